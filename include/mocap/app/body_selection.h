// Body selection: which markers of a capture form which body, from the
// selection options of mocap_estimator (--body_prefix, --markers, --bodies).
#pragma once

#include <string>
#include <vector>

#include "mocap/core/recording.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

struct BodySelectionOptions {
  // The bodies' names, comma-separated: A,B selects the labels A:* and B:*; with
  // `markers` the names of its bodies (default body, or body1, body2, ...).
  std::string body_prefix;
  // Marker labels, comma-separated, in this order; bodies separated by '/'
  // (A1,A2,A3/B1,B2,B3).
  std::string markers;
  // "all": every label prefix before ':' is a body; "" otherwise.
  std::string bodies;
  // --origin_weights=a,b,c: each body's point P = a M1 + b M2 + c M3 (its layout's
  // origin, the point the estimators track; ParseOriginWeights); empty: the
  // layout's own origin (the centroid of a calibrated layout).
  std::string origin_weights;

  bool all() const { return bodies == "all"; }
};

// One selected body: its name and its markers (indices into the recording).
struct BodySelection {
  std::string name;
  std::vector<int> indices;
};

// The bodies of a recording: --bodies=all (every BODY:MARKER prefix, in order of
// first appearance), --markers (one body per '/' group), --body_prefix=A[,B...],
// or, with no option, the one body that every label belongs to. A marker may
// belong to one body only. False with *error (naming `file` and the body or
// label) when the options contradict each other or do not fit the labels.
// *left_out_labels (may be null) gets the labels that --bodies=all leaves out
// because they have no 'BODY:' prefix, also when it returns false.
bool SelectBodies(const Recording& recording, const std::string& file,
                  const BodySelectionOptions& options, std::vector<BodySelection>* bodies,
                  std::vector<std::string>* left_out_labels, std::string* error);

// Moves the body's origin to the body point of `origin_weights` (see
// BodySelectionOptions; empty: unchanged; planar: RigidBody::WithOriginAt's
// planar form). False with *error on bad weights.
bool ApplyOriginWeights(const std::string& origin_weights, bool planar, RigidBody* body, std::string* error);

// The markers `labels` of a recording, in that order; an error names `file`.
bool SelectByLabels(const Recording& recording, const std::string& file,
                    const std::vector<std::string>& labels, Recording* selected, std::string* error);

}  // namespace mocap
