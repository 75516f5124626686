#ifndef TOPOMAP_CORE_GCS_BMU_SEARCH_H_
#define TOPOMAP_CORE_GCS_BMU_SEARCH_H_

#include <vector>

#include "core/common/descriptors.h"
#include "core/gcs/gcs_types.h"

namespace topomap::gcs {

class PrototypeStore;

// Squared Euclidean distance d_i = sum_j (x_j - w_ij)^2 (first paper, eq. 1)
// between two `dimension`-float vectors, accumulated in double in a fixed
// order. The result depends only on the values, never on where they sit in
// memory, which is what makes training reproducible after a state is
// restored into a different slot layout.
float SquaredDistance(const float* a, const float* b, int dimension);
float SquaredNorm(const float* a, int dimension);
// out[k] = SquaredDistance(a, rows[k], dimension) for k < count, the same
// bits, computed four rows at a time: 1.5x the throughput of one call per
// row for 128-D rows (14 vs 21 ns), which matters for the neighbourhoods of
// hub cells.
void SquaredDistances(const float* a, const float* const* rows, int count,
                      int dimension, float* out);

// Nodes per block of the batched search: the M x block distance tile stays
// at a few MB while each block is still a large GEMM.
inline constexpr int kBmuBlockNodes = 2048;
// Queries per block, which bounds the tile for very large query sets.
inline constexpr int kBmuBlockQueries = 512;

// Exact batched best-matching-unit search of every row of `queries` against
// every live slot of `store`. Candidates are ranked with the expansion
// ||x||^2 - 2 x.w + ||w||^2: one Eigen float GEMM per (query block, node
// block), reusing one tile buffer. The two best candidates of each query are
// then re-scored with SquaredDistance, so the reported distances are exact
// and ties are broken by the lower NodeId; the ranking itself can only
// differ from an exhaustive exact search when distances agree to float
// rounding. Only cells with an id below `before` take part (cells are
// numbered in creation order, so this is "the cells that existed then").
// `queries.cols()` must equal store.dimension(); otherwise every match is
// invalid (NodeId(-1), +inf). Pure function of its arguments; safe to call
// concurrently on the same store.
std::vector<BmuMatch> FindBestMatchesBatched(
    const DescriptorMatrix& queries, const PrototypeStore& store,
    int block_nodes = kBmuBlockNodes, int block_queries = kBmuBlockQueries,
    NodeId before = kAnyNode);

// The same search as FindBestMatchesBatched, over the cells in `slots`
// only (local search: the cells near where a tracked vehicle is, see
// GrowingCellStructures::FindBestMatches). Slots that are free, out of
// range, listed twice or hold a cell with an id at or after `before` are
// ignored; the listed order does not matter. The rows are gathered in
// NodeId order and ranked exactly as the global search ranks them, so when
// the global winner (or runner-up) is among `slots` this search reports it
// too, with the same exact distance; the ranking keys are float
// expansions, so, as for the global search, the two can only disagree when
// distances agree to float rounding. Every match is invalid when no slot
// is left or the column count is wrong. Cost: O(|slots| x queries), never
// O(store). Pure function of its arguments.
std::vector<BmuMatch> FindBestMatchesAmong(
    const DescriptorMatrix& queries, const PrototypeStore& store,
    std::vector<int> slots, NodeId before = kAnyNode,
    int block_nodes = kBmuBlockNodes, int block_queries = kBmuBlockQueries);

// Exhaustive exact search of one query (store.dimension() floats), one
// SquaredDistance per live slot. The reference the batched search is
// tested against, and the fallback of training when a frame-start winner
// was deleted.
BmuMatch FindBestMatchExact(const float* query, const PrototypeStore& store);
// The same over the live slots of `slots` (free ones are skipped).
BmuMatch FindBestMatchExactAmong(const float* query,
                                 const PrototypeStore& store,
                                 const std::vector<int>& slots);

}  // namespace topomap::gcs

#endif  // TOPOMAP_CORE_GCS_BMU_SEARCH_H_
