#include "storage/checkpoint_io.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <type_traits>

#include "absl/container/btree_map.h"
#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "storage/blob_codec.h"
#include "storage/frame_log.h"
#include "storage/options_codec.h"
#include "storage/pg_db.h"
#include "storage/sqlite_db.h"

namespace topomap::storage {
namespace {

// Children before parents, so no ON DELETE CASCADE has to fan out.
constexpr const char* kDeletes[] = {
    "DELETE FROM gcs_edges WHERE map = ?",
    "DELETE FROM gcs_nodes WHERE map = ?",
    "DELETE FROM gcs_positions WHERE map = ?",
    "DELETE FROM gcs_state WHERE map = ?",
    "DELETE FROM place_nodes WHERE map = ?",
    "DELETE FROM place_edges WHERE map = ?",
    "DELETE FROM places WHERE map = ?",
    "DELETE FROM vehicles WHERE map = ?",
};

// PostgreSQL: the cells and edges of a full checkpoint in batches of rows
// per statement (unnest of arrays) rather than a round trip per row; the
// same rows and values as the SQLite loop below.
absl::Status WriteGcsBatched(PgDatabase& db, const std::string& map,
                             const std::string& sid, const gcs::GcsState& g) {
  constexpr size_t kBatch = 2000;
  for (size_t start = 0; start < g.nodes.size(); start += kBatch) {
    const size_t end = std::min(g.nodes.size(), start + kBatch);
    std::vector<int64_t> ids, wins, updates;
    std::vector<Blob> protos;
    std::vector<double> xs, ys, counters, errors;
    for (size_t i = start; i < end; ++i) {
      const gcs::Node& n = g.nodes[i];
      if (n.prototype.size() != g.dimension) {
        return absl::InvalidArgumentError(absl::StrCat(
            "sensor ", sid, " node ", n.id.value(), " has a prototype of ",
            n.prototype.size(), " values, expected ", g.dimension));
      }
      ids.push_back(n.id.value());
      protos.push_back(EncodeFloats(
          absl::Span<const float>(n.prototype.data(), n.prototype.size())));
      xs.push_back(n.position.x());
      ys.push_back(n.position.y());
      wins.push_back(static_cast<int64_t>(n.win_count));
      counters.push_back(n.signal_counter);
      errors.push_back(n.error);
      updates.push_back(static_cast<int64_t>(n.last_update));
    }
    TOPOMAP_ASSIGN_OR_RETURN(
        auto s,
        db.Cached("INSERT INTO gcs_nodes(map, sensor, id, prototype, x, y, "
                  "win_count, signal_counter, error, last_update) "
                  "SELECT ?1, ?2, u.* FROM unnest(?3::bigint[], ?4::bytea[], "
                  "?5::float8[], ?6::float8[], ?7::bigint[], ?8::float8[], "
                  "?9::float8[], ?10::bigint[]) AS u"));
    s->Bind(1, map).Bind(2, sid).Bind(3, PgArray(ids));
    s->Bind(4, PgByteaArray(protos)).Bind(5, PgArray(xs)).Bind(6, PgArray(ys));
    s->Bind(7, PgArray(wins)).Bind(8, PgArray(counters));
    s->Bind(9, PgArray(errors)).Bind(10, PgArray(updates));
    TOPOMAP_RETURN_IF_ERROR(s->Run());
  }
  std::vector<int64_t> as, bs;
  auto flush = [&]() -> absl::Status {
    if (as.empty()) return absl::OkStatus();
    TOPOMAP_ASSIGN_OR_RETURN(
        auto s, db.Cached("INSERT INTO gcs_edges(map, sensor, a, b) "
                          "SELECT ?1, ?2, u.* FROM unnest(?3::bigint[], "
                          "?4::bigint[]) AS u"));
    s->Bind(1, map).Bind(2, sid).Bind(3, PgArray(as)).Bind(4, PgArray(bs));
    as.clear();
    bs.clear();
    return s->Run();
  };
  for (const gcs::Node& n : g.nodes) {
    for (const NodeId& other : n.neighbours) {
      if (other.value() <= n.id.value()) continue;  // written once
      as.push_back(n.id.value());
      bs.push_back(other.value());
      if (as.size() == 4 * kBatch) TOPOMAP_RETURN_IF_ERROR(flush());
    }
  }
  return flush();
}

template <typename Db>
absl::Status WriteGcs(Db& db, const std::string& map,
                      const engine::SensorSnapshot& sensor) {
  const std::string& sid = sensor.config.id.value();
  const gcs::GcsState& g = sensor.gcs;
  {
    TOPOMAP_ASSIGN_OR_RETURN(
        auto s,
        db.Cached("INSERT INTO gcs_state(map, sensor, dimension, next_id, "
                  "signals, counter_scale) VALUES(?,?,?,?,?,?)"));
    s->Bind(1, map).Bind(2, sid).Bind(3, static_cast<int64_t>(g.dimension));
    s->Bind(4, g.next_id).Bind(5, g.signals).Bind(6, g.counter_scale);
    TOPOMAP_RETURN_IF_ERROR(s->Run());
  }
  if constexpr (std::is_same_v<Db, PgDatabase>) {
    return WriteGcsBatched(db, map, sid, g);
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto node,
      db.Cached("INSERT INTO gcs_nodes(map, sensor, id, prototype, x, y, "
                "win_count, signal_counter, error, last_update) "
                "VALUES(?,?,?,?,?,?,?,?,?,?)"));
  Blob proto;
  for (const gcs::Node& n : g.nodes) {
    if (n.prototype.size() != g.dimension) {
      return absl::InvalidArgumentError(absl::StrCat(
          "sensor ", sid, " node ", n.id.value(), " has a prototype of ",
          n.prototype.size(), " values, expected ", g.dimension));
    }
    proto = EncodeFloats(
        absl::Span<const float>(n.prototype.data(), n.prototype.size()));
    node->Reset();
    node->Bind(1, map).Bind(2, sid).Bind(3, n.id.value()).BindBlob(4, proto);
    node->Bind(5, n.position.x()).Bind(6, n.position.y());
    node->Bind(7, n.win_count).Bind(8, n.signal_counter).Bind(9, n.error);
    node->Bind(10, n.last_update);
    TOPOMAP_RETURN_IF_ERROR(node->Run());
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto edge,
      db.Cached("INSERT INTO gcs_edges(map, sensor, a, b) VALUES(?,?,?,?)"));
  for (const gcs::Node& n : g.nodes) {
    for (const NodeId& other : n.neighbours) {
      // Each undirected edge appears in both nodes' lists; write it once.
      if (other.value() <= n.id.value()) continue;
      edge->Reset();
      edge->Bind(1, map)
          .Bind(2, sid)
          .Bind(3, n.id.value())
          .Bind(4, other.value());
      TOPOMAP_RETURN_IF_ERROR(edge->Run());
    }
  }
  return absl::OkStatus();
}

template <typename Db>
absl::Status WritePlaces(Db& db, const engine::MapSnapshot& snap) {
  const std::string& map = snap.id.value();
  TOPOMAP_ASSIGN_OR_RETURN(
      auto place,
      db.Cached("INSERT INTO places(map, id, x, y, heading, vehicle, "
                "timestamp) VALUES(?,?,?,?,?,?,?)"));
  TOPOMAP_ASSIGN_OR_RETURN(
      auto link,
      db.Cached("INSERT INTO place_nodes(map, place, ordinal, sensor, node) "
                "VALUES(?,?,?,?,?)"));
  for (const map::Place& p : snap.places) {
    place->Reset();
    place->Bind(1, map).Bind(2, p.id.value()).Bind(3, p.pose.x);
    place->Bind(4, p.pose.y).Bind(5, p.pose.heading);
    place->Bind(6, p.vehicle.value()).Bind(7, p.timestamp);
    TOPOMAP_RETURN_IF_ERROR(place->Run());
    for (size_t i = 0; i < p.observed_nodes.size(); ++i) {
      link->Reset();
      link->Bind(1, map).Bind(2, p.id.value()).Bind(3, static_cast<int64_t>(i));
      link->Bind(4, p.observed_nodes[i].first.value());
      link->Bind(5, p.observed_nodes[i].second.value());
      TOPOMAP_RETURN_IF_ERROR(link->Run());
    }
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto edge,
      db.Cached("INSERT INTO place_edges(map, ordinal, a, b, weight, kind) "
                "VALUES(?,?,?,?,?,?)"));
  for (size_t i = 0; i < snap.edges.size(); ++i) {
    const map::PlaceEdge& e = snap.edges[i];
    edge->Reset();
    edge->Bind(1, map).Bind(2, static_cast<int64_t>(i)).Bind(3, e.a.value());
    edge->Bind(4, e.b.value()).Bind(5, e.weight);
    edge->Bind(6, static_cast<int64_t>(e.kind));
    TOPOMAP_RETURN_IF_ERROR(edge->Run());
  }
  // Views never change: only the new ones are written, and those whose
  // place is gone are dropped (schema.cc, migration 5). Places get
  // ascending ids and their views with them, so the new views are those
  // above the highest stored one: a checkpoint encodes only those.
  int64_t stored = 0;
  {
    TOPOMAP_ASSIGN_OR_RETURN(
        auto newest,
        db.Cached("SELECT max(place) FROM place_views WHERE map = ?"));
    newest->Bind(1, map);
    TOPOMAP_ASSIGN_OR_RETURN(const bool row, newest->Step());
    if (row && !newest->IsNull(0)) stored = newest->ColumnInt(0);
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto view, db.Cached("INSERT OR IGNORE INTO place_views(map, place, "
                           "metres_per_pixel, texture) VALUES(?,?,?,?)"));
  for (const auto& [id, v] : snap.place_views) {
    if (id.value() <= stored) continue;
    view->Reset();
    view->Bind(1, map).Bind(2, id.value()).Bind(3, v.metres_per_pixel);
    view->BindBlob(4, EncodeTexture(v.texture));
    TOPOMAP_RETURN_IF_ERROR(view->Run());
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto prune,
      db.Cached("DELETE FROM place_views WHERE map = ?1 AND place NOT IN "
                "(SELECT id FROM places WHERE map = ?1)"));
  prune->Bind(1, map);
  return prune->Run();
}

template <typename Db>
absl::Status WriteVehicles(
    Db& db, const MapId& map,
    const std::vector<engine::VehicleSnapshot>& vehicles) {
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s,
      db.Cached("INSERT INTO vehicles(map, id, placed, x, y, heading, "
                "position_variance, heading_variance, last_sequence, "
                "last_place, recent_places, has_odometry, odometry_sensor, "
                "odometry_x, odometry_y, odometry_heading, odometry_reference, "
                "odometry_inliers, odometry_failures, tracking, last_run, "
                "odometry_keyframe, odometry_keyframe_mpp) "
                "VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)"));
  for (const engine::VehicleSnapshot& v : vehicles) {
    std::vector<int64_t> recent;
    recent.reserve(v.recent_places.size());
    for (const PlaceId& p : v.recent_places) recent.push_back(p.value());
    s->Reset();
    s->Bind(1, map.value()).Bind(2, v.id.value());
    s->Bind(3, static_cast<int64_t>(v.placed));
    s->Bind(4, v.pose.x).Bind(5, v.pose.y).Bind(6, v.pose.heading);
    s->Bind(7, v.position_variance).Bind(8, v.heading_variance);
    s->Bind(9, v.last_sequence);
    if (v.last_place.has_value()) {
      s->Bind(10, v.last_place->value());
    } else {
      s->BindNull(10);
    }
    s->BindBlob(11, EncodeInt64s(recent));
    s->Bind(12, static_cast<int64_t>(v.has_odometry));
    s->Bind(13, v.odometry_sensor.value());
    s->Bind(14, v.odometry_pose.x).Bind(15, v.odometry_pose.y);
    s->Bind(16, v.odometry_pose.heading);
    if (v.odometry_reference.has_value()) {
      s->BindBlob(17, EncodeFrameFeatures(*v.odometry_reference));
    } else {
      s->BindNull(17);
    }
    s->BindBlob(18, EncodeInt32s(v.odometry_inliers));
    s->Bind(19, static_cast<int64_t>(v.odometry_failures));
    s->BindBlob(20, EncodeDoubles(v.tracking.Encode()));
    s->Bind(21, v.last_run);
    if (v.odometry_keyframe.has_value()) {
      s->BindBlob(22, EncodeFrameFeatures(*v.odometry_keyframe));
    } else {
      s->BindNull(22);
    }
    if (v.odometry_keyframe_metres_per_pixel > 0.0) {
      s->Bind(23, v.odometry_keyframe_metres_per_pixel);
    } else {
      s->BindNull(23);
    }
    TOPOMAP_RETURN_IF_ERROR(s->Run());
  }
  return absl::OkStatus();
}

template <typename Db>
absl::Status WriteCheckpointRow(Db& db, const MapId& map,
                                int64_t through_log_id, int64_t frames,
                                int64_t next_place_id, int64_t written_at_us,
                                const engine::LoopClosureState& loops) {
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s,
      db.Cached("INSERT OR REPLACE INTO checkpoints(map, through_log_id, "
                "frames, next_place_id, written_at, loop_closure) "
                "VALUES(?,?,?,?,?,?)"));
  s->Bind(1, map.value()).Bind(2, through_log_id).Bind(3, frames);
  s->Bind(4, next_place_id).Bind(5, written_at_us);
  s->BindBlob(6, EncodeDoubles(engine::EncodeLoopClosureState(loops)));
  return s->Run();
}

// The rows of one node (gcs_nodes) and the edges it owns (gcs_edges rows
// (id, b) with b > id) replaced by `n`'s.
template <typename Db>
absl::Status WriteNodeAndOwnedEdges(Db& db, const std::string& map,
                                    const std::string& sid, int dimension,
                                    const gcs::Node& n) {
  if (n.prototype.size() != dimension) {
    return absl::InvalidArgumentError(absl::StrCat(
        "sensor ", sid, " node ", n.id.value(), " has a prototype of ",
        n.prototype.size(), " values, expected ", dimension));
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto node,
      db.Cached("INSERT OR REPLACE INTO gcs_nodes(map, sensor, id, prototype, "
                "x, y, win_count, signal_counter, error, last_update) "
                "VALUES(?,?,?,?,?,?,?,?,?,?)"));
  node->Bind(1, map).Bind(2, sid).Bind(3, n.id.value());
  node->BindBlob(4, EncodeFloats(absl::Span<const float>(n.prototype.data(),
                                                         n.prototype.size())));
  node->Bind(5, n.position.x()).Bind(6, n.position.y());
  node->Bind(7, n.win_count).Bind(8, n.signal_counter).Bind(9, n.error);
  node->Bind(10, n.last_update);
  TOPOMAP_RETURN_IF_ERROR(node->Run());
  TOPOMAP_ASSIGN_OR_RETURN(
      auto drop,
      db.Cached(
          "DELETE FROM gcs_edges WHERE map = ? AND sensor = ? AND a = ?"));
  drop->Bind(1, map).Bind(2, sid).Bind(3, n.id.value());
  TOPOMAP_RETURN_IF_ERROR(drop->Run());
  TOPOMAP_ASSIGN_OR_RETURN(
      auto edge,
      db.Cached("INSERT INTO gcs_edges(map, sensor, a, b) VALUES(?,?,?,?)"));
  for (const NodeId& other : n.neighbours) {
    if (other.value() <= n.id.value()) continue;  // owned by the other end
    edge->Reset();
    edge->Bind(1, map).Bind(2, sid).Bind(3, n.id.value());
    edge->Bind(4, other.value());
    TOPOMAP_RETURN_IF_ERROR(edge->Run());
  }
  return absl::OkStatus();
}

// The chunk of a cell id, and its slot in it (ids are >= 0:
// GrowingCellStructures::FromState refuses negative ones).
int64_t ChunkOf(const NodeId& id) { return id.value() / kPositionChunkCells; }
int SlotOf(const NodeId& id) {
  return static_cast<int>(id.value() % kPositionChunkCells);
}

// The positions of a delta in gcs_positions (docs/STORAGE.md, "Cell
// positions in chunks"). A chunk's entries override the gcs_nodes rows'
// x, y, so every cell of the delta that has an entry, or gets one, must
// leave it true: the moved cells are written into their chunks (made if
// missing), the changed cells (whose rows were just rewritten with their
// positions) only over the entries they have, and the removed ones cleared
// from them. Each chunk that changed is read, changed and written back
// whole, in the delta's transaction; one left empty is deleted.
template <typename Db>
absl::Status WritePositionChunks(Db& db, const std::string& map,
                                 const std::string& sid,
                                 const gcs::GcsChanges& g) {
  if (g.moved.empty() && g.changed.empty() && g.removed.empty()) {
    return absl::OkStatus();
  }
  // Read on first use; `chunk` nullopt: it has no row (and needs none yet).
  struct Touched {
    std::optional<PositionChunk> chunk;
    bool dirty = false;
  };
  absl::btree_map<int64_t, Touched> chunks;
  TOPOMAP_ASSIGN_OR_RETURN(
      auto read, db.Cached("SELECT data FROM gcs_positions WHERE map = ? AND "
                           "sensor = ? AND chunk = ?"));
  auto chunk_of = [&](const NodeId& id, bool make) -> absl::StatusOr<Touched*> {
    if (id.value() < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("sensor ", sid, " cell ", id.value()));
    }
    const int64_t c = ChunkOf(id);
    auto [it, fresh] = chunks.try_emplace(c);
    if (fresh) {
      read->Reset();
      read->Bind(1, map).Bind(2, sid).Bind(3, c);
      TOPOMAP_ASSIGN_OR_RETURN(const bool row, read->Step());
      if (row) {
        absl::StatusOr<PositionChunk> decoded =
            DecodePositionChunk(read->ColumnBlob(0));
        if (!decoded.ok()) {
          return absl::DataLossError(absl::StrCat("sensor ", sid,
                                                  " position chunk ", c, ": ",
                                                  decoded.status().message()));
        }
        it->second.chunk = *std::move(decoded);
      }
      read->Reset();  // no cursor open on the table while it is written
    }
    Touched& t = it->second;
    if (!t.chunk.has_value() && make) t.chunk.emplace();
    return &t;
  };
  auto set = [](Touched& t, const NodeId& id, const Eigen::Vector2d& p) {
    const int slot = SlotOf(id);
    t.chunk->present[slot] = 1;
    t.chunk->xy[2 * slot] = p.x();
    t.chunk->xy[2 * slot + 1] = p.y();
    t.dirty = true;
  };
  // The rows' order: removed, then changed; moved are neither.
  for (const NodeId& id : g.removed) {
    TOPOMAP_ASSIGN_OR_RETURN(Touched* const t, chunk_of(id, false));
    if (t->chunk.has_value() && t->chunk->present[SlotOf(id)] != 0) {
      t->chunk->present[SlotOf(id)] = 0;
      t->dirty = true;
    }
  }
  for (const gcs::Node& n : g.changed) {
    // Without an entry the row just written holds the position.
    TOPOMAP_ASSIGN_OR_RETURN(Touched* const t, chunk_of(n.id, false));
    if (t->chunk.has_value() && t->chunk->present[SlotOf(n.id)] != 0) {
      set(*t, n.id, n.position);
    }
  }
  for (const auto& [id, position] : g.moved) {
    TOPOMAP_ASSIGN_OR_RETURN(Touched* const t, chunk_of(id, true));
    set(*t, id, position);
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto write,
      db.Cached("INSERT INTO gcs_positions(map, sensor, chunk, data) "
                "VALUES(?,?,?,?) ON CONFLICT(map, sensor, chunk) DO UPDATE "
                "SET data = excluded.data"));
  TOPOMAP_ASSIGN_OR_RETURN(
      auto drop, db.Cached("DELETE FROM gcs_positions WHERE map = ? AND "
                           "sensor = ? AND chunk = ?"));
  for (const auto& [c, touched] : chunks) {
    if (!touched.dirty) continue;
    const PositionChunk& chunk = *touched.chunk;
    if (chunk.empty()) {
      drop->Reset();
      drop->Bind(1, map).Bind(2, sid).Bind(3, c);
      TOPOMAP_RETURN_IF_ERROR(drop->Run());
      continue;
    }
    write->Reset();
    write->Bind(1, map).Bind(2, sid).Bind(3, c);
    write->BindBlob(4, EncodePositionChunk(chunk));
    TOPOMAP_RETURN_IF_ERROR(write->Run());
  }
  return absl::OkStatus();
}

// An edge (a, b), a < b, is owned by a: a changed cell rewrites the edges
// it owns, and every edge added or removed changed both its ends
// (GrowingCellStructures marks them), so the owner's rewrite covers it;
// a removed cell's edges to lower ids are rewritten by their owners, which
// lost the edge and are marked too.
template <typename Db>
absl::Status WriteGcsDelta(Db& db, const std::string& map,
                           const engine::SensorDelta& sensor) {
  const std::string& sid = sensor.config.id.value();
  const gcs::GcsChanges& g = sensor.gcs;
  {
    // An upsert, not INSERT OR REPLACE: replacing the row would cascade to
    // every node of the sensor.
    TOPOMAP_ASSIGN_OR_RETURN(
        auto s,
        db.Cached("INSERT INTO gcs_state(map, sensor, dimension, next_id, "
                  "signals, counter_scale) VALUES(?,?,?,?,?,?) "
                  "ON CONFLICT(map, sensor) DO UPDATE SET "
                  "dimension = excluded.dimension, next_id = excluded.next_id, "
                  "signals = excluded.signals, "
                  "counter_scale = excluded.counter_scale"));
    s->Bind(1, map).Bind(2, sid).Bind(3, static_cast<int64_t>(g.dimension));
    s->Bind(4, g.next_id).Bind(5, g.signals).Bind(6, g.counter_scale);
    TOPOMAP_RETURN_IF_ERROR(s->Run());
  }
  // The folds of the lazy decay multiplied every counter in memory; the
  // stored counters of the cells not rewritten below get the same double
  // products, in the same order (SQLite multiplies REALs as doubles).
  for (const double fold : g.counter_folds) {
    TOPOMAP_ASSIGN_OR_RETURN(
        auto s,
        db.Cached("UPDATE gcs_nodes SET signal_counter = signal_counter * ?3 "
                  "WHERE map = ?1 AND sensor = ?2"));
    s->Bind(1, map).Bind(2, sid).Bind(3, fold);
    TOPOMAP_RETURN_IF_ERROR(s->Run());
  }
  for (const NodeId& id : g.removed) {
    for (const char* sql :
         {"DELETE FROM gcs_nodes WHERE map = ? AND sensor = ? AND id = ?",
          "DELETE FROM gcs_edges WHERE map = ? AND sensor = ? AND a = ?"}) {
      TOPOMAP_ASSIGN_OR_RETURN(auto s, db.Cached(sql));
      s->Bind(1, map).Bind(2, sid).Bind(3, id.value());
      TOPOMAP_RETURN_IF_ERROR(s->Run());
    }
  }
  for (const gcs::Node& n : g.changed) {
    TOPOMAP_RETURN_IF_ERROR(
        WriteNodeAndOwnedEdges(db, map, sid, g.dimension, n));
  }
  return WritePositionChunks(db, map, sid, g);
}

// Place rows like the cells': a place edge (a, b), a < b, is owned by a,
// and PlaceGraph marks the owner of every edge added or reweighted.
template <typename Db>
absl::Status WritePlacesDelta(Db& db, const engine::MapDelta& delta) {
  const std::string& map = delta.id.value();
  const map::PlaceGraphChanges& changes = delta.places;
  for (const PlaceId& id : changes.removed) {
    for (const char* sql :
         {"DELETE FROM place_edges WHERE map = ? AND a = ?",
          "DELETE FROM place_edges WHERE map = ? AND b = ?",
          "DELETE FROM place_nodes WHERE map = ? AND place = ?",
          "DELETE FROM place_views WHERE map = ? AND place = ?",
          "DELETE FROM places WHERE map = ? AND id = ?"}) {
      TOPOMAP_ASSIGN_OR_RETURN(auto s, db.Cached(sql));
      s->Bind(1, map).Bind(2, id.value());
      TOPOMAP_RETURN_IF_ERROR(s->Run());
    }
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto place,
      db.Cached("INSERT INTO places(map, id, x, y, heading, vehicle, "
                "timestamp) VALUES(?,?,?,?,?,?,?) ON CONFLICT(map, id) DO "
                "UPDATE SET x = excluded.x, y = excluded.y, "
                "heading = excluded.heading, vehicle = excluded.vehicle, "
                "timestamp = excluded.timestamp"));
  TOPOMAP_ASSIGN_OR_RETURN(
      auto drop_edges,
      db.Cached("DELETE FROM place_edges WHERE map = ? AND a = ?"));
  for (const map::Place& p : changes.places) {
    place->Reset();
    place->Bind(1, map).Bind(2, p.id.value()).Bind(3, p.pose.x);
    place->Bind(4, p.pose.y).Bind(5, p.pose.heading);
    place->Bind(6, p.vehicle.value()).Bind(7, p.timestamp);
    TOPOMAP_RETURN_IF_ERROR(place->Run());
    drop_edges->Reset();
    drop_edges->Bind(1, map).Bind(2, p.id.value());
    TOPOMAP_RETURN_IF_ERROR(drop_edges->Run());
  }
  {
    TOPOMAP_ASSIGN_OR_RETURN(
        auto drop,
        db.Cached("DELETE FROM place_nodes WHERE map = ? AND place = ?"));
    TOPOMAP_ASSIGN_OR_RETURN(
        auto link,
        db.Cached("INSERT INTO place_nodes(map, place, ordinal, sensor, "
                  "node) VALUES(?,?,?,?,?)"));
    size_t at = 0;  // both ascending id; relinked is a subset of places
    for (const PlaceId& id : changes.relinked) {
      while (at < changes.places.size() && changes.places[at].id < id) ++at;
      if (at == changes.places.size() || changes.places[at].id != id) {
        return absl::InvalidArgumentError(
            absl::StrCat("delta of map ", map, ": relinked place ", id.value(),
                         " is not among its places"));
      }
      const map::Place& p = changes.places[at];
      drop->Reset();
      drop->Bind(1, map).Bind(2, id.value());
      TOPOMAP_RETURN_IF_ERROR(drop->Run());
      for (size_t i = 0; i < p.observed_nodes.size(); ++i) {
        link->Reset();
        link->Bind(1, map).Bind(2, id.value());
        link->Bind(3, static_cast<int64_t>(i));
        link->Bind(4, p.observed_nodes[i].first.value());
        link->Bind(5, p.observed_nodes[i].second.value());
        TOPOMAP_RETURN_IF_ERROR(link->Run());
      }
    }
  }
  if (!changes.edges.empty()) {
    // Ordinals only keep rows apart: edges are read in (a, b) order.
    int64_t ordinal = 0;
    {
      TOPOMAP_ASSIGN_OR_RETURN(
          auto last,
          db.Cached("SELECT coalesce(max(ordinal), -1) FROM place_edges "
                    "WHERE map = ?"));
      last->Bind(1, map);
      TOPOMAP_ASSIGN_OR_RETURN(const bool row, last->Step());
      if (row) ordinal = last->ColumnInt(0) + 1;
    }
    TOPOMAP_ASSIGN_OR_RETURN(
        auto edge,
        db.Cached("INSERT INTO place_edges(map, ordinal, a, b, weight, kind) "
                  "VALUES(?,?,?,?,?,?)"));
    for (const map::PlaceEdge& e : changes.edges) {
      edge->Reset();
      edge->Bind(1, map).Bind(2, ordinal++).Bind(3, e.a.value());
      edge->Bind(4, e.b.value()).Bind(5, e.weight);
      edge->Bind(6, static_cast<int64_t>(e.kind));
      TOPOMAP_RETURN_IF_ERROR(edge->Run());
    }
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto view, db.Cached("INSERT OR IGNORE INTO place_views(map, place, "
                           "metres_per_pixel, texture) VALUES(?,?,?,?)"));
  for (const auto& [id, v] : delta.new_views) {
    view->Reset();
    view->Bind(1, map).Bind(2, id.value()).Bind(3, v.metres_per_pixel);
    view->BindBlob(4, EncodeTexture(v.texture));
    TOPOMAP_RETURN_IF_ERROR(view->Run());
  }
  return absl::OkStatus();
}

template <typename Db>
absl::Status ReadGcs(Db& db, const MapId& map,
                     std::vector<engine::SensorSnapshot>& sensors) {
  absl::flat_hash_map<std::string, gcs::GcsState*> by_id;
  for (engine::SensorSnapshot& s : sensors) by_id[s.config.id.value()] = &s.gcs;
  {
    TOPOMAP_ASSIGN_OR_RETURN(
        auto s, db.Cached("SELECT sensor, id, prototype, x, y, win_count, "
                          "signal_counter, error, last_update FROM gcs_nodes "
                          "WHERE map = ? ORDER BY sensor, id"));
    s->Bind(1, map.value());
    std::string last_sensor;
    gcs::GcsState* g = nullptr;
    while (true) {
      TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
      if (!row) break;
      std::string sensor = s->ColumnText(0);
      if (g == nullptr || sensor != last_sensor) {
        auto it = by_id.find(sensor);
        if (it == by_id.end()) {
          return absl::DataLossError(
              absl::StrCat("gcs node of unknown sensor ", sensor));
        }
        g = it->second;
        last_sensor = std::move(sensor);
      }
      gcs::Node& n = g->nodes.emplace_back();
      n.id = NodeId(s->ColumnInt(1));
      n.prototype.resize(g->dimension);
      absl::Status decoded =
          DecodeFloatsInto(s->ColumnBlob(2),
                           absl::Span<float>(n.prototype.data(), g->dimension));
      if (!decoded.ok()) {
        return absl::DataLossError(absl::StrCat("sensor ", last_sensor,
                                                " node ", n.id.value(), ": ",
                                                decoded.message()));
      }
      n.position = {s->ColumnDouble(3), s->ColumnDouble(4)};
      n.win_count = s->ColumnInt(5);
      n.signal_counter = s->ColumnDouble(6);
      n.error = s->ColumnDouble(7);
      n.last_update = s->ColumnInt(8);
    }
  }
  auto find_node = [](gcs::GcsState& g, int64_t id) -> gcs::Node* {
    auto it = std::lower_bound(
        g.nodes.begin(), g.nodes.end(), id,
        [](const gcs::Node& n, int64_t v) { return n.id.value() < v; });
    return it != g.nodes.end() && it->id.value() == id ? &*it : nullptr;
  };
  {
    // The chunks' positions override the rows' (none before version 8).
    TOPOMAP_ASSIGN_OR_RETURN(
        auto p, db.Cached("SELECT sensor, chunk, data FROM gcs_positions "
                          "WHERE map = ? ORDER BY sensor, chunk"));
    p->Bind(1, map.value());
    while (true) {
      TOPOMAP_ASSIGN_OR_RETURN(const bool row, p->Step());
      if (!row) break;
      const std::string sensor = p->ColumnText(0);
      const int64_t c = p->ColumnInt(1);
      auto it = by_id.find(sensor);
      if (it == by_id.end()) {
        return absl::DataLossError(
            absl::StrCat("position chunk of unknown sensor ", sensor));
      }
      absl::StatusOr<PositionChunk> chunk =
          DecodePositionChunk(p->ColumnBlob(2));
      if (!chunk.ok()) {
        return absl::DataLossError(absl::StrCat("sensor ", sensor,
                                                " position chunk ", c, ": ",
                                                chunk.status().message()));
      }
      if (c < 0 ||
          c > std::numeric_limits<int64_t>::max() / kPositionChunkCells - 1) {
        return absl::DataLossError(
            absl::StrCat("sensor ", sensor, " position chunk ", c));
      }
      for (int slot = 0; slot < kPositionChunkCells; ++slot) {
        if (chunk->present[slot] == 0) continue;
        const int64_t id = c * kPositionChunkCells + slot;
        gcs::Node* n = find_node(*it->second, id);
        if (n == nullptr) {
          return absl::DataLossError(absl::StrCat(
              "sensor ", sensor, " position of missing node ", id));
        }
        n->position = {chunk->xy[2 * slot], chunk->xy[2 * slot + 1]};
      }
    }
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto e, db.Cached("SELECT sensor, a, b FROM gcs_edges WHERE map = ? "
                        "ORDER BY sensor, a, b"));
  e->Bind(1, map.value());
  while (true) {
    TOPOMAP_ASSIGN_OR_RETURN(const bool row, e->Step());
    if (!row) break;
    auto it = by_id.find(e->ColumnText(0));
    gcs::Node* a =
        it == by_id.end() ? nullptr : find_node(*it->second, e->ColumnInt(1));
    gcs::Node* b =
        it == by_id.end() ? nullptr : find_node(*it->second, e->ColumnInt(2));
    if (a == nullptr || b == nullptr) {
      return absl::DataLossError(absl::StrCat("gcs edge ", e->ColumnInt(1), "-",
                                              e->ColumnInt(2),
                                              " names a missing node"));
    }
    a->neighbours.push_back(b->id);
    b->neighbours.push_back(a->id);
  }
  for (engine::SensorSnapshot& s : sensors) {
    for (gcs::Node& n : s.gcs.nodes) {
      std::sort(n.neighbours.begin(), n.neighbours.end());
    }
  }
  return absl::OkStatus();
}

template <typename Db>
absl::Status ReadPlaces(Db& db, engine::MapSnapshot& snap) {
  const std::string& map = snap.id.value();
  {
    TOPOMAP_ASSIGN_OR_RETURN(
        auto s,
        db.Cached("SELECT id, x, y, heading, vehicle, timestamp FROM places "
                  "WHERE map = ? ORDER BY id"));
    s->Bind(1, map);
    while (true) {
      TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
      if (!row) break;
      map::Place& p = snap.places.emplace_back();
      p.id = PlaceId(s->ColumnInt(0));
      p.pose = {s->ColumnDouble(1), s->ColumnDouble(2), s->ColumnDouble(3)};
      p.vehicle = VehicleId(s->ColumnText(4));
      p.timestamp = s->ColumnInt(5);
    }
  }
  {
    TOPOMAP_ASSIGN_OR_RETURN(
        auto s,
        db.Cached("SELECT place, sensor, node FROM place_nodes WHERE map = ? "
                  "ORDER BY place, ordinal"));
    s->Bind(1, map);
    size_t at = 0;  // both sides are in ascending place id
    while (true) {
      TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
      if (!row) break;
      const int64_t place = s->ColumnInt(0);
      while (at < snap.places.size() && snap.places[at].id.value() < place) {
        ++at;
      }
      if (at == snap.places.size() || snap.places[at].id.value() != place) {
        return absl::DataLossError(
            absl::StrCat("node link of missing place ", place));
      }
      snap.places[at].observed_nodes.emplace_back(SensorId(s->ColumnText(1)),
                                                  NodeId(s->ColumnInt(2)));
    }
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s,
      db.Cached("SELECT a, b, weight, kind FROM place_edges WHERE map = ? "
                "ORDER BY a, b"));
  s->Bind(1, map);
  while (true) {
    TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
    if (!row) break;
    map::PlaceEdge& e = snap.edges.emplace_back();
    e.a = PlaceId(s->ColumnInt(0));
    e.b = PlaceId(s->ColumnInt(1));
    e.weight = s->ColumnDouble(2);
    e.kind = static_cast<map::EdgeKind>(s->ColumnInt(3));
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto v,
      db.Cached("SELECT place, metres_per_pixel, texture FROM place_views "
                "WHERE map = ? ORDER BY place"));
  v->Bind(1, map);
  while (true) {
    TOPOMAP_ASSIGN_OR_RETURN(const bool row, v->Step());
    if (!row) break;
    const int64_t place = v->ColumnInt(0);
    absl::StatusOr<features::DenseTexture> texture =
        DecodeTexture(v->ColumnBlob(2));
    if (!texture.ok()) {
      return absl::DataLossError(absl::StrCat("view of place ", place, ": ",
                                              texture.status().message()));
    }
    snap.place_views.emplace_back(
        PlaceId(place),
        engine::PlaceView{*std::move(texture), v->ColumnDouble(1)});
  }
  return absl::OkStatus();
}

template <typename Db>
absl::Status ReadVehicles(Db& db, engine::MapSnapshot& snap) {
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s,
      db.Cached("SELECT id, placed, x, y, heading, position_variance, "
                "heading_variance, last_sequence, last_place, recent_places, "
                "has_odometry, odometry_sensor, odometry_x, odometry_y, "
                "odometry_heading, odometry_reference, odometry_inliers, "
                "odometry_failures, tracking, last_run, odometry_keyframe, "
                "odometry_keyframe_mpp FROM vehicles "
                "WHERE map = ? "
                "ORDER BY id"));
  s->Bind(1, snap.id.value());
  while (true) {
    TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
    if (!row) break;
    engine::VehicleSnapshot& v = snap.vehicles.emplace_back();
    v.id = VehicleId(s->ColumnText(0));
    v.placed = s->ColumnInt(1) != 0;
    v.pose = {s->ColumnDouble(2), s->ColumnDouble(3), s->ColumnDouble(4)};
    v.position_variance = s->ColumnDouble(5);
    v.heading_variance = s->ColumnDouble(6);
    v.last_sequence = s->ColumnInt(7);
    if (!s->IsNull(8)) v.last_place = PlaceId(s->ColumnInt(8));
    TOPOMAP_ASSIGN_OR_RETURN(const std::vector<int64_t> recent,
                             DecodeInt64s(s->ColumnBlob(9)));
    for (int64_t p : recent) v.recent_places.emplace_back(p);
    v.has_odometry = s->ColumnInt(10) != 0;
    v.odometry_sensor = SensorId(s->ColumnText(11));
    v.odometry_pose = {s->ColumnDouble(12), s->ColumnDouble(13),
                       s->ColumnDouble(14)};
    if (!s->IsNull(15)) {
      TOPOMAP_ASSIGN_OR_RETURN(v.odometry_reference,
                               DecodeFrameFeatures(s->ColumnBlob(15)));
    }
    TOPOMAP_ASSIGN_OR_RETURN(v.odometry_inliers,
                             DecodeInt32s(s->ColumnBlob(16)));
    v.odometry_failures = static_cast<int>(s->ColumnInt(17));
    // Maps written before tracking states existed have none: the defaults.
    if (!s->IsNull(18)) {
      TOPOMAP_ASSIGN_OR_RETURN(const std::vector<double> tracking,
                               DecodeDoubles(s->ColumnBlob(18)));
      absl::StatusOr<engine::TrackingMemory> memory =
          engine::TrackingMemory::Decode(tracking);
      if (!memory.ok()) {
        return absl::DataLossError(absl::StrCat(
            "vehicle '", v.id.value(), "': ", memory.status().message()));
      }
      v.tracking = *memory;
    }
    v.last_run = s->ColumnInt(19);
    if (!s->IsNull(20)) {
      TOPOMAP_ASSIGN_OR_RETURN(v.odometry_keyframe,
                               DecodeFrameFeatures(s->ColumnBlob(20)));
    }
    if (!s->IsNull(21)) {
      const double mpp = s->ColumnDouble(21);
      if (!std::isfinite(mpp) || !(mpp > 0.0)) {
        return absl::DataLossError(absl::StrCat("vehicle '", v.id.value(),
                                                "': keyframe scale ", mpp,
                                                " is not a positive number"));
      }
      v.odometry_keyframe_metres_per_pixel = mpp;
    }
  }
  return absl::OkStatus();
}

// The pose graph (schema version 3; NULL before it: no constraints yet).
template <typename Db>
absl::Status ReadLoopClosure(Db& db, engine::MapSnapshot& snap) {
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s, db.Cached("SELECT loop_closure FROM checkpoints WHERE map = ?"));
  s->Bind(1, snap.id.value());
  TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
  if (!row || s->IsNull(0)) return absl::OkStatus();
  TOPOMAP_ASSIGN_OR_RETURN(const std::vector<double> values,
                           DecodeDoubles(s->ColumnBlob(0)));
  auto state = engine::DecodeLoopClosureState(values);
  if (!state.ok()) {
    return absl::DataLossError(
        absl::StrCat("map ", snap.id.value(), ": ", state.status().message()));
  }
  snap.loop_closure = *std::move(state);
  return absl::OkStatus();
}

}  // namespace

template <typename Db>
absl::Status WriteSnapshotRows(Db& db, const engine::MapSnapshot& snap,
                               int64_t through_log_id, int64_t written_at_us) {
  const std::string& map = snap.id.value();
  for (const char* sql : kDeletes) {
    TOPOMAP_ASSIGN_OR_RETURN(auto s, db.Cached(sql));
    s->Bind(1, map);
    TOPOMAP_RETURN_IF_ERROR(s->Run());
  }
  for (const engine::SensorSnapshot& sensor : snap.sensors) {
    TOPOMAP_RETURN_IF_ERROR(WriteGcs(db, map, sensor));
  }
  TOPOMAP_RETURN_IF_ERROR(WritePlaces(db, snap));
  TOPOMAP_RETURN_IF_ERROR(WriteVehicles(db, snap.id, snap.vehicles));
  return WriteCheckpointRow(db, snap.id, through_log_id, snap.frames,
                            snap.next_place_id, written_at_us,
                            snap.loop_closure);
}

template <typename Db>
absl::Status WriteDeltaRows(Db& db, const engine::MapDelta& delta,
                            int64_t through_log_id, int64_t written_at_us) {
  for (const engine::SensorDelta& sensor : delta.sensors) {
    TOPOMAP_RETURN_IF_ERROR(WriteGcsDelta(db, delta.id.value(), sensor));
  }
  TOPOMAP_RETURN_IF_ERROR(WritePlacesDelta(db, delta));
  {
    // A handful of rows: rewritten whole.
    TOPOMAP_ASSIGN_OR_RETURN(auto s,
                             db.Cached("DELETE FROM vehicles WHERE map = ?"));
    s->Bind(1, delta.id.value());
    TOPOMAP_RETURN_IF_ERROR(s->Run());
  }
  TOPOMAP_RETURN_IF_ERROR(WriteVehicles(db, delta.id, delta.vehicles));
  return WriteCheckpointRow(db, delta.id, through_log_id, delta.frames,
                            delta.places.next_id, written_at_us,
                            delta.loop_closure);
}

template <typename Db>
absl::StatusOr<std::optional<CheckpointRow>> ReadCheckpointRow(
    Db& db, const MapId& map) {
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s,
      db.Cached("SELECT through_log_id, frames, next_place_id, written_at "
                "FROM checkpoints WHERE map = ?"));
  s->Bind(1, map.value());
  TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
  if (!row) return std::optional<CheckpointRow>();
  return CheckpointRow{s->ColumnInt(0), s->ColumnInt(1), s->ColumnInt(2),
                       s->ColumnInt(3)};
}

template <typename Db>
absl::StatusOr<engine::MapSnapshot> ReadSnapshotRows(
    Db& db, const MapId& map, const engine::MapOptions& options,
    const std::vector<engine::SensorConfig>& sensors,
    const CheckpointRow& row) {
  engine::MapSnapshot snap;
  snap.id = map;
  snap.options = options;
  snap.frames = row.frames;
  snap.next_place_id = row.next_place_id;
  {
    TOPOMAP_ASSIGN_OR_RETURN(
        auto s,
        db.Cached("SELECT sensor, dimension, next_id, signals, counter_scale "
                  "FROM gcs_state WHERE map = ?"));
    s->Bind(1, map.value());
    absl::flat_hash_map<std::string, gcs::GcsState> states;
    while (true) {
      TOPOMAP_ASSIGN_OR_RETURN(const bool r, s->Step());
      if (!r) break;
      gcs::GcsState& g = states[s->ColumnText(0)];
      g.dimension = static_cast<int>(s->ColumnInt(1));
      g.next_id = s->ColumnInt(2);
      g.signals = s->ColumnInt(3);
      g.counter_scale = s->ColumnDouble(4);
    }
    for (const engine::SensorConfig& config : sensors) {
      auto it = states.find(config.id.value());
      if (it == states.end()) continue;  // added after the checkpoint
      // Checked before ReadGcs sizes every prototype by it: a damaged
      // dimension (stored_map_fuzzer) asked for gigabytes per cell.
      if (it->second.dimension != config.gcs.dimension) {
        return absl::DataLossError(absl::StrCat(
            "gcs_state of sensor ", config.id.value(), ": dimension ",
            it->second.dimension, " != the sensor's ", config.gcs.dimension));
      }
      snap.sensors.push_back({config, std::move(it->second)});
    }
  }
  TOPOMAP_RETURN_IF_ERROR(ReadGcs(db, map, snap.sensors));
  TOPOMAP_RETURN_IF_ERROR(ReadPlaces(db, snap));
  TOPOMAP_RETURN_IF_ERROR(ReadVehicles(db, snap));
  TOPOMAP_RETURN_IF_ERROR(ReadLoopClosure(db, snap));
  return snap;
}

// The map's options and sensors, its checkpoint and the frames after it.
template <typename Db>
absl::StatusOr<engine::StoredMap> ReadStoredMap(Db& db, const MapId& map_id) {
  engine::StoredMap map;
  map.id = map_id;
  {
    TOPOMAP_ASSIGN_OR_RETURN(
        auto s, db.Cached("SELECT options FROM maps WHERE id = ?"));
    s->Bind(1, map_id.value());
    TOPOMAP_ASSIGN_OR_RETURN(const bool found, s->Step());
    if (!found)
      return absl::NotFoundError(absl::StrCat("no map ", map_id.value()));
    absl::StatusOr<engine::MapOptions> options =
        DecodeMapOptions(s->ColumnText(0));
    if (!options.ok()) {
      return absl::DataLossError(absl::StrCat(
          "options of map ", map_id.value(), ": ", options.status().message()));
    }
    map.options = *options;
  }
  {
    TOPOMAP_ASSIGN_OR_RETURN(
        auto s, db.Cached("SELECT id, config FROM sensors WHERE map = ? "
                          "ORDER BY ordinal"));
    s->Bind(1, map_id.value());
    while (true) {
      TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
      if (!row) break;
      absl::StatusOr<engine::SensorConfig> config =
          DecodeSensorConfig(s->ColumnText(1));
      if (!config.ok()) {
        return absl::DataLossError(absl::StrCat("config of sensor ",
                                                s->ColumnText(0), ": ",
                                                config.status().message()));
      }
      config->id = SensorId(s->ColumnText(0));
      map.sensors.push_back(*std::move(config));
    }
  }
  TOPOMAP_ASSIGN_OR_RETURN(const std::optional<CheckpointRow> row,
                           ReadCheckpointRow(db, map_id));
  if (row.has_value()) {
    TOPOMAP_ASSIGN_OR_RETURN(
        map.checkpoint,
        ReadSnapshotRows(db, map_id, map.options, map.sensors, *row));
    map.checkpoint_log_id = row->through_log_id;
  }
  TOPOMAP_ASSIGN_OR_RETURN(map.history,
                           ReadHistory(db, map_id, map.checkpoint_log_id));
  TOPOMAP_ASSIGN_OR_RETURN(map.replay,
                           ReadReplay(db, map_id, map.checkpoint_log_id));
  return map;
}

// The two connection types the row code runs on.
#define TOPOMAP_CHECKPOINT_IO_INSTANTIATE(Db)                                  \
  template absl::Status WriteSnapshotRows<Db>(Db&, const engine::MapSnapshot&, \
                                              int64_t, int64_t);               \
  template absl::Status WriteDeltaRows<Db>(Db&, const engine::MapDelta&,       \
                                           int64_t, int64_t);                  \
  template absl::StatusOr<std::optional<CheckpointRow>> ReadCheckpointRow<Db>( \
      Db&, const MapId&);                                                      \
  template absl::StatusOr<engine::MapSnapshot> ReadSnapshotRows<Db>(           \
      Db&, const MapId&, const engine::MapOptions&,                            \
      const std::vector<engine::SensorConfig>&, const CheckpointRow&);         \
  template absl::StatusOr<engine::StoredMap> ReadStoredMap<Db>(Db&,            \
                                                               const MapId&);
TOPOMAP_CHECKPOINT_IO_INSTANTIATE(Database)
TOPOMAP_CHECKPOINT_IO_INSTANTIATE(PgDatabase)
#undef TOPOMAP_CHECKPOINT_IO_INSTANTIATE

}  // namespace topomap::storage
