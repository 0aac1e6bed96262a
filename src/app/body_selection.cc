#include "mocap/app/body_selection.h"

#include <algorithm>
#include <set>

namespace mocap {
namespace {

// The body of each label prefix (the text before ':'), in order of first
// appearance; labels without ':' belong to no body and are left out.
bool SelectAllBodies(const Recording& recording, const std::string& file,
                     std::vector<BodySelection>* bodies, std::vector<std::string>* left_out,
                     std::string* error) {
  for (int i = 0; i < recording.num_markers(); ++i) {
    const std::string& label = recording.labels()[i];
    const size_t colon = label.find(':');
    if (colon == std::string::npos || colon == 0) {
      left_out->push_back(label);
      continue;
    }
    const std::string prefix = label.substr(0, colon);
    auto it = std::find_if(bodies->begin(), bodies->end(),
                           [&](const BodySelection& b) { return b.name == prefix; });
    if (it == bodies->end()) it = bodies->insert(bodies->end(), BodySelection{prefix, {}});
    it->indices.push_back(i);
  }
  if (bodies->empty()) {
    *error = file + ": --bodies=all found no label of the form BODY:MARKER";
    return false;
  }
  return true;
}

// False with *error when two selected bodies share a name or a marker.
bool DistinctBodies(const std::vector<BodySelection>& bodies, const Recording& recording,
                    std::string* error) {
  std::set<std::string> names;
  std::set<int> markers;
  for (const BodySelection& body : bodies) {
    if (!names.insert(body.name).second) {
      *error = "body '" + body.name + "' is selected twice";
      return false;
    }
    for (int i : body.indices) {
      if (!markers.insert(i).second) {
        *error = "marker '" + recording.labels()[i] + "' is selected in two bodies";
        return false;
      }
    }
  }
  return true;
}

// --markers: bodies separated by '/', named by the prefixes (one name per body),
// else body, or body1, body2, ...
bool SelectListedBodies(const Recording& recording, const std::string& file,
                        const BodySelectionOptions& options, const std::vector<std::string>& prefixes,
                        std::vector<BodySelection>* bodies, std::string* error) {
  std::vector<std::string> groups;
  for (size_t begin = 0;;) {
    const size_t slash = options.markers.find('/', begin);
    groups.push_back(options.markers.substr(
        begin, slash == std::string::npos ? std::string::npos : slash - begin));
    if (slash == std::string::npos) break;
    begin = slash + 1;
  }
  if (!prefixes.empty() && prefixes.size() != groups.size()) {
    *error = "--markers names " + std::to_string(groups.size()) + " body(ies), --body_prefix='" +
             options.body_prefix + "' " + std::to_string(prefixes.size()) + " name(s)";
    return false;
  }
  for (size_t g = 0; g < groups.size(); ++g) {
    BodySelection body;
    body.name = !prefixes.empty()   ? prefixes[g]
                : groups.size() == 1 ? std::string("body")
                                     : "body" + std::to_string(g + 1);
    if (!SelectMarkersByName(recording.labels(), SplitCommaList(groups[g]), &body.indices, error)) {
      *error = file + ": --markers body " + std::to_string(g + 1) + ": " + *error;
      return false;
    }
    bodies->push_back(body);
  }
  return DistinctBodies(*bodies, recording, error);
}

}  // namespace

bool SelectBodies(const Recording& recording, const std::string& file,
                  const BodySelectionOptions& options, std::vector<BodySelection>* bodies,
                  std::vector<std::string>* left_out_labels, std::string* error) {
  bodies->clear();
  std::vector<std::string> left_out;
  if (left_out_labels == nullptr) left_out_labels = &left_out;
  left_out_labels->clear();
  const std::vector<std::string> prefixes = SplitCommaList(options.body_prefix);
  if (!options.bodies.empty()) {
    if (!options.all()) {
      *error = "--bodies='" + options.bodies + "': expected all (or name the bodies with --body_prefix=A,B)";
      return false;
    }
    if (!options.body_prefix.empty() || !options.markers.empty()) {
      *error = "--bodies=all cannot be combined with --body_prefix or --markers";
      return false;
    }
    return SelectAllBodies(recording, file, bodies, left_out_labels, error);
  }
  if (!options.markers.empty()) {
    return SelectListedBodies(recording, file, options, prefixes, bodies, error);
  }
  std::vector<std::string> names = prefixes;
  if (names.empty()) {
    // One body in the file: every label shares the prefix before ':'.
    std::string prefix;
    for (const std::string& label : recording.labels()) {
      const std::string p = label.substr(0, label.find(':'));
      if (label.find(':') == std::string::npos || (!prefix.empty() && p != prefix)) {
        *error = file + ": the labels are not one body; choose with --body_prefix, --markers or "
                        "--bodies=all";
        return false;
      }
      prefix = p;
    }
    names.push_back(prefix);
  }
  for (std::string name : names) {
    BodySelection body;
    if (!SelectMarkersByPrefix(recording.labels(), name, &body.indices, error)) {
      *error = file + ": " + *error;
      return false;
    }
    if (!name.empty() && name.back() == ':') name.pop_back();
    body.name = name;
    bodies->push_back(body);
  }
  return DistinctBodies(*bodies, recording, error);
}

bool ApplyOriginWeights(const std::string& origin_weights, bool planar, RigidBody* body, std::string* error) {
  if (origin_weights.empty()) return true;
  Eigen::VectorXd weights;
  if (!ParseOriginWeights(origin_weights, body->num_markers(), &weights, error)) return false;
  RigidBody moved;
  if (!body->WithOriginAt(weights, planar, &moved, error)) return false;
  *body = moved;
  return true;
}

bool SelectByLabels(const Recording& recording, const std::string& file,
                    const std::vector<std::string>& labels, Recording* selected, std::string* error) {
  std::vector<int> indices;
  if (!SelectMarkersByName(recording.labels(), labels, &indices, error)) {
    *error = file + ": " + *error;
    return false;
  }
  *selected = recording.SelectMarkers(indices);
  return true;
}

}  // namespace mocap
