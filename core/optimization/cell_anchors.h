#ifndef TOPOMAP_CORE_OPTIMIZATION_CELL_ANCHORS_H_
#define TOPOMAP_CORE_OPTIMIZATION_CELL_ANCHORS_H_

#include <Eigen/Core>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/common/ids.h"
#include "core/common/pose2d.h"
#include "core/optimization/pose_graph_2d.h"

namespace topomap::optimization {

// A cell's world position tied to a place: the offset of the cell in the
// body frame of its anchor place (x right, y down at the place's heading,
// core/common/pose2d.h). Its world position is
//
//   x = t_p + R(heading_p) * offset,
//
// so when the place graph is optimised, the cell moves rigidly with its
// anchor (issue 15, item 3). A down-looking camera sees a cell from the
// places whose footprint covers it; anchoring it to the nearest of those
// keeps the offset short, so a heading correction moves it least wrongly.
struct CellAnchor {
  PlaceId place;
  Eigen::Vector2d offset = Eigen::Vector2d::Zero();  // metres, place frame
};

// offset = R(heading)^T (world - t). Pure.
CellAnchor AnchorCell(PlaceId place, const Pose2d& place_pose,
                      const Eigen::Vector2d& world);

// t + R(heading) * anchor.offset, the inverse of AnchorCell. Pure.
Eigen::Vector2d AnchoredPosition(const Pose2d& place_pose,
                                 const CellAnchor& anchor);

// The anchor for a cell at `world` among the places it was observed from:
// the nearest (ties to the smaller id). InvalidArgument for no observers or
// a non-finite position. Pure.
absl::StatusOr<CellAnchor> AnchorToNearest(
    const Eigen::Vector2d& world, absl::Span<const PoseGraphNode> observers);

// The world positions of `anchors` under the place poses `places` (e.g. the
// optimiser's result.nodes), in order. NotFound for an anchor place that is
// not among `places`; InvalidArgument for a repeated place. Pure.
absl::StatusOr<std::vector<Eigen::Vector2d>> AnchoredPositions(
    absl::Span<const PoseGraphNode> places,
    absl::Span<const CellAnchor> anchors);

// Re-expresses cell positions after an optimisation: each cell keeps its
// offset in its anchor's frame, the frame moving from `before` to `after`
// (the optimiser's input nodes and result.nodes). Equal to AnchorCell at the
// old poses then AnchoredPosition at the new ones, without storing offsets:
// this form also corrects a cell that GCS training moved since it was
// anchored. Errors as PlaceCorrections::Create and ApplyInPlace. Pure.
absl::StatusOr<std::vector<Eigen::Vector2d>> ReanchorCells(
    absl::Span<const PoseGraphNode> before,
    absl::Span<const PoseGraphNode> after, absl::Span<const PlaceId> anchors,
    absl::Span<const Eigen::Vector2d> positions);

}  // namespace topomap::optimization

#endif  // TOPOMAP_CORE_OPTIMIZATION_CELL_ANCHORS_H_
