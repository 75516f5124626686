#ifndef TOPOMAP_CORE_MAP_PLACE_GRAPH_H_
#define TOPOMAP_CORE_MAP_PLACE_GRAPH_H_

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "absl/container/btree_set.h"
#include "absl/container/flat_hash_map.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "core/common/ids.h"
#include "core/common/pose2d.h"

namespace topomap::map {

// The localisation space of Leivas et al., "Sensor Fusion based on
// Multi-Self-Organizing Maps for SLAM", section II.B: a graph whose nodes are
// the robot's fused positions ("places"), each linked to the nodes of the
// sensorial maps (GCS networks) that were observed at the same time. Its
// edges are what the planners of the first paper (Botelho et al., "Self
// organizing maps for AUVs mapping", section 3) search: an edge joins
// consecutive places of one vehicle, or a place and an earlier one that
// localisation recognised, and weighs the Euclidean distance between them.
//
// Threading: thread-compatible. Const methods may run concurrently with each
// other (the lazily built adjacency snapshot is guarded internally); any
// non-const call needs exclusive access. The engine owns the lock.
//
// Ownership: pointers and spans returned by const methods stay valid until
// the next non-const call.

struct Place {
  PlaceId id;
  Pose2d pose;
  VehicleId vehicle;
  int64_t timestamp = 0;
  // Links to the sensor-map nodes observed at this place, in insertion order.
  std::vector<std::pair<SensorId, NodeId>> observed_nodes;
};

enum class EdgeKind : uint8_t {
  kOdometry,  // consecutive places of one vehicle
  kRevisit,   // localisation recognised an earlier place
};

struct PlaceEdge {
  PlaceId a;
  PlaceId b;
  double weight = 0.0;  // Euclidean distance between the places, metres
  EdgeKind kind = EdgeKind::kOdometry;
};

// What changed in a graph since the last PlaceGraph::TakeChanges, for
// incremental checkpoints: rewriting these rows over the graph as it was
// then gives the graph of now.
struct PlaceGraphChanges {
  // Places added, moved, relinked, or owning an edge that was added or
  // reweighted (an edge a < b is owned by a), ascending id. Their
  // observed_nodes are filled only for the places in `relinked`.
  std::vector<Place> places;
  std::vector<PlaceId> relinked;  // ascending; each also in `places`
  // Every edge owned by a place of `places`, ascending (a, b).
  std::vector<PlaceEdge> edges;
  std::vector<PlaceId> removed;  // ascending; may name places added since
  int64_t next_id = 1;
};

struct PlaceGraphOptions {
  // Side of the square cells of the spatial hash behind NearestPlace, in
  // metres. Best near the typical spacing between places; any positive value
  // is correct, only speed depends on it. Default 1 m: consecutive camera
  // frames of an AUV over the sea floor are some tens of centimetres to a
  // few metres apart.
  double grid_cell_size_m = 1.0;

  absl::Status Validate() const;
};

class PlaceGraph {
 public:
  // Adjacency in compressed sparse row form over dense slots: the arcs out of
  // slot s are targets[offsets[s] .. offsets[s+1]) with the same weights.
  // Every undirected edge appears as two arcs.
  struct Csr {
    std::vector<int32_t> offsets;  // size() + 1 entries
    std::vector<int32_t> targets;
    std::vector<double> weights;
  };

  // Requires options.Validate().ok(); use Create() to validate.
  explicit PlaceGraph(const PlaceGraphOptions& options = {});
  static absl::StatusOr<PlaceGraph> Create(const PlaceGraphOptions& options);

  // Move-only. A moved-from graph may only be destroyed or assigned to.
  PlaceGraph(PlaceGraph&&) noexcept;
  PlaceGraph& operator=(PlaceGraph&&) noexcept;
  PlaceGraph(const PlaceGraph&) = delete;
  PlaceGraph& operator=(const PlaceGraph&) = delete;
  ~PlaceGraph();

  // Adds a place with a new id (1, 2, 3, ... never reused, always above any
  // restored id) and no edges or node links. Precondition: the position is
  // finite (RestorePlace checks this; live poses come from odometry).
  PlaceId AddPlace(const Pose2d& pose, const VehicleId& vehicle,
                   int64_t timestamp);

  // Adds `place` under its own id, with its node links, for a storage layer
  // loading a map. AlreadyExists if the id is taken; InvalidArgument if the
  // id is not positive or the position is not finite.
  absl::Status RestorePlace(const Place& place);

  // Joins a and b with an undirected edge weighing their Euclidean distance.
  // NotFound for an unknown place, InvalidArgument for a == b. Adding an
  // existing edge again is OK and changes nothing (the first kind is kept).
  absl::Status AddEdge(PlaceId a, PlaceId b, EdgeKind kind);

  // Appends (sensor, node) links to the place. NotFound for an unknown place.
  absl::Status LinkNodes(PlaceId place, const SensorId& sensor,
                         const std::vector<NodeId>& nodes);

  // Moves places to new poses (a pose-graph optimisation's result):
  // `poses[i]` for `ids[i]`. Edge weights follow. All or nothing: NotFound
  // for an unknown place, InvalidArgument for spans of different lengths or
  // a non-finite position, before anything moves.
  absl::Status SetPoses(absl::Span<const PlaceId> ids,
                        absl::Span<const Pose2d> poses);

  // Removes the place and all its edges. NotFound for an unknown place.
  // Dense slots of other places may change.
  absl::Status RemovePlace(PlaceId place);

  // nullptr for an unknown place.
  const Place* place(PlaceId id) const;

  // Every edge once, with a.value() < b.value(), in no particular order.
  std::vector<PlaceEdge> edges() const;

  // The edges touching `place`, each with a == place. NotFound if unknown.
  absl::StatusOr<std::vector<PlaceEdge>> Neighbours(PlaceId place) const;

  // The id the next AddPlace will use; a storage layer saves it so that ids
  // of removed places are never handed out again after a reload.
  int64_t next_id() const { return next_id_; }
  // Raises the counter (never lowers it below an existing id + 1).
  void set_next_id(int64_t next) { next_id_ = std::max(next_id_, next); }

  int size() const { return static_cast<int>(places_.size()); }
  int edge_count() const { return edge_count_; }
  bool empty() const { return places_.empty(); }

  // The place nearest to `position` (ties to the smaller id). NotFound when
  // the graph is empty, InvalidArgument for a non-finite position. Expected
  // O(1) when places are spread at about the grid cell size.
  absl::StatusOr<PlaceId> NearestPlace(const Eigen::Vector2d& position) const;

  // As NearestPlace, but NotFound unless that place is within `radius_m`
  // (inclusive). InvalidArgument for a negative or NaN radius (infinity is
  // allowed and means no limit).
  absl::StatusOr<PlaceId> NearestPlaceWithin(const Eigen::Vector2d& position,
                                             double radius_m) const;

  // Every place within `radius_m` of `position` (inclusive), nearest first
  // (ties to the smaller id). Empty when there is none. InvalidArgument for
  // a non-finite position or a radius that is negative, NaN or infinite.
  // O(places in the cells the disc touches).
  absl::StatusOr<std::vector<PlaceId>> PlacesWithin(
      const Eigen::Vector2d& position, double radius_m) const;

  // Dense-index view for algorithms (planners). Slots are 0 .. size()-1 and
  // are invalidated by RemovePlace.
  // Change tracking for incremental checkpoints: every place added, moved,
  // relinked or removed, and every edge added or reweighted, is noted; the
  // changes since the last call are returned (in time proportional to
  // them) and tracking starts afresh. ClearChanges only starts afresh (after
  // a graph was restored from a checkpoint).
  PlaceGraphChanges TakeChanges();
  void ClearChanges();
  int changes_pending() const {
    return static_cast<int>(changed_.size() + removed_.size());
  }

  int SlotOf(PlaceId id) const;  // -1 if unknown
  PlaceId IdAt(int slot) const { return places_[slot].id; }
  const Eigen::Vector2d& PositionAt(int slot) const { return positions_[slot]; }
  absl::Span<const Eigen::Vector2d> positions() const { return positions_; }
  // Built on first use after a change, O(size() + edge_count()).
  const Csr& csr() const;

 private:
  struct Arc {
    int32_t target;
    EdgeKind kind;
    double weight;
  };
  struct CsrCache;  // mutex + snapshot; defined in the .cc

  int64_t CellKey(const Eigen::Vector2d& p) const;
  void GridInsert(int slot);
  void GridErase(int slot);
  void GridRenumber(int from_slot, int to_slot);
  int InsertSlot(Place place);
  void Invalidate();
  // The slot nearest to p among places within max_radius, or -1.
  int NearestSlot(const Eigen::Vector2d& p, double max_radius) const;

  PlaceGraphOptions options_;
  int64_t next_id_ = 1;
  int edge_count_ = 0;
  std::vector<Place> places_;                // by slot
  std::vector<Eigen::Vector2d> positions_;   // by slot, for cache locality
  std::vector<std::vector<Arc>> adjacency_;  // by slot
  absl::flat_hash_map<int64_t, int32_t> slot_of_;  // PlaceId value -> slot
  // Spatial hash: packed cell coordinates -> slots of the places inside.
  absl::flat_hash_map<int64_t, std::vector<int32_t>> grid_;
  // Bounding box of the occupied cells. It only grows (until the graph
  // empties), so it stays a valid bound under removals; max < min is empty.
  int32_t min_cx_ = 0, max_cx_ = -1, min_cy_ = 0, max_cy_ = -1;
  std::unique_ptr<CsrCache> csr_cache_;
  // Since the last TakeChanges (ids): rows (and owned edges) to rewrite,
  // places whose node links to rewrite, places removed.
  absl::btree_set<int64_t> changed_;
  absl::btree_set<int64_t> relinked_;
  absl::btree_set<int64_t> removed_;
};

}  // namespace topomap::map

#endif  // TOPOMAP_CORE_MAP_PLACE_GRAPH_H_
