#include "core/optimization/place_corrections.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace topomap::optimization {
namespace {

bool Finite(const Pose2d& p) {
  return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.heading);
}

}  // namespace

absl::StatusOr<PlaceCorrections> PlaceCorrections::Create(
    absl::Span<const PoseGraphNode> before,
    absl::Span<const PoseGraphNode> after) {
  if (before.size() != after.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("place corrections: ", before.size(),
                     " places before and ", after.size(), " after"));
  }
  PlaceCorrections c;
  c.index_of_.reserve(before.size());
  c.rotations_.reserve(before.size());
  c.translations_.reserve(before.size());
  c.heading_changes_.reserve(before.size());
  for (size_t i = 0; i < before.size(); ++i) {
    const PoseGraphNode& b = before[i];
    const PoseGraphNode& a = after[i];
    if (b.id != a.id) {
      return absl::InvalidArgumentError(absl::StrCat(
          "place corrections: place ", b.id.value(), " before is place ",
          a.id.value(), " after, at index ", i));
    }
    if (!Finite(b.pose) || !Finite(a.pose)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "place corrections: place ", b.id.value(), " has a non-finite pose"));
    }
    if (!c.index_of_.emplace(b.id.value(), static_cast<int32_t>(i)).second) {
      return absl::InvalidArgumentError(absl::StrCat(
          "place corrections: place ", b.id.value(), " appears twice"));
    }
    // C = T_a T_b^-1: rotation R_a R_b^T, translation t_a - R_a R_b^T t_b.
    const Eigen::Matrix2d r = a.pose.rotation() * b.pose.rotation().transpose();
    c.rotations_.push_back(r);
    c.translations_.push_back(a.pose.translation() - r * b.pose.translation());
    c.heading_changes_.push_back(WrapAngle(a.pose.heading - b.pose.heading));
  }
  return c;
}

int PlaceCorrections::IndexOf(PlaceId id) const {
  const auto it = index_of_.find(id.value());
  return it == index_of_.end() ? -1 : it->second;
}

absl::Status PlaceCorrections::Follow(PlaceId place, PlaceId leader) {
  const int l = IndexOf(leader);
  if (l < 0) {
    return absl::NotFoundError(absl::StrCat(
        "place corrections: no correction for leader place ", leader.value()));
  }
  if (!index_of_.emplace(place.value(), size()).second) {
    return absl::AlreadyExistsError(absl::StrCat(
        "place corrections: place ", place.value(), " has one already"));
  }
  // Copies, not references: push_back may reallocate.
  const Eigen::Matrix2d r = rotations_[l];
  const Eigen::Vector2d t = translations_[l];
  const double h = heading_changes_[l];
  rotations_.push_back(r);
  translations_.push_back(t);
  heading_changes_.push_back(h);
  return absl::OkStatus();
}

absl::StatusOr<Eigen::Vector2d> PlaceCorrections::Apply(
    PlaceId anchor, const Eigen::Vector2d& position) const {
  const int i = IndexOf(anchor);
  if (i < 0) {
    return absl::NotFoundError(absl::StrCat(
        "place corrections: no correction for place ", anchor.value()));
  }
  return Eigen::Vector2d(rotations_[i] * position + translations_[i]);
}

absl::StatusOr<Pose2d> PlaceCorrections::ApplyToPose(PlaceId anchor,
                                                     const Pose2d& pose) const {
  const int i = IndexOf(anchor);
  if (i < 0) {
    return absl::NotFoundError(absl::StrCat(
        "place corrections: no correction for place ", anchor.value()));
  }
  const Eigen::Vector2d t =
      rotations_[i] * pose.translation() + translations_[i];
  return Pose2d{t.x(), t.y(), WrapAngle(pose.heading + heading_changes_[i])};
}

absl::Status PlaceCorrections::ApplyInPlace(
    absl::Span<const PlaceId> anchors,
    absl::Span<Eigen::Vector2d> positions) const {
  if (anchors.size() != positions.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("place corrections: ", anchors.size(), " anchors for ",
                     positions.size(), " positions"));
  }
  // Resolve every anchor before writing anything: all or nothing.
  std::vector<int32_t> index(anchors.size());
  for (size_t k = 0; k < anchors.size(); ++k) {
    index[k] = IndexOf(anchors[k]);
    if (index[k] < 0) {
      return absl::NotFoundError(
          absl::StrCat("place corrections: no correction for place ",
                       anchors[k].value(), " (cell ", k, ")"));
    }
  }
  for (size_t k = 0; k < anchors.size(); ++k) {
    positions[k] =
        rotations_[index[k]] * positions[k] + translations_[index[k]];
  }
  return absl::OkStatus();
}

}  // namespace topomap::optimization
