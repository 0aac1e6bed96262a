// Offline smoothing of a whole capture by two causal estimators: one run forward
// in time, one over the time-reversed capture, fused frame by frame (the
// two-filter smoother of Fraser and Potter, 1969).
//
// For frame k the forward estimator has used frames 0..k and the backward one
// frames k..n-1. Each gives a pose xf, xb with covariance Pf, Pb (planar:
// x, y, yaw; spatial: position and the body-frame rotation error,
// q_true = q (x) Exp(dtheta)). The fused pose is the information-weighted mean
// on the tangent space at the forward pose:
//
//   d  = xb [-] xf                       (yaw difference wrapped; Log(qf^-1 qb))
//   P  = (Pf^-1 + Pb^-1)^-1
//   x  = xf [+] P Pb^-1 d
//
// Inside a gap the forward covariance grows from the gap's start and the
// backward one from its end, so the fused pose moves from the forward to the
// backward prediction: model-based interpolation across the gap, with the
// rigid layout holding the hidden markers to the seen ones. Seen markers are
// kept as measured; hidden ones are placed by the fused pose.
//
// Approximation: in a frame where markers are seen both estimates have used
// them, so P counts that frame's information twice (too small by up to a factor
// of 2 there). Inside gaps, where the fill matters, the two estimates share no
// measurement; their priors overlap only through the layout.
//
// The process model must run backwards: the unicycle and the spatial models
// do (time reversal flips the velocities, and keeps the accelerations); the truck model, driven by
// delayed commands, does not and is refused.
#pragma once

#include <string>
#include <vector>

#include "mocap/core/recording.h"
#include "mocap/estimation/estimator.h"
#include "mocap/estimation/estimator_factory.h"
#include "mocap/model/rigid_body.h"

namespace mocap {

// The capture with its frames in reverse order and times mirrored
// (t' = t_first + t_last - t), so that time still increases. Controls dropped.
Recording TimeReversed(const Recording& recording);

// Fuses a forward and a backward estimate of one frame (see above). Either may be
// uninitialised or lack a covariance: the other is then taken as it is (both
// without covariance: the mean of the two poses). `frame` gives the seen markers.
Estimate FuseForwardBackward(const Estimate& forward, const Estimate& backward, const RigidBody& body,
                             bool spatial, const Frame& frame);

// One smoothed estimate per frame of body_recording (only the body's markers, in
// the body's label order), from two estimators built by `config` (its rate_hz is
// ignored: one tick per frame). False with *error for the truck model, an empty
// recording, or an estimator that cannot be built.
bool SmoothOffline(const Recording& body_recording, const EstimatorConfig& config,
                   const RigidBody& body, std::vector<Estimate>* estimates, std::string* error);

}  // namespace mocap
