#include "core/gcs/ann_index.h"

#include <hnswlib/hnswlib.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>
#include <utility>

#include "absl/container/flat_hash_map.h"
#include "core/gcs/bmu_search.h"
#include "core/gcs/prototype_store.h"

namespace topomap::gcs {
namespace {

// Cells sampled to measure the typical nearest-neighbour distance.
constexpr int kDistanceSamples = 256;
// Graph nodes of removed cells are dropped (the index rebuilt from its own
// copies) once they outnumber the live cells and this many.
constexpr int kMinCompaction = 4096;

}  // namespace

// Each indexed copy of a cell is an HNSW element with a label of its own
// (labels count up, never reused), so a re-indexed cell is a removed
// element and a new one: hnswlib's in-place update (updatePoint) re-links
// the neighbours of the moved element and can leave elements with no link
// into them; in AnnIndexTest.FollowsInsertionsDeletionsAndAdaptation 11%
// of the cells were then not found by their own prototype, and none are
// with a removal and an insertion.
struct AnnIndex::Impl {
  explicit Impl(int dimension) : space(dimension) {}
  hnswlib::L2Space space;
  std::unique_ptr<hnswlib::HierarchicalNSW<float>> hnsw;
  std::vector<int64_t> cell_of_label;  // NodeId value, -1 removed
  absl::flat_hash_map<int64_t, size_t> label_of_cell;  // live cells only
  int live = 0;

  const float* Copy(size_t label) const {
    return reinterpret_cast<const float*>(
        hnsw->getDataByInternalId(hnsw->label_lookup_.at(label)));
  }
};

AnnIndex::AnnIndex(int dimension, const AnnOptions& options)
    : dimension_(dimension),
      options_(options),
      impl_(std::make_unique<Impl>(dimension)) {}

AnnIndex::~AnnIndex() = default;

void AnnIndex::Reserve(size_t elements) {
  if (!impl_->hnsw) {
    impl_->hnsw = std::make_unique<hnswlib::HierarchicalNSW<float>>(
        &impl_->space, std::max<size_t>(elements, 1024), options_.m,
        options_.ef_construction, options_.seed);
    impl_->hnsw->setEf(std::max(options_.ef_search, options_.candidates));
    return;
  }
  if (elements > impl_->hnsw->max_elements_) {
    impl_->hnsw->resizeIndex(
        std::max(elements, 2 * impl_->hnsw->max_elements_));
  }
}

void AnnIndex::Add(int64_t cell, const float* prototype) {
  const size_t label = impl_->cell_of_label.size();
  Reserve(label + 1);
  impl_->hnsw->addPoint(prototype, label);
  impl_->cell_of_label.push_back(cell);
  impl_->label_of_cell[cell] = label;
  ++impl_->live;
}

bool AnnIndex::Rebuild(std::vector<std::pair<int64_t, const float*>> cells,
                       const std::atomic<bool>* cancel) {
  std::sort(cells.begin(), cells.end());  // label i is the i-th lowest id
  impl_->hnsw.reset();                    // `cells` never point into it
  impl_->cell_of_label.clear();
  impl_->label_of_cell.clear();
  Reserve(cells.size());
  const size_t n = cells.size();
  impl_->cell_of_label.resize(n);
  impl_->label_of_cell.reserve(n);
  for (size_t i = 0; i < n; ++i) {
    impl_->cell_of_label[i] = cells[i].first;
    impl_->label_of_cell[cells[i].first] = i;
  }
  impl_->live = static_cast<int>(n);
  // hnswlib's insertions may run concurrently (per-element locks), and a
  // build is minutes of one core at 1M cells. The graph then depends on
  // the threads' interleaving, which only matters where the index's answer
  // is allowed to depend on its history anyway (class comment).
  auto& hnsw = *impl_->hnsw;
  const int threads = static_cast<int>(std::clamp<size_t>(
      n / 8192, 1, std::max(1u, std::thread::hardware_concurrency())));
  std::atomic<size_t> next{0};
  std::atomic<bool> stopped{false};
  auto work = [&] {
    for (size_t i; (i = next.fetch_add(1)) < n;) {
      // One relaxed load per insertion (tens of microseconds each).
      if (cancel != nullptr && cancel->load(std::memory_order_relaxed)) {
        stopped = true;
        return;
      }
      hnsw.addPoint(cells[i].second, i);
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
  return !stopped;
}

void AnnIndex::Build(const PrototypeStore& store) {
  std::vector<std::pair<int64_t, const float*>> cells;
  cells.reserve(store.size());
  for (int slot = 0; slot < store.slot_limit(); ++slot) {
    if (store.live(slot))
      cells.emplace_back(store.id(slot).value(), store.row(slot));
  }
  Rebuild(std::move(cells));
  MeasureReindexThreshold();
}

bool AnnIndex::Build(const AnnCells& copy, const std::atomic<bool>* cancel) {
  std::vector<std::pair<int64_t, const float*>> cells;
  cells.reserve(copy.ids.size());
  for (size_t i = 0; i < copy.ids.size(); ++i) {
    cells.emplace_back(copy.ids[i], copy.prototypes.data() + i * dimension_);
  }
  if (!Rebuild(std::move(cells), cancel)) return false;
  MeasureReindexThreshold();
  return true;
}

void AnnIndex::MeasureReindexThreshold() {
  // The typical distance between a cell and its nearest other cell.
  std::vector<float> nearest;
  const int n = impl_->live;
  const int step = std::max(1, n / kDistanceSamples);
  for (int i = 0; i < n; i += step) {
    auto top = impl_->hnsw->searchKnn(impl_->Copy(i), 2);
    // The farther of the two is the nearest other cell (the first is the
    // cell itself, at 0).
    if (top.size() == 2) nearest.push_back(top.top().first);
  }
  reindex_threshold2_ = 0.0;
  if (!nearest.empty()) {
    std::nth_element(nearest.begin(), nearest.begin() + nearest.size() / 2,
                     nearest.end());
    const double d = std::sqrt(nearest[nearest.size() / 2]);
    reindex_threshold2_ =
        (options_.reindex_fraction * d) * (options_.reindex_fraction * d);
  }
}

void AnnIndex::CatchUp(NodeId id, const float* prototype) {
  if (prototype == nullptr) {
    Remove(id);
  } else if (!impl_->label_of_cell.contains(id.value())) {
    Insert(id, prototype);
  } else {
    Refresh(id, prototype);
  }
}

void AnnIndex::Insert(NodeId id, const float* prototype) {
  Remove(id);
  Add(id.value(), prototype);
}

void AnnIndex::Remove(NodeId id) {
  const auto it = impl_->label_of_cell.find(id.value());
  if (it == impl_->label_of_cell.end()) return;
  impl_->hnsw->markDelete(it->second);
  impl_->cell_of_label[it->second] = -1;
  impl_->label_of_cell.erase(it);
  --impl_->live;
  // hnswlib 0.6 never reuses a removed element: rebuild from the live
  // copies once the removed ones outnumber them. Amortised over the
  // removals and re-indexings that made them, O(log cells) each.
  const int dead = deleted();
  if (dead > kMinCompaction && dead > impl_->live) {
    std::vector<std::pair<int64_t, const float*>> cells;
    cells.reserve(impl_->live);
    for (const auto& [cell, label] : impl_->label_of_cell) {
      cells.emplace_back(cell, impl_->Copy(label));
    }
    std::vector<std::vector<float>> copies;  // Rebuild drops the old graph
    copies.reserve(cells.size());
    for (auto& [cell, prototype] : cells) {
      copies.emplace_back(prototype, prototype + dimension_);
      prototype = copies.back().data();
    }
    Rebuild(std::move(cells));
    ++compactions_;
  }
}

bool AnnIndex::Refresh(NodeId id, const float* prototype) {
  const auto it = impl_->label_of_cell.find(id.value());
  if (it == impl_->label_of_cell.end()) return false;
  if (SquaredDistance(impl_->Copy(it->second), prototype, dimension_) <=
      reindex_threshold2_) {
    return false;
  }
  Insert(id, prototype);
  ++reindexed_;
  return true;
}

void AnnIndex::Search(const float* query, std::vector<int64_t>& out) const {
  out.clear();
  if (!impl_->hnsw || impl_->live == 0) return;
  auto top = impl_->hnsw->searchKnn(query, options_.candidates);
  out.resize(top.size());
  // The queue pops farthest first.
  for (size_t i = out.size(); i-- > 0;) {
    out[i] = impl_->cell_of_label[top.top().second];
    top.pop();
  }
}

double AnnIndex::IndexedDistance2(NodeId id, const float* prototype) const {
  const auto it = impl_->label_of_cell.find(id.value());
  if (it == impl_->label_of_cell.end()) return -1.0;
  return SquaredDistance(impl_->Copy(it->second), prototype, dimension_);
}

void AnnIndex::set_ef_search(int ef) {
  options_.ef_search = std::max(ef, options_.candidates);
  if (impl_->hnsw) impl_->hnsw->setEf(options_.ef_search);
}

int AnnIndex::size() const { return impl_->live; }

int AnnIndex::deleted() const {
  return impl_->hnsw ? static_cast<int>(impl_->hnsw->num_deleted_) : 0;
}

size_t AnnIndex::memory_bytes() const {
  if (!impl_->hnsw) return 0;
  const auto& h = *impl_->hnsw;
  size_t bytes = h.max_elements_ * (h.size_data_per_element_ + sizeof(void*) +
                                    sizeof(int) /* element_levels_ */ +
                                    sizeof(std::mutex) /* link locks */);
  for (size_t i = 0; i < h.cur_element_count; ++i) {
    bytes +=
        static_cast<size_t>(h.element_levels_[i]) * h.size_links_per_element_;
  }
  // hnswlib's label map (an unordered_map node and a bucket per element)
  // and ours.
  bytes += h.label_lookup_.size() * (sizeof(void*) * 2 + 16);
  bytes += impl_->cell_of_label.capacity() * sizeof(int64_t);
  bytes +=
      impl_->label_of_cell.capacity() * (sizeof(int64_t) + sizeof(size_t) + 1);
  return bytes;
}

void AnnBuild::Prefault() {
  const size_t ids = cells.ids.size();
  const size_t rows = cells.prototypes.size();
  cells.ids.resize(cells.ids.capacity());
  cells.prototypes.resize(cells.prototypes.capacity());
  cells.ids.resize(ids);
  cells.prototypes.resize(rows);
}

bool AnnBuild::Run(const std::atomic<bool>* cancel) {
  if (!copied) return false;  // a slice is missing: not an index of the map
  const bool built = index->Build(cells, cancel);
  cells = AnnCells();  // the index holds its own copies
  return built;
}

void AnnBuild::CatchUp(const AnnChanges& changes) {
  const size_t dimension =
      changes.live.ids.empty()
          ? 0
          : changes.live.prototypes.size() / changes.live.ids.size();
  for (size_t i = 0; i < changes.live.ids.size(); ++i) {
    index->CatchUp(NodeId(changes.live.ids[i]),
                   changes.live.prototypes.data() + i * dimension);
  }
  for (int64_t id : changes.removed) index->CatchUp(NodeId(id), nullptr);
}

}  // namespace topomap::gcs
