#ifndef TOPOMAP_STORAGE_FRAME_LOG_H_
#define TOPOMAP_STORAGE_FRAME_LOG_H_

#include <cstdint>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "core/engine/map_store.h"
#include "storage/sqlite_db.h"

namespace topomap::storage {

// The `frames` table: the log of acknowledged frames. Functions here run
// statements on `db` inside the caller's transaction (they never begin or
// commit one), so SqliteStore can group them with other writes and the
// benchmark can measure group commits. `Db` is a SQLite Database
// (sqlite_db.h) or a PgDatabase (pg_db.h): the same SQL runs on both (the
// latter translates it), instantiated for both in frame_log.cc.

// Inserts one frame row with its result columns and the payload (the
// perceptions' descriptors, keypoints and altitudes, see blob_codec.h).
// Returns the new log id. AlreadyExists when (map, vehicle, sequence) is
// already logged (nothing is inserted); InvalidArgument when observations
// and perceptions differ in count.
template <typename Db>
absl::StatusOr<int64_t> InsertFrame(Db& db, const MapId& map,
                                    const engine::FrameInput& frame,
                                    const std::vector<engine::Perception>& p,
                                    const engine::IngestResult& result);

// Frames of `map` with log_id <= through (results only), in log order.
template <typename Db>
absl::StatusOr<std::vector<std::pair<VehicleId, engine::IngestResult>>>
ReadHistory(Db& db, const MapId& map, int64_t through);

// Frames of `map` with log_id > after, with decoded payloads, in log order.
// DataLoss if such a frame has no payload (it was dropped by a checkpoint
// that claims to include it).
template <typename Db>
absl::StatusOr<std::vector<engine::LoggedFrame>> ReadReplay(Db& db,
                                                            const MapId& map,
                                                            int64_t after);

// Sets payload = NULL for frames of `map` with after < log_id <= through
// (`after` is the previous checkpoint's log id, so each frame is visited
// once over the life of the map).
template <typename Db>
absl::Status DropPayloads(Db& db, const MapId& map, int64_t after,
                          int64_t through);

}  // namespace topomap::storage

#endif  // TOPOMAP_STORAGE_FRAME_LOG_H_
