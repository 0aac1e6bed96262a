#include "mocap/core/recording.h"

#include <cmath>

#include <gtest/gtest.h>

namespace mocap {
namespace {

Recording MakeRecording() {
  Recording recording({"car:M1", "car:M2", "other:M1", "car:M3"}, 100.0);
  for (int f = 0; f < 3; ++f) {
    recording.AddFrame(0.01 * f);
    for (int m = 0; m < recording.num_markers(); ++m) {
      recording.SetPosition(f, m, Eigen::Vector3d(f, m, 1.0));
    }
  }
  return recording;
}

TEST(RecordingTest, NonFinitePositionIsNotSeen) {
  Recording recording = MakeRecording();
  EXPECT_TRUE(recording.IsSeen(1, 2));
  recording.SetPosition(1, 2, Eigen::Vector3d(std::nan(""), 0.0, 0.0));
  EXPECT_FALSE(recording.IsSeen(1, 2));
  recording.SetPosition(2, 0, Eigen::Vector3d(INFINITY, 0.0, 0.0));
  EXPECT_FALSE(recording.IsSeen(2, 0));
  EXPECT_EQ(recording.FrameAt(1).NumSeen(), 3);
  EXPECT_FALSE(recording.FrameAt(1).marker_world_m[2].has_value());
}

TEST(RecordingTest, SelectByPrefixKeepsFileOrder) {
  const Recording recording = MakeRecording();
  std::vector<int> indices;
  std::string error;
  ASSERT_TRUE(SelectMarkersByPrefix(recording.labels(), "car", &indices, &error)) << error;
  EXPECT_EQ(indices, (std::vector<int>{0, 1, 3}));
  ASSERT_TRUE(SelectMarkersByPrefix(recording.labels(), "car:", &indices, &error)) << error;
  EXPECT_EQ(indices.size(), 3u);
  // "ca" is not a body name: prefixes match whole names before ':'.
  EXPECT_FALSE(SelectMarkersByPrefix(recording.labels(), "ca", &indices, &error));
  EXPECT_NE(error.find("'car:M1'"), std::string::npos) << error;
}

TEST(RecordingTest, SelectByNameRejectsUnknownAndRepeatedLabels) {
  const Recording recording = MakeRecording();
  std::vector<int> indices;
  std::string error;
  ASSERT_TRUE(SelectMarkersByName(recording.labels(), {"car:M3", "other:M1"}, &indices, &error));
  EXPECT_EQ(indices, (std::vector<int>{3, 2}));
  EXPECT_FALSE(SelectMarkersByName(recording.labels(), {"car:M9"}, &indices, &error));
  EXPECT_NE(error.find("unknown marker label 'car:M9'"), std::string::npos) << error;
  EXPECT_NE(error.find("4 labels exist"), std::string::npos) << error;
  EXPECT_FALSE(SelectMarkersByName(recording.labels(), {"car:M1", "car:M1"}, &indices, &error));
  EXPECT_FALSE(SelectMarkersByName(recording.labels(), {}, &indices, &error));
}

TEST(RecordingTest, SelectMarkersCopiesPositionsAndControls) {
  Recording recording = MakeRecording();
  recording.SetControls(1, Controls{80.0, 61.0});
  recording.SetMissing(2, 3);
  const Recording body = recording.SelectMarkers({3, 0});
  ASSERT_EQ(body.num_markers(), 2);
  ASSERT_EQ(body.num_frames(), 3);
  EXPECT_EQ(body.labels()[0], "car:M3");
  EXPECT_EQ(body.Position(1, 0), Eigen::Vector3d(1, 3, 1));
  EXPECT_FALSE(body.IsSeen(2, 0));
  EXPECT_TRUE(body.has_controls());
  ASSERT_TRUE(body.controls(1).has_value());
  EXPECT_DOUBLE_EQ(body.controls(1)->u_steering, 61.0);
  EXPECT_FALSE(body.controls(0).has_value());
}

TEST(RecordingTest, SplitCommaList) {
  EXPECT_EQ(SplitCommaList("A,B,,C"), (std::vector<std::string>{"A", "B", "C"}));
  EXPECT_TRUE(SplitCommaList("").empty());
}

}  // namespace
}  // namespace mocap
