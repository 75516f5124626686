#ifndef TOPOMAP_CORE_ENGINE_LOOP_CLOSER_H_
#define TOPOMAP_CORE_ENGINE_LOOP_CLOSER_H_

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <optional>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/common/ids.h"
#include "core/common/pose2d.h"
#include "core/engine/engine_types.h"
#include "core/map/place_graph.h"
#include "core/optimization/place_corrections.h"
#include "core/optimization/pose_graph_2d.h"

namespace topomap::engine {

// Everything of the loop closer that the next frame depends on: part of the
// map's snapshot. The cell anchors are not here: they follow from the
// places' node links (LoopCloser::RestoreAnchors).
struct LoopClosureState {
  std::vector<optimization::PoseConstraint> constraints;  // in added order
  // Since the last optimisation: the chi^2 of the edges added, against the
  // poses they were added at; loop edges and places added.
  double chi2_since = 0.0;
  int64_t loops_since = 0;
  int64_t places_since = 0;
  LoopClosureStats stats;
};

// The place graph as a pose graph (issue 15): the relative-pose constraints
// of every place (odometry from the vehicle's previous place, a loop edge
// from each localisation against the map), when to optimise them, and which
// place each cell is tied to so that the cells move with the places.
//
// Optimising is a plain function of the state, so replaying the same frames
// gives the same map bit for bit. MapState owns one per map and applies the
// corrections it returns (MapState::CloseLoops).
//
// Thread-compatible, like MapState.
class LoopCloser {
 public:
  explicit LoopCloser(const LoopClosureOptions& options) : options_(options) {}

  // Records a constraint whose places exist in `places`; its chi^2 at the
  // present poses counts towards the next optimisation (Due).
  void Add(const optimization::PoseConstraint& constraint,
           const map::PlaceGraph& places);
  // A place was added (one per place, after its constraints).
  void PlaceAdded() { ++state_.places_since; }

  // Whether to optimise now: a loop edge arrived since the last
  // optimisation, the edges since then disagree with the graph by at least
  // options.trigger_chi2, and at least options.min_new_place_fraction of
  // the map's `places` are new since then (so the solves' cost per place
  // stays flat as the map grows).
  bool Due(int places) const;

  // The corrections an optimisation of every place in `places` against the
  // constraints gives, or nullopt when there is nothing to optimise (fewer
  // than two places, or no constraint between existing places). Resets the
  // counters of Due and updates stats() whatever the outcome; Internal when
  // the solver failed.
  struct Outcome {
    std::vector<optimization::PoseGraphNode> before;
    std::vector<optimization::PoseGraphNode> after;
    optimization::PlaceCorrections corrections;
  };
  absl::StatusOr<std::optional<Outcome>> Optimize(const map::PlaceGraph& places,
                                                  int64_t frame);

  // Cell anchors, per sensor index: the first place that observed the cell
  // (it shares the drift of the poses it was laid from). Anchor keeps an
  // existing anchor.
  void Anchor(size_t sensor, NodeId node, PlaceId place);
  void Forget(size_t sensor, NodeId node);
  std::optional<PlaceId> AnchorOf(size_t sensor, NodeId node) const;
  // Rebuilds the anchors from the places' node links (ascending place id),
  // keeping only cells for which `exists(sensor, node)`.
  template <typename Exists>
  void RestoreAnchors(const map::PlaceGraph& places,
                      const std::vector<SensorId>& sensor_ids, Exists exists);

  const LoopClosureState& state() const { return state_; }
  void Restore(LoopClosureState state) { state_ = std::move(state); }
  const LoopClosureOptions& options() const { return options_; }

 private:
  LoopClosureOptions options_;
  LoopClosureState state_;
  std::vector<absl::flat_hash_map<int64_t, PlaceId>> anchors_;  // by sensor
};

// A flat array for the store, and back: InvalidArgument for a wrong length,
// a non-finite value or a bad constraint (ids, kind, information that is
// not symmetric positive definite).
std::vector<double> EncodeLoopClosureState(const LoopClosureState& state);
absl::StatusOr<LoopClosureState> DecodeLoopClosureState(
    absl::Span<const double> v);

// e^T information e of `c` at the poses of `from` and `to`.
double ConstraintChi2(const optimization::PoseConstraint& c, const Pose2d& from,
                      const Pose2d& to);

template <typename Exists>
void LoopCloser::RestoreAnchors(const map::PlaceGraph& places,
                                const std::vector<SensorId>& sensor_ids,
                                Exists exists) {
  anchors_.assign(sensor_ids.size(), {});
  std::vector<PlaceId> ids;
  ids.reserve(places.size());
  for (int s = 0; s < places.size(); ++s) ids.push_back(places.IdAt(s));
  std::sort(ids.begin(), ids.end(),
            [](PlaceId a, PlaceId b) { return a.value() < b.value(); });
  for (PlaceId id : ids) {
    for (const auto& [sensor, node] : places.place(id)->observed_nodes) {
      for (size_t i = 0; i < sensor_ids.size(); ++i) {
        if (sensor_ids[i] == sensor && exists(i, node)) Anchor(i, node, id);
      }
    }
  }
}

}  // namespace topomap::engine

#endif  // TOPOMAP_CORE_ENGINE_LOOP_CLOSER_H_
