#include "core/map/place_graph.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <mutex>

#include "absl/strings/str_cat.h"

namespace topomap::map {
namespace {

// Cell coordinates are clamped so that far-away (or absurd) positions still
// hash; correctness of the ring search only needs cells to be monotonic in
// the coordinate, which clamping preserves.
constexpr double kMaxCell = 1 << 30;

int32_t CellCoord(double v, double cell_size) {
  const double c = std::floor(v / cell_size);
  if (!(c > -kMaxCell)) return static_cast<int32_t>(-kMaxCell);  // also NaN
  if (c > kMaxCell) return static_cast<int32_t>(kMaxCell);
  return static_cast<int32_t>(c);
}

int64_t PackCell(int32_t cx, int32_t cy) {
  return (static_cast<int64_t>(cx) << 32) |
         static_cast<int64_t>(static_cast<uint32_t>(cy));
}

int32_t CellX(int64_t key) { return static_cast<int32_t>(key >> 32); }
int32_t CellY(int64_t key) { return static_cast<int32_t>(key & 0xffffffff); }

bool IsFinite(const Eigen::Vector2d& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y());
}

}  // namespace

struct PlaceGraph::CsrCache {
  std::mutex mu;
  std::atomic<bool> valid{false};
  Csr csr;
};

absl::Status PlaceGraphOptions::Validate() const {
  if (!(grid_cell_size_m > 0.0) || !std::isfinite(grid_cell_size_m)) {
    return absl::InvalidArgumentError(
        absl::StrCat("grid_cell_size_m must be positive and finite, got ",
                     grid_cell_size_m));
  }
  return absl::OkStatus();
}

PlaceGraph::PlaceGraph(const PlaceGraphOptions& options)
    : options_(options), csr_cache_(std::make_unique<CsrCache>()) {}
PlaceGraph::PlaceGraph(PlaceGraph&&) noexcept = default;
PlaceGraph& PlaceGraph::operator=(PlaceGraph&&) noexcept = default;
PlaceGraph::~PlaceGraph() = default;

absl::StatusOr<PlaceGraph> PlaceGraph::Create(
    const PlaceGraphOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  return PlaceGraph(options);
}

int64_t PlaceGraph::CellKey(const Eigen::Vector2d& p) const {
  return PackCell(CellCoord(p.x(), options_.grid_cell_size_m),
                  CellCoord(p.y(), options_.grid_cell_size_m));
}

void PlaceGraph::GridInsert(int slot) {
  const int64_t key = CellKey(positions_[slot]);
  grid_[key].push_back(slot);
  const int32_t cx = CellX(key), cy = CellY(key);
  if (max_cx_ < min_cx_) {
    min_cx_ = max_cx_ = cx;
    min_cy_ = max_cy_ = cy;
  } else {
    min_cx_ = std::min(min_cx_, cx);
    max_cx_ = std::max(max_cx_, cx);
    min_cy_ = std::min(min_cy_, cy);
    max_cy_ = std::max(max_cy_, cy);
  }
}

void PlaceGraph::GridErase(int slot) {
  auto it = grid_.find(CellKey(positions_[slot]));
  std::vector<int32_t>& cell = it->second;
  cell.erase(std::find(cell.begin(), cell.end(), slot));
  if (cell.empty()) grid_.erase(it);
  if (grid_.empty()) max_cx_ = min_cx_ - 1;  // the box restarts empty
}

void PlaceGraph::GridRenumber(int from_slot, int to_slot) {
  std::vector<int32_t>& cell = grid_.find(CellKey(positions_[to_slot]))->second;
  *std::find(cell.begin(), cell.end(), from_slot) = to_slot;
}

void PlaceGraph::Invalidate() {
  csr_cache_->valid.store(false, std::memory_order_relaxed);
}

int PlaceGraph::InsertSlot(Place place) {
  const int slot = size();
  slot_of_.emplace(place.id.value(), slot);
  positions_.push_back(place.pose.translation());
  places_.push_back(std::move(place));
  adjacency_.emplace_back();
  GridInsert(slot);
  Invalidate();
  changed_.insert(places_[slot].id.value());
  relinked_.insert(places_[slot].id.value());
  return slot;
}

PlaceId PlaceGraph::AddPlace(const Pose2d& pose, const VehicleId& vehicle,
                             int64_t timestamp) {
  const PlaceId id(next_id_++);
  InsertSlot(Place{id, pose, vehicle, timestamp, {}});
  return id;
}

absl::Status PlaceGraph::RestorePlace(const Place& place) {
  if (place.id.value() <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("place id must be positive, got ", place.id.value()));
  }
  if (!IsFinite(place.pose.translation())) {
    return absl::InvalidArgumentError(
        absl::StrCat("place ", place.id.value(), " has a non-finite position"));
  }
  if (slot_of_.contains(place.id.value())) {
    return absl::AlreadyExistsError(
        absl::StrCat("place ", place.id.value(), " already exists"));
  }
  next_id_ = std::max(next_id_, place.id.value() + 1);
  InsertSlot(place);
  return absl::OkStatus();
}

int PlaceGraph::SlotOf(PlaceId id) const {
  auto it = slot_of_.find(id.value());
  return it == slot_of_.end() ? -1 : it->second;
}

const Place* PlaceGraph::place(PlaceId id) const {
  const int slot = SlotOf(id);
  return slot < 0 ? nullptr : &places_[slot];
}

absl::Status PlaceGraph::AddEdge(PlaceId a, PlaceId b, EdgeKind kind) {
  const int sa = SlotOf(a), sb = SlotOf(b);
  if (sa < 0) return absl::NotFoundError(absl::StrCat("no place ", a.value()));
  if (sb < 0) return absl::NotFoundError(absl::StrCat("no place ", b.value()));
  if (sa == sb) {
    return absl::InvalidArgumentError(
        absl::StrCat("self-loop on place ", a.value()));
  }
  for (const Arc& arc : adjacency_[sa]) {
    if (arc.target == sb) return absl::OkStatus();
  }
  // The same expression as the planners' heuristic, so that in floating
  // point the heuristic never exceeds an edge it summarises.
  const double w = (positions_[sa] - positions_[sb]).norm();
  adjacency_[sa].push_back({sb, kind, w});
  adjacency_[sb].push_back({sa, kind, w});
  ++edge_count_;
  changed_.insert(std::min(a, b).value());  // the edge's owner
  Invalidate();
  return absl::OkStatus();
}

absl::Status PlaceGraph::LinkNodes(PlaceId id, const SensorId& sensor,
                                   const std::vector<NodeId>& nodes) {
  const int slot = SlotOf(id);
  if (slot < 0) {
    return absl::NotFoundError(absl::StrCat("no place ", id.value()));
  }
  auto& links = places_[slot].observed_nodes;
  for (const NodeId& n : nodes) links.emplace_back(sensor, n);
  changed_.insert(id.value());
  relinked_.insert(id.value());
  return absl::OkStatus();
}

absl::Status PlaceGraph::SetPoses(absl::Span<const PlaceId> ids,
                                  absl::Span<const Pose2d> poses) {
  if (ids.size() != poses.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat(ids.size(), " place ids but ", poses.size(), " poses"));
  }
  std::vector<int> slots(ids.size());
  for (size_t i = 0; i < ids.size(); ++i) {
    slots[i] = SlotOf(ids[i]);
    if (slots[i] < 0) {
      return absl::NotFoundError(absl::StrCat("no place ", ids[i].value()));
    }
    if (!IsFinite(poses[i].translation()) || !std::isfinite(poses[i].heading)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "place ", ids[i].value(), " would get a non-finite pose"));
    }
  }
  for (size_t i = 0; i < ids.size(); ++i) {
    const int s = slots[i];
    // A loop closure moves every place, most of them within their grid
    // cell: those keep their entry (NearestSlot breaks ties by id, so the
    // order within a cell is immaterial).
    const Eigen::Vector2d to = poses[i].translation();
    const bool same_cell = CellKey(to) == CellKey(positions_[s]);
    if (!same_cell) GridErase(s);
    places_[s].pose = poses[i];
    positions_[s] = to;
    if (!same_cell) GridInsert(s);
  }
  // Weights as AddEdge computes them, on both arcs of every moved edge.
  for (const int s : slots) {
    changed_.insert(places_[s].id.value());
    for (Arc& arc : adjacency_[s]) {
      // The edge's owner (its lower id) rewrites it.
      changed_.insert(
          std::min(places_[s].id.value(), places_[arc.target].id.value()));
      arc.weight = (positions_[s] - positions_[arc.target]).norm();
      for (Arc& back : adjacency_[arc.target]) {
        if (back.target == s) back.weight = arc.weight;
      }
    }
  }
  Invalidate();
  return absl::OkStatus();
}

absl::Status PlaceGraph::RemovePlace(PlaceId id) {
  const int s = SlotOf(id);
  if (s < 0) return absl::NotFoundError(absl::StrCat("no place ", id.value()));
  for (const Arc& arc : adjacency_[s]) {
    auto& back = adjacency_[arc.target];
    back.erase(std::find_if(back.begin(), back.end(),
                            [s](const Arc& x) { return x.target == s; }));
  }
  edge_count_ -= static_cast<int>(adjacency_[s].size());
  for (const Arc& arc : adjacency_[s]) {
    // An owner of an edge to it rewrites its edges without that one.
    const int64_t other = places_[arc.target].id.value();
    if (other < id.value()) changed_.insert(other);
  }
  changed_.erase(id.value());
  relinked_.erase(id.value());
  removed_.insert(id.value());
  GridErase(s);
  slot_of_.erase(id.value());

  // Keep slots dense: the last place moves into the hole.
  const int last = size() - 1;
  if (s != last) {
    places_[s] = std::move(places_[last]);
    positions_[s] = positions_[last];
    adjacency_[s] = std::move(adjacency_[last]);
    for (const Arc& arc : adjacency_[s]) {
      for (Arc& x : adjacency_[arc.target]) {
        if (x.target == last) x.target = s;
      }
    }
    GridRenumber(last, s);
    slot_of_[places_[s].id.value()] = s;
  }
  places_.pop_back();
  positions_.pop_back();
  adjacency_.pop_back();
  Invalidate();
  return absl::OkStatus();
}

std::vector<PlaceEdge> PlaceGraph::edges() const {
  std::vector<PlaceEdge> out;
  out.reserve(edge_count_);
  for (int s = 0; s < size(); ++s) {
    const PlaceId a = places_[s].id;
    for (const Arc& arc : adjacency_[s]) {
      const PlaceId b = places_[arc.target].id;
      if (a < b) out.push_back({a, b, arc.weight, arc.kind});
    }
  }
  return out;
}

absl::StatusOr<std::vector<PlaceEdge>> PlaceGraph::Neighbours(
    PlaceId id) const {
  const int s = SlotOf(id);
  if (s < 0) return absl::NotFoundError(absl::StrCat("no place ", id.value()));
  std::vector<PlaceEdge> out;
  out.reserve(adjacency_[s].size());
  for (const Arc& arc : adjacency_[s]) {
    out.push_back({id, places_[arc.target].id, arc.weight, arc.kind});
  }
  return out;
}

const PlaceGraph::Csr& PlaceGraph::csr() const {
  CsrCache& c = *csr_cache_;
  if (c.valid.load(std::memory_order_acquire)) return c.csr;
  std::lock_guard<std::mutex> lock(c.mu);
  if (c.valid.load(std::memory_order_relaxed)) return c.csr;
  Csr& csr = c.csr;
  csr.offsets.assign(size() + 1, 0);
  csr.targets.resize(2 * static_cast<size_t>(edge_count_));
  csr.weights.resize(2 * static_cast<size_t>(edge_count_));
  int32_t k = 0;
  for (int s = 0; s < size(); ++s) {
    csr.offsets[s] = k;
    for (const Arc& arc : adjacency_[s]) {
      csr.targets[k] = arc.target;
      csr.weights[k] = arc.weight;
      ++k;
    }
  }
  csr.offsets[size()] = k;
  c.valid.store(true, std::memory_order_release);
  return csr;
}

int PlaceGraph::NearestSlot(const Eigen::Vector2d& p, double max_radius) const {
  if (grid_.empty()) return -1;
  const double cell = options_.grid_cell_size_m;
  int best = -1;
  double best_d2 = std::numeric_limits<double>::infinity();
  auto consider_cell = [&](int64_t key) {
    auto it = grid_.find(key);
    if (it == grid_.end()) return;
    for (int32_t slot : it->second) {
      const double d2 = (positions_[slot] - p).squaredNorm();
      if (best < 0 || d2 < best_d2 ||
          (d2 == best_d2 && places_[slot].id < places_[best].id)) {
        best_d2 = d2;
        best = slot;
      }
    }
  };
  const double r2 = max_radius * max_radius;
  auto finish = [&]() { return best_d2 <= r2 ? best : -1; };

  // Rings of cells around p's cell, nearest first. Every cell of ring k is at
  // least (k - 1) * cell from p, which bounds the search.
  const int64_t cx = CellCoord(p.x(), cell), cy = CellCoord(p.y(), cell);
  const int64_t budget = static_cast<int64_t>(grid_.size()) + 64;
  int64_t visited = 0;
  // Rings below k0 miss the occupied box entirely.
  const int64_t k0 = std::max<int64_t>(
      {0, min_cx_ - cx, cx - max_cx_, min_cy_ - cy, cy - max_cy_});
  for (int64_t k = k0;; ++k) {
    const double ring_bound = (k - 1) * cell;
    if (k > 0 && (ring_bound * ring_bound > best_d2 || ring_bound > max_radius))
      return finish();
    const int64_t x0 = std::max<int64_t>(cx - k, min_cx_);
    const int64_t x1 = std::min<int64_t>(cx + k, max_cx_);
    const int64_t y0 = std::max<int64_t>(cy - k, min_cy_);
    const int64_t y1 = std::min<int64_t>(cy + k, max_cy_);
    if (k == 0) {
      consider_cell(PackCell(cx, cy));
      ++visited;
    } else if (x0 <= x1 && y0 <= y1) {
      for (int64_t y : {cy - k, cy + k}) {
        if (y < y0 || y > y1) continue;
        for (int64_t x = x0; x <= x1; ++x) consider_cell(PackCell(x, y));
        visited += x1 - x0 + 1;
      }
      const int64_t yi0 = std::max(y0, cy - k + 1);
      const int64_t yi1 = std::min(y1, cy + k - 1);
      for (int64_t x : {cx - k, cx + k}) {
        if (x < x0 || x > x1) continue;
        for (int64_t y = yi0; y <= yi1; ++y) consider_cell(PackCell(x, y));
        visited += std::max<int64_t>(0, yi1 - yi0 + 1);
      }
    }
    const bool covers_box = cx - k <= min_cx_ && cx + k >= max_cx_ &&
                            cy - k <= min_cy_ && cy + k >= max_cy_;
    if (covers_box) return finish();
    if (++visited > budget) break;
  }

  // p is far from most places relative to the cell size: scanning the
  // occupied cells is cheaper than more rings.
  for (const auto& [key, slots] : grid_) {
    const double lx = CellX(key) * cell, ly = CellY(key) * cell;
    const double dx = std::max({lx - p.x(), 0.0, p.x() - (lx + cell)});
    const double dy = std::max({ly - p.y(), 0.0, p.y() - (ly + cell)});
    if (dx * dx + dy * dy > best_d2) continue;
    consider_cell(key);
  }
  return finish();
}

absl::StatusOr<PlaceId> PlaceGraph::NearestPlace(
    const Eigen::Vector2d& position) const {
  return NearestPlaceWithin(position, std::numeric_limits<double>::infinity());
}

absl::StatusOr<std::vector<PlaceId>> PlaceGraph::PlacesWithin(
    const Eigen::Vector2d& position, double radius_m) const {
  if (!IsFinite(position)) {
    return absl::InvalidArgumentError("query position is not finite");
  }
  if (!(radius_m >= 0.0) || !std::isfinite(radius_m)) {
    return absl::InvalidArgumentError(
        absl::StrCat("radius must be finite and non-negative, got ", radius_m));
  }
  std::vector<std::pair<double, int32_t>> found;  // (squared distance, slot)
  if (!grid_.empty()) {
    const double cell = options_.grid_cell_size_m;
    const double r2 = radius_m * radius_m;
    const int64_t x0 =
        std::max<int64_t>(CellCoord(position.x() - radius_m, cell), min_cx_);
    const int64_t x1 =
        std::min<int64_t>(CellCoord(position.x() + radius_m, cell), max_cx_);
    const int64_t y0 =
        std::max<int64_t>(CellCoord(position.y() - radius_m, cell), min_cy_);
    const int64_t y1 =
        std::min<int64_t>(CellCoord(position.y() + radius_m, cell), max_cy_);
    for (int64_t y = y0; y <= y1; ++y) {
      for (int64_t x = x0; x <= x1; ++x) {
        auto it = grid_.find(PackCell(x, y));
        if (it == grid_.end()) continue;
        for (int32_t slot : it->second) {
          const double d2 = (positions_[slot] - position).squaredNorm();
          if (d2 <= r2) found.emplace_back(d2, slot);
        }
      }
    }
  }
  std::sort(found.begin(), found.end(), [&](const auto& a, const auto& b) {
    if (a.first != b.first) return a.first < b.first;
    return places_[a.second].id < places_[b.second].id;
  });
  std::vector<PlaceId> ids;
  ids.reserve(found.size());
  for (const auto& [unused, slot] : found) ids.push_back(places_[slot].id);
  return ids;
}

absl::StatusOr<PlaceId> PlaceGraph::NearestPlaceWithin(
    const Eigen::Vector2d& position, double radius_m) const {
  if (!IsFinite(position)) {
    return absl::InvalidArgumentError("query position is not finite");
  }
  if (!(radius_m >= 0.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("radius must be non-negative, got ", radius_m));
  }
  if (empty()) return absl::NotFoundError("map has no places");
  const int slot = NearestSlot(position, radius_m);
  if (slot < 0) {
    return absl::NotFoundError(absl::StrCat("no place within ", radius_m,
                                            " m of (", position.x(), ", ",
                                            position.y(), ")"));
  }
  return places_[slot].id;
}

}  // namespace topomap::map

namespace topomap::map {

void PlaceGraph::ClearChanges() {
  changed_.clear();
  relinked_.clear();
  removed_.clear();
}

PlaceGraphChanges PlaceGraph::TakeChanges() {
  PlaceGraphChanges out;
  out.next_id = next_id_;
  out.places.reserve(changed_.size());
  for (const int64_t id : changed_) {
    const int s = SlotOf(PlaceId(id));
    if (s < 0) continue;  // removed since (then in removed_)
    const Place& p = places_[s];
    Place& row = out.places.emplace_back();
    row.id = p.id;
    row.pose = p.pose;
    row.vehicle = p.vehicle;
    row.timestamp = p.timestamp;
    if (relinked_.contains(id)) {
      row.observed_nodes = p.observed_nodes;
      out.relinked.push_back(p.id);
    }
    const size_t first = out.edges.size();
    for (const Arc& arc : adjacency_[s]) {
      const PlaceId b = places_[arc.target].id;
      if (p.id < b) out.edges.push_back({p.id, b, arc.weight, arc.kind});
    }
    std::sort(out.edges.begin() + first, out.edges.end(),
              [](const PlaceEdge& x, const PlaceEdge& y) { return x.b < y.b; });
  }
  out.removed.reserve(removed_.size());
  for (const int64_t id : removed_) out.removed.emplace_back(id);
  ClearChanges();
  return out;
}

}  // namespace topomap::map
