#include "core/localization/localizer.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"

namespace topomap::localization {
namespace {

// W = t + scale R(heading) o: a similarity, the scale being the ratio of
// the true ground scale to the one the offsets were measured at.
struct Hypothesis {
  double heading = 0.0;
  double scale = 1.0;
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
};

Eigen::Matrix2d Rotation(double a) {
  Eigen::Matrix2d r;
  r << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
  return r;
}

std::vector<int> Inliers(const std::vector<Vote>& votes, const Hypothesis& h,
                         double radius) {
  const Eigen::Matrix2d r = h.scale * Rotation(h.heading);
  const double r2 = radius * radius;
  std::vector<int> inliers;
  for (int i = 0; i < static_cast<int>(votes.size()); ++i) {
    const Eigen::Vector2d predicted = h.t + r * votes[i].offset;
    if ((predicted - votes[i].world).squaredNorm() <= r2) inliers.push_back(i);
  }
  return inliers;
}

// Least-squares similarity W = t + s R o over the inliers (Umeyama 1991 in
// 2-D: the rotation angle is the argument of the summed cross-covariance,
// the scale its magnitude over the offsets' spread), the scale clamped to
// 1 +- max_scale. With `fixed_heading` only the translation is solved.
Hypothesis Refine(const std::vector<Vote>& votes, const std::vector<int>& idx,
                  std::optional<double> fixed_heading, double max_scale) {
  Eigen::Vector2d mean_w = Eigen::Vector2d::Zero();
  Eigen::Vector2d mean_o = Eigen::Vector2d::Zero();
  for (int i : idx) {
    mean_w += votes[i].world;
    mean_o += votes[i].offset;
  }
  mean_w /= idx.size();
  mean_o /= idx.size();
  Hypothesis h;
  if (fixed_heading) {
    h.heading = *fixed_heading;
  } else {
    double s_cos = 0.0, s_sin = 0.0, spread = 0.0;
    for (int i : idx) {
      const Eigen::Vector2d o = votes[i].offset - mean_o;
      const Eigen::Vector2d w = votes[i].world - mean_w;
      s_cos += o.x() * w.x() + o.y() * w.y();
      s_sin += o.x() * w.y() - o.y() * w.x();
      spread += o.squaredNorm();
    }
    h.heading = std::atan2(s_sin, s_cos);
    if (spread > 0.0) {
      h.scale = std::clamp(std::hypot(s_cos, s_sin) / spread, 1.0 - max_scale,
                           1.0 + max_scale);
    }
  }
  h.t = mean_w - h.scale * Rotation(h.heading) * mean_o;
  return h;
}

}  // namespace

absl::Status LocalizerOptions::Validate() const {
  if (!(max_descriptor_distance > 0)) {
    return absl::InvalidArgumentError("max_descriptor_distance must be > 0");
  }
  if (!(ratio > 0 && ratio <= 1)) {
    return absl::InvalidArgumentError("ratio must be in (0, 1]");
  }
  if (min_matches < 2 || min_inliers < 2 || min_inliers > min_matches) {
    return absl::InvalidArgumentError("need 2 <= min_inliers <= min_matches");
  }
  if (!(inlier_radius_m > 0)) {
    return absl::InvalidArgumentError("inlier_radius_m must be > 0");
  }
  if (ransac_iterations < 1) {
    return absl::InvalidArgumentError("ransac_iterations must be >= 1");
  }
  if (!(max_heading_deviation > 0) || !(max_scale_mismatch > 0)) {
    return absl::InvalidArgumentError(
        "max_heading_deviation and max_scale_mismatch must be > 0");
  }
  return absl::OkStatus();
}

namespace {

// FindCandidates' argument checks and the NotFound of an empty map or
// frame, shared with FindCandidatesAmong.
absl::Status CheckCandidateSearch(const gcs::GrowingCellStructures& map,
                                  const DescriptorMatrix& descriptors,
                                  const OffsetMatrix& offsets,
                                  const LocalizerOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (descriptors.rows() != offsets.rows()) {
    return absl::InvalidArgumentError(
        absl::StrCat("descriptors (", descriptors.rows(), ") and offsets (",
                     offsets.rows(), ") differ in count"));
  }
  if (descriptors.rows() > 0 && descriptors.cols() != map.options().dimension) {
    return absl::InvalidArgumentError(
        absl::StrCat("descriptor dimension ", descriptors.cols(),
                     " does not match the map's ", map.options().dimension));
  }
  if (map.size() == 0) return absl::NotFoundError("the map has no nodes yet");
  if (descriptors.rows() == 0) {
    return absl::NotFoundError("the frame has no descriptors to match");
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<Candidates> FindCandidates(
    const gcs::GrowingCellStructures& map, const DescriptorMatrix& descriptors,
    const OffsetMatrix& offsets, const LocalizerOptions& options, NodeId before,
    const std::optional<gcs::WorldBox>& region, GlobalSearch search) {
  TOPOMAP_RETURN_IF_ERROR(
      CheckCandidateSearch(map, descriptors, offsets, options));
  Candidates out = CandidatesFromMatches(
      map,
      region || search == GlobalSearch::kExact
          ? map.FindBestMatches(descriptors, before, region)
          : map.FindBestMatchesIndexed(descriptors, before),
      offsets, options);
  out.descriptors = static_cast<int>(descriptors.rows());
  return out;
}

absl::StatusOr<Candidates> FindCandidatesAmong(
    const gcs::GrowingCellStructures& map, const DescriptorMatrix& descriptors,
    const OffsetMatrix& offsets, const LocalizerOptions& options,
    absl::Span<const NodeId> cells, NodeId before) {
  TOPOMAP_RETURN_IF_ERROR(
      CheckCandidateSearch(map, descriptors, offsets, options));
  if (cells.size() != 2 * static_cast<size_t>(descriptors.rows())) {
    return absl::InvalidArgumentError(
        absl::StrCat(cells.size(), " candidate cells for ", descriptors.rows(),
                     " descriptors; expected two per descriptor"));
  }
  Candidates out = CandidatesFromMatches(
      map, map.ScoreCandidates(descriptors, cells, 2, before), offsets,
      options);
  out.descriptors = static_cast<int>(descriptors.rows());
  return out;
}

Candidates CandidatesFromMatches(const gcs::GrowingCellStructures& map,
                                 const std::vector<gcs::BmuMatch>& matches,
                                 const OffsetMatrix& offsets,
                                 const LocalizerOptions& options) {
  // Candidate matches: distance threshold and ratio test on eq. 1.
  const double max_d2 =
      options.max_descriptor_distance * options.max_descriptor_distance;
  const double ratio2 = options.ratio * options.ratio;
  Candidates out;
  out.descriptors = static_cast<int>(offsets.rows());
  std::vector<Vote>& votes = out.votes;
  for (const gcs::BmuMatch& m : matches) {
    if (m.best.value() < 0 || m.best_distance2 > max_d2) continue;
    if (options.ratio < 1 && std::isfinite(m.second_distance2) &&
        m.best_distance2 > ratio2 * m.second_distance2) {
      continue;
    }
    const gcs::Node* node = map.node(m.best);
    votes.push_back(
        {m.query, m.best, node->position, offsets.row(m.query).transpose()});
  }
  return out;
}

gcs::WorldBox LocalSearchBox(const Eigen::Vector2d& position,
                             const OffsetMatrix& offsets, double margin,
                             const LocalizerOptions& options) {
  const double reach =
      offsets.rows() > 0 ? offsets.rowwise().norm().maxCoeff() : 0.0;
  return gcs::WorldBox::Around(
      position, reach * (1.0 + options.max_scale_mismatch) + margin);
}

absl::StatusOr<Localization> Place(const Candidates& matched,
                                   std::optional<double> heading_prior,
                                   const LocalizerOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  const std::vector<Vote>& votes = matched.votes;
  const int candidates = static_cast<int>(votes.size());
  if (candidates < options.min_matches) {
    return absl::NotFoundError(absl::StrCat(
        "only ", candidates, " of ", matched.descriptors,
        " descriptors matched a map node (need ", options.min_matches, ")"));
  }

  bool heading_observed = false;
  for (const Vote& v : votes) {
    if (v.offset.squaredNorm() > 1e-18) heading_observed = true;
  }

  // Hypotheses: two votes fix heading and translation; one vote fixes the
  // translation when the heading is known or unobservable.
  std::mt19937 rng(options.seed);
  std::uniform_int_distribution<int> pick(0, candidates - 1);
  Hypothesis best;
  std::vector<int> best_inliers;
  for (int it = 0; it < options.ransac_iterations; ++it) {
    Hypothesis h;
    const Vote& a = votes[pick(rng)];
    if (!heading_observed) {
      h.heading = heading_prior.value_or(0.0);
      h.t = a.world;
    } else {
      const Vote& b = votes[pick(rng)];
      const Eigen::Vector2d dw = b.world - a.world;
      const Eigen::Vector2d doff = b.offset - a.offset;
      const double lo = doff.norm();
      if (lo < 4 * options.inlier_radius_m) continue;  // too short a baseline
      h.scale = dw.norm() / lo;
      if (std::abs(h.scale - 1.0) > options.max_scale_mismatch) continue;
      h.heading = WrapAngle(std::atan2(dw.y(), dw.x()) -
                            std::atan2(doff.y(), doff.x()));
      if (heading_prior && std::abs(WrapAngle(h.heading - *heading_prior)) >
                               options.max_heading_deviation) {
        continue;
      }
      h.t = a.world - h.scale * Rotation(h.heading) * a.offset;
    }
    std::vector<int> inliers = Inliers(votes, h, options.inlier_radius_m);
    if (inliers.size() > best_inliers.size()) {
      best = h;
      best_inliers = std::move(inliers);
    }
  }
  if (static_cast<int>(best_inliers.size()) < options.min_inliers) {
    return absl::NotFoundError(absl::StrCat(
        "no consistent pose: at most ", best_inliers.size(), " of ", candidates,
        " matches agree (need ", options.min_inliers, ")"));
  }

  // Two rounds of refine-and-recount settle the consensus set.
  const std::optional<double> fixed =
      heading_observed ? std::nullopt
                       : std::optional<double>(heading_prior.value_or(0.0));
  for (int round = 0; round < 2; ++round) {
    const Hypothesis refined =
        Refine(votes, best_inliers, fixed, options.max_scale_mismatch);
    std::vector<int> inliers = Inliers(votes, refined, options.inlier_radius_m);
    if (inliers.size() < best_inliers.size()) break;
    best = refined;
    best_inliers = std::move(inliers);
  }
  if (static_cast<int>(best_inliers.size()) < options.min_inliers) {
    return absl::NotFoundError("consensus collapsed on refinement");
  }

  Localization result;
  result.pose = {best.t.x(), best.t.y(), WrapAngle(best.heading)};
  result.candidate_matches = candidates;
  result.supporting_matches = static_cast<int>(best_inliers.size());
  result.heading_observed = heading_observed;
  result.scale = best.scale;
  for (int i : best_inliers) {
    result.support.emplace_back(votes[i].row, votes[i].node);
    result.support_nodes.push_back(votes[i].node);
  }
  std::sort(result.support_nodes.begin(), result.support_nodes.end());
  result.support_nodes.erase(
      std::unique(result.support_nodes.begin(), result.support_nodes.end()),
      result.support_nodes.end());
  {
    const Eigen::Matrix2d r = best.scale * Rotation(best.heading);
    double residual2 = 0.0, spread2 = 0.0;
    Eigen::Vector2d mean_o = Eigen::Vector2d::Zero();
    for (int i : best_inliers) mean_o += votes[i].offset;
    mean_o /= best_inliers.size();
    for (int i : best_inliers) {
      residual2 +=
          (best.t + r * votes[i].offset - votes[i].world).squaredNorm();
      spread2 += (votes[i].offset - mean_o).squaredNorm();
    }
    const double n = best_inliers.size();
    const double rms = std::sqrt(residual2 / n);
    result.position_sigma_m = rms / std::sqrt(n);
    const double spread = std::sqrt(spread2 / n);
    result.heading_sigma_rad =
        heading_observed && spread > 0 ? result.position_sigma_m / spread : 0.0;
  }
  const double inliers = result.supporting_matches;
  result.confidence =
      (inliers / candidates) * (1.0 - std::exp(-inliers / options.min_inliers));
  return result;
}

absl::StatusOr<Localization> Localize(const gcs::GrowingCellStructures& map,
                                      const DescriptorMatrix& descriptors,
                                      const OffsetMatrix& offsets,
                                      std::optional<double> heading_prior,
                                      const LocalizerOptions& options,
                                      NodeId before, GlobalSearch search) {
  TOPOMAP_ASSIGN_OR_RETURN(const Candidates matched,
                           FindCandidates(map, descriptors, offsets, options,
                                          before, std::nullopt, search));
  return Place(matched, heading_prior, options);
}

}  // namespace topomap::localization
