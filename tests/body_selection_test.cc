// Body selection (--body_prefix, --markers, --bodies=all) through the library,
// without spawning mocap_estimator.
#include "mocap/app/body_selection.h"

#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace mocap {
namespace {

// A capture with the given labels and one frame (selection reads only labels).
Recording WithLabels(const std::vector<std::string>& labels) {
  Recording recording(labels, 100.0);
  recording.AddFrame(0.0);
  return recording;
}

// A Vicon-like file: two bodies, a loose marker between them, a label that
// starts with ':' and a third body after them.
const std::vector<std::string> kLabels = {"A:M1", "A:M2", "loose", "B:M1", "A:M3",
                                          ":odd",  "B:M2", "B:M3",  "C:M1"};

struct Selected {
  bool ok = false;
  std::vector<BodySelection> bodies;
  std::vector<std::string> left_out;
  std::string error;
};

Selected Select(const std::vector<std::string>& labels, const std::string& body_prefix,
                const std::string& markers, const std::string& bodies) {
  BodySelectionOptions options;
  options.body_prefix = body_prefix;
  options.markers = markers;
  options.bodies = bodies;
  Selected s;
  s.ok = SelectBodies(WithLabels(labels), "capture.c3d", options, &s.bodies, &s.left_out, &s.error);
  return s;
}

TEST(BodySelectionTest, BodyPrefixesSelectTheirLabelsInFileOrder) {
  const Selected s = Select(kLabels, "B,A", "", "");
  ASSERT_TRUE(s.ok) << s.error;
  ASSERT_EQ(s.bodies.size(), 2u);
  EXPECT_EQ(s.bodies[0].name, "B");  // the order of --body_prefix
  EXPECT_EQ(s.bodies[0].indices, (std::vector<int>{3, 6, 7}));
  EXPECT_EQ(s.bodies[1].name, "A");
  EXPECT_EQ(s.bodies[1].indices, (std::vector<int>{0, 1, 4}));
  EXPECT_TRUE(s.left_out.empty());
}

TEST(BodySelectionTest, PrefixWithTrailingColonNamesTheBodyWithoutIt) {
  const Selected s = Select(kLabels, "C:", "", "");
  ASSERT_TRUE(s.ok) << s.error;
  ASSERT_EQ(s.bodies.size(), 1u);
  EXPECT_EQ(s.bodies[0].name, "C");
  EXPECT_EQ(s.bodies[0].indices, (std::vector<int>{8}));
}

TEST(BodySelectionTest, UnknownPrefixIsAnErrorNamingTheFileAndThePrefix) {
  const Selected s = Select(kLabels, "A,D", "", "");
  EXPECT_FALSE(s.ok);
  EXPECT_NE(s.error.find("capture.c3d"), std::string::npos) << s.error;
  EXPECT_NE(s.error.find("'D:'"), std::string::npos) << s.error;
}

TEST(BodySelectionTest, BodiesAllGroupsByPrefixAndLeavesOutLabelsWithoutOne) {
  const Selected s = Select(kLabels, "", "", "all");
  ASSERT_TRUE(s.ok) << s.error;
  ASSERT_EQ(s.bodies.size(), 3u);
  // In order of first appearance, each with its markers in file order.
  EXPECT_EQ(s.bodies[0].name, "A");
  EXPECT_EQ(s.bodies[0].indices, (std::vector<int>{0, 1, 4}));
  EXPECT_EQ(s.bodies[1].name, "B");
  EXPECT_EQ(s.bodies[1].indices, (std::vector<int>{3, 6, 7}));
  EXPECT_EQ(s.bodies[2].name, "C");
  EXPECT_EQ(s.bodies[2].indices, (std::vector<int>{8}));
  // "loose" has no ':'; ":odd" has an empty prefix: neither belongs to a body.
  EXPECT_EQ(s.left_out, (std::vector<std::string>{"loose", ":odd"}));
}

TEST(BodySelectionTest, BodiesAllWithoutAnyPrefixedLabelIsAnError) {
  const Selected s = Select({"M1", "M2", "M3"}, "", "", "all");
  EXPECT_FALSE(s.ok);
  EXPECT_NE(s.error.find("capture.c3d"), std::string::npos) << s.error;
  EXPECT_NE(s.error.find("BODY:MARKER"), std::string::npos) << s.error;
  // The labels left out are reported even when nothing is selected.
  EXPECT_EQ(s.left_out, (std::vector<std::string>{"M1", "M2", "M3"}));
}

TEST(BodySelectionTest, BodiesTakesOnlyAllAndNotWithOtherSelections) {
  Selected s = Select(kLabels, "", "", "every");
  EXPECT_FALSE(s.ok);
  EXPECT_NE(s.error.find("--bodies='every'"), std::string::npos) << s.error;
  s = Select(kLabels, "A", "", "all");
  EXPECT_FALSE(s.ok);
  EXPECT_NE(s.error.find("cannot be combined"), std::string::npos) << s.error;
}

TEST(BodySelectionTest, MarkerListsFormBodiesNamedByPrefixOrNumbered) {
  Selected s = Select(kLabels, "", "B:M3,A:M1,loose/C:M1", "");
  ASSERT_TRUE(s.ok) << s.error;
  ASSERT_EQ(s.bodies.size(), 2u);
  EXPECT_EQ(s.bodies[0].name, "body1");
  EXPECT_EQ(s.bodies[0].indices, (std::vector<int>{7, 0, 2}));  // the listed order
  EXPECT_EQ(s.bodies[1].name, "body2");
  EXPECT_EQ(s.bodies[1].indices, (std::vector<int>{8}));

  s = Select(kLabels, "", "A:M1,A:M2,A:M3", "");
  ASSERT_TRUE(s.ok) << s.error;
  ASSERT_EQ(s.bodies.size(), 1u);
  EXPECT_EQ(s.bodies[0].name, "body");

  s = Select(kLabels, "head,arm", "A:M1,A:M2/B:M1,B:M2", "");
  ASSERT_TRUE(s.ok) << s.error;
  ASSERT_EQ(s.bodies.size(), 2u);
  EXPECT_EQ(s.bodies[0].name, "head");
  EXPECT_EQ(s.bodies[1].name, "arm");
  EXPECT_EQ(s.bodies[1].indices, (std::vector<int>{3, 6}));
}

TEST(BodySelectionTest, MarkerListErrorsNameTheBodyAndTheLabel) {
  Selected s = Select(kLabels, "", "A:M1,A:M2/B:M1,B:M9", "");
  EXPECT_FALSE(s.ok);
  EXPECT_NE(s.error.find("capture.c3d: --markers body 2"), std::string::npos) << s.error;
  EXPECT_NE(s.error.find("B:M9"), std::string::npos) << s.error;

  s = Select(kLabels, "head", "A:M1/B:M1", "");
  EXPECT_FALSE(s.ok);
  EXPECT_NE(s.error.find("--markers names 2 body(ies)"), std::string::npos) << s.error;
}

TEST(BodySelectionTest, AMarkerBelongsToOneBodyOnly) {
  Selected s = Select(kLabels, "", "A:M1,A:M2/B:M1,A:M2", "");
  EXPECT_FALSE(s.ok);
  EXPECT_NE(s.error.find("marker 'A:M2' is selected in two bodies"), std::string::npos) << s.error;

  s = Select(kLabels, "A,A", "", "");
  EXPECT_FALSE(s.ok);
  EXPECT_NE(s.error.find("body 'A' is selected twice"), std::string::npos) << s.error;
}

TEST(BodySelectionTest, WithoutOptionsTheLabelsMustBeOneBody) {
  Selected s = Select({"truck:M1", "truck:M2", "truck:M3"}, "", "", "");
  ASSERT_TRUE(s.ok) << s.error;
  ASSERT_EQ(s.bodies.size(), 1u);
  EXPECT_EQ(s.bodies[0].name, "truck");
  EXPECT_EQ(s.bodies[0].indices, (std::vector<int>{0, 1, 2}));

  s = Select(kLabels, "", "", "");
  EXPECT_FALSE(s.ok);
  EXPECT_NE(s.error.find("capture.c3d: the labels are not one body"), std::string::npos) << s.error;
}

TEST(BodySelectionTest, SelectByLabelsKeepsTheGivenOrderAndNamesTheFile) {
  Recording selected;
  std::string error;
  ASSERT_TRUE(SelectByLabels(WithLabels(kLabels), "layout.csv", {"B:M2", "A:M1"}, &selected, &error))
      << error;
  EXPECT_EQ(selected.labels(), (std::vector<std::string>{"B:M2", "A:M1"}));
  EXPECT_FALSE(SelectByLabels(WithLabels(kLabels), "layout.csv", {"Z:M1"}, &selected, &error));
  EXPECT_NE(error.find("layout.csv: "), std::string::npos) << error;
  EXPECT_NE(error.find("Z:M1"), std::string::npos) << error;
}

TEST(BodySelectionTest, OriginWeightsMoveTheBodyPoint) {
  RigidBody body;
  std::string error;
  ASSERT_TRUE(RigidBody::FromLayout({"a", "b", "c"}, {{0.0, 0.0, 0.0}, {0.3, 0.0, 0.0}, {0.0, 0.3, 0.0}},
                                    &body, &error))
      << error;
  RigidBody moved = body;
  ASSERT_TRUE(ApplyOriginWeights("", /*planar=*/true, &moved, &error)) << error;  // empty: unchanged
  EXPECT_EQ(moved.marker_body_m(1), body.marker_body_m(1));
  ASSERT_TRUE(ApplyOriginWeights("0,0.5,0.5", /*planar=*/true, &moved, &error)) << error;  // P midway between b and c
  EXPECT_NEAR((moved.marker_body_m(1) - Eigen::Vector3d(0.15, -0.15, 0.0)).norm(), 0.0, 1e-12);
  EXPECT_NEAR((moved.marker_body_m(0) - Eigen::Vector3d(-0.15, -0.15, 0.0)).norm(), 0.0, 1e-12);
  EXPECT_FALSE(ApplyOriginWeights("1,1,1", true, &moved, &error));
  EXPECT_NE(error.find("sum to 1"), std::string::npos) << error;
  // A spatial body: P in 3D, heights included (planar: only under it).
  RigidBody raised;
  ASSERT_TRUE(RigidBody::FromLayout({"a", "b", "c"}, {{0.0, 0.0, 0.1}, {0.3, 0.0, 0.0}, {0.0, 0.3, 0.0}},
                                    &raised, &error))
      << error;
  moved = raised;
  ASSERT_TRUE(ApplyOriginWeights("1,0,0", /*planar=*/false, &moved, &error)) << error;
  EXPECT_NEAR(moved.marker_body_m(0).norm(), 0.0, 1e-15);
  moved = raised;
  ASSERT_TRUE(ApplyOriginWeights("1,0,0", /*planar=*/true, &moved, &error)) << error;
  EXPECT_NEAR((moved.marker_body_m(0) - Eigen::Vector3d(0.0, 0.0, 0.1)).norm(), 0.0, 1e-15);
}

}  // namespace
}  // namespace mocap
