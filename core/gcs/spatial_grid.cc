#include "core/gcs/spatial_grid.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace topomap::gcs {
namespace {

// Bucket coordinates are clamped to 32 bits so that a key packs both; a
// position beyond +-2^31 buckets shares the edge bucket, which only makes
// that bucket fuller (Query filters by position anyway).
constexpr double kMaxCoordinate = 2147483647.0;
constexpr double kMinCoordinate = -2147483648.0;

int64_t Pack(int64_t ix, int64_t iy) {
  return static_cast<int64_t>((static_cast<uint64_t>(ix) << 32) |
                              static_cast<uint32_t>(iy));
}
int64_t UnpackX(int64_t key) { return key >> 32; }
int64_t UnpackY(int64_t key) { return static_cast<int32_t>(key & 0xffffffff); }

}  // namespace

SpatialGrid::SpatialGrid(double bucket_m)
    : bucket_m_(bucket_m > 0.0 && std::isfinite(bucket_m) ? bucket_m : 1.0) {}

int64_t SpatialGrid::Coordinate(double v) const {
  const double c = std::floor(v / bucket_m_);
  // NaN compares false everywhere and lands on 0.
  if (!(c >= kMinCoordinate)) return c < 0 ? -2147483648LL : 0;
  if (!(c <= kMaxCoordinate)) return 2147483647LL;
  return static_cast<int64_t>(c);
}

int64_t SpatialGrid::KeyOf(const Eigen::Vector2d& p) const {
  return Pack(Coordinate(p.x()), Coordinate(p.y()));
}

void SpatialGrid::Attach(int handle, int64_t key) {
  auto [it, inserted] =
      bucket_of_key_.emplace(key, static_cast<int>(buckets_.size()));
  if (inserted) {
    buckets_.emplace_back();
    bucket_keys_.push_back(key);
  }
  Entry& e = entries_[handle];
  e.key = key;
  e.bucket = it->second;
  std::vector<int>& list = buckets_[e.bucket];
  e.index = static_cast<int>(list.size());
  list.push_back(handle);
}

void SpatialGrid::Detach(int handle) {
  Entry& e = entries_[handle];
  std::vector<int>& list = buckets_[e.bucket];
  // Swap-remove: order within a bucket carries no meaning.
  const int last = list.back();
  list[e.index] = last;
  entries_[last].index = e.index;
  list.pop_back();
  e.bucket = -1;
}

void SpatialGrid::Reserve(int handles) {
  if (handles > 0) entries_.reserve(static_cast<size_t>(handles));
}

void SpatialGrid::Insert(int handle, const Eigen::Vector2d& position) {
  if (handle >= static_cast<int>(entries_.size())) {
    // Geometric growth of the capacity, the size only to the handle: a
    // capacity reserved ahead (Reserve) is paged in as it is used.
    if (static_cast<size_t>(handle) >= entries_.capacity()) {
      entries_.reserve(std::max<size_t>(handle + 1, entries_.capacity() * 2));
    }
    entries_.resize(static_cast<size_t>(handle) + 1);
  }
  entries_[handle].position = position;
  Attach(handle, KeyOf(position));
  ++size_;
}

void SpatialGrid::Move(int handle, const Eigen::Vector2d& position) {
  Entry& e = entries_[handle];
  e.position = position;
  const int64_t key = KeyOf(position);
  if (key == e.key) return;
  Detach(handle);
  Attach(handle, key);
}

void SpatialGrid::Remove(int handle) {
  Detach(handle);
  --size_;
}

void SpatialGrid::Query(const WorldBox& box, std::vector<int>& out) const {
  if (size_ == 0 || !(box.min.x() <= box.max.x()) ||
      !(box.min.y() <= box.max.y())) {
    return;
  }
  const int64_t x0 = Coordinate(box.min.x()), x1 = Coordinate(box.max.x());
  const int64_t y0 = Coordinate(box.min.y()), y1 = Coordinate(box.max.y());
  const auto take = [&](const std::vector<int>& list) {
    for (int h : list) {
      if (box.Contains(entries_[h].position)) out.push_back(h);
    }
  };
  // A box wider than the occupied buckets is answered by visiting those.
  const double covered = (static_cast<double>(x1 - x0) + 1.0) *
                         (static_cast<double>(y1 - y0) + 1.0);
  if (covered > static_cast<double>(buckets_.size())) {
    for (size_t b = 0; b < buckets_.size(); ++b) {
      const int64_t x = UnpackX(bucket_keys_[b]);
      const int64_t y = UnpackY(bucket_keys_[b]);
      if (x >= x0 && x <= x1 && y >= y0 && y <= y1) take(buckets_[b]);
    }
    return;
  }
  for (int64_t x = x0; x <= x1; ++x) {
    for (int64_t y = y0; y <= y1; ++y) {
      const auto it = bucket_of_key_.find(Pack(x, y));
      if (it != bucket_of_key_.end()) take(buckets_[it->second]);
    }
  }
}

void SpatialGrid::Rebucket(double bucket_m) {
  SpatialGrid fresh(bucket_m);
  for (size_t h = 0; h < entries_.size(); ++h) {
    if (entries_[h].bucket >= 0) {
      fresh.Insert(static_cast<int>(h), entries_[h].position);
    }
  }
  *this = std::move(fresh);
}

}  // namespace topomap::gcs
