#include "core/optimization/cell_anchors.h"

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "core/optimization/place_corrections.h"

namespace topomap::optimization {

CellAnchor AnchorCell(PlaceId place, const Pose2d& place_pose,
                      const Eigen::Vector2d& world) {
  return {place, place_pose.rotation().transpose() *
                     (world - place_pose.translation())};
}

Eigen::Vector2d AnchoredPosition(const Pose2d& place_pose,
                                 const CellAnchor& anchor) {
  return place_pose.translation() + place_pose.rotation() * anchor.offset;
}

absl::StatusOr<CellAnchor> AnchorToNearest(
    const Eigen::Vector2d& world, absl::Span<const PoseGraphNode> observers) {
  if (observers.empty()) {
    return absl::InvalidArgumentError("cell anchor: no observing places");
  }
  if (!world.allFinite()) {
    return absl::InvalidArgumentError("cell anchor: non-finite position");
  }
  const PoseGraphNode* best = nullptr;
  double best_d2 = 0.0;
  for (const PoseGraphNode& p : observers) {
    const double d2 = (p.pose.translation() - world).squaredNorm();
    if (best == nullptr || d2 < best_d2 || (d2 == best_d2 && p.id < best->id)) {
      best = &p;
      best_d2 = d2;
    }
  }
  return AnchorCell(best->id, best->pose, world);
}

absl::StatusOr<std::vector<Eigen::Vector2d>> AnchoredPositions(
    absl::Span<const PoseGraphNode> places,
    absl::Span<const CellAnchor> anchors) {
  absl::flat_hash_map<int64_t, const Pose2d*> pose_of;
  pose_of.reserve(places.size());
  for (const PoseGraphNode& p : places) {
    if (!pose_of.emplace(p.id.value(), &p.pose).second) {
      return absl::InvalidArgumentError(
          absl::StrCat("cell anchors: place ", p.id.value(), " appears twice"));
    }
  }
  std::vector<Eigen::Vector2d> out;
  out.reserve(anchors.size());
  for (const CellAnchor& a : anchors) {
    const auto it = pose_of.find(a.place.value());
    if (it == pose_of.end()) {
      return absl::NotFoundError(absl::StrCat("cell anchors: anchor place ",
                                              a.place.value(), " is unknown"));
    }
    out.push_back(AnchoredPosition(*it->second, a));
  }
  return out;
}

absl::StatusOr<std::vector<Eigen::Vector2d>> ReanchorCells(
    absl::Span<const PoseGraphNode> before,
    absl::Span<const PoseGraphNode> after, absl::Span<const PlaceId> anchors,
    absl::Span<const Eigen::Vector2d> positions) {
  TOPOMAP_ASSIGN_OR_RETURN(const PlaceCorrections corrections,
                           PlaceCorrections::Create(before, after));
  std::vector<Eigen::Vector2d> out(positions.begin(), positions.end());
  TOPOMAP_RETURN_IF_ERROR(
      corrections.ApplyInPlace(anchors, absl::MakeSpan(out)));
  return out;
}

}  // namespace topomap::optimization
