#ifndef TOPOMAP_STORAGE_CHECKPOINT_IO_H_
#define TOPOMAP_STORAGE_CHECKPOINT_IO_H_

#include <cstdint>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "core/engine/map_snapshot.h"
#include "storage/sqlite_db.h"

namespace topomap::storage {

// The checkpoint tables (checkpoints, gcs_state, gcs_nodes, gcs_edges,
// places, place_edges, place_nodes, vehicles) of one map. Like frame_log.h,
// these run inside the caller's transaction.

// Replaces every checkpoint row of snapshot.id by the snapshot's content and
// records `through_log_id`. Each sensor of the snapshot must already be in
// the sensors table (FailedPrecondition otherwise, from the foreign key).
// GCS edges are written once, as (a, b) with a < b, from the nodes'
// neighbour lists; place edges keep their order (an `ordinal` column) so a
// reload re-adds them in the same order.
absl::Status WriteSnapshotRows(Database& db, const engine::MapSnapshot& snap,
                               int64_t through_log_id, int64_t written_at_us);

struct CheckpointRow {
  int64_t through_log_id = 0;
  int64_t frames = 0;
  int64_t next_place_id = 1;
  int64_t written_at_us = 0;
};

// The checkpoint row of `map`, or nullopt when it has none.
absl::StatusOr<std::optional<CheckpointRow>> ReadCheckpointRow(
    Database& db, const MapId& map);

// Rebuilds the snapshot of `map` from the checkpoint tables. `options` and
// `sensors` (in order) come from the maps/sensors tables; the snapshot's
// sensors are those with a gcs_state row, in sensor order. Prototypes come
// back bit for bit; neighbour lists ascending. DataLoss for inconsistent
// rows (a prototype of the wrong length, an edge to a missing node, a bad
// blob).
absl::StatusOr<engine::MapSnapshot> ReadSnapshotRows(
    Database& db, const MapId& map, const engine::MapOptions& options,
    const std::vector<engine::SensorConfig>& sensors, const CheckpointRow& row);

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_CHECKPOINT_IO_H_
