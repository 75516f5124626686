#ifndef TOPOMAP_CORE_OPTIMIZATION_PLACE_CORRECTIONS_H_
#define TOPOMAP_CORE_OPTIMIZATION_PLACE_CORRECTIONS_H_

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/common/ids.h"
#include "core/common/pose2d.h"
#include "core/optimization/pose_graph_2d.h"

namespace topomap::optimization {

// How an optimisation moved each place, as the rigid motion that carries the
// place's old pose onto its new one:
//
//   C_p = T_new(p) * T_old(p)^-1,  so that  C_p * T_old(p) = T_new(p),
//
// and carries anything expressed in the place's frame with it. A cell
// anchored at place p (its position x is a fixed offset o in p's frame,
// x = T_old(p) o) moves to C_p x = T_new(p) o: the same offset in the
// corrected frame (see cell_anchors.h). That is how the cells of the GCS
// maps follow the place graph when a loop closes (issue 15, item 3).
//
// Built off the map's lock from the optimiser's input and output; Apply*
// is what runs under the write lock, one hash lookup and a 2x2 product per
// cell.
//
// Threading: immutable after Create and Follow; const methods may run
// concurrently. Copyable.
class PlaceCorrections {
 public:
  // `before` and `after` must name the same places in the same order (the
  // optimiser's input nodes and its result.nodes). InvalidArgument
  // otherwise, or for a non-finite pose or a repeated id.
  static absl::StatusOr<PlaceCorrections> Create(
      absl::Span<const PoseGraphNode> before,
      absl::Span<const PoseGraphNode> after);

  // Makes `place` (one the optimiser did not see, e.g. added while it ran)
  // move as `leader` moved, typically its vehicle's previous place.
  // NotFound for an unknown leader, AlreadyExists if `place` has a
  // correction already.
  absl::Status Follow(PlaceId place, PlaceId leader);

  // C_anchor * position. NotFound for an unknown anchor.
  absl::StatusOr<Eigen::Vector2d> Apply(PlaceId anchor,
                                        const Eigen::Vector2d& position) const;
  // C_anchor * pose (a pose expressed in the world, moved rigidly).
  absl::StatusOr<Pose2d> ApplyToPose(PlaceId anchor, const Pose2d& pose) const;

  // positions[i] = C_{anchors[i]} * positions[i], all or nothing: NotFound
  // (naming the first unknown anchor) before anything is written;
  // InvalidArgument when the spans differ in length.
  absl::Status ApplyInPlace(absl::Span<const PlaceId> anchors,
                            absl::Span<Eigen::Vector2d> positions) const;

  int size() const { return static_cast<int>(rotations_.size()); }

 private:
  PlaceCorrections() = default;
  int IndexOf(PlaceId id) const;  // -1 if unknown

  absl::flat_hash_map<int64_t, int32_t> index_of_;  // place id -> index
  std::vector<Eigen::Matrix2d> rotations_;          // by index
  std::vector<Eigen::Vector2d> translations_;       // by index
  std::vector<double> heading_changes_;             // by index
};

}  // namespace topomap::optimization

#endif  // TOPOMAP_CORE_OPTIMIZATION_PLACE_CORRECTIONS_H_
