#include "mocap/model/control_history.h"

#include <gtest/gtest.h>

namespace mocap {
namespace {

// Commands at the paper's 10 Hz ticks: throttle 70 + k, steering 60 - k.
ControlHistory TenTicks() {
  ControlHistory history;
  for (int k = 0; k < 10; ++k) EXPECT_TRUE(history.Add(0.1 * k, Controls{70.0 + k, 60.0 - k}));
  return history;
}

TEST(ControlHistoryTest, DelayedCommandsUseThePapersTransportDelays) {
  const ControlHistory history = TenTicks();
  // At tick 7 (0.7 s): throttle from tick 3 (0.4 s earlier), steering from tick 5.
  const Controls u = *history.Delayed(0.7, 0.4, 0.2);
  EXPECT_DOUBLE_EQ(u.u_throttle, 73.0);
  EXPECT_DOUBLE_EQ(u.u_steering, 55.0);
  // Zero-order hold between ticks, and float sums count as the tick.
  EXPECT_DOUBLE_EQ(history.At(0.35)->u_throttle, 73.0);
  EXPECT_DOUBLE_EQ(history.At(0.1 + 0.2)->u_throttle, 73.0);
  // Before the first sample: the first command.
  EXPECT_DOUBLE_EQ(history.At(-1.0)->u_throttle, 70.0);
}

TEST(ControlHistoryTest, RejectsOlderSamplesAndReplacesEqualTimes) {
  ControlHistory history = TenTicks();
  EXPECT_FALSE(history.Add(0.5, Controls{1.0, 1.0}));
  EXPECT_TRUE(history.Add(0.9, Controls{99.0, 1.0}));
  EXPECT_EQ(history.size(), 10);
  EXPECT_DOUBLE_EQ(history.At(5.0)->u_throttle, 99.0);
  EXPECT_FALSE(history.Add(std::nan(""), Controls{1.0, 1.0}));
  EXPECT_FALSE(ControlHistory().At(0.0).has_value());
}

TEST(ControlHistoryTest, DropBeforeKeepsTheCommandInEffect) {
  ControlHistory history = TenTicks();
  history.DropBefore(0.45);
  EXPECT_EQ(history.size(), 6);
  EXPECT_DOUBLE_EQ(history.At(0.45)->u_throttle, 74.0);
  EXPECT_NEAR(history.oldest_time_s(), 0.4, 1e-12);
}

}  // namespace
}  // namespace mocap
