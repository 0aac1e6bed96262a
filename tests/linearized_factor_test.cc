// LinearizedFactor answers from its copies exactly when the wrapped factor
// would give the same bits: at the parameters of its last evaluation with
// Jacobians, with every Jacobian asked for among those it kept. Anywhere else
// it evaluates the factor, and a residual-only evaluation leaves the copies.
#include "cost_functions/linearized_factor.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include <ceres/sized_cost_function.h>
#include <gtest/gtest.h>

namespace mocap {
namespace {

// r = (a0 * b0, a1 + b0^2), blocks a (2) and b (1); counts its evaluations.
class CountingFactor : public ceres::SizedCostFunction<2, 2, 1> {
 public:
  explicit CountingFactor(int* evaluations) : evaluations_(evaluations) {}
  bool Evaluate(double const* const* p, double* r, double** j) const override {
    ++*evaluations_;
    const double* a = p[0];
    const double b = p[1][0];
    r[0] = a[0] * b;
    r[1] = a[1] + b * b;
    if (j == nullptr) return true;
    if (j[0] != nullptr) {  // row-major 2 x 2
      j[0][0] = b;
      j[0][1] = 0.0;
      j[0][2] = 0.0;
      j[0][3] = 1.0;
    }
    if (j[1] != nullptr) {  // 2 x 1
      j[1][0] = a[0];
      j[1][1] = 2.0 * b;
    }
    return true;
  }

 private:
  int* evaluations_;
};

struct Point {
  std::array<double, 2> a;
  double b;
  std::array<const double*, 2> blocks() const { return {a.data(), &b}; }
};

struct Answer {
  std::array<double, 2> r = {NAN, NAN};
  std::array<double, 4> ja = {NAN, NAN, NAN, NAN};
  std::array<double, 2> jb = {NAN, NAN};
};

Answer Expected(const Point& x) {
  Answer e;
  e.r = {x.a[0] * x.b, x.a[1] + x.b * x.b};
  e.ja = {x.b, 0.0, 0.0, 1.0};
  e.jb = {x.a[0], 2.0 * x.b};
  return e;
}

// Evaluates with the Jacobians of the blocks asked for (a, b).
Answer Evaluate(const LinearizedFactor& f, const Point& x, bool want_a, bool want_b,
                bool residuals_only = false) {
  Answer out;
  const std::array<const double*, 2> blocks = x.blocks();
  std::array<double*, 2> jacobians = {want_a ? out.ja.data() : nullptr, want_b ? out.jb.data() : nullptr};
  EXPECT_TRUE(f.Evaluate(blocks.data(), out.r.data(), residuals_only ? nullptr : jacobians.data()));
  return out;
}

void ExpectAnswer(const Answer& got, const Answer& expected, bool a, bool b) {
  EXPECT_EQ(got.r, expected.r);
  if (a) {
    EXPECT_EQ(got.ja, expected.ja);
  }
  if (b) {
    EXPECT_EQ(got.jb, expected.jb);
  }
}

TEST(LinearizedFactorTest, AnswersFromItsCopiesOnlyAtTheirPoint) {
  int evaluations = 0;
  LinearizedFactor f(new CountingFactor(&evaluations));
  ASSERT_EQ(f.num_residuals(), 2);
  ASSERT_EQ(f.parameter_block_sizes(), (std::vector<int32_t>{2, 1}));
  const Point x{{1.5, -2.0}, 0.25};
  const Point y{{1.5, -2.0}, std::nextafter(0.25, 1.0)};  // one bit away in b

  // Nothing kept yet: the factor is evaluated, with or without Jacobians.
  ExpectAnswer(Evaluate(f, x, false, false, /*residuals_only=*/true), Expected(x), false, false);
  EXPECT_EQ(evaluations, 1);
  ExpectAnswer(Evaluate(f, x, true, true), Expected(x), true, true);
  EXPECT_EQ(evaluations, 2);
  // The same point: the copies, residuals only or with any Jacobians.
  ExpectAnswer(Evaluate(f, x, true, true), Expected(x), true, true);
  ExpectAnswer(Evaluate(f, x, false, true), Expected(x), false, true);
  ExpectAnswer(Evaluate(f, x, false, false, /*residuals_only=*/true), Expected(x), false, false);
  EXPECT_EQ(evaluations, 2);
  EXPECT_EQ(f.residuals()[1], Expected(x).r[1]);
  EXPECT_EQ(f.jacobian(1)[1], Expected(x).jb[1]);

  // Another point, residuals only: evaluated, and the copies stay at x.
  ExpectAnswer(Evaluate(f, y, false, false, /*residuals_only=*/true), Expected(y), false, false);
  EXPECT_EQ(evaluations, 3);
  ExpectAnswer(Evaluate(f, x, true, true), Expected(x), true, true);
  EXPECT_EQ(evaluations, 3);
  // Another point with Jacobians: evaluated, and the copies move there.
  ExpectAnswer(Evaluate(f, y, true, true), Expected(y), true, true);
  EXPECT_EQ(evaluations, 4);
  EXPECT_EQ(f.jacobian(1)[1], Expected(y).jb[1]);
  ExpectAnswer(Evaluate(f, y, true, true), Expected(y), true, true);
  EXPECT_EQ(evaluations, 4);
  ExpectAnswer(Evaluate(f, x, true, true), Expected(x), true, true);
  EXPECT_EQ(evaluations, 5);
}

// A block held constant by Ceres (its Jacobian not asked for) is not kept: a
// later request for that Jacobian at the same point evaluates the factor.
TEST(LinearizedFactorTest, AJacobianNotKeptIsEvaluatedWhenAskedFor) {
  int evaluations = 0;
  LinearizedFactor f(new CountingFactor(&evaluations));
  const Point x{{-0.5, 3.0}, 2.0};
  ExpectAnswer(Evaluate(f, x, true, false), Expected(x), true, false);
  EXPECT_EQ(evaluations, 1);
  ExpectAnswer(Evaluate(f, x, true, false), Expected(x), true, false);
  EXPECT_EQ(evaluations, 1);
  ExpectAnswer(Evaluate(f, x, true, true), Expected(x), true, true);
  EXPECT_EQ(evaluations, 2);
  ExpectAnswer(Evaluate(f, x, false, true), Expected(x), false, true);
  EXPECT_EQ(evaluations, 2);
}

// Relinearize evaluates every Jacobian at the point, whatever was kept, and
// later evaluations there answer from it.
TEST(LinearizedFactorTest, RelinearizeKeepsEveryJacobianAtThePoint) {
  int evaluations = 0;
  LinearizedFactor f(new CountingFactor(&evaluations));
  const Point x{{0.75, 1.0}, -1.25};
  const Point y{{0.5, 1.0}, -1.25};
  ExpectAnswer(Evaluate(f, x, true, false), Expected(x), true, false);
  const std::array<const double*, 2> blocks = y.blocks();
  ASSERT_TRUE(f.Relinearize(blocks.data()));
  EXPECT_EQ(evaluations, 2);
  const Answer e = Expected(y);
  for (int i = 0; i < 2; ++i) EXPECT_EQ(f.residuals()[i], e.r[i]);
  for (int i = 0; i < 4; ++i) EXPECT_EQ(f.jacobian(0)[i], e.ja[i]);
  for (int i = 0; i < 2; ++i) EXPECT_EQ(f.jacobian(1)[i], e.jb[i]);
  ExpectAnswer(Evaluate(f, y, true, true), e, true, true);
  EXPECT_EQ(evaluations, 2);
}

}  // namespace
}  // namespace mocap
