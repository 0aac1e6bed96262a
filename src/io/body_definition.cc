#include "mocap/io/body_definition.h"

#include <cmath>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "mocap/io/atomic_file.h"

namespace mocap {

std::string BodyDefinitionToJson(const BodyDefinition& definition) {
  nlohmann::json markers = nlohmann::json::array();
  for (size_t i = 0; i < definition.labels.size(); ++i) {
    const Eigen::Vector3d& p = definition.markers_body_m[i];
    markers.push_back({{"label", definition.labels[i]}, {"body_m", {p.x(), p.y(), p.z()}}});
  }
  const nlohmann::json json = {{"body", definition.name}, {"markers", std::move(markers)}};
  return json.dump(2) + "\n";
}

bool ParseBodyDefinition(const std::string& text, const std::string& path,
                         BodyDefinition* definition, std::string* error) {
  const nlohmann::json json = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  auto fail = [&](const std::string& message) {
    *error = path + ": " + message;
    return false;
  };
  if (json.is_discarded()) return fail("not JSON");
  if (!json.is_object()) return fail("not a JSON object");
  *definition = BodyDefinition();
  const auto body = json.find("body");
  if (body == json.end() || !body->is_string() || body->get<std::string>().empty()) {
    return fail("\"body\": must be the body's name, a non-empty string");
  }
  definition->name = body->get<std::string>();
  const auto markers = json.find("markers");
  if (markers == json.end() || !markers->is_array() || markers->empty()) {
    return fail("\"markers\": must be a non-empty array of {\"label\": ..., \"body_m\": [x, y, z]}");
  }
  for (size_t i = 0; i < markers->size(); ++i) {
    const nlohmann::json& marker = (*markers)[i];
    const std::string field = "markers[" + std::to_string(i) + "]";
    if (!marker.is_object()) return fail(field + ": not an object");
    const auto label = marker.find("label");
    if (label == marker.end() || !label->is_string() || label->get<std::string>().empty()) {
      return fail(field + ".label: must be a non-empty string");
    }
    const std::string name = label->get<std::string>();
    for (const std::string& earlier : definition->labels) {
      if (earlier == name) return fail(field + ".label: '" + name + "' is named twice");
    }
    const auto body_m = marker.find("body_m");
    if (body_m == marker.end() || !body_m->is_array() || body_m->size() != 3) {
      return fail(field + ".body_m: must be [x, y, z] in metres");
    }
    Eigen::Vector3d p;
    for (int k = 0; k < 3; ++k) {
      const nlohmann::json& value = (*body_m)[static_cast<size_t>(k)];
      if (!value.is_number() || !std::isfinite(value.get<double>())) {
        return fail(field + ".body_m[" + std::to_string(k) + "]: " + value.dump() +
                    " is not a finite number");
      }
      p[k] = value.get<double>();
    }
    definition->labels.push_back(name);
    definition->markers_body_m.push_back(p);
  }
  return true;
}

bool ReadBodyDefinition(const std::string& path, BodyDefinition* definition, std::string* error) {
  std::ifstream in(path);
  if (!in) {
    *error = path + ": cannot open the body definition";
    return false;
  }
  std::ostringstream text;
  text << in.rdbuf();
  return ParseBodyDefinition(text.str(), path, definition, error);
}

bool WriteBodyDefinition(const std::string& path, const BodyDefinition& definition,
                         std::string* error) {
  AtomicFileWriter writer(path);
  if (!writer.Open(error)) return false;
  writer.stream() << BodyDefinitionToJson(definition);
  return writer.Commit(error);
}

}  // namespace mocap
