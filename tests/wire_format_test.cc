#include "mocap/io/wire_format.h"

#include <cmath>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

namespace mocap {
namespace {

const std::vector<std::string> kLabels = {"M1", "M2", "M3"};

bool Parse(const std::string& text, Frame* frame, WireFrameInfo* info, WireErrorKind* kind,
           std::string* error) {
  return ParseWireFrame(text, kLabels, frame, info, kind, error);
}

TEST(WireFormatTest, ParsesTheDocumentedExample) {
  const std::string text =
      R"({"frame": 1203, "time_s": 12.03, "markers": {"M1": [0.512, 1.204, 0.081], "M2": null},)"
      R"( "controls": {"u_throttle": 80, "u_steering": 61}})";
  Frame frame;
  WireFrameInfo info;
  WireErrorKind kind;
  std::string error;
  ASSERT_TRUE(Parse(text, &frame, &info, &kind, &error)) << error;
  EXPECT_EQ(frame.frame_index, 1203);
  EXPECT_EQ(info.frame_number, 1203);
  EXPECT_DOUBLE_EQ(frame.time_s, 12.03);
  ASSERT_EQ(frame.marker_world_m.size(), 3u);
  ASSERT_TRUE(frame.marker_world_m[0].has_value());
  EXPECT_DOUBLE_EQ(frame.marker_world_m[0]->x(), 0.512);
  EXPECT_DOUBLE_EQ(frame.marker_world_m[0]->y(), 1.204);
  EXPECT_DOUBLE_EQ(frame.marker_world_m[0]->z(), 0.081);
  EXPECT_FALSE(frame.marker_world_m[1].has_value());  // null
  EXPECT_FALSE(frame.marker_world_m[2].has_value());  // absent
  EXPECT_EQ(frame.NumSeen(), 1);
  ASSERT_TRUE(frame.controls.has_value());
  EXPECT_DOUBLE_EQ(frame.controls->u_throttle, 80.0);
  EXPECT_DOUBLE_EQ(frame.controls->u_steering, 61.0);
  EXPECT_EQ(info.unknown_labels, 0);
  EXPECT_FALSE(info.planar);
}

TEST(WireFormatTest, PlanarMarkersUnknownLabelsAndNoFrameNumber) {
  const std::string text =
      R"({"time_s": -0.5, "markers": {"M3": [1.5, -2.25], "other:M1": [1, 2, 3], "X": "junk"}})";
  Frame frame;
  WireFrameInfo info;
  std::string error;
  ASSERT_TRUE(Parse(text, &frame, &info, nullptr, &error)) << error;
  EXPECT_EQ(frame.frame_index, -1);
  EXPECT_EQ(info.frame_number, -1);
  EXPECT_DOUBLE_EQ(frame.time_s, -0.5);
  ASSERT_TRUE(frame.marker_world_m[2].has_value());
  EXPECT_EQ(*frame.marker_world_m[2], Eigen::Vector3d(1.5, -2.25, 0.0));
  EXPECT_TRUE(info.planar);
  // Labels of other bodies are ignored (even with a value of the wrong type) and counted.
  EXPECT_EQ(info.unknown_labels, 2);
  EXPECT_EQ(info.first_unknown_label, "other:M1");
  EXPECT_FALSE(frame.controls.has_value());
}

TEST(WireFormatTest, EmptyMarkersAndNullControlsAreValid) {
  Frame frame;
  std::string error;
  ASSERT_TRUE(Parse(R"({"frame": 0, "time_s": 3, "markers": {}, "controls": null})", &frame,
                    nullptr, nullptr, &error))
      << error;
  EXPECT_EQ(frame.NumSeen(), 0);
  EXPECT_EQ(frame.frame_index, 0);
  EXPECT_FALSE(frame.controls.has_value());
  // An integral float frame number is accepted.
  ASSERT_TRUE(Parse(R"({"frame": 7.0, "time_s": 3, "markers": {}})", &frame, nullptr, nullptr,
                    &error));
  EXPECT_EQ(frame.frame_index, 7);
}

struct MalformedCase {
  const char* text;
  WireErrorKind kind;
  const char* message_part;  // the field the message must name
};

TEST(WireFormatTest, EveryMalformedKindIsRejectedWithTheField) {
  const std::vector<MalformedCase> cases = {
      {"", WireErrorKind::kNotJson, "not JSON"},
      {"hello", WireErrorKind::kNotJson, "not JSON"},
      {R"({"time_s": 1.0, "markers": {)", WireErrorKind::kNotJson, "not JSON"},
      {R"({"time_s": NaN, "markers": {}})", WireErrorKind::kNotJson, "not JSON"},
      {R"({"time_s": Infinity, "markers": {}})", WireErrorKind::kNotJson, "not JSON"},
      {"[1, 2, 3]", WireErrorKind::kNotObject, "array"},
      {"42", WireErrorKind::kNotObject, "number"},
      {R"({"frame": -3, "time_s": 1, "markers": {}})", WireErrorKind::kBadFrame, "frame"},
      {R"({"frame": 1.5, "time_s": 1, "markers": {}})", WireErrorKind::kBadFrame, "frame"},
      {R"({"frame": "12", "time_s": 1, "markers": {}})", WireErrorKind::kBadFrame, "frame"},
      {R"({"frame": 99999999999, "time_s": 1, "markers": {}})", WireErrorKind::kBadFrame,
       "frame"},
      {R"({"frame": 1, "markers": {}})", WireErrorKind::kBadTime, "time_s: missing"},
      {R"({"time_s": "1.0", "markers": {}})", WireErrorKind::kBadTime, "time_s"},
      {R"({"time_s": null, "markers": {}})", WireErrorKind::kBadTime, "time_s"},
      {R"({"time_s": true, "markers": {}})", WireErrorKind::kBadTime, "time_s"},
      {R"({"time_s": 1e999, "markers": {}})", WireErrorKind::kNotJson, "not JSON"},
      {R"({"time_s": 1})", WireErrorKind::kBadMarkers, "markers: missing"},
      {R"({"time_s": 1, "markers": [1, 2]})", WireErrorKind::kBadMarkers, "markers"},
      {R"({"time_s": 1, "markers": {"M1": [1, 2, 3, 4]}})", WireErrorKind::kBadMarker,
       "markers.M1"},
      {R"({"time_s": 1, "markers": {"M1": [1]}})", WireErrorKind::kBadMarker, "markers.M1"},
      {R"({"time_s": 1, "markers": {"M2": "1,2,3"}})", WireErrorKind::kBadMarker, "markers.M2"},
      {R"({"time_s": 1, "markers": {"M2": [1, "2", 3]}})", WireErrorKind::kBadMarker,
       "markers.M2[1]"},
      {R"({"time_s": 1, "markers": {"M3": [1, 2, null]}})", WireErrorKind::kBadMarker,
       "markers.M3[2]"},
      {R"({"time_s": 1, "markers": {"M3": [true, 2, 3]}})", WireErrorKind::kBadMarker,
       "markers.M3[0]"},
      {R"({"time_s": 1, "markers": {}, "controls": 5})", WireErrorKind::kBadControls,
       "controls"},
      {R"({"time_s": 1, "markers": {}, "controls": {"u_throttle": 1}})",
       WireErrorKind::kBadControls, "controls.u_steering: missing"},
      {R"({"time_s": 1, "markers": {}, "controls": {"u_throttle": "x", "u_steering": 1}})",
       WireErrorKind::kBadControls, "controls.u_throttle"},
      {R"({"time_s": 1, "markers": {}, "controls": {"u_throttle": 1, "u_steering": null}})",
       WireErrorKind::kBadControls, "controls.u_steering"},
  };
  for (const MalformedCase& c : cases) {
    Frame frame;
    WireErrorKind kind = WireErrorKind::kNotObject;
    std::string error;
    EXPECT_FALSE(Parse(c.text, &frame, nullptr, &kind, &error)) << c.text;
    EXPECT_EQ(kind, c.kind) << c.text << " -> " << error;
    EXPECT_NE(error.find(c.message_part), std::string::npos)
        << c.text << " -> '" << error << "' should contain '" << c.message_part << "'";
  }
}

TEST(WireFormatTest, RejectsOverlongMessages) {
  std::string text = R"({"time_s": 1, "markers": {}, "pad": ")";
  text += std::string(kMaxWireMessageBytes, 'x');
  text += "\"}";
  Frame frame;
  WireErrorKind kind;
  std::string error;
  EXPECT_FALSE(Parse(text, &frame, nullptr, &kind, &error));
  EXPECT_EQ(kind, WireErrorKind::kTooLong);
  EXPECT_NE(error.find("bytes"), std::string::npos) << error;
}

TEST(WireFormatTest, RandomBytesNeverCrashOrThrow) {
  // A seeded fuzz smoke test: mutations of a valid message and random bytes.
  const std::string valid = R"({"frame": 5, "time_s": 0.05, "markers": {"M1": [1, 2, 3]}})";
  std::mt19937_64 rng(7);
  int rejected = 0;
  for (int i = 0; i < 3000; ++i) {
    std::string text = valid;
    const int edits = 1 + static_cast<int>(rng() % 4);
    for (int e = 0; e < edits; ++e) {
      const size_t pos = rng() % text.size();
      text[pos] = static_cast<char>(rng() % 256);
    }
    if (i % 3 == 0) text = text.substr(0, rng() % text.size());
    Frame frame;
    WireErrorKind kind;
    std::string error;
    bool ok = true;
    EXPECT_NO_THROW(ok = ParseWireFrame(text, kLabels, &frame, nullptr, &kind, &error));
    if (!ok) {
      ++rejected;
      EXPECT_FALSE(error.empty());
    } else {
      EXPECT_TRUE(std::isfinite(frame.time_s));
      for (const auto& marker : frame.marker_world_m) {
        if (marker) {
          EXPECT_TRUE(marker->allFinite());
        }
      }
    }
  }
  EXPECT_GT(rejected, 1000);
}

TEST(WireFormatTest, FrameRoundTripIsExact) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> position(-10.0, 10.0);
  for (int i = 0; i < 200; ++i) {
    Frame frame;
    frame.frame_index = i % 5 == 0 ? -1 : i;
    frame.time_s = 0.01 * i + 1e-7 * position(rng);
    frame.marker_world_m.resize(kLabels.size());
    for (size_t m = 0; m < kLabels.size(); ++m) {
      if ((i + m) % 4 != 0) {
        frame.marker_world_m[m] =
            Eigen::Vector3d(position(rng), position(rng), position(rng));
      }
    }
    if (i % 2 == 0) frame.controls = Controls{position(rng), position(rng)};
    const std::string text = FrameToWireJson(frame, kLabels, /*planar=*/false);
    EXPECT_EQ(text.find('\n'), std::string::npos);
    Frame back;
    std::string error;
    ASSERT_TRUE(ParseWireFrame(text, kLabels, &back, nullptr, nullptr, &error))
        << error << " in " << text;
    EXPECT_EQ(back.frame_index, frame.frame_index);
    EXPECT_EQ(back.time_s, frame.time_s);  // exact: shortest round-trip formatting
    ASSERT_EQ(back.marker_world_m.size(), frame.marker_world_m.size());
    for (size_t m = 0; m < kLabels.size(); ++m) {
      ASSERT_EQ(back.marker_world_m[m].has_value(), frame.marker_world_m[m].has_value());
      if (frame.marker_world_m[m]) {
        EXPECT_EQ(*back.marker_world_m[m], *frame.marker_world_m[m]);
      }
    }
    ASSERT_EQ(back.controls.has_value(), frame.controls.has_value());
    if (frame.controls) {
      EXPECT_EQ(back.controls->u_throttle, frame.controls->u_throttle);
      EXPECT_EQ(back.controls->u_steering, frame.controls->u_steering);
    }
  }
}

TEST(WireFormatTest, PlanarFrameWritesTwoCoordinatesAndLabelsKeepOrder) {
  Frame frame;
  frame.frame_index = 3;
  frame.time_s = 0.3;
  frame.marker_world_m = {Eigen::Vector3d(1, 2, 0), std::nullopt, Eigen::Vector3d(5, 6, 0)};
  const std::vector<std::string> labels = {"car:Z", "car:A", "car:M"};
  const std::string text = FrameToWireJson(frame, labels, /*planar=*/true);
  EXPECT_NE(text.find(R"("car:Z":[1.0,2.0])"), std::string::npos) << text;
  EXPECT_NE(text.find(R"("car:A":null)"), std::string::npos) << text;
  std::vector<std::string> order;
  std::string error;
  ASSERT_TRUE(WireMarkerLabels(text, &order, &error)) << error;
  EXPECT_EQ(order, labels);  // sender order, not sorted
  EXPECT_FALSE(WireMarkerLabels("[1]", &order, &error));
}

TEST(WireFormatTest, EstimateRoundTrip) {
  Estimate estimate;
  estimate.time_s = 12.03;
  estimate.status = EstimateStatus::kPredicted;
  estimate.position_world_m = Eigen::Vector3d(0.5, -1.25, 0.0);
  estimate.yaw_rad = 0.75;
  estimate.q_world_body = Eigen::Quaterniond(Eigen::AngleAxisd(0.75, Eigen::Vector3d::UnitZ()));
  estimate.velocity_world_mps = Eigen::Vector3d(0.1, 0.2, 0.0);
  estimate.pose_covariance = Eigen::Matrix3d::Identity() * 1e-4;
  estimate.pose_covariance(0, 1) = estimate.pose_covariance(1, 0) = 2e-5;
  estimate.covariance_valid = true;
  estimate.marker_world_m = {Eigen::Vector3d(1, 2, 0), Eigen::Vector3d(3, 4, 0),
                             Eigen::Vector3d(5, 6, 0)};
  estimate.marker_source = {MarkerSource::kMeasured, MarkerSource::kPredicted,
                            MarkerSource::kMeasured};
  estimate.solve_us = 321.5;
  estimate.markers_rejected = 1;
  estimate.lag_ticks = 5;
  EstimateWireContext context;
  context.body = "truck";
  context.mode = "ekf";
  context.labels = kLabels;
  context.planar = true;
  context.tick = 42;
  context.frames_used = 10;
  const std::string text = EstimateToWireJson(estimate, context);
  EXPECT_EQ(text.find('\n'), std::string::npos);
  EXPECT_NE(text.find(R"("status":"predicted")"), std::string::npos) << text;
  EXPECT_NE(text.find(R"("order":["x_m","y_m","yaw_rad"])"), std::string::npos) << text;
  EXPECT_NE(text.find(R"("M2":{"position_m":[3.0,4.0],"source":"predicted"})"),
            std::string::npos)
      << text;

  Estimate back;
  EstimateWireContext back_context;
  std::string error;
  ASSERT_TRUE(ParseWireEstimate(text, &back, &back_context, &error)) << error;
  EXPECT_EQ(back.time_s, estimate.time_s);
  EXPECT_EQ(back.status, estimate.status);
  EXPECT_EQ(back.position_world_m, estimate.position_world_m);
  EXPECT_EQ(back.yaw_rad, estimate.yaw_rad);
  EXPECT_TRUE(back.q_world_body.isApprox(estimate.q_world_body, 1e-15));
  EXPECT_TRUE(back.covariance_valid);
  EXPECT_EQ(back.pose_covariance, estimate.pose_covariance);
  EXPECT_EQ(back.marker_world_m, estimate.marker_world_m);
  EXPECT_EQ(back.marker_source, estimate.marker_source);
  EXPECT_EQ(back.solve_us, 321.5);
  EXPECT_EQ(back.markers_rejected, 1);
  EXPECT_EQ(back.lag_ticks, 5);
  EXPECT_NE(text.find(R"("lag_ticks":5)"), std::string::npos) << text;
  EXPECT_EQ(back_context.body, "truck");
  EXPECT_EQ(back_context.mode, "ekf");
  EXPECT_EQ(back_context.labels, kLabels);
  EXPECT_EQ(back_context.tick, 42);
  EXPECT_EQ(back_context.frames_used, 10);
}

// Every status goes out by its name and comes back (calibrating: the layout
// is still being learned, --layout_from=online).
TEST(WireFormatTest, EveryStatusRoundTrips) {
  const std::pair<EstimateStatus, const char*> statuses[] = {
      {EstimateStatus::kUninitialized, "uninitialized"}, {EstimateStatus::kTracking, "tracking"},
      {EstimateStatus::kPredicted, "predicted"},         {EstimateStatus::kLost, "lost"},
      {EstimateStatus::kOverrun, "overrun"},             {EstimateStatus::kCalibrating, "calibrating"}};
  for (const auto& [status, name] : statuses) {
    Estimate estimate;
    estimate.status = status;
    EstimateWireContext context;
    const std::string text = EstimateToWireJson(estimate, context);
    EXPECT_NE(text.find(std::string(R"("status":")") + name + "\""), std::string::npos) << text;
    Estimate back;
    std::string error;
    ASSERT_TRUE(ParseWireEstimate(text, &back, nullptr, &error)) << error;
    EXPECT_EQ(back.status, status) << name;
  }
}

TEST(WireFormatTest, EstimateWithoutCovarianceAndNonFiniteValues) {
  Estimate estimate;
  estimate.status = EstimateStatus::kUninitialized;
  estimate.yaw_rad = std::nan("");
  estimate.marker_world_m = {Eigen::Vector3d(1, 2, 3)};
  estimate.marker_source = {MarkerSource::kMeasured};
  EstimateWireContext context;
  context.labels = {"A"};
  context.planar = false;
  const std::string text = EstimateToWireJson(estimate, context);
  EXPECT_NE(text.find(R"("covariance":null)"), std::string::npos) << text;
  EXPECT_NE(text.find(R"("yaw_rad":null)"), std::string::npos) << text;
  EXPECT_EQ(text.find("\"tick\""), std::string::npos) << text;
  Estimate back;
  std::string error;
  ASSERT_TRUE(ParseWireEstimate(text, &back, nullptr, &error)) << error;
  EXPECT_FALSE(back.covariance_valid);
  EXPECT_TRUE(std::isnan(back.yaw_rad));
  EXPECT_EQ(back.marker_world_m[0], Eigen::Vector3d(1, 2, 3));
  EXPECT_FALSE(ParseWireEstimate(R"({"time_s": 1, "status": "flying"})", &back, nullptr, &error));
  EXPECT_NE(error.find("status"), std::string::npos);
  EXPECT_FALSE(ParseWireEstimate("not json", &back, nullptr, &error));
}

}  // namespace
}  // namespace mocap
