#ifndef TOPOMAP_CORE_GCS_ANN_INDEX_H_
#define TOPOMAP_CORE_GCS_ANN_INDEX_H_

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "core/common/ids.h"

namespace topomap::gcs {

class PrototypeStore;

// Options of AnnIndex. The defaults were chosen with BM_Relocalize
// (bench/scale_bench.cc, docs/EVALUATION.md "Global relocalisation").
struct AnnOptions {
  int m = 16;                // HNSW links per cell and layer (2m on layer 0)
  int ef_construction = 64;  // beam width while inserting
  int ef_search = 48;        // beam width while searching (>= candidates)
  int candidates = 8;        // cells proposed per query
  // A moved prototype is re-indexed once it has moved more than this
  // fraction of the typical nearest-neighbour distance between cells
  // (measured on the cells when the index is built).
  double reindex_fraction = 0.1;
  uint32_t seed = 16;  // HNSW level generator
};

// A copy of cells for an index built off the network's lock
// (GrowingCellStructures::StartAnnBuild): ids ascending, and their
// prototypes row after row (ids.size() x dimension floats).
struct AnnCells {
  std::vector<int64_t> ids;
  std::vector<float> prototypes;
};

// An approximate nearest-neighbour index (hnswlib's HNSW, squared L2 on the
// descriptor prototypes, eq. 1's d_i) over the cells of one network, for
// global search: relocalising a frame against every cell (issue 16 item 2).
// It only proposes candidate cells; callers re-score the candidates with
// the exact SquaredDistance (bmu_search.h), so a reported distance is
// always exact, and only which cells are looked at is approximate.
//
// Derived state, never stored: Build reads every live cell of a store, and
// the owner (GrowingCellStructures) keeps it up to date with Insert,
// Remove and Refresh. A re-indexed cell is a removed HNSW element and a new
// one (see ann_index.cc for why not hnswlib's update in place); removed
// elements stay in the graph, which hnswlib 0.6 needs to navigate, until
// they outnumber the live ones, when the index is rebuilt from its own
// copies (O(cells log cells) then, rare: compactions()). The index keeps its
// own copy of each prototype as it was last indexed, so a prototype that eq. 4
// moved a little is still found through its old position; Refresh re-indexes it
// once it has moved more than reindex_fraction of the typical nearest-neighbour
// distance. What it answers depends on the order of those calls (HNSW's graph
// and random levels), not only on the current cells: docs/ARCHITECTURE.md,
// "Global search", says where that is allowed.
//
// Thread-compatible: Search may run concurrently with Search; every other
// call needs exclusive access.
class AnnIndex {
 public:
  AnnIndex(int dimension, const AnnOptions& options);
  ~AnnIndex();
  AnnIndex(const AnnIndex&) = delete;
  AnnIndex& operator=(const AnnIndex&) = delete;

  // Indexes every live slot of `store` (replacing what was indexed), on
  // up to hardware_concurrency() threads, and measures the typical
  // nearest-neighbour distance.
  void Build(const PrototypeStore& store);
  // The same from a copy of the cells, which may be taken while the
  // network goes on changing (docs/ARCHITECTURE.md, "Global search").
  // Returns false, leaving an index that must not be used, as soon as
  // `cancel` (when given) is seen set: a build of 1M cells is minutes, and
  // a map being deleted or a server shutting down does not wait for it.
  bool Build(const AnnCells& cells, const std::atomic<bool>* cancel);
  // Brings one cell up to date after a build from a copy, with the rules
  // the network's own upkeep follows: a cell not indexed is inserted, an
  // indexed one re-indexed only past the drift threshold (Refresh), and
  // with `prototype` null (the cell is gone) it is removed.
  void CatchUp(NodeId id, const float* prototype);
  // Adds a cell (re-indexes it if it is indexed).
  void Insert(NodeId id, const float* prototype);
  // Forgets a cell (a no-op for an id not indexed).
  void Remove(NodeId id);
  // Re-indexes `id` at `prototype` if it drifted past the threshold from
  // where it was indexed; returns whether it did.
  bool Refresh(NodeId id, const float* prototype);

  // Up to options().candidates cell ids near `query` (dimension floats),
  // nearest first by the indexed copies (approximate).
  void Search(const float* query, std::vector<int64_t>& out) const;

  // The squared distance between `prototype` and `id`'s indexed copy, or
  // -1 when `id` is not indexed (for tests of the upkeep).
  double IndexedDistance2(NodeId id, const float* prototype) const;

  int size() const;     // cells indexed
  int deleted() const;  // removed cells whose graph nodes are still held
  // Bytes the index holds (graph, prototype copies, label map), estimated
  // from its element count.
  size_t memory_bytes() const;
  // The squared drift past which Refresh re-indexes.
  double reindex_threshold2() const { return reindex_threshold2_; }
  const AnnOptions& options() const { return options_; }
  // Sets options().ef_search (at least options().candidates) for the
  // searches from now on: for benchmarks that tune it on a built index.
  void set_ef_search(int ef);
  int64_t reindexed() const { return reindexed_; }  // Refresh calls that did
  // Rebuilds that dropped removed elements (Remove).
  int64_t compactions() const { return compactions_; }

 private:
  struct Impl;
  void Reserve(size_t elements);
  void Add(int64_t cell, const float* prototype);
  // Indexes exactly `cells` (id, prototype); false when cancelled.
  bool Rebuild(std::vector<std::pair<int64_t, const float*>> cells,
               const std::atomic<bool>* cancel = nullptr);
  // The typical nearest-neighbour distance, once built.
  void MeasureReindexThreshold();

  int dimension_;
  AnnOptions options_;
  std::unique_ptr<Impl> impl_;
  double reindex_threshold2_ = 0.0;
  int64_t reindexed_ = 0;
  int64_t compactions_ = 0;
};

// What changed in a network since its cells were copied for a build
// (GrowingCellStructures::TakeAnnChanges): the cells created or retrained
// since, with their prototypes now, and the cells removed since.
struct AnnChanges {
  AnnCells live;
  std::vector<int64_t> removed;
  bool empty() const { return live.ids.empty() && removed.empty(); }
};

// A global index built from a copy of a network's cells, away from the
// network (docs/ARCHITECTURE.md, "Global search"): StartAnnBuild copies the
// cells under the caller's reader lock, Run builds on any thread with no
// lock, CatchUp applies what changed since (also off the lock), and
// GrowingCellStructures::InstallAnnIndex brings in the rest and swaps it in
// under the writer lock. Thread-compatible; owned by one builder.
struct AnnBuild {
  uint64_t token = 0;  // which StartAnnBuild of which network
  AnnCells cells;      // the copy; dropped once built
  // The copy is taken in slices (GrowingCellStructures::CopyAnnCells): the
  // next slice starts at the first live id at or above `copy_next`, and
  // `copied` says every slice is in.
  int64_t copy_next = 0;
  bool copied = false;
  std::unique_ptr<AnnIndex> index;

  // Pages in the room StartAnnBuild allocated for the copy (writes it),
  // keeping what is copied: for a caller with no lock held, so that the
  // slices under it copy into memory already there.
  void Prefault();
  // Builds `index` from `cells` (every slice copied); false when `cancel`
  // was seen set.
  bool Run(const std::atomic<bool>* cancel);
  void CatchUp(const AnnChanges& changes);
};

}  // namespace topomap::gcs

#endif  // TOPOMAP_CORE_GCS_ANN_INDEX_H_
