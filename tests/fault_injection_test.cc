// The fault injection of eval/fault_injection.h on a small hand-made recording:
// every fault changes exactly its marker's samples over its span, by the stated
// amount, and refuses faults outside the recording.
#include "mocap/eval/fault_injection.h"

#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>

namespace mocap {
namespace {

// 3 markers, 100 frames at 50 Hz; marker i at (i, f / 100, 0.5 i) in frame f;
// marker 2 not seen in frames 10..12.
Recording MakeRecording(bool planar) {
  Recording recording({"a", "b", "c"}, 50.0);
  recording.planar = planar;
  for (int f = 0; f < 100; ++f) {
    recording.AddFrame(f / 50.0);
    for (int i = 0; i < 3; ++i) {
      recording.SetPosition(f, i, Eigen::Vector3d(i, f / 100.0, planar ? 0.0 : 0.5 * i));
    }
  }
  for (int f = 10; f < 13; ++f) recording.SetMissing(f, 2);
  return recording;
}

// Every sample outside (span, markers) is unchanged, seen state included.
void ExpectUnchangedOutside(const Recording& original, const FaultedRecording& faulted) {
  for (int f = 0; f < original.num_frames(); ++f) {
    for (int i = 0; i < original.num_markers(); ++i) {
      const bool faulted_sample =
          faulted.span.Contains(f) &&
          std::find(faulted.markers.begin(), faulted.markers.end(), i) != faulted.markers.end();
      if (faulted_sample) continue;
      ASSERT_EQ(original.IsSeen(f, i), faulted.recording.IsSeen(f, i)) << f << " " << i;
      if (original.IsSeen(f, i)) {
        EXPECT_EQ(original.Position(f, i), faulted.recording.Position(f, i)) << f << " " << i;
      }
    }
  }
}

TEST(FaultInjectionTest, SwapExchangesTwoMarkersForItsDuration) {
  const Recording recording = MakeRecording(false);
  SwapFault fault;
  fault.marker_a = 0;
  fault.marker_b = 2;
  fault.first_frame = 5;
  fault.duration_s = 0.2;  // 10 frames at 50 Hz
  FaultedRecording faulted;
  std::string error;
  ASSERT_TRUE(InjectSwap(recording, fault, &faulted, &error)) << error;
  EXPECT_EQ(faulted.span.first_frame, 5);
  EXPECT_EQ(faulted.span.end_frame, 15);
  ExpectUnchangedOutside(recording, faulted);
  for (int f = 5; f < 15; ++f) {
    ASSERT_EQ(faulted.recording.IsSeen(f, 0), recording.IsSeen(f, 2)) << f;
    ASSERT_EQ(faulted.recording.IsSeen(f, 2), recording.IsSeen(f, 0)) << f;
    if (recording.IsSeen(f, 2)) {
      EXPECT_EQ(faulted.recording.Position(f, 0), recording.Position(f, 2));
    }
    EXPECT_EQ(faulted.recording.Position(f, 2), recording.Position(f, 0));
  }
  // The missing samples of marker 2 moved to marker 0.
  EXPECT_FALSE(faulted.recording.IsSeen(11, 0));
  EXPECT_TRUE(faulted.recording.IsSeen(11, 2));
}

TEST(FaultInjectionTest, GhostIsOffsetByItsDistanceInOneSeededDirection) {
  for (bool planar : {false, true}) {
    const Recording recording = MakeRecording(planar);
    GhostFault fault;
    fault.marker = 1;
    fault.first_frame = 20;
    fault.seed = 7;
    FaultedRecording faulted;
    std::string error;
    ASSERT_TRUE(InjectGhost(recording, fault, &faulted, &error)) << error;
    EXPECT_EQ(faulted.span.num_frames(), 25);  // 0.5 s at 50 Hz
    ExpectUnchangedOutside(recording, faulted);
    const Eigen::Vector3d offset0 =
        faulted.recording.Position(20, 1) - recording.Position(20, 1);
    for (int f = 20; f < 45; ++f) {
      const Eigen::Vector3d offset = faulted.recording.Position(f, 1) - recording.Position(f, 1);
      EXPECT_NEAR(offset.norm(), 0.02, 1e-12);
      EXPECT_LT((offset - offset0).norm(), 1e-12);  // one direction for the whole fault
    }
    if (planar) {
      EXPECT_EQ(offset0.z(), 0.0);
    }
    // The same seed, the same ghost; another seed, another direction.
    FaultedRecording again, other;
    ASSERT_TRUE(InjectGhost(recording, fault, &again, &error));
    fault.seed = 8;
    ASSERT_TRUE(InjectGhost(recording, fault, &other, &error));
    EXPECT_EQ(again.recording.Position(30, 1), faulted.recording.Position(30, 1));
    EXPECT_GT((other.recording.Position(30, 1) - faulted.recording.Position(30, 1)).norm(), 1e-6);
  }
}

TEST(FaultInjectionTest, JumpMovesAMarkerForThreeFramesAndLeavesHiddenSamplesHidden) {
  const Recording recording = MakeRecording(false);
  JumpFault fault;
  fault.marker = 2;
  fault.first_frame = 9;  // frames 9, 10, 11: 10 and 11 are not seen
  FaultedRecording faulted;
  std::string error;
  ASSERT_TRUE(InjectJump(recording, fault, &faulted, &error)) << error;
  EXPECT_EQ(faulted.span.first_frame, 9);
  EXPECT_EQ(faulted.span.end_frame, 12);
  ExpectUnchangedOutside(recording, faulted);
  EXPECT_NEAR((faulted.recording.Position(9, 2) - recording.Position(9, 2)).norm(), 0.05, 1e-12);
  EXPECT_FALSE(faulted.recording.IsSeen(10, 2));
  EXPECT_FALSE(faulted.recording.IsSeen(11, 2));
  EXPECT_EQ(faulted.recording.Position(13, 2), recording.Position(13, 2));
}

TEST(FaultInjectionTest, ReacquireHidesThenOffsetsForItsSpanOrTheRest) {
  const Recording recording = MakeRecording(false);
  ReacquireFault fault;
  fault.marker = 0;
  fault.first_frame = 30;
  fault.hidden_s = 0.2;  // frames 30..39
  fault.offset_s = 0.4;  // frames 40..59
  FaultedRecording faulted;
  std::string error;
  ASSERT_TRUE(InjectReacquire(recording, fault, &faulted, &error)) << error;
  EXPECT_EQ(faulted.span.first_frame, 30);
  EXPECT_EQ(faulted.span.end_frame, 60);
  ExpectUnchangedOutside(recording, faulted);
  for (int f = 30; f < 40; ++f) EXPECT_FALSE(faulted.recording.IsSeen(f, 0)) << f;
  for (int f = 40; f < 60; ++f) {
    EXPECT_NEAR((faulted.recording.Position(f, 0) - recording.Position(f, 0)).norm(), 0.01, 1e-12);
  }
  fault.offset_s = 0.0;  // the rest of the capture
  ASSERT_TRUE(InjectReacquire(recording, fault, &faulted, &error)) << error;
  EXPECT_EQ(faulted.span.end_frame, 100);
  EXPECT_NEAR((faulted.recording.Position(99, 0) - recording.Position(99, 0)).norm(), 0.01, 1e-12);
}

TEST(FaultInjectionTest, RefusesFaultsOutsideTheRecording) {
  const Recording recording = MakeRecording(false);
  FaultedRecording faulted;
  std::string error;
  SwapFault swap;
  swap.marker_b = 0;  // the same marker twice
  EXPECT_FALSE(InjectSwap(recording, swap, &faulted, &error));
  EXPECT_NE(error.find("differ"), std::string::npos) << error;
  swap.marker_b = 3;  // no such marker
  EXPECT_FALSE(InjectSwap(recording, swap, &faulted, &error));
  EXPECT_NE(error.find("marker 3"), std::string::npos) << error;
  GhostFault ghost;
  ghost.first_frame = 90;  // 25 frames do not fit
  EXPECT_FALSE(InjectGhost(recording, ghost, &faulted, &error));
  EXPECT_NE(error.find("not inside"), std::string::npos) << error;
  JumpFault jump;
  jump.frames = 0;
  EXPECT_FALSE(InjectJump(recording, jump, &faulted, &error));
  ReacquireFault reacquire;
  reacquire.first_frame = 80;
  reacquire.hidden_s = 0.4;  // hidden to the end
  reacquire.offset_s = 0.0;
  EXPECT_FALSE(InjectReacquire(recording, reacquire, &faulted, &error));
  EXPECT_NE(error.find("never re-acquired"), std::string::npos) << error;
}

TEST(FaultInjectionTest, ParsesTheFaultList) {
  std::vector<FaultType> types;
  std::string error;
  ASSERT_TRUE(ParseFaultList("swap,ghost,jump,reacquire", &types, &error)) << error;
  ASSERT_EQ(types.size(), 4u);
  EXPECT_EQ(types[3], FaultType::kReacquire);
  EXPECT_FALSE(ParseFaultList("swap,swap", &types, &error));
  EXPECT_FALSE(ParseFaultList("mirror", &types, &error));
  EXPECT_NE(error.find("mirror"), std::string::npos);
  EXPECT_FALSE(ParseFaultList("", &types, &error));
}

TEST(FaultInjectionTest, RandomDirectionsAreUnitAndSpreadOverTheSphere) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  constexpr int kDraws = 2000;
  for (uint64_t seed = 0; seed < kDraws; ++seed) {
    const Eigen::Vector3d d = RandomDirection(seed, false);
    ASSERT_NEAR(d.norm(), 1.0, 1e-12);
    mean += d / kDraws;
  }
  // Uniform on the sphere: each coordinate has variance 1/3, so the mean of
  // 2000 has a standard deviation of 0.013; 0.06 is over 4 of them.
  EXPECT_LT(mean.cwiseAbs().maxCoeff(), 0.06);
}

}  // namespace
}  // namespace mocap
