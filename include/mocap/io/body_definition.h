// A body definition file (mocap_estimator --body_def=FILE.json, written by
// --save_body_def=FILE.json from any calibration): the body's name, its
// marker labels and their body-frame coordinates in metres.
//   {"body": "truck",
//    "markers": [{"label": "truck:M1", "body_m": [0.104, 0.0, 0.0]}, ...]}
// Reading never throws: a malformed file gives false and a message naming the
// file and the field.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

namespace mocap {

struct BodyDefinition {
  std::string name;
  std::vector<std::string> labels;
  std::vector<Eigen::Vector3d> markers_body_m;  // one per label
};

// JSON text of a definition (one object, indented).
std::string BodyDefinitionToJson(const BodyDefinition& definition);
// Parses the text of `path` (named in the messages): a body name, at least one
// marker, labels non-empty and distinct, coordinates three finite numbers.
bool ParseBodyDefinition(const std::string& text, const std::string& path,
                         BodyDefinition* definition, std::string* error);
bool ReadBodyDefinition(const std::string& path, BodyDefinition* definition, std::string* error);
// Written whole or not at all (AtomicFileWriter).
bool WriteBodyDefinition(const std::string& path, const BodyDefinition& definition,
                         std::string* error);

}  // namespace mocap
