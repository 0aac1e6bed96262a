#include "mocap/eval/reference_fill.h"

#include <cmath>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

namespace mocap {
namespace {

constexpr double kRateHz = 100.0;

// One marker moving with p(t) = p0 + v t + 0.5 a t^2.
Recording OneMarker(int frames, const Eigen::Vector3d& v, const Eigen::Vector3d& a) {
  Recording body({"m"}, kRateHz);
  for (int f = 0; f < frames; ++f) {
    const double t = f / kRateHz;
    body.AddFrame(t);
    body.SetPosition(f, 0, Eigen::Vector3d(1, 2, 3) + v * t + 0.5 * a * t * t);
  }
  return body;
}

// A 4-marker rigid body with constant linear velocity of its centroid and a
// constant angular velocity about a fixed axis.
const std::vector<Eigen::Vector3d> kLayout = {
    {0.1, 0.0, 0.0}, {-0.05, 0.08, 0.0}, {-0.05, -0.08, 0.01}, {0.0, 0.0, -0.01}};

Eigen::Vector3d Centred(int m) {
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : kLayout) c += p;
  return kLayout[m] - c / 4.0;
}

Recording RigidBody(int frames) {
  Recording body({"b:1", "b:2", "b:3", "b:4"}, kRateHz);
  const Eigen::Vector3d axis = Eigen::Vector3d(0.2, -0.3, 1.0).normalized();
  for (int f = 0; f < frames; ++f) {
    const double t = f / kRateHz;
    body.AddFrame(t);
    const Eigen::Matrix3d r = Eigen::AngleAxisd(1.5 * t, axis).toRotationMatrix();
    const Eigen::Vector3d c = Eigen::Vector3d(0.5, -0.2, 1.0) + Eigen::Vector3d(0.6, 0.3, -0.1) * t;
    for (int m = 0; m < 4; ++m) body.SetPosition(f, m, r * Centred(m) + c);
  }
  return body;
}

std::vector<Eigen::Vector3d> CentredLayout() {
  std::vector<Eigen::Vector3d> layout;
  for (int m = 0; m < 4; ++m) layout.push_back(Centred(m));
  return layout;
}

double MaxHiddenError(const Recording& filled, const Recording& truth, const HiddenMask& hidden) {
  double worst = 0.0;
  for (int f = 0; f < truth.num_frames(); ++f) {
    for (int m = 0; m < truth.num_markers(); ++m) {
      if (!hidden.IsHidden(f, m)) continue;
      if (!filled.IsSeen(f, m)) return INFINITY;
      worst = std::max(worst, (filled.Position(f, m) - truth.Position(f, m)).norm());
    }
  }
  return worst;
}

TEST(HiddenMaskTest, HideAndApply) {
  const Recording body = RigidBody(10);
  HiddenMask hidden(10, 4);
  hidden.HideFrames(2, 3, 7);
  hidden.HideFrames(0, 8, 50);  // clipped
  hidden.Hide(1, 1);
  EXPECT_EQ(hidden.CountHidden(), 4 + 2 + 1);
  EXPECT_TRUE(hidden.IsHidden(3, 2));
  EXPECT_FALSE(hidden.IsHidden(7, 2));
  const Recording applied = ApplyHiddenMask(body, hidden);
  EXPECT_FALSE(applied.IsSeen(3, 2));
  EXPECT_FALSE(applied.IsSeen(9, 0));
  EXPECT_TRUE(applied.IsSeen(7, 2));
  EXPECT_TRUE(applied.IsSeen(3, 1));
}

TEST(ReferenceFillTest, HoldRepeatsLastSeenSample) {
  const Recording truth = OneMarker(50, {1.0, 0.0, 0.0}, Eigen::Vector3d::Zero());
  HiddenMask hidden(50, 1);
  hidden.HideFrames(0, 20, 30);
  hidden.Hide(0, 0);  // nothing seen before: unfilled
  const Recording filled = FillHold(ApplyHiddenMask(truth, hidden), hidden);
  for (int f = 20; f < 30; ++f) {
    EXPECT_NEAR((filled.Position(f, 0) - truth.Position(19, 0)).norm(), 0.0, 1e-15) << f;
  }
  EXPECT_FALSE(filled.IsSeen(0, 0));
}

TEST(ReferenceFillTest, ConstantVelocityExactOnLinearMotionAndHandValueUnderAcceleration) {
  const Recording linear = OneMarker(60, {0.7, -0.2, 0.1}, Eigen::Vector3d::Zero());
  HiddenMask hidden(60, 1);
  hidden.HideFrames(0, 30, 50);
  const ReferenceFillOptions options;
  EXPECT_LT(MaxHiddenError(FillConstantVelocity(ApplyHiddenMask(linear, hidden), hidden, options),
                           linear, hidden), 1e-12);
  // x(t) = 1 + 0.5 a t^2 with a = 2: the velocity from frames 19 and 29 (0.1 s
  // apart) is a * 0.24 = 0.48 m/s; at frame 39 (0.1 s after frame 29)
  // x = x(0.29) + 0.048 = 1.0841 + 0.048 = 1.1321; the truth is 1.1521.
  const Recording accel = OneMarker(60, Eigen::Vector3d::Zero(), {2.0, 0.0, 0.0});
  const Recording filled = FillConstantVelocity(ApplyHiddenMask(accel, hidden), hidden, options);
  EXPECT_NEAR(filled.Position(39, 0).x(), 1.1321, 1e-12);
  EXPECT_NEAR(accel.Position(39, 0).x(), 1.1521, 1e-12);
}

TEST(ReferenceFillTest, RigidFitsWithThreeSeenAndExtrapolatesPoseWithFewer) {
  const Recording truth = RigidBody(80);
  const std::vector<Eigen::Vector3d> layout = CentredLayout();
  const ReferenceFillOptions options;
  // One hidden: 3 seen, the rigid fit places it exactly.
  HiddenMask one(80, 4);
  one.HideFrames(1, 30, 70);
  EXPECT_LT(MaxHiddenError(FillRigid(ApplyHiddenMask(truth, one), one, layout, options), truth, one),
            1e-12);
  // Two hidden: 2 seen (< 3), the pose is extrapolated with constant linear and
  // angular velocity, which is exact for this motion.
  HiddenMask two(80, 4);
  two.HideFrames(0, 30, 70);
  two.HideFrames(3, 30, 70);
  EXPECT_LT(MaxHiddenError(FillRigid(ApplyHiddenMask(truth, two), two, layout, options), truth, two),
            1e-9);
  // Per-marker constant velocity cannot follow the rotation.
  EXPECT_GT(MaxHiddenError(FillConstantVelocity(ApplyHiddenMask(truth, two), two, options), truth,
                           two), 0.005);
}

TEST(ReferenceFillTest, CausalMethodsIgnoreTheFuture) {
  const Recording truth = RigidBody(80);
  HiddenMask hidden(80, 4);
  hidden.HideFrames(0, 30, 60);
  hidden.HideFrames(2, 30, 60);
  Recording altered = truth;  // the future after frame 45 changes completely
  for (int f = 46; f < 80; ++f) {
    for (int m = 0; m < 4; ++m) altered.SetPosition(f, m, Eigen::Vector3d(5, 5, 5));
  }
  const auto methods = ReferenceFillMethods(CentredLayout(), ReferenceFillOptions());
  ASSERT_EQ(methods.size(), 4u);
  EXPECT_EQ(methods[0].name, "hold");
  EXPECT_EQ(methods[1].name, "cv");
  EXPECT_EQ(methods[2].name, "rigid");
  EXPECT_EQ(methods[3].name, "spline");
  for (const NamedFillMethod& method : methods) {
    const Recording a = method.fill(ApplyHiddenMask(truth, hidden), hidden);
    const Recording b = method.fill(ApplyHiddenMask(altered, hidden), hidden);
    double max_change = 0.0;
    for (int f = 30; f <= 45; ++f) {
      for (int m : {0, 2}) max_change = std::max(max_change, (a.Position(f, m) - b.Position(f, m)).norm());
    }
    if (method.offline) {
      EXPECT_GT(max_change, 0.01) << method.name << " should use frames after the gap";
    } else {
      EXPECT_EQ(max_change, 0.0) << method.name;
    }
  }
  EXPECT_TRUE(methods[3].offline);
  EXPECT_FALSE(methods[0].offline || methods[1].offline || methods[2].offline);
}

TEST(ReferenceFillTest, SplineHandValueAndSmoothMotion) {
  // Knots (0,0), (1,1), (2,0): M1 = -3, S(0.5) = 0.5 + 0.375 * 3 / 6 = 0.6875.
  const NaturalCubicSpline spline({0.0, 1.0, 2.0}, {0.0, 1.0, 0.0});
  EXPECT_NEAR(spline.Evaluate(0.5), 0.6875, 1e-12);
  EXPECT_NEAR(spline.Evaluate(1.5), 0.6875, 1e-12);
  EXPECT_NEAR(spline.Evaluate(1.0), 1.0, 1e-12);
  EXPECT_NEAR(NaturalCubicSpline({0.0, 2.0}, {1.0, 3.0}).Evaluate(0.5), 1.5, 1e-12);
  EXPECT_TRUE(std::isnan(NaturalCubicSpline({}, {}).Evaluate(0.0)));

  // A marker on a circle: the spline across a 0.2 s gap beats constant velocity.
  Recording body({"m"}, kRateHz);
  for (int f = 0; f < 100; ++f) {
    const double t = f / kRateHz;
    body.AddFrame(t);
    body.SetPosition(f, 0, Eigen::Vector3d(0.3 * std::cos(3 * t), 0.3 * std::sin(3 * t), 1.0));
  }
  HiddenMask hidden(100, 1);
  hidden.HideFrames(0, 40, 60);
  const Recording input = ApplyHiddenMask(body, hidden);
  const double spline_error = MaxHiddenError(FillSpline(input, hidden, {}), body, hidden);
  const double cv_error = MaxHiddenError(FillConstantVelocity(input, hidden, {}), body, hidden);
  EXPECT_LT(spline_error, 2e-3);
  EXPECT_GT(cv_error, 10 * spline_error);
  // Linear motion is reproduced exactly.
  const Recording linear = OneMarker(60, {0.7, -0.2, 0.1}, Eigen::Vector3d::Zero());
  HiddenMask lh(60, 1);
  lh.HideFrames(0, 20, 40);
  EXPECT_LT(MaxHiddenError(FillSpline(ApplyHiddenMask(linear, lh), lh, {}), linear, lh), 1e-12);
}

TEST(ReferenceFillTest, SplineUsesTenSeenSamplesEachSide) {
  // A jump far from the gap (more than 10 samples away) does not change the fill.
  Recording body = OneMarker(80, {0.5, 0.0, 0.0}, Eigen::Vector3d::Zero());
  HiddenMask hidden(80, 1);
  hidden.HideFrames(0, 40, 50);
  const Recording base = FillSpline(ApplyHiddenMask(body, hidden), hidden, {});
  Recording far = body;
  far.SetPosition(29, 0, Eigen::Vector3d(9, 9, 9));  // 11th sample before the gap
  far.SetPosition(60, 0, Eigen::Vector3d(9, 9, 9));  // 11th sample after
  const Recording same = FillSpline(ApplyHiddenMask(far, hidden), hidden, {});
  Recording near = body;
  near.SetPosition(30, 0, Eigen::Vector3d(9, 9, 9));  // 10th sample before
  const Recording changed = FillSpline(ApplyHiddenMask(near, hidden), hidden, {});
  for (int f = 40; f < 50; ++f) {
    EXPECT_EQ(base.Position(f, 0), same.Position(f, 0)) << f;
  }
  EXPECT_GT((changed.Position(45, 0) - base.Position(45, 0)).norm(), 1e-5);
}

}  // namespace
}  // namespace mocap
