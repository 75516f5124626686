#ifndef TOPOMAP_CORE_LOCALIZATION_LOCALIZER_H_
#define TOPOMAP_CORE_LOCALIZATION_LOCALIZER_H_

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/common/descriptors.h"
#include "core/common/ids.h"
#include "core/common/pose2d.h"
#include "core/gcs/growing_cell_structures.h"

namespace topomap::localization {

// Body-frame offsets of observations, metres, one row per descriptor: where
// the observed point lies relative to the vehicle at heading 0. For a
// down-looking camera this is s * (p - c) (core/common/pose2d.h); for a
// sensor whose descriptors have no image position (a scan signature) it is
// zero, and the heading cannot be observed.
using OffsetMatrix = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;

// Options of Localize(). Defaults suit 128-D SIFT from OpenCV 4.6, whose
// descriptors have an L2 norm of about 512.
struct LocalizerOptions {
  // A descriptor matches its best node only if the Euclidean distance is at
  // most this (first paper section 3: "correlating them with the nodes of
  // the current trained SOM").
  double max_descriptor_distance = 260.0;
  // Lowe's ratio test between the best and second-best node distances;
  // 1 disables it.
  double ratio = 0.85;
  // Fewer candidate matches than this is NotFound.
  int min_matches = 8;
  // Fewer votes agreeing on one pose than this is NotFound.
  int min_inliers = 6;
  // A vote agrees with a pose hypothesis when the node's world position is
  // within this distance of where the pose puts the observation, metres.
  double inlier_radius_m = 0.05;
  // RANSAC hypotheses drawn from pairs of matches (deterministic: the
  // sampler is seeded with `seed` on every call).
  int ransac_iterations = 256;
  uint32_t seed = 0x5eed;
  // With a heading prior, hypotheses whose heading differs from it by more
  // than this are discarded, radians.
  double max_heading_deviation = 0.35;
  // The placement is a similarity whose scale (the true ground scale over
  // the one the offsets were measured at: a camera without an altimeter
  // knows its height only roughly) is within 1 +- this.
  double max_scale_mismatch = 0.15;

  absl::Status Validate() const;
};

// The outcome of a successful localisation.
struct Localization {
  Pose2d pose;                 // vehicle pose in the world, metres/radians
  int candidate_matches = 0;   // descriptors that passed distance and ratio
  int supporting_matches = 0;  // candidates that agree with `pose`
  // In [0, 1]: the share of candidates that agree, discounted when the
  // support is thin: (inliers / candidates) * (1 - exp(-inliers /
  // min_inliers)).
  double confidence = 0.0;
  std::vector<NodeId> support_nodes;  // distinct nodes that voted for `pose`
  // For each supporting match, the row of the query descriptor and its node;
  // fusion moves exactly these nodes (second paper, II.C step c).
  std::vector<std::pair<int, NodeId>> support;
  bool heading_observed = true;  // false when all offsets were zero
  // World distance over body distance of the agreeing observations: the
  // offsets were this much too short (1 when the heading is unobserved).
  double scale = 1.0;
  // Standard errors of the estimate from the agreeing votes' residuals:
  // rms / sqrt(n) for the position, and that over the spread of the offsets
  // for the heading (0 when the heading was not observed). They assume
  // independent votes, so callers put a floor under them.
  double position_sigma_m = 0.0;
  double heading_sigma_rad = 0.0;
};

// One candidate match: the observation in row `row` of the frame matched
// cell `node`, which lies at `world`; the observation lies at `offset` in
// the vehicle's body frame.
struct Vote {
  int row;
  NodeId node;
  Eigen::Vector2d world;
  Eigen::Vector2d offset;
};

// A frame's candidate matches against a map: the expensive half of
// Localize (the best-matching-unit search), which Place can use for
// several hypotheses' priors.
struct Candidates {
  int descriptors = 0;  // rows of the frame
  std::vector<Vote> votes;
};

// How a search without a region looks for each descriptor's best cells:
// kExact scans every cell (GrowingCellStructures::FindBestMatches);
// kIndexed asks the map's approximate global index for candidates and
// scores them exactly (FindBestMatchesIndexed; the exact scan below
// GrowingCellStructures::ann_min_cells() cells). kIndexed answers in
// O(log cells) per descriptor but may miss a descriptor's best cell; the
// RANSAC placement tolerates a few missed votes. Its answer depends on the
// index's history, not only on the map: docs/ARCHITECTURE.md, "Global
// search", says where the engine uses it.
enum class GlobalSearch { kExact, kIndexed };

// Localises one perception against a sensor's map (first paper, section 3
// and Table II: matching a new frame against the SOM). Each descriptor is
// matched to its best and second-best node; each match says "the vehicle is
// where this node's world position W puts the observation":
//     t = W - s R(heading) * offset                   (core/common/pose2d.h)
// A placement (heading, t and a ground-scale factor s near 1) is found by
// RANSAC over pairs of matches and refined by least squares on the
// agreeing votes. With zero offsets the heading is the prior (or 0), s is
// 1 and t is the consensus of the votes.
//
// Errors: InvalidArgument for mismatched sizes or options; NotFound when the
// map is empty, too few descriptors match, or too few votes agree; the
// message gives the counts. Never returns a made-up pose.
//
// Only cells with an id below `before` are matched: a vehicle's own recent
// trail shares its drift and would only confirm it (MapState::Apply).
//
// Never changes `map`. Safe to call concurrently with other const calls on
// `map` (it only calls FindBestMatches and node()).
absl::StatusOr<Localization> Localize(
    const gcs::GrowingCellStructures& map, const DescriptorMatrix& descriptors,
    const OffsetMatrix& offsets, std::optional<double> heading_prior,
    const LocalizerOptions& options, NodeId before = gcs::kAnyNode,
    GlobalSearch search = GlobalSearch::kExact);

// Localize in two halves: the candidate matches (distance and ratio test),
// with Localize's InvalidArgument errors, and the placement from them with
// its NotFound errors. Localize(...) is Place(FindCandidates(...)).
// With `region` (local search while tracking, see LocalSearchBox), each
// descriptor's best and second-best cells are those among the cells
// positioned in the region (GrowingCellStructures::FindBestMatches), so the
// ratio test compares cells of the region only. Without one, `search`
// says how the whole map is searched.
absl::StatusOr<Candidates> FindCandidates(
    const gcs::GrowingCellStructures& map, const DescriptorMatrix& descriptors,
    const OffsetMatrix& offsets, const LocalizerOptions& options,
    NodeId before = gcs::kAnyNode,
    const std::optional<gcs::WorldBox>& region = std::nullopt,
    GlobalSearch search = GlobalSearch::kExact);

// FindCandidates over given cells: each descriptor's best and second-best
// cells among its two in `cells` (row-major: the best and second-best that
// a global index search reported for it, GlobalCandidates), scored exactly
// (GrowingCellStructures::ScoreCandidates; gone cells and those at or
// after `before` skipped), then the distance threshold and ratio test. No
// index is read: the answer is a function of `map` and the arguments, for
// MapState::Apply and its replay. FindCandidates' errors, and
// InvalidArgument when `cells` does not hold two per descriptor.
absl::StatusOr<Candidates> FindCandidatesAmong(
    const gcs::GrowingCellStructures& map, const DescriptorMatrix& descriptors,
    const OffsetMatrix& offsets, const LocalizerOptions& options,
    absl::Span<const NodeId> cells, NodeId before = gcs::kAnyNode);

// The candidate matches from given best/second-best cells of each
// descriptor (`matches`, one per row of `offsets`, as the map's searches
// return them): the distance threshold and the ratio test of
// FindCandidates, without its argument checks. For callers with a search
// of their own (BM_Relocalize's faiss index).
Candidates CandidatesFromMatches(const gcs::GrowingCellStructures& map,
                                 const std::vector<gcs::BmuMatch>& matches,
                                 const OffsetMatrix& offsets,
                                 const LocalizerOptions& options);

// The world box holding every cell that a frame taken within `margin`
// metres of `position` can see: the vehicle's position plus the longest
// offset at the largest ground scale Place accepts (1 +
// max_scale_mismatch), whatever the heading, plus `margin` (the pose's
// uncertainty and the correction gate, MapState::Apply).
gcs::WorldBox LocalSearchBox(const Eigen::Vector2d& position,
                             const OffsetMatrix& offsets, double margin,
                             const LocalizerOptions& options);
absl::StatusOr<Localization> Place(const Candidates& matched,
                                   std::optional<double> heading_prior,
                                   const LocalizerOptions& options);

}  // namespace topomap::localization

#endif  // TOPOMAP_CORE_LOCALIZATION_LOCALIZER_H_
