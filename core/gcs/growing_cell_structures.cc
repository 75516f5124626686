#include "core/gcs/growing_cell_structures.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iterator>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "core/gcs/bmu_search.h"
#include "core/gcs/gcs_validator.h"
#include "core/gcs/prototype_rounding.h"

namespace topomap::gcs {

namespace {
// The largest next cell id FromState accepts (see there).
constexpr int64_t kMaxNextCellId = int64_t{1} << 62;

// Below this the lazy decay scale is folded into the counters so that the
// raw counters (incremented by 1 / scale) stay far from overflow.
constexpr double kMinCounterScale = 1e-100;

bool AllFinite(const Eigen::Ref<const Eigen::VectorXf>& v) {
  return v.allFinite();
}

void InsertSorted(std::vector<NodeId>& list, NodeId id) {
  list.insert(std::lower_bound(list.begin(), list.end(), id), id);
}

void EraseSorted(std::vector<NodeId>& list, NodeId id) {
  const auto it = std::lower_bound(list.begin(), list.end(), id);
  if (it != list.end() && *it == id) list.erase(it);
}

}  // namespace

GrowingCellStructures::GrowingCellStructures(const GcsOptions& options)
    : options_(options), store_(options.dimension) {
  const absl::Status status = options.Validate();
  if (!status.ok()) {
    std::fprintf(stderr, "GrowingCellStructures: %s\n",
                 std::string(status.message()).c_str());
    std::abort();
  }
}

absl::StatusOr<GrowingCellStructures> GrowingCellStructures::Create(
    const GcsOptions& options) {
  TOPOMAP_RETURN_IF_ERROR(options.Validate());
  return GrowingCellStructures(options);
}

// ---------------------------------------------------------------- queries

int GrowingCellStructures::SlotOf(NodeId id) const {
  const auto it = slot_by_id_.find(id.value());
  return it == slot_by_id_.end() ? -1 : it->second;
}

const Node* GrowingCellStructures::node(NodeId id) const {
  const int slot = SlotOf(id);
  return slot < 0 ? nullptr : &nodes_[slot];
}

std::vector<NodeId> GrowingCellStructures::node_ids() const {
  std::vector<NodeId> ids;
  ids.reserve(slot_of_.size());
  for (const auto& [id, slot] : slot_of_) ids.push_back(id);
  return ids;
}

void GrowingCellStructures::ForEachNode(
    const std::function<void(const Node&)>& fn) const {
  for (const auto& [id, slot] : slot_of_) fn(nodes_[slot]);
}

std::vector<BmuMatch> GrowingCellStructures::FindBestMatches(
    const DescriptorMatrix& queries, NodeId before,
    const std::optional<WorldBox>& region) const {
  if (std::optional<std::vector<int>> local = LocalSlots(region)) {
    return FindBestMatchesAmong(queries, store_, *std::move(local), before);
  }
  return FindBestMatchesBatched(queries, store_, kBmuBlockNodes,
                                kBmuBlockQueries, before);
}

const AnnIndex& GrowingCellStructures::ann_index() const {
  std::lock_guard<std::mutex> lock(*ann_.mu);
  if (!ann_.index) {
    // AnnOptions' defaults (m, ef, candidates, drift) come from
    // BM_Relocalize; they are not user settings.
    auto index = std::make_unique<AnnIndex>(options_.dimension, AnnOptions());
    index->Build(store_);
    ann_.index = std::move(index);
  }
  return *ann_.index;
}

bool GrowingCellStructures::ann_index_built() const {
  std::lock_guard<std::mutex> lock(*ann_.mu);
  return ann_.index != nullptr;
}

void GrowingCellStructures::set_ann_ef_search(int ef) {
  std::lock_guard<std::mutex> lock(*ann_.mu);
  if (ann_.index) ann_.index->set_ef_search(ef);
}

namespace {
// Tokens of builds off the lock, unique over every network of the process.
std::atomic<uint64_t> next_ann_build{1};
}  // namespace

AnnBuild GrowingCellStructures::StartAnnBuild(int max_cells) const {
  AnnBuild build;
  build.token = next_ann_build.fetch_add(1);
  build.index = std::make_unique<AnnIndex>(options_.dimension, AnnOptions());
  // Room for the cells created while the slices are copied; the pages are
  // touched slice by slice, not here.
  const size_t room = static_cast<size_t>(size()) + size() / 16 + 64;
  build.cells.ids.reserve(room);
  build.cells.prototypes.reserve(room * options_.dimension);
  {
    // The record starts before the first slice is copied.
    std::lock_guard<std::mutex> lock(*ann_.mu);
    ann_.build_token = build.token;
    ann_.touched.clear();
  }
  CopyAnnCells(build, max_cells);
  return build;
}

bool GrowingCellStructures::CopyAnnCells(AnnBuild& build, int max_cells) const {
  if (build.copied) return true;
  {
    std::lock_guard<std::mutex> lock(*ann_.mu);
    if (ann_.build_token == 0 || ann_.build_token != build.token) {
      build.copied = true;  // superseded or abandoned: refused at install
      return true;
    }
  }
  const int d = options_.dimension;
  // Ascending ids, as AnnIndex::Build(store) labels them.
  auto it = slot_of_.lower_bound(NodeId(build.copy_next));
  for (int n = 0; it != slot_of_.end() && n < max_cells; ++it, ++n) {
    build.cells.ids.push_back(it->first.value());
    const float* row = store_.row(it->second);
    build.cells.prototypes.insert(build.cells.prototypes.end(), row, row + d);
  }
  if (it == slot_of_.end()) {
    build.copied = true;
  } else {
    build.copy_next = it->first.value();
  }
  return build.copied;
}

AnnChanges GrowingCellStructures::TakeAnnChanges(const AnnBuild& build) const {
  std::vector<int64_t> touched;
  {
    std::lock_guard<std::mutex> lock(*ann_.mu);
    if (ann_.build_token == 0 || ann_.build_token != build.token) return {};
    touched.swap(ann_.touched);
  }
  std::sort(touched.begin(), touched.end());
  touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
  // Each cell as it is now: ids are never reused, so its last state is all
  // the index needs, whatever happened to it in between.
  AnnChanges out;
  const int d = options_.dimension;
  for (int64_t id : touched) {
    const int slot = SlotOf(NodeId(id));
    if (slot < 0) {
      out.removed.push_back(id);
      continue;
    }
    out.live.ids.push_back(id);
    const float* row = store_.row(slot);
    out.live.prototypes.insert(out.live.prototypes.end(), row, row + d);
  }
  return out;
}

bool GrowingCellStructures::InstallAnnIndex(AnnBuild build) {
  std::lock_guard<std::mutex> lock(*ann_.mu);
  if (ann_.build_token == 0 || ann_.build_token != build.token ||
      build.index == nullptr) {
    return false;
  }
  ann_.build_token = 0;
  std::vector<int64_t> touched = std::move(ann_.touched);
  ann_.touched.clear();
  if (ann_.index) return false;  // built meanwhile by ann_index()
  std::sort(touched.begin(), touched.end());
  touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
  for (int64_t id : touched) {
    const int slot = SlotOf(NodeId(id));
    build.index->CatchUp(NodeId(id), slot < 0 ? nullptr : store_.row(slot));
  }
  ann_.index = std::move(build.index);
  return true;
}

void GrowingCellStructures::AbandonAnnBuild(const AnnBuild& build) const {
  std::lock_guard<std::mutex> lock(*ann_.mu);
  if (ann_.build_token != 0 && ann_.build_token == build.token) {
    ann_.build_token = 0;
    ann_.touched.clear();
  }
}

int GrowingCellStructures::ann_changes_pending() const {
  std::lock_guard<std::mutex> lock(*ann_.mu);
  return static_cast<int>(ann_.touched.size());
}

std::vector<BmuMatch> GrowingCellStructures::FindBestMatchesIndexed(
    const DescriptorMatrix& queries, NodeId before) const {
  if (size() < ann_.min_cells || queries.cols() != options_.dimension) {
    return FindBestMatches(queries, before);
  }
  const AnnIndex& index = ann_index();
  std::vector<BmuMatch> out(queries.rows());
  std::vector<int64_t> ids;
  for (int q = 0; q < static_cast<int>(queries.rows()); ++q) {
    BmuMatch& m = out[q];
    m.query = q;
    const float* x = queries.row(q).data();
    index.Search(x, ids);
    for (int64_t id : ids) ScoreCandidate(x, NodeId(id), before, m);
  }
  return out;
}

std::vector<BmuMatch> GrowingCellStructures::ScoreCandidates(
    const DescriptorMatrix& queries, absl::Span<const NodeId> candidates,
    int per_query, NodeId before) const {
  std::vector<BmuMatch> out(queries.rows());
  for (int q = 0; q < static_cast<int>(out.size()); ++q) out[q].query = q;
  if (queries.cols() != options_.dimension || per_query < 0 ||
      candidates.size() != static_cast<size_t>(queries.rows()) *
                               static_cast<size_t>(per_query)) {
    return out;
  }
  for (int q = 0; q < static_cast<int>(out.size()); ++q) {
    const float* x = queries.row(q).data();
    for (int j = 0; j < per_query; ++j) {
      ScoreCandidate(x, candidates[static_cast<size_t>(q) * per_query + j],
                     before, out[q]);
    }
  }
  return out;
}

void GrowingCellStructures::ScoreCandidate(const float* x, NodeId n,
                                           NodeId before, BmuMatch& m) const {
  if (n.value() < 0 || n >= before || n == m.best || n == m.second) return;
  const int slot = SlotOf(n);
  if (slot < 0) return;
  // The exact eq. 1 distance, as the exact search re-scores its two best:
  // which cells are looked at is approximate, not what they score.
  const float d = SquaredDistance(x, store_.row(slot), options_.dimension);
  if (d < m.best_distance2 || (d == m.best_distance2 && n < m.best)) {
    m.second = m.best;
    m.second_distance2 = m.best_distance2;
    m.best = n;
    m.best_distance2 = d;
  } else if (d < m.second_distance2 ||
             (d == m.second_distance2 && n < m.second)) {
    m.second = n;
    m.second_distance2 = d;
  }
}

std::optional<std::vector<int>> GrowingCellStructures::LocalSlots(
    const std::optional<WorldBox>& region) const {
  if (!region) return std::nullopt;
  std::vector<int> slots;
  grid_.Query(*region, slots);
  // An empty box has no winner to offer; one holding most of the map
  // saves little over the global search, which is then the exact answer.
  if (slots.empty() || static_cast<double>(slots.size()) >
                           kLocalSearchMaxShare * static_cast<double>(size())) {
    return std::nullopt;
  }
  return slots;
}

std::vector<NodeId> GrowingCellStructures::CellsIn(const WorldBox& box) const {
  std::vector<int> slots;
  grid_.Query(box, slots);
  std::vector<NodeId> ids;
  ids.reserve(slots.size());
  for (int slot : slots) ids.push_back(nodes_[slot].id);
  std::sort(ids.begin(), ids.end());
  return ids;
}

void GrowingCellStructures::SetIndexBucket(double metres) {
  if (metres > 0.0 && std::isfinite(metres)) grid_.Rebucket(metres);
}

absl::Status GrowingCellStructures::MoveNodePosition(
    NodeId id, const Eigen::Vector2d& delta) {
  if (!delta.allFinite()) {
    return absl::InvalidArgumentError("MoveNodePosition: non-finite delta");
  }
  const int slot = SlotOf(id);
  if (slot < 0) {
    return absl::NotFoundError(
        absl::StrCat("MoveNodePosition: no cell ", id.value()));
  }
  const Eigen::Vector2d before = nodes_[slot].position;
  nodes_[slot].position += delta;
  grid_.Move(slot, nodes_[slot].position);
  // A loop closure moves every cell by its anchor's correction, most of
  // them by nothing: only a cell whose bits changed is a change to store.
  if (std::memcmp(before.data(), nodes_[slot].position.data(),
                  sizeof(double) * 2) != 0) {
    MarkMoved(slot);
  }
  return absl::OkStatus();
}

std::vector<GrowingCellStructures::PositionMove>
GrowingCellStructures::ExportPositions() const {
  std::vector<PositionMove> out;
  out.reserve(static_cast<size_t>(size()));
  for (size_t slot = 0; slot < nodes_.size(); ++slot) {
    if (!store_.live(static_cast<int>(slot))) continue;
    PositionMove& m = out.emplace_back();
    m.id = nodes_[slot].id;
    m.slot = static_cast<int32_t>(slot);
    m.from = nodes_[slot].position;
  }
  return out;
}

int GrowingCellStructures::ExportPositions(
    int first_slot, int max_cells, std::vector<PositionMove>* out) const {
  if (out->capacity() - out->size() < static_cast<size_t>(max_cells)) {
    out->reserve(out->size() + std::min(max_cells, size()));
  }
  int n = 0;
  size_t slot = static_cast<size_t>(std::max(first_slot, 0));
  for (; slot < nodes_.size() && n < max_cells; ++slot) {
    if (!store_.live(static_cast<int>(slot))) continue;
    PositionMove& m = out->emplace_back();
    m.id = nodes_[slot].id;
    m.slot = static_cast<int32_t>(slot);
    m.from = nodes_[slot].position;
    ++n;
  }
  return slot < nodes_.size() ? static_cast<int>(slot) : -1;
}

namespace {
// Where a prepared move puts a cell still at `m.from`.
Eigen::Vector2d PreparedTarget(const GrowingCellStructures::PositionMove& m) {
  if (!m.prepared || !m.delta.allFinite()) return m.from;
  Eigen::Vector2d to = m.from;
  to += m.delta;  // as MovePositions adds it, for the same bits
  return to;
}
}  // namespace

SpatialGrid GrowingCellStructures::GridAfter(
    absl::Span<const PositionMove> moves, double bucket_m) {
  SpatialGrid grid(bucket_m);
  // Room for the slots the network may add before the move, so that an
  // insertion under the lock does not copy the whole grid.
  if (!moves.empty()) grid.Reserve(2 * (moves.back().slot + 1));
  for (const PositionMove& m : moves) grid.Insert(m.slot, PreparedTarget(m));
  return grid;
}

int GrowingCellStructures::MovePositions(
    absl::Span<const PositionMove> moves,
    absl::FunctionRef<std::optional<Eigen::Vector2d>(const Node&)> fallback,
    SpatialGrid* grid_after) {
  // The prepared grid only for the same buckets: which cells a box holds
  // does not depend on them, but the cost of a query does.
  SpatialGrid* const after =
      grid_after != nullptr && grid_after->bucket_m() == grid_.bucket_m()
          ? grid_after
          : nullptr;
  int fell_back = 0;
  size_t k = 0;
  for (size_t slot = 0; slot < nodes_.size(); ++slot) {
    while (k < moves.size() && static_cast<size_t>(moves[k].slot) < slot) ++k;
    const PositionMove* const m =
        k < moves.size() && static_cast<size_t>(moves[k].slot) == slot
            ? &moves[k++]
            : nullptr;
    const bool exported = m != nullptr;
    if (!store_.live(static_cast<int>(slot))) {
      // Gone since the export.
      if (after != nullptr && exported) after->Remove(static_cast<int>(slot));
      continue;
    }
    Node& n = nodes_[slot];
    const bool unchanged =
        exported && m->id == n.id &&
        std::memcmp(m->from.data(), n.position.data(), sizeof(double) * 2) == 0;
    std::optional<Eigen::Vector2d> delta;
    if (unchanged && m->prepared) {
      delta = m->delta;
    } else {
      ++fell_back;
      delta = fallback(n);
    }
    const Eigen::Vector2d before = n.position;
    if (delta && delta->allFinite()) n.position += *delta;
    if (after == nullptr) {
      // As MoveNodePosition, without its lookup.
      if (delta && delta->allFinite()) {
        grid_.Move(static_cast<int>(slot), n.position);
      }
    } else if (!exported) {
      after->Insert(static_cast<int>(slot), n.position);
    } else if (!unchanged || !m->prepared) {
      // GridAfter put it where the export said it would go.
      after->Move(static_cast<int>(slot), n.position);
    }
    if (std::memcmp(before.data(), n.position.data(), sizeof(double) * 2) !=
        0) {
      MarkMoved(static_cast<int>(slot));
    }
  }
  if (after != nullptr) {
    // Exported from slots the network does not have (none: its slots are
    // never given back).
    for (; k < moves.size(); ++k) {
      if (after->contains(moves[k].slot)) after->Remove(moves[k].slot);
    }
    std::swap(grid_, *after);
  }
  return fell_back;
}

// ------------------------------------------------------ graph bookkeeping

int GrowingCellStructures::CreateCell(const float* prototype,
                                      const Eigen::Vector2d& position,
                                      int64_t timestamp) {
  const NodeId id(next_id_++);
  Eigen::VectorXf rounded;
  if (options_.precision != PrototypePrecision::kFloat32) {
    rounded = Eigen::Map<const Eigen::VectorXf>(prototype, options_.dimension);
    RoundPrototype(options_.precision, options_.rounding,
                   DitherKey(id, timestamp), rounded.data(),
                   options_.dimension);
    prototype = rounded.data();
  }
  const int slot = store_.Add(id, prototype);
  const size_t capacity = static_cast<size_t>(store_.matrix().rows());
  if (nodes_.size() < capacity) {
    nodes_.resize(capacity);
    for (size_t i = mean_distance_.size(); i < capacity; ++i) {
      nodes_[i].id = NodeId(-1);
    }
    mean_distance_.resize(capacity, 0.0);
    mean_dirty_.resize(capacity, 1);
    visit_mark_.resize(capacity, 0);
    move_flags_.resize(capacity, 0);
    change_mark_.resize(capacity, 0);
  }
  Node& n = nodes_[slot];
  n = Node();
  n.id = id;
  n.prototype =
      Eigen::Map<const Eigen::VectorXf>(prototype, options_.dimension);
  n.position = position;
  n.last_update = timestamp;
  slot_of_.emplace(id, slot);
  slot_by_id_[id.value()] = slot;
  mean_dirty_[slot] = 1;
  if (mean_index_ready_) dirty_means_.push_back(slot);
  if (counter_index_ready_) by_counter_.insert({0.0, id.value()});
  grid_.Insert(slot, position);
  if (ann_.index) ann_.index->Insert(id, prototype);
  if (ann_.build_token != 0) ann_.touched.push_back(id.value());
  MarkChanged(slot);
  return slot;
}

void GrowingCellStructures::RemoveCell(int slot) {
  Node& n = nodes_[slot];
  for (NodeId nb : n.neighbours) {
    const int other = SlotOf(nb);
    EraseSorted(nodes_[other].neighbours, n.id);
    MarkMeanDirty(other);
    MarkChanged(other);  // its edge to n is gone
  }
  change_removed_.push_back(n.id);
  if (mean_index_ready_ && !mean_dirty_[slot]) {
    by_mean_.erase({mean_distance_[slot], n.id.value()});
  }
  mean_dirty_[slot] = 1;  // a freed slot is indexed by nothing
  if (counter_index_ready_) by_counter_.erase({n.signal_counter, n.id.value()});
  slot_of_.erase(n.id);
  slot_by_id_.erase(n.id.value());
  if (ann_.index) ann_.index->Remove(n.id);
  if (ann_.build_token != 0) ann_.touched.push_back(n.id.value());
  store_.Remove(slot);
  grid_.Remove(slot);
  n = Node();
  n.id = NodeId(-1);
}

void GrowingCellStructures::Connect(int a, int b) {
  InsertSorted(nodes_[a].neighbours, nodes_[b].id);
  InsertSorted(nodes_[b].neighbours, nodes_[a].id);
  MarkMeanDirty(a);
  MarkMeanDirty(b);
  MarkChanged(a);
  MarkChanged(b);
}

void GrowingCellStructures::Disconnect(int a, int b) {
  EraseSorted(nodes_[a].neighbours, nodes_[b].id);
  EraseSorted(nodes_[b].neighbours, nodes_[a].id);
  MarkMeanDirty(a);
  MarkMeanDirty(b);
  MarkChanged(a);
  MarkChanged(b);
}

void GrowingCellStructures::MarkDirty(int slot) {
  // A cell's mean distance depends on its own and its neighbours' weights.
  MarkMeanDirty(slot);
  for (NodeId nb : nodes_[slot].neighbours) MarkMeanDirty(SlotOf(nb));
}

void GrowingCellStructures::MarkMeanDirty(int slot) {
  if (mean_dirty_[slot]) return;
  mean_dirty_[slot] = 1;
  if (mean_index_ready_) {
    by_mean_.erase({mean_distance_[slot], nodes_[slot].id.value()});
    dirty_means_.push_back(slot);
  }
}

void GrowingCellStructures::SetCounter(int slot, double raw) {
  Node& n = nodes_[slot];
  MarkChanged(slot);
  if (counter_index_ready_ && raw != n.signal_counter) {
    by_counter_.erase({n.signal_counter, n.id.value()});
    by_counter_.insert({raw, n.id.value()});
  }
  n.signal_counter = raw;
}

template <typename Fn>
void GrowingCellStructures::ForEachNeighbourDistance(int slot,
                                                     const float* from,
                                                     Fn&& fn) const {
  // In chunks, so that SquaredDistances can run several at once (hub cells
  // have over a hundred neighbours).
  constexpr int kChunk = 8;
  const std::vector<NodeId>& nbs = nodes_[slot].neighbours;
  int slots[kChunk];
  const float* rows[kChunk];
  float d2[kChunk];
  for (size_t k0 = 0; k0 < nbs.size(); k0 += kChunk) {
    const int n = static_cast<int>(std::min<size_t>(kChunk, nbs.size() - k0));
    for (int k = 0; k < n; ++k) {
      slots[k] = SlotOf(nbs[k0 + k]);
      rows[k] = store_.row(slots[k]);
    }
    SquaredDistances(from, rows, n, options_.dimension, d2);
    for (int k = 0; k < n; ++k) fn(slots[k], d2[k]);
  }
}

double GrowingCellStructures::MeanNeighbourDistance(int slot) const {
  const auto& nbs = nodes_[slot].neighbours;
  if (nbs.empty()) return -std::numeric_limits<double>::infinity();
  double sum = 0.0;
  ForEachNeighbourDistance(slot, store_.row(slot), [&](int, float d2) {
    sum += std::sqrt(static_cast<double>(d2));
  });
  return sum / static_cast<double>(nbs.size());
}

double GrowingCellStructures::SignalCounter(NodeId id) const {
  const int slot = SlotOf(id);
  return slot < 0 ? 0.0 : nodes_[slot].signal_counter * counter_scale_;
}

void GrowingCellStructures::FoldCounterScale() {
  if (counter_scale_ == 1.0) return;
  // O(cells), but only once the scale underflows its bound: with
  // beta = 0.0005 every ~460k signals (a camera frame has a few hundred).
  // Slot order: each counter is scaled on its own, the order cannot matter.
  for (Node& n : nodes_) {
    if (n.id.value() >= 0) n.signal_counter *= counter_scale_;
  }
  // Every cell changed: recorded as the factor, not as every cell, so that
  // a checkpoint stays proportional to the cells trained since.
  change_folds_.push_back(counter_scale_);
  counter_scale_ = 1.0;
  // Rounding may tie counters that differed: rebuilt when next needed.
  counter_index_ready_ = false;
  by_counter_.clear();
}

// ------------------------------------------------------------- adaptation

void GrowingCellStructures::MoveToward(int slot, const float* x, double rate,
                                       int64_t timestamp) {
  // Element-wise float arithmetic only (Eigen vectorises it; GCC at -O2
  // did not vectorise the plain loop), so every element gets the same bits
  // either way.
  const float r = static_cast<float>(rate);
  Eigen::Map<Eigen::VectorXf> w(store_.mutable_row(slot), options_.dimension);
  w += r * (Eigen::Map<const Eigen::VectorXf>(x, options_.dimension) - w);
  // The step is taken in float32, then the prototype goes back onto its
  // grid (GcsOptions::precision); no unrounded copy is kept.
  // The dither's key changes with the frame's timestamp, so that a cell
  // moved by the same step from the same value in frame after frame does
  // not round the same way every time.
  RoundPrototype(options_.precision, options_.rounding,
                 DitherKey(nodes_[slot].id, timestamp), w.data(),
                 options_.dimension);
  nodes_[slot].last_update = timestamp;
  MarkChanged(slot);
  uint8_t& flags = move_flags_[slot];
  if (!(flags & kUnsynced)) unsynced_slots_.push_back(slot);
  if (!(flags & kMeanStale)) moved_slots_.push_back(slot);
  flags |= kUnsynced | kMeanStale;
}

void GrowingCellStructures::SyncMovedPrototypes() {
  for (int slot : unsynced_slots_) {
    move_flags_[slot] &= ~kUnsynced;
    // A slot freed since it moved holds nothing; one reused since holds a
    // new cell whose state CreateCell set, and refreshing it is harmless.
    if (!store_.live(slot)) continue;
    store_.RefreshNorm(slot);
    nodes_[slot].prototype =
        Eigen::Map<const Eigen::VectorXf>(store_.row(slot), options_.dimension);
    // Eq. 4 moved it: the global index follows once it drifted past the
    // threshold (AnnIndex::Refresh), which only the indexed search reads.
    if (ann_.index) ann_.index->Refresh(nodes_[slot].id, store_.row(slot));
    if (ann_.build_token != 0) ann_.touched.push_back(nodes_[slot].id.value());
  }
  unsynced_slots_.clear();
}

void GrowingCellStructures::MarkMovedDirty() {
  // With today's edges: a mean distance depends on the cell's prototype and
  // its current neighbours'; edges changed since the move marked both ends
  // (Connect, Disconnect, RemoveCell).
  for (int slot : moved_slots_) {
    move_flags_[slot] &= ~kMeanStale;
    if (store_.live(slot)) MarkDirty(slot);
  }
  moved_slots_.clear();
}

void GrowingCellStructures::Adapt(int winner, const float* x,
                                  int64_t timestamp) {
  if (options_.neighbourhood == Neighbourhood::kDirect) {
    MoveToward(winner, x, options_.eps_b, timestamp);
    if (options_.eps_n > 0.0) {
      for (NodeId nb : nodes_[winner].neighbours) {
        MoveToward(SlotOf(nb), x, options_.eps_n, timestamp);
      }
    }
    return;
  }
  // Eq. 4 with a Gaussian of the hop distance: breadth-first in ascending
  // id order, so the visiting order (and thus the result) is deterministic.
  if (++visit_epoch_ == 0) {
    std::fill(visit_mark_.begin(), visit_mark_.end(), 0);
    visit_epoch_ = 1;
  }
  const double two_sigma2 =
      2.0 * options_.gaussian_sigma_hops * options_.gaussian_sigma_hops;
  std::vector<int> frontier{winner};
  visit_mark_[winner] = visit_epoch_;
  for (int hops = 0; hops <= options_.gaussian_radius_hops; ++hops) {
    const double rate =
        options_.eps_b *
        std::exp(-static_cast<double>(hops * hops) / two_sigma2);
    std::vector<int> next;
    for (int slot : frontier) {
      MoveToward(slot, x, rate, timestamp);
      if (hops == options_.gaussian_radius_hops) continue;
      for (NodeId nb : nodes_[slot].neighbours) {
        const int s = SlotOf(nb);
        if (visit_mark_[s] == visit_epoch_) continue;
        visit_mark_[s] = visit_epoch_;
        next.push_back(s);
      }
    }
    frontier = std::move(next);
  }
}

void GrowingCellStructures::RecordWin(int slot, float distance2,
                                      const Eigen::Vector2d& position,
                                      int64_t timestamp) {
  Node& n = nodes_[slot];
  // Saturating too: a count loaded from a damaged checkpoint may already be
  // the largest int64 (found by fuzz/stored_map_fuzzer).
  if (n.win_count < std::numeric_limits<int64_t>::max()) ++n.win_count;
  // Saturating: one input far from everything (a value of 1e20 squares to
  // inf in float) must not make the cell's error inf, which no checkpoint
  // could store and load again. `!(d < cap)` also catches NaN.
  const double d = distance2;
  n.error = !(d < kMaxCellError) ? kMaxCellError
                                 : std::min(n.error + d, kMaxCellError);
  SetCounter(slot, n.signal_counter + 1.0 / counter_scale_);
  const double weight =
      n.id.value() < weigh_before_.value() ? position_weight_ : 1.0;
  if (options_.position_update == PositionUpdate::kRunningMean) {
    n.position +=
        weight * (position - n.position) / static_cast<double>(n.win_count);
  } else {
    n.position += weight * options_.position_rate * (position - n.position);
  }
  grid_.Move(slot, n.position);
  n.last_update = timestamp;
  MarkChanged(slot);
}

void GrowingCellStructures::BuildFrameGram(
    const DescriptorMatrix& inputs, int first,
    const std::vector<BmuMatch>& matches) {
  FrameGram& gram = frame_gram_;
  // A row can only become a cell if it is far from its winner, and its
  // winner is at least as near as its frame-start best; the margin keeps
  // float rounding from dropping a creator.
  const double limit = 0.99 * options_.insertion_distance;
  gram.column_of_row.assign(inputs.rows(), -1);
  gram.far_rows.clear();
  for (int row = first; row < inputs.rows(); ++row) {
    if (limit > 0.0 && matches[row - first].best_distance2 > limit * limit) {
      gram.column_of_row[row] = static_cast<int>(gram.far_rows.size());
      gram.far_rows.push_back(row);
    }
  }
  gram.far_inputs.resize(gram.far_rows.size(), inputs.cols());
  for (size_t k = 0; k < gram.far_rows.size(); ++k) {
    gram.far_inputs.row(k) = inputs.row(gram.far_rows[k]);
  }
  gram.norms = inputs.rowwise().squaredNorm();
  gram.block_begin = gram.block_end = 0;
  gram.ready = true;
}

void GrowingCellStructures::ComputeGramBlock(const DescriptorMatrix& inputs,
                                             int row) {
  // 64 rows: a GEMM still large enough to run at full speed, and the
  // skipped upper triangle is most of the saving already.
  constexpr int kBlockRows = 64;
  FrameGram& gram = frame_gram_;
  const int end = std::min<int>(inputs.rows(), row + kBlockRows);
  // Creators of cells screened in this block are rows below `end`.
  const int columns = static_cast<int>(
      std::lower_bound(gram.far_rows.begin(), gram.far_rows.end(), end) -
      gram.far_rows.begin());
  gram.block.resize(end - row, columns);
  gram.block.noalias() = inputs.middleRows(row, end - row) *
                         gram.far_inputs.topRows(columns).transpose();
  gram.block_begin = row;
  gram.block_end = end;
}

int GrowingCellStructures::ChooseWinner(const DescriptorMatrix& inputs, int row,
                                        const BmuMatch& frame_start,
                                        const std::vector<Created>& created,
                                        float& distance2) const {
  const FrameGram& gram = frame_gram_;
  const float* x = inputs.row(row).data();
  int slot = SlotOf(frame_start.best);
  if (slot < 0) slot = SlotOf(frame_start.second);
  if (slot < 0) slot = ExactWinnerSlot(x);
  float best = SquaredDistance(x, store_.row(slot), options_.dimension);
  // Cells made from an input of this frame are screened by their distance
  // to that input (the cell as created: the same frame-start view as the
  // batched search); only one that screens near or below the current best
  // is scored exactly. Cells made otherwise are scored exactly (few).
  // The screen comes first: it is the cheap test that rejects almost every
  // cell, and skipping a cell has no side effect, so the order of the tests
  // cannot change the winner.
  const float norm = gram.ready ? gram.norms[row] : 0.0f;
  // Float rounding of the screen is far below this margin.
  float screen_limit = best * 1.05f + 1.0f;
  for (const Created& c : created) {
    if (c.column >= 0) {
      const float screened = norm + c.norm - 2.0f * gram.product(row, c.column);
      if (screened > screen_limit) continue;
    }
    if (c.slot == slot || !store_.live(c.slot) || store_.id(c.slot) != c.id) {
      continue;
    }
    const float d = SquaredDistance(x, store_.row(c.slot), options_.dimension);
    if (d < best || (d == best && c.id < store_.id(slot))) {
      best = d;
      slot = c.slot;
      screen_limit = best * 1.05f + 1.0f;
    }
  }
  distance2 = best;
  return slot;
}

int GrowingCellStructures::ExactWinnerSlot(const float* x) const {
  if (frame_local_) {
    // Frame-start cells only: a candidate's slot may have been freed and
    // given to a cell of this frame, which ChooseWinner checks anyway;
    // skipping it keeps the answer independent of the slot layout.
    BmuMatch m;
    for (int slot : frame_slots_) {
      if (!store_.live(slot) || !(store_.id(slot) < frame_first_new_)) {
        continue;
      }
      const float d = SquaredDistance(x, store_.row(slot), options_.dimension);
      if (m.best.value() < 0 || d < m.best_distance2 ||
          (d == m.best_distance2 && store_.id(slot) < m.best)) {
        m.best = store_.id(slot);
        m.best_distance2 = d;
      }
    }
    if (m.best.value() >= 0) return SlotOf(m.best);
  }
  return SlotOf(FindBestMatchExact(x, store_).best);
}

// --------------------------------------------------------------- training

absl::StatusOr<TrainSummary> GrowingCellStructures::Train(
    const DescriptorMatrix& inputs,
    const std::vector<Eigen::Vector2d>& positions, int64_t timestamp,
    TrainMode mode, double position_weight, NodeId weigh_before,
    const std::optional<WorldBox>& region) {
  const int rows = static_cast<int>(inputs.rows());
  if (!(position_weight >= 0.0 && position_weight <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "Train: position_weight ", position_weight, " is outside [0, 1]"));
  }
  position_weight_ = position_weight;
  weigh_before_ = weigh_before;
  const int dim = options_.dimension;
  if (inputs.cols() != dim) {
    return absl::InvalidArgumentError(absl::StrCat(
        "Train: inputs have ", inputs.cols(), " columns, dimension is ", dim));
  }
  if (positions.size() != static_cast<size_t>(rows)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "Train: ", rows, " inputs but ", positions.size(), " positions"));
  }
  // One vectorised pass: x * 0 is 0 for every finite x and NaN otherwise
  // (Eigen's allFinite() was 6% of a frame's training).
  const bool inputs_finite = !std::isnan((inputs.array() * 0.0f).sum());
  for (int i = 0; i < rows; ++i) {
    if ((!inputs_finite && !AllFinite(inputs.row(i).transpose())) ||
        !positions[i].allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat("Train: row ", i, " has a non-finite value"));
    }
  }
  if (mode == TrainMode::kAdaptOnly && size() < 3) {
    return absl::FailedPreconditionError(
        "Train: kAdaptOnly needs a network of at least three cells");
  }

  TrainSummary summary;
  summary.signals = rows;
  summary.winners.assign(rows, NodeId(-1));
  int row = 0;
  // The first three inputs ever presented are the initial 2-simplex.
  for (; row < rows && size() < 3; ++row) {
    const int slot =
        CreateCell(inputs.row(row).data(), positions[row], timestamp);
    Node& n = nodes_[slot];
    n.win_count = 1;
    SetCounter(slot, 1.0 / counter_scale_);
    for (const auto& [id, other] : slot_of_) {
      if (other != slot) Connect(slot, other);
    }
    summary.winners[row] = n.id;
    summary.inserted.push_back(n.id);
  }
  if (row == rows) return summary;

  // One batched search against the network as it is now: over the cells
  // in `region`, or all of them.
  std::optional<std::vector<int>> local = LocalSlots(region);
  frame_local_ = local.has_value();
  frame_slots_ = local ? *std::move(local) : std::vector<int>();
  frame_first_new_ = NodeId(next_id_);
  const auto search = [&](const DescriptorMatrix& q) {
    return frame_local_ ? FindBestMatchesAmong(q, store_, frame_slots_)
                        : FindBestMatchesBatched(q, store_);
  };
  const std::vector<BmuMatch> matches =
      row == 0 ? search(inputs)
               : search(DescriptorMatrix(inputs.bottomRows(rows - row)));
  std::vector<Created> created;  // cells made during this frame
  frame_gram_.ready = false;
  double error_sum = 0.0;
  const int first = row;
  for (; row < rows; ++row) {
    const float* x = inputs.row(row).data();
    if (frame_gram_.ready && row >= frame_gram_.block_end) {
      ComputeGramBlock(inputs, row);
    }
    float d2;
    int winner = ChooseWinner(inputs, row, matches[row - first], created, d2);
    error_sum += d2;
    if (mode == TrainMode::kAdaptOnly) {
      Adapt(winner, x, timestamp);
      summary.winners[row] = store_.id(winner);
      continue;
    }
    const double limit = options_.insertion_distance;
    bool far = limit > 0.0 && std::sqrt(static_cast<double>(d2)) > limit;
    if (far && !MakeRoom(summary)) far = false;
    if (far && !store_.live(winner)) {
      // Making room deleted the winner: the exact winner of what is left.
      winner = ExactWinnerSlot(x);
      d2 = SquaredDistance(x, store_.row(winner), dim);
      far = std::sqrt(static_cast<double>(d2)) > limit;
    }
    Adapt(winner, x, timestamp);
    int owner = winner;
    if (far) {
      if (!frame_gram_.ready) BuildFrameGram(inputs, first, matches);
      owner = InsertFromInput(winner, x, positions[row], timestamp);
      const int column = frame_gram_.column_of_row[row];
      created.push_back({store_.id(owner), owner, column,
                         column >= 0 ? frame_gram_.norms[row] : 0.0f});
      summary.inserted.push_back(store_.id(owner));
    } else {
      RecordWin(winner, d2, positions[row], timestamp);
    }
    summary.winners[row] = store_.id(owner);

    counter_scale_ *= 1.0 - options_.beta;
    if (counter_scale_ < kMinCounterScale) FoldCounterScale();
    if (signals_ < std::numeric_limits<int64_t>::max()) ++signals_;
    if (options_.lambda > 0 && signals_ % options_.lambda == 0) {
      const int slot = InsertBetween(timestamp, summary);
      if (slot >= 0) created.push_back({store_.id(slot), slot, -1, 0.0f});
    }
    if (options_.deletion_interval > 0 &&
        signals_ % options_.deletion_interval == 0) {
      DeleteWorst(summary.removed);
    }
  }
  summary.quantization_error = error_sum / static_cast<double>(rows - first);
  // The scale is not folded here: that would cost O(cells) per frame (92%
  // of a frame's training at 1M cells). It stays part of the state
  // (ExportState, FromState), so a restored network goes on bit for bit.
  SyncMovedPrototypes();
  return summary;
}

// -------------------------------------------------------------- insertion

bool GrowingCellStructures::MakeRoom(TrainSummary& summary) {
  if (options_.max_nodes == 0 || size() < options_.max_nodes) return true;
  DeleteWorst(summary.removed);
  return size() < options_.max_nodes;
}

int GrowingCellStructures::InsertBetween(int64_t timestamp,
                                         TrainSummary& summary) {
  if (!MakeRoom(summary)) return -1;
  // Eq. 5's q: highest signal counter (raw counters share one scale, so
  // comparing them compares the true counters); ties to the lower id. The
  // first term of by_counter_, which orders the cells so, in O(log cells)
  // instead of a scan of every cell each lambda signals.
  if (!counter_index_ready_) BuildCounterIndex();
  const int q = SlotOf(NodeId(by_counter_.begin()->second));
  const bool nearest = options_.partner == InsertionPartner::kNearest;
  int f = -1;
  float f_d2 = 0.0f;
  ForEachNeighbourDistance(q, store_.row(q), [&](int s, float d) {
    if (f < 0 || (nearest ? d < f_d2 : d > f_d2)) {
      f = s;
      f_d2 = d;
    }
  });
  if (f < 0) return -1;  // unreachable in a valid graph of >= 3 cells
  std::vector<NodeId> common;
  std::set_intersection(nodes_[q].neighbours.begin(),
                        nodes_[q].neighbours.end(),
                        nodes_[f].neighbours.begin(),
                        nodes_[f].neighbours.end(), std::back_inserter(common));
  // Eq. 5.
  Eigen::VectorXf w(options_.dimension);
  for (int j = 0; j < options_.dimension; ++j) {
    w[j] = 0.5f * (store_.row(q)[j] + store_.row(f)[j]);
  }
  const Eigen::Vector2d position =
      0.5 * (nodes_[q].position + nodes_[f].position);
  const int r = CreateCell(w.data(), position, timestamp);
  const double from_q = options_.alpha * nodes_[q].signal_counter;
  const double from_f = options_.alpha * nodes_[f].signal_counter;
  SetCounter(q, nodes_[q].signal_counter - from_q);
  SetCounter(f, nodes_[f].signal_counter - from_f);
  SetCounter(r, from_q + from_f);
  nodes_[q].last_update = nodes_[f].last_update = timestamp;
  if (!common.empty()) Disconnect(q, f);
  Connect(r, q);
  Connect(r, f);
  for (NodeId c : common) Connect(r, SlotOf(c));
  summary.inserted.push_back(nodes_[r].id);
  return r;
}

int GrowingCellStructures::InsertFromInput(int winner, const float* x,
                                           const Eigen::Vector2d& position,
                                           int64_t timestamp) {
  // The neighbour of the winner closest to the winner (second paper: "the
  // BMU and his closest neighbour"); being adjacent to the winner, it
  // closes a triangle with the new cell.
  int closest = -1;
  float closest_d2 = 0.0f;
  ForEachNeighbourDistance(winner, store_.row(winner), [&](int s, float d) {
    if (closest < 0 || d < closest_d2) {
      closest = s;
      closest_d2 = d;
    }
  });
  const int n = CreateCell(x, position, timestamp);
  nodes_[n].win_count = 1;
  SetCounter(n, 1.0 / counter_scale_);
  Connect(n, winner);
  Connect(n, closest);
  return n;
}

// --------------------------------------------------------------- deletion

std::vector<NodeId> GrowingCellStructures::DeleteWorstCell() {
  std::vector<NodeId> removed;
  DeleteWorst(removed);
  return removed;
}

void GrowingCellStructures::DeleteWorst(std::vector<NodeId>& removed) {
  if (size() <= 3) return;
  MarkMovedDirty();
  // The cell with the highest mean distance, ties to the lower id: the
  // first term of by_mean_ once the cells changed since the last deletion
  // are re-scored, O(changes * log cells) instead of a scan of every cell.
  if (!mean_index_ready_) {
    for (const auto& [id, slot] : slot_of_) {
      if (mean_dirty_[slot]) {
        mean_distance_[slot] = MeanNeighbourDistance(slot);
        mean_dirty_[slot] = 0;
      }
      by_mean_.insert({mean_distance_[slot], id.value()});
    }
    dirty_means_.clear();
    mean_index_ready_ = true;
  }
  for (int slot : dirty_means_) {
    if (!store_.live(slot) || !mean_dirty_[slot]) continue;
    mean_distance_[slot] = MeanNeighbourDistance(slot);
    mean_dirty_[slot] = 0;
    by_mean_.insert({mean_distance_[slot], nodes_[slot].id.value()});
  }
  dirty_means_.clear();
  const int victim = SlotOf(NodeId(by_mean_.begin()->second));
  const std::vector<int> cascade = DeletionCascade(victim);
  if (size() - static_cast<int>(cascade.size()) < 3) return;
  for (int slot : cascade) {
    removed.push_back(nodes_[slot].id);
    RemoveCell(slot);
  }
}

void GrowingCellStructures::BuildCounterIndex() {
  by_counter_.clear();
  for (const auto& [id, slot] : slot_of_) {
    by_counter_.insert({nodes_[slot].signal_counter, id.value()});
  }
  counter_index_ready_ = true;
}

std::vector<int> GrowingCellStructures::DeletionCascade(int victim) const {
  std::vector<int> order{victim};
  absl::btree_map<NodeId, int> pending;  // ordered worklist: deterministic
  absl::btree_map<NodeId, int> gone{{nodes_[victim].id, victim}};
  for (NodeId nb : nodes_[victim].neighbours) pending.emplace(nb, SlotOf(nb));
  const auto alive = [&](NodeId id) { return !gone.contains(id); };
  while (!pending.empty()) {
    const auto [id, slot] = *pending.begin();
    pending.erase(pending.begin());
    if (!alive(id)) continue;
    // Is `id` still in a triangle of surviving cells?
    const auto& nbs = nodes_[slot].neighbours;
    bool in_triangle = false;
    for (size_t i = 0; i < nbs.size() && !in_triangle; ++i) {
      if (!alive(nbs[i])) continue;
      const auto& other = nodes_[SlotOf(nbs[i])].neighbours;
      for (size_t j = i + 1; j < nbs.size(); ++j) {
        if (alive(nbs[j]) &&
            std::binary_search(other.begin(), other.end(), nbs[j])) {
          in_triangle = true;
          break;
        }
      }
    }
    if (in_triangle) continue;
    gone.emplace(id, slot);
    order.push_back(slot);
    for (NodeId nb : nbs) {
      if (alive(nb)) pending.emplace(nb, SlotOf(nb));
    }
  }
  return order;
}

// ------------------------------------------------------------ persistence

GcsState GrowingCellStructures::ExportState() const {
  GcsState state;
  state.dimension = options_.dimension;
  state.next_id = next_id_;
  state.signals = signals_;
  state.counter_scale = counter_scale_;
  state.nodes.reserve(slot_of_.size());
  for (const auto& [id, slot] : slot_of_) state.nodes.push_back(nodes_[slot]);
  return state;
}

absl::StatusOr<GrowingCellStructures> GrowingCellStructures::FromState(
    const GcsOptions& options, GcsState state) {
  TOPOMAP_RETURN_IF_ERROR(options.Validate());
  if (state.dimension != options.dimension) {
    return absl::InvalidArgumentError(
        absl::StrCat("FromState: state dimension ", state.dimension,
                     " != options dimension ", options.dimension));
  }
  // kMaxNextCellId (2^62) is far more cells than any network makes (one
  // per signal at most) and far below where next_id_++ overflows: a larger
  // next_id is a damaged checkpoint (stored_map_fuzzer wrote INT64_MAX into
  // gcs_state.next_id). A negative cell id likewise (-1 marks a free slot).
  if (state.next_id < 0 || state.next_id > kMaxNextCellId) {
    return absl::InvalidArgumentError(
        absl::StrCat("FromState: next_id ", state.next_id, " outside [0, ",
                     kMaxNextCellId, "]"));
  }
  if (state.signals < 0 || !(state.counter_scale > 0.0) ||
      !std::isfinite(state.counter_scale)) {
    return absl::InvalidArgumentError(
        "FromState: negative signals or bad counter_scale");
  }
  for (size_t i = 0; i < state.nodes.size(); ++i) {
    const Node& n = state.nodes[i];
    if (i > 0 && !(state.nodes[i - 1].id < n.id)) {
      return absl::InvalidArgumentError(
          "FromState: nodes are not in strictly ascending id order");
    }
    if (n.id.value() < 0) {  // -1 marks a free slot
      return absl::InvalidArgumentError(
          absl::StrCat("FromState: cell id ", n.id.value(), " is negative"));
    }
    if (n.id.value() >= state.next_id) {
      return absl::InvalidArgumentError(absl::StrCat(
          "FromState: cell ", n.id.value(), " >= next_id ", state.next_id));
    }
    // An error of +inf is what a binary without the saturation wrote; read
    // it as the cap (FromState's loop below saturates it).
    if ((n.prototype.size() == options.dimension && !n.prototype.allFinite()) ||
        !n.position.allFinite() || !std::isfinite(n.signal_counter) ||
        std::isnan(n.error) || n.signal_counter < 0 || n.error < 0 ||
        n.win_count < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("FromState: cell ", n.id.value(), " has a bad value"));
    }
  }
  TOPOMAP_RETURN_IF_ERROR(ValidateCellGraph(options.dimension, state.nodes));

  GrowingCellStructures gcs(options);
  for (Node& n : state.nodes) {
    // CreateCell hands out ids from next_id_; set it so the cell keeps its
    // own.
    gcs.next_id_ = n.id.value();
    const int slot = gcs.CreateCell(n.prototype.data(), n.position, 0);
    n.error = std::min(n.error, kMaxCellError);
    gcs.nodes_[slot] = std::move(n);
  }
  gcs.next_id_ = state.next_id;
  gcs.signals_ = state.signals;
  gcs.counter_scale_ = state.counter_scale;
  gcs.ClearChanges();  // the restored state is the baseline
  return gcs;
}

}  // namespace topomap::gcs

namespace topomap::gcs {

// ------------------------------------------------------- change tracking

void GrowingCellStructures::ClearChanges() {
  for (int slot : change_slots_) change_mark_[slot] = 0;
  change_slots_.clear();
  change_full_ = 0;
  change_removed_.clear();
  change_folds_.clear();
}

GcsChanges GrowingCellStructures::TakeChanges() {
  GcsChanges changes;
  changes.dimension = options_.dimension;
  changes.next_id = next_id_;
  changes.signals = signals_;
  changes.counter_scale = counter_scale_;
  changes.counter_folds = std::move(change_folds_);
  changes.changed.reserve(change_slots_.size());
  for (int slot : change_slots_) {
    // A slot freed since holds nothing (its cell is in change_removed_);
    // one reused since holds a new cell, marked when it was created.
    if (!store_.live(slot)) continue;
    const Node& n = nodes_[slot];
    if (change_mark_[slot] == kMarkMoved) {
      changes.moved.emplace_back(n.id, n.position);
      continue;
    }
    Node& out = changes.changed.emplace_back();
    out.id = n.id;
    // From the store: Node::prototype follows it only after a Train.
    out.prototype =
        Eigen::Map<const Eigen::VectorXf>(store_.row(slot), options_.dimension);
    out.position = n.position;
    out.win_count = n.win_count;
    out.signal_counter = n.signal_counter;
    out.error = n.error;
    out.last_update = n.last_update;
    out.neighbours = n.neighbours;
  }
  std::sort(changes.changed.begin(), changes.changed.end(),
            [](const Node& a, const Node& b) { return a.id < b.id; });
  std::sort(changes.moved.begin(), changes.moved.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  changes.removed = std::move(change_removed_);
  std::sort(changes.removed.begin(), changes.removed.end());
  ClearChanges();
  return changes;
}

}  // namespace topomap::gcs
