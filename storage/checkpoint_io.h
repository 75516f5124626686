#ifndef TOPOMAP_STORAGE_CHECKPOINT_IO_H_
#define TOPOMAP_STORAGE_CHECKPOINT_IO_H_

#include <cstdint>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "core/engine/map_snapshot.h"
#include "core/engine/map_store.h"
#include "storage/sqlite_db.h"

namespace topomap::storage {

// The checkpoint tables (checkpoints, gcs_state, gcs_nodes, gcs_edges,
// gcs_positions, places, place_edges, place_nodes, vehicles) of one map. Like
// frame_log.h, these run inside the caller's transaction, on a SQLite Database
// or a PgDatabase (`Db`; instantiated for both in checkpoint_io.cc).

// Replaces every checkpoint row of snapshot.id by the snapshot's content and
// records `through_log_id`. The cells' positions go to their rows; the
// map's position chunks are deleted. Each sensor of the snapshot must already
// be in the sensors table (FailedPrecondition otherwise, from the foreign key).
// GCS edges are written once, as (a, b) with a < b, from the nodes'
// neighbour lists; place edges come back in ascending (a, b) order, the
// order MapState::Export gives them (their `ordinal` column only keeps rows
// apart since incremental checkpoints append edges).
template <typename Db>
absl::Status WriteSnapshotRows(Db& db, const engine::MapSnapshot& snap,
                               int64_t through_log_id, int64_t written_at_us);

// Writes `delta` over the checkpoint rows it is relative to (the snapshot
// or delta written before it): the rows of its changed and removed cells,
// the edges those own (gcs_edges (a, b) and place_edges (a, b) are owned
// by a), its places, new place views and links, every vehicle row, the
// gcs_state rows (upserted) and the checkpoints row. Each cell's counter
// folds are applied to the stored counters first. The positions of cells
// that only moved go to their gcs_positions chunks (read, changed and
// rewritten whole), not to their rows; a chunk's positions override the
// rows' (docs/STORAGE.md, "Cell positions in chunks"). Only the rows and
// chunks of the delta are touched, so its cost is proportional to the
// change, in bytes.
template <typename Db>
absl::Status WriteDeltaRows(Db& db, const engine::MapDelta& delta,
                            int64_t through_log_id, int64_t written_at_us);

struct CheckpointRow {
  int64_t through_log_id = 0;
  int64_t frames = 0;
  int64_t next_place_id = 1;
  int64_t written_at_us = 0;
};

// What MapStore::LoadMap returns for `map_id`: its options and sensors
// (NotFound for no such map, DataLoss for a bad stored option), its
// checkpoint (ReadSnapshotRows) and the frames logged after it. Call inside
// one read transaction.
template <typename Db>
absl::StatusOr<engine::StoredMap> ReadStoredMap(Db& db, const MapId& map_id);

// The checkpoint row of `map`, or nullopt when it has none.
template <typename Db>
absl::StatusOr<std::optional<CheckpointRow>> ReadCheckpointRow(
    Db& db, const MapId& map);

// Rebuilds the snapshot of `map` from the checkpoint tables. `options` and
// `sensors` (in order) come from the maps/sensors tables; the snapshot's
// sensors are those with a gcs_state row, in sensor order. Prototypes come
// back bit for bit, positions from the rows overlaid by the position
// chunks; neighbour lists ascending. DataLoss for inconsistent rows (a
// prototype of the wrong length, an edge to or a chunk position of a
// missing node, a bad blob).
template <typename Db>
absl::StatusOr<engine::MapSnapshot> ReadSnapshotRows(
    Db& db, const MapId& map, const engine::MapOptions& options,
    const std::vector<engine::SensorConfig>& sensors, const CheckpointRow& row);

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_CHECKPOINT_IO_H_
