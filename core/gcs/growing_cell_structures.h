#ifndef TOPOMAP_CORE_GCS_GROWING_CELL_STRUCTURES_H_
#define TOPOMAP_CORE_GCS_GROWING_CELL_STRUCTURES_H_

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <utility>
#include <vector>

#include "absl/container/btree_map.h"
#include "absl/container/btree_set.h"
#include "absl/container/flat_hash_map.h"
#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/common/descriptors.h"
#include "core/common/ids.h"
#include "core/gcs/ann_index.h"
#include "core/gcs/gcs_options.h"
#include "core/gcs/gcs_types.h"
#include "core/gcs/prototype_store.h"
#include "core/gcs/spatial_grid.h"

namespace topomap::gcs {

// A Growing Cell Structures network (Fritzke, TR-93-026) of 2-simplices
// whose cells are descriptor prototypes carrying a world position, as used
// by the first paper ("Self organizing maps for AUVs mapping", sections
// 2.1-2.2) and the second ("Sensor fusion based on multi-self-organizing
// maps for SLAM", II.A "Construction of maps").
//
// Per input x with world position p (one row of a frame):
//  * Winner s = argmin_i d_i, d_i = ||x - w_i||^2 (eq. 1).
//  * Adaptation (eq. 4), w_j += alpha h_j (x - w_j): Neighbourhood::kDirect
//    moves s by eps_b and its neighbours by eps_n (Fritzke);
//    Neighbourhood::kGaussian uses alpha = eps_b, h = exp(-hops^2/2sigma^2)
//    up to gaussian_radius_hops.
//  * s wins: win_count + 1, error + d_s, signal counter + 1, position
//    toward p (PositionUpdate). Then every signal counter *= (1 - beta).
//  * Second paper: if insertion_distance > 0 and sqrt(d_s) exceeds it, x
//    becomes a new cell (position p) joined to s and to the neighbour of s
//    closest to s in descriptor space, a new triangle; the new cell then
//    owns this observation (win_count 1, counter 1) instead of s. s and its
//    neighbourhood are still adapted toward x, as the paper says.
//  * Every lambda signals (eq. 5): q = cell with the highest signal counter,
//    f = its nearest (first paper 2.2.1) or farthest (Fritzke) neighbour,
//    w_new = (w_q + w_f) / 2, position = mean of theirs. Fritzke's split
//    keeps the triangles: edge q-f is removed and the new cell joined to q,
//    f and every common neighbour of q and f (if they have none, q-f is
//    kept so q, f, new still form a triangle). q and f each hand the
//    fraction alpha of their signal counter to the new cell (total
//    conserved, the Voronoi-volume redistribution approximated).
//  * Every deletion_interval signals, and before any insertion that would
//    exceed max_nodes: first paper 2.2.2 / Figure 5 — the cell A with the
//    highest mean Euclidean distance to its neighbours is removed with its
//    edges, and so is every former neighbour left with one connection or
//    none. The same rule is then applied in waves with Fritzke's criterion
//    (a cell in no triangle is removed) until every remaining cell is in a
//    triangle; a cell with <= 1 connection is in no triangle, so Figure 5's
//    rule is exactly the first wave. If the cascade would leave fewer than
//    three cells nothing is deleted (and a capped insertion is skipped).
// The first three inputs ever presented become the initial triangle.
//
// Within one frame the winners are found by one batched search against the
// network as it was at the start of the frame; inputs are then applied one
// by one, and every cell created earlier in the same frame is also checked
// (screened by its distance to the input it was made from, a GEMM per block
// of 64 rows, then scored exactly; if a frame-start winner was deleted, its
// frame-start runner-up, or else an exhaustive search, is used). The only
// approximation is therefore the drift of prototypes within one frame. Train is
// fully deterministic (no RNG, ordered containers, ties to the lower NodeId,
// distances independent of memory layout), so replaying logged frames on a
// restored state reproduces the network bit for bit.
//
// Local search (docs/ARCHITECTURE.md, "Local search"): the cells' world
// positions are indexed in a SpatialGrid, derived state kept up to date on
// every create, delete and position change (RecordWin's position update,
// MoveNodePosition, restore) and never stored. Train and FindBestMatches
// take an optional world box; with one, the winners (eq. 1) are searched
// for among the cells positioned inside it only, an exact search of the
// same kind (FindBestMatchesAmong), so a winner found in the box is the
// global winner whenever the global winner lies in the box. The search is
// global instead when the box holds no cell, or more than
// kLocalSearchMaxShare of all cells (it would cost as much). Which cells a
// box holds depends only on the cells' positions, so results do not depend
// on the grid's bucket size or on the slot layout, and replay after a
// restore stays bit-identical.
//
// Global search (docs/ARCHITECTURE.md, "Global search"): an approximate
// nearest-neighbour index over the prototypes (AnnIndex, HNSW) is built on
// the first FindBestMatchesIndexed call on a network of at least
// ann_min_cells() cells, and from then on kept up to date on every create
// and delete and, at the end of each Train, for every prototype eq. 4
// moved past AnnIndex's drift threshold. It is derived state, never stored
// nor copied (a copy, or a restored network, builds its own on first use),
// and only FindBestMatchesIndexed reads it; Train and FindBestMatches never
// do, so training stays exact and deterministic.
//
// Signal-counter decay is lazy: counters are kept relative to one global
// scale (true counter = Node::signal_counter * counter scale), so a signal
// costs O(degree * dimension), not O(cells). The scale is folded back into
// the counters (O(cells)) only when it underflows 1e-100, with the default
// beta once per ~460k signals; it is part of the state (GcsState::
// counter_scale, stored), so a restored network continues bit for bit.
// SignalCounter gives a cell's true counter.
//
// Prototype precision (GcsOptions::precision, docs/EVALUATION.md "Compact
// cells"): every value a prototype takes (a new cell, eq. 4's step taken
// in float32, eq. 5's midpoint) is rounded onto the float16 or uint8 grid
// by RoundPrototype, a pure function of the cell, the frame's timestamp
// and the values, so training stays deterministic. The store still holds
// float32.
//
// Cell ids come from a counter, increase monotonically and are never
// reused. Prototypes live in a dense slot matrix (PrototypeStore) for the
// batched search; Node::prototype is a copy, up to date whenever Train is
// not running.
//
// Threading: const methods may run concurrently with each other (the
// lazy build of the global index is guarded by a mutex of its own); Train,
// MoveNodePosition, MovePositions and DeleteWorstCell need exclusive
// access. Pointers and references to nodes stay valid until the next
// non-const call.
class GrowingCellStructures {
 public:
  // A box holding more than this share of the cells is searched globally.
  static constexpr double kLocalSearchMaxShare = 0.5;
  // From this many cells on FindBestMatchesIndexed goes through the
  // approximate index: BM_Relocalize (docs/EVALUATION.md) measured the
  // exact scan and the index at 1k, 100k and 1M cells.
  static constexpr int kAnnMinCells = 20000;

  // Aborts the process if `options` is invalid; use Create to get a status.
  explicit GrowingCellStructures(const GcsOptions& options);
  // InvalidArgument if options.Validate() fails.
  static absl::StatusOr<GrowingCellStructures> Create(
      const GcsOptions& options);

  // Presents one frame: row i of `inputs` (options().dimension columns) is
  // an observation at world position `positions[i]` (metres), taken at
  // `timestamp`. InvalidArgument for a wrong column count, a size mismatch
  // or a non-finite value (nothing is changed then); FailedPrecondition
  // for kAdaptOnly on a network of fewer than three cells.
  // `position_weight` in [0, 1] scales how far a winner's position moves
  // toward the observation's (PositionUpdate), for a frame whose pose is
  // uncertain; new cells take the observation's position whatever it is.
  // It applies to cells with an id below `weigh_before`; later cells (the
  // ones laid down along with the uncertain pose, which share its error)
  // move at full weight. InvalidArgument outside [0, 1].
  // With `region`, the frame-start winners are the best cells among those
  // positioned inside it (see "Local search" above); the cells created
  // during the frame are checked wherever they lie, as without one.
  absl::StatusOr<TrainSummary> Train(
      const DescriptorMatrix& inputs,
      const std::vector<Eigen::Vector2d>& positions, int64_t timestamp,
      TrainMode mode = TrainMode::kGrow, double position_weight = 1.0,
      NodeId weigh_before = kAnyNode,
      const std::optional<WorldBox>& region = std::nullopt);

  // Exact batched best and second-best cells of each query (see
  // bmu_search.h: one blocked float GEMM, memory bounded at any size,
  // distances re-scored exactly), among the cells with an id below
  // `before`, and with `region` among those positioned inside it (see
  // "Local search" above). queries.cols() must be options().dimension,
  // otherwise every match is invalid.
  std::vector<BmuMatch> FindBestMatches(
      const DescriptorMatrix& queries, NodeId before = kAnyNode,
      const std::optional<WorldBox>& region = std::nullopt) const;

  // Global search through the approximate index, for relocalisation:
  // best and second-best cells of each query among the cells with an id
  // below `before`, like FindBestMatches without a region, but the cells
  // looked at are AnnIndex's candidates (options().candidates per query),
  // re-scored with the exact SquaredDistance, ties to the lower id: every
  // reported distance is exact, and a reported best is the true best
  // whenever the index proposed it. Candidates at or after `before` are
  // dropped (the index does not filter), so a query can be left with one
  // or no cell. Below ann_min_cells() cells this is FindBestMatches (the
  // exact scan is faster there). The first call above it builds the index
  // (O(cells log cells), seconds at 100k cells); the calls after it cost
  // O(queries x candidates x log cells).
  std::vector<BmuMatch> FindBestMatchesIndexed(const DescriptorMatrix& queries,
                                               NodeId before = kAnyNode) const;
  // Best and second-best cells of each query among the cells given for it:
  // candidates[q * per_query + j] for j < per_query (what
  // FindBestMatchesIndexed reported, logged with a frame), scored with the
  // exact SquaredDistance, ties to the lower id, as FindBestMatchesIndexed
  // scores the index's candidates. Ids of cells that no longer exist, at or
  // after `before`, or negative are skipped. A function of the network and
  // the arguments only: no index is read or built. Every match is invalid
  // when queries.cols() is not options().dimension or candidates.size() is
  // not queries.rows() * per_query.
  std::vector<BmuMatch> ScoreCandidates(const DescriptorMatrix& queries,
                                        absl::Span<const NodeId> candidates,
                                        int per_query,
                                        NodeId before = kAnyNode) const;
  // The cell count from which FindBestMatchesIndexed uses the index
  // (kAnnMinCells, from BM_Relocalize). Tests lower it to reach the index
  // on small maps; only speed and the approximation depend on it.
  int ann_min_cells() const { return ann_.min_cells; }
  void set_ann_min_cells(int cells) { ann_.min_cells = cells; }
  // The global index, building it if it is not built (whatever the cell
  // count). For tests and benchmarks.
  const AnnIndex& ann_index() const;
  // Whether it is built.
  bool ann_index_built() const;
  // The built index's search beam (AnnIndex::set_ef_search); a no-op when
  // it is not built. For benchmarks: only speed and recall depend on it.
  void set_ann_ef_search(int ef);

  // Building the global index off the caller's lock, for a caller that
  // guards the network with a reader/writer lock (docs/ARCHITECTURE.md,
  // "Global search"):
  //  1. StartAnnBuild, under the reader lock: from then on a record of
  //     every cell created, moved by eq. 4 or removed (where Train keeps a
  //     built index up to date), and a copy of the first `max_cells` live
  //     cells in ascending id (ids and prototypes, flat rows, cheap next to
  //     the build). It supersedes any earlier build not installed (that
  //     one's record is dropped). Until `build.copied`, CopyAnnCells copies
  //     the next `max_cells` (ids above the last copied), each call under a
  //     reader lock of its own, so that writers run between slices: a cell
  //     changed after its slice was copied is in the record, one changed
  //     before it is copied as it is, and one created meanwhile has a
  //     higher id than any copied (ids are a counter), so the copy and the
  //     catch-up below miss nothing (docs/ARCHITECTURE.md, "Global search").
  //     CopyAnnCells returns build.copied; it stops (copied, nothing more)
  //     for a build superseded or abandoned, which InstallAnnIndex refuses.
  //  2. AnnBuild::Run, once copied, with no lock held.
  //  3. TakeAnnChanges, under the reader lock, as often as wanted: the
  //     cells recorded since the copy or the last call, as they are now,
  //     for AnnBuild::CatchUp with no lock held.
  //  4. InstallAnnIndex, with exclusive access: the cells recorded since,
  //     applied from the store, and the index swapped in; from then on the
  //     network keeps it up to date as a lazily built one. False, changing
  //     nothing, for a build this network did not start or that was
  //     superseded or abandoned, or when an index is built already.
  // AbandonAnnBuild (reader lock) drops the record of a build that will not
  // be installed. What the index then answers depends on when the changes
  // were caught up, as any index's answer depends on its history; training
  // never reads it.
  AnnBuild StartAnnBuild(int max_cells = std::numeric_limits<int>::max()) const;
  bool CopyAnnCells(AnnBuild& build, int max_cells) const;
  AnnChanges TakeAnnChanges(const AnnBuild& build) const;
  bool InstallAnnIndex(AnnBuild build);
  void AbandonAnnBuild(const AnnBuild& build) const;
  // Cells recorded (with repeats) for the build in flight; 0 without one.
  int ann_changes_pending() const;

  // The cells whose world position lies inside `box`, ascending (the
  // spatial index, exact).
  std::vector<NodeId> CellsIn(const WorldBox& box) const;
  // Buckets of the spatial index, metres (default 1; a camera map uses its
  // footprint width). Only speed depends on it. Ignored unless > 0, finite.
  void SetIndexBucket(double metres);
  double index_bucket() const { return grid_.bucket_m(); }

  // The id the next cell created will get: every cell that exists now has
  // a lower one.
  NodeId next_id() const { return NodeId(next_id_); }

  int size() const { return store_.size(); }
  const Node* node(NodeId id) const;  // nullptr if absent
  // The true signal counter tau of a cell (its Node::signal_counter is
  // relative to the lazy decay's scale); 0 if absent.
  double SignalCounter(NodeId id) const;
  std::vector<NodeId> node_ids() const;  // ascending
  // Calls `fn` for every cell in ascending id order.
  void ForEachNode(const std::function<void(const Node&)>& fn) const;

  // Fusion (second paper II.C step c): position += delta. NotFound for an
  // unknown id, InvalidArgument for a non-finite delta.
  absl::Status MoveNodePosition(NodeId id, const Eigen::Vector2d& delta);

  // Moving every cell at once, with the moves worked out off the map's lock
  // (a loop closure, docs/ARCHITECTURE.md "Loop closure"). ExportPositions
  // is the cells' ids and positions in slot order (O(cells), one pass over
  // flat arrays); the caller fills in each move's `delta` and `prepared`
  // elsewhere, on its own copy, while the network goes on changing.
  // MovePositions then moves every cell, in slot order, as
  // MoveNodePosition(id, delta) would (the spatial grid, the change
  // tracking; a non-finite delta leaves the cell where it is):
  //  - by moves[k].delta where the cell in moves[k].slot is still
  //    moves[k].id, exactly at moves[k].from (bit for bit), and the move is
  //    prepared: no lookup, the cost is the pass over the slots;
  //  - by fallback(cell) otherwise (a cell created, moved or retrained since
  //    the export, or one the caller did not prepare); nullopt leaves it.
  // So the result is the same as calling fallback for every cell, provided
  // a prepared delta is what fallback would give for a cell at `from`.
  // `moves` must be ascending by slot (as exported). Returns the number of
  // cells the fallback was asked for.
  //
  // With `grid_after` (GridAfter of the same `moves`, built off the lock),
  // the spatial grid is not updated cell by cell: `*grid_after` holds every
  // exported cell at its prepared position already, and the pass corrects it
  // for the cells that differ (a cell moved by the fallback, created in a
  // slot not exported, or gone since the export) and swaps it in, O(1); the
  // old grid is left in `*grid_after`, for the caller to destroy after its
  // lock. The grid answers the same queries either way (every live cell at
  // its position, no other). A grid of another bucket size is not used
  // (the grid is updated cell by cell, as without one).
  struct PositionMove {
    NodeId id;
    int32_t slot = -1;
    bool prepared = false;  // here, not last: 48 bytes, not 56, to read
    Eigen::Vector2d from = Eigen::Vector2d::Zero();
    Eigen::Vector2d delta = Eigen::Vector2d::Zero();
  };
  std::vector<PositionMove> ExportPositions() const;
  // The same a slice at a time (each under a reader lock of the caller's
  // own): the live cells from slot `first_slot` on, at most `max_cells` of
  // them, appended to `*out`; returns the slot to go on from, or -1 once
  // the last slot is exported. Slices exported one after the other are
  // ascending by slot, as MovePositions wants them.
  int ExportPositions(int first_slot, int max_cells,
                      std::vector<PositionMove>* out) const;
  int MovePositions(
      absl::Span<const PositionMove> moves,
      absl::FunctionRef<std::optional<Eigen::Vector2d>(const Node&)> fallback,
      SpatialGrid* grid_after = nullptr);
  // The spatial grid, in buckets of `bucket_m` (index_bucket()), of the
  // cells of `moves` where MovePositions would put them if none changed:
  // from + delta for a prepared move with a finite delta, `from` otherwise.
  // Touches nothing of a network: for the thread that prepares the moves.
  static SpatialGrid GridAfter(absl::Span<const PositionMove> moves,
                               double bucket_m);

  // Runs the deletion rule once (see above) outside training; returns the
  // removed ids in removal order (empty if it would leave < 3 cells).
  std::vector<NodeId> DeleteWorstCell();

  // The whole state (nodes ascending by id, counters, next id, signal
  // clock, counter scale), prototypes bit for bit.
  GcsState ExportState() const;
  // InvalidArgument for invalid options, a dimension mismatch, non-finite or
  // negative values, unsorted nodes or next_id <= a node id; the graph
  // checks of ValidateCellGraph (FailedPrecondition) otherwise.
  static absl::StatusOr<GrowingCellStructures> FromState(
      const GcsOptions& options, GcsState state);

  const GcsOptions& options() const { return options_; }

  // Change tracking for incremental checkpoints. Every cell that is
  // created, moved, retrained, re-counted or gains or loses an edge is
  // marked (O(1) each); TakeChanges returns them (and the removed ones and
  // the counter folds) and starts afresh, in time proportional to the
  // change. A network made by FromState starts with nothing marked.
  // Cells marked changed (not only moved) or removed since the last
  // TakeChanges (an upper bound of changed.size() + removed.size()); and
  // those marked only moved.
  int changes_pending() const {
    return change_full_ + static_cast<int>(change_removed_.size());
  }
  int moves_pending() const {
    return static_cast<int>(change_slots_.size()) - change_full_;
  }
  GcsChanges TakeChanges();

 private:
  // change_mark_: 0 unmarked, kMarkMoved (the position only), kMarkChanged.
  static constexpr uint8_t kMarkMoved = 1;
  // Offers cell `n` to query `x`'s match `m` (FindBestMatchesIndexed,
  // ScoreCandidates): skipped if it is negative, at or after `before`, gone
  // or already in `m`.
  void ScoreCandidate(const float* x, NodeId n, NodeId before,
                      BmuMatch& m) const;
  static constexpr uint8_t kMarkChanged = 2;
  void MarkChanged(int slot) {
    uint8_t& mark = change_mark_[slot];
    if (mark == kMarkChanged) return;
    if (mark == 0) change_slots_.push_back(slot);
    mark = kMarkChanged;
    ++change_full_;
  }
  void MarkMoved(int slot) {
    if (change_mark_[slot] != 0) return;
    change_mark_[slot] = kMarkMoved;
    change_slots_.push_back(slot);
  }
  void ClearChanges();
  int SlotOf(NodeId id) const;
  // The slots of the cells inside `region`, or nullopt for a global search
  // (no region, an empty one, or one holding more than
  // kLocalSearchMaxShare of the cells).
  std::optional<std::vector<int>> LocalSlots(
      const std::optional<WorldBox>& region) const;
  // The exact best cell of `x` among the current frame's candidates that
  // still exist (cells of the frame's start only), or of every cell when
  // the frame searches globally or none is left.
  int ExactWinnerSlot(const float* x) const;
  int CreateCell(const float* prototype, const Eigen::Vector2d& position,
                 int64_t timestamp);
  void RemoveCell(int slot);
  void Connect(int a, int b);
  void Disconnect(int a, int b);
  void MarkDirty(int slot);
  // Marks one cell's mean distance stale (and takes it out of by_mean_).
  void MarkMeanDirty(int slot);
  // Sets a cell's raw signal counter, keeping by_counter_ in step.
  void SetCounter(int slot, double raw);
  void BuildCounterIndex();
  void MoveToward(int slot, const float* x, double rate, int64_t timestamp);
  // Brings the squared norms and Node::prototype of the cells moved since
  // the last call up to date (end of every Train).
  void SyncMovedPrototypes();
  // Marks the mean distances of the cells moved since the last call, and of
  // their neighbours, stale (before a deletion reads them).
  void MarkMovedDirty();
  void Adapt(int winner, const float* x, int64_t timestamp);
  void RecordWin(int slot, float distance2, const Eigen::Vector2d& position,
                 int64_t timestamp);
  // A cell created during the current frame. `column` is the row of
  // FrameGram::far_inputs it was made from, with that input's squared norm,
  // or -1 when it is not screened (inserted between two cells, or made from
  // an input that was near at the start of the frame).
  struct Created {
    NodeId id;
    int slot;
    int column;
    float norm;
  };
  // Products between a frame's inputs and those of its inputs that may
  // become cells (farther than insertion_distance from every cell at the
  // start of the frame), to screen created cells. Set up on the first
  // creation of the frame; the products are computed one block of rows at a
  // time, each block only against the far inputs above its last row (a
  // cell can only be created by an earlier row), about half of the full
  // product. A member so that its buffers are reused from frame to frame.
  struct FrameGram {
    bool ready = false;
    DescriptorMatrix far_inputs;     // the far rows, in row order
    std::vector<int> far_rows;       // their rows, ascending
    Eigen::VectorXf norms;           // squared row norms of the inputs
    std::vector<int> column_of_row;  // row of far_inputs, or -1 (not far)
    int block_begin = 0;             // rows [block_begin, block_end) ...
    int block_end = 0;
    // ... times far_inputs.topRows(block.cols())^T, row-major so that one
    // input's products are contiguous.
    DescriptorMatrix block;
    float product(int row, int column) const {
      return block(row - block_begin, column);
    }
  };
  void BuildFrameGram(const DescriptorMatrix& inputs, int first,
                      const std::vector<BmuMatch>& matches);
  void ComputeGramBlock(const DescriptorMatrix& inputs, int row);
  // The winner's slot; its squared distance to the input in `distance2`.
  int ChooseWinner(const DescriptorMatrix& inputs, int row,
                   const BmuMatch& frame_start,
                   const std::vector<Created>& created, float& distance2) const;
  // Calls fn(neighbour_slot, squared_distance) for each neighbour of `slot`
  // in neighbour order, the distance taken from `from`.
  template <typename Fn>
  void ForEachNeighbourDistance(int slot, const float* from, Fn&& fn) const;
  int InsertBetween(int64_t timestamp, TrainSummary& summary);
  int InsertFromInput(int winner, const float* x,
                      const Eigen::Vector2d& position, int64_t timestamp);
  bool MakeRoom(TrainSummary& summary);
  void DeleteWorst(std::vector<NodeId>& removed);
  std::vector<int> DeletionCascade(int victim) const;
  double MeanNeighbourDistance(int slot) const;
  void FoldCounterScale();

  GcsOptions options_;
  PrototypeStore store_;
  std::vector<Node> nodes_;  // indexed by slot; free slots have id -1
  absl::btree_map<NodeId, int> slot_of_;  // ordered: iteration is by id
  // The same map for O(1) lookups on the hot path (SlotOf).
  absl::flat_hash_map<int64_t, int> slot_by_id_;
  int64_t next_id_ = 0;
  int64_t signals_ = 0;
  double counter_scale_ = 1.0;
  // Cache of MeanNeighbourDistance per slot, recomputed lazily when dirty.
  std::vector<double> mean_distance_;
  std::vector<char> mean_dirty_;
  // Highest value first, ties to the lower id: the order in which eq. 5
  // picks q (raw signal counters) and the deletion rule its victim (mean
  // distances), so neither scans every cell. Derived state, never stored;
  // each is built on its first use (a camera map, with lambda = 0 and no
  // deletion, never builds them) and then kept up to date: by_counter_ holds
  // every cell, by_mean_ every cell whose mean distance is not dirty, and
  // dirty_means_ the slots made dirty since the last deletion.
  struct HigherFirst {
    bool operator()(const std::pair<double, int64_t>& a,
                    const std::pair<double, int64_t>& b) const {
      return a.first != b.first ? a.first > b.first : a.second < b.second;
    }
  };
  using ValueIndex = absl::btree_set<std::pair<double, int64_t>, HigherFirst>;
  bool counter_index_ready_ = false;
  ValueIndex by_counter_;
  bool mean_index_ready_ = false;
  ValueIndex by_mean_;
  std::vector<int> dirty_means_;
  // Breadth-first search marks of the Gaussian neighbourhood.
  std::vector<uint32_t> visit_mark_;
  uint32_t visit_epoch_ = 0;
  // A move of a prototype only writes its slot row and lists the slot once;
  // the dependent state is brought up to date in bulk when it is needed: a
  // hub cell (degree > 100 in a grown camera map) moves its whole
  // neighbourhood for every input it wins, and refreshing norm, node copy
  // and the mean distances of the neighbours' neighbours per move cost more
  // than the moves themselves. Both refreshes are pure functions of the
  // current prototypes, so the results are bit for bit those of refreshing
  // after every move.
  enum MoveFlag : uint8_t { kUnsynced = 1, kMeanStale = 2 };
  std::vector<uint8_t> move_flags_;  // per slot, MoveFlag bits
  std::vector<int> unsynced_slots_;  // norm + Node::prototype out of date
  std::vector<int> moved_slots_;     // mean distances not yet marked dirty
  FrameGram frame_gram_;
  // Change tracking (TakeChanges): a mark per slot, the marked slots, the
  // cells removed and the counter folds since the last TakeChanges.
  std::vector<uint8_t> change_mark_;
  std::vector<int> change_slots_;
  int change_full_ = 0;  // slots of change_slots_ marked kMarkChanged
  std::vector<NodeId> change_removed_;
  std::vector<double> change_folds_;
  SpatialGrid grid_;  // world positions by slot (derived, never stored)
  // The global index (derived, never stored): built lazily by a const
  // caller under `mu`, then changed only by non-const calls, which have
  // exclusive access. A copy starts without one.
  struct LazyAnn {
    LazyAnn() : mu(std::make_unique<std::mutex>()) {}
    LazyAnn(const LazyAnn& other)
        : mu(std::make_unique<std::mutex>()), min_cells(other.min_cells) {}
    LazyAnn& operator=(const LazyAnn& other) {
      index.reset();
      build_token = 0;
      touched.clear();
      min_cells = other.min_cells;
      return *this;
    }
    // Each keeps a mutex of its own, so a moved-from network stays usable.
    LazyAnn(LazyAnn&& other) noexcept
        : mu(std::make_unique<std::mutex>()),
          index(std::move(other.index)),
          build_token(std::exchange(other.build_token, 0)),
          touched(std::move(other.touched)),
          min_cells(other.min_cells) {}
    LazyAnn& operator=(LazyAnn&& other) noexcept {
      index = std::move(other.index);
      build_token = std::exchange(other.build_token, 0);
      touched = std::move(other.touched);
      min_cells = other.min_cells;
      return *this;
    }
    std::unique_ptr<std::mutex> mu;
    std::unique_ptr<AnnIndex> index;
    // The build off the lock in flight (StartAnnBuild), 0 for none, and the
    // ids of the cells created, retrained or removed since its copy (or
    // its last TakeAnnChanges). Set and drained by const calls under `mu`;
    // appended to by non-const calls, which have exclusive access.
    uint64_t build_token = 0;
    std::vector<int64_t> touched;
    int min_cells = kAnnMinCells;
  };
  mutable LazyAnn ann_;
  // The current frame's local candidates (frame_local_ false: global).
  bool frame_local_ = false;
  std::vector<int> frame_slots_;
  NodeId frame_first_new_ = kAnyNode;  // next_id at the frame's start
  double position_weight_ = 1.0;       // of the frame being trained
  NodeId weigh_before_ = kAnyNode;     // cells it applies to
};

// Checks the live graph: symmetric edges, no self-loops, no duplicate
// edges, no reference to a deleted cell, every cell in at least one
// triangle once there are three or more cells, prototype dimensions. OK, or
// Internal describing the first violation (a live network can only get
// there through a bug). Defined in gcs_validator.cc.
absl::Status ValidateGraph(const GrowingCellStructures& gcs);

}  // namespace topomap::gcs

#endif  // TOPOMAP_CORE_GCS_GROWING_CELL_STRUCTURES_H_
