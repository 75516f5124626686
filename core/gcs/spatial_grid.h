#ifndef TOPOMAP_CORE_GCS_SPATIAL_GRID_H_
#define TOPOMAP_CORE_GCS_SPATIAL_GRID_H_

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/container/flat_hash_map.h"

namespace topomap::gcs {

// An axis-aligned box of the world, metres; `min` <= `max` per axis.
struct WorldBox {
  Eigen::Vector2d min = Eigen::Vector2d::Zero();
  Eigen::Vector2d max = Eigen::Vector2d::Zero();

  bool Contains(const Eigen::Vector2d& p) const {
    return p.x() >= min.x() && p.x() <= max.x() && p.y() >= min.y() &&
           p.y() <= max.y();
  }
  // The box of everything within `radius` (per axis) of `centre`.
  static WorldBox Around(const Eigen::Vector2d& centre, double radius) {
    const Eigen::Vector2d r(radius, radius);
    return {centre - r, centre + r};
  }
};

// The world positions of a network's cells, bucketed in a uniform grid of
// square buckets keyed by (floor(x / bucket), floor(y / bucket)), so that
// the cells inside a box are found in time proportional to the buckets it
// covers and the cells in them, not to the size of the map. Entries are
// keyed by an integer handle (GrowingCellStructures uses the cell's slot).
//
// Derived state only: it is never stored, and a network builds it again
// from its cells' positions when it is restored. The answer of Query is
// the exact set of handles whose position is inside the box, whatever the
// bucket size, which only trades memory for speed.
//
// Thread-compatible: Query may run concurrently with other Query calls;
// anything else needs exclusive access.
class SpatialGrid {
 public:
  // `bucket_m` > 0 and finite; anything else is taken as 1 m.
  explicit SpatialGrid(double bucket_m = 1.0);

  double bucket_m() const { return bucket_m_; }
  int size() const { return size_; }
  bool contains(int handle) const {
    return handle >= 0 && handle < static_cast<int>(entries_.size()) &&
           entries_[handle].bucket >= 0;
  }

  // Capacity for the handles below `handles` without reallocating (the
  // memory is paged in only as handles are inserted).
  void Reserve(int handles);
  // Adds `handle` (>= 0, not present) at `position` (finite).
  void Insert(int handle, const Eigen::Vector2d& position);
  // Moves a present handle to `position` (finite).
  void Move(int handle, const Eigen::Vector2d& position);
  // Removes a present handle.
  void Remove(int handle);
  // Every present handle whose position lies inside `box` (boundary
  // included), appended to `out` in no particular order.
  void Query(const WorldBox& box, std::vector<int>& out) const;

  // The same entries in buckets of `bucket_m` metres.
  void Rebucket(double bucket_m);

 private:
  struct Entry {
    Eigen::Vector2d position = Eigen::Vector2d::Zero();
    int64_t key = 0;
    int bucket = -1;  // index into buckets_, -1 when absent
    int index = 0;    // position within that bucket's handle list
  };
  int64_t KeyOf(const Eigen::Vector2d& p) const;
  int64_t Coordinate(double v) const;
  void Attach(int handle, int64_t key);
  void Detach(int handle);

  double bucket_m_;
  int size_ = 0;
  std::vector<Entry> entries_;  // by handle
  // Occupied buckets: key -> index into buckets_; emptied buckets stay
  // (they cost a few bytes and are refilled when a cell comes back).
  absl::flat_hash_map<int64_t, int> bucket_of_key_;
  std::vector<std::vector<int>> buckets_;
  std::vector<int64_t> bucket_keys_;
};

}  // namespace topomap::gcs

#endif  // TOPOMAP_CORE_GCS_SPATIAL_GRID_H_
