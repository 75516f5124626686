#ifndef TOPOMAP_CORE_COMMON_IDS_H_
#define TOPOMAP_CORE_COMMON_IDS_H_

#include <compare>
#include <cstdint>
#include <functional>
#include <ostream>
#include <string>
#include <utility>

namespace topomap {

// A value of type Rep that cannot be mixed up with another kind of id: a
// NodeId is not a PlaceId even though both are integers. Cheap to copy,
// ordered, hashable. Thread-compatible.
template <typename Tag, typename Rep = int64_t>
class StrongId {
 public:
  using ValueType = Rep;

  constexpr StrongId() = default;
  constexpr explicit StrongId(Rep value) : value_(std::move(value)) {}

  constexpr const Rep& value() const { return value_; }

  friend constexpr auto operator<=>(const StrongId&, const StrongId&) = default;
  friend std::ostream& operator<<(std::ostream& os, const StrongId& id) {
    return os << id.value_;
  }

 private:
  Rep value_{};
};

using MapId = StrongId<struct MapIdTag, std::string>;
using SensorId = StrongId<struct SensorIdTag, std::string>;
using VehicleId = StrongId<struct VehicleIdTag, std::string>;
using NodeId = StrongId<struct NodeIdTag, int64_t>;
using PlaceId = StrongId<struct PlaceIdTag, int64_t>;

}  // namespace topomap

template <typename Tag, typename Rep>
struct std::hash<topomap::StrongId<Tag, Rep>> {
  size_t operator()(const topomap::StrongId<Tag, Rep>& id) const noexcept {
    return std::hash<Rep>()(id.value());
  }
};

#endif  // TOPOMAP_CORE_COMMON_IDS_H_
