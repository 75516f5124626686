#include "storage/frame_log.h"

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "storage/blob_codec.h"
#include "storage/pg_db.h"
#include "storage/sqlite_db.h"

namespace topomap::storage {
namespace {

// Result columns, shared by the INSERT and the SELECTs so they cannot drift.
#define TOPOMAP_RESULT_COLUMNS                                                 \
  "placed, odometry_x, odometry_y, odometry_heading, corrected_x, "            \
  "corrected_y, corrected_heading, odometry_ok, keypoints, odometry_matches, " \
  "odometry_inliers, localized, localization_matches, localization_support, "  \
  "localization_confidence, nodes_added, nodes_removed, node_count, place, "   \
  "revisit, tracking_state, run, digest"
constexpr int kResultColumns = 23;

template <typename S>
void BindResult(S& s, int first, const engine::IngestResult& r) {
  int i = first;
  s.Bind(i++, static_cast<int64_t>(r.placed));
  s.Bind(i++, r.odometry_pose.x);
  s.Bind(i++, r.odometry_pose.y);
  s.Bind(i++, r.odometry_pose.heading);
  s.Bind(i++, r.corrected_pose.x);
  s.Bind(i++, r.corrected_pose.y);
  s.Bind(i++, r.corrected_pose.heading);
  s.Bind(i++, static_cast<int64_t>(r.odometry_ok));
  s.Bind(i++, static_cast<int64_t>(r.keypoints));
  s.Bind(i++, static_cast<int64_t>(r.odometry_matches));
  s.Bind(i++, static_cast<int64_t>(r.odometry_inliers));
  s.Bind(i++, static_cast<int64_t>(r.localized));
  s.Bind(i++, static_cast<int64_t>(r.localization_matches));
  s.Bind(i++, static_cast<int64_t>(r.localization_support));
  s.Bind(i++, r.localization_confidence);
  s.Bind(i++, static_cast<int64_t>(r.nodes_added));
  s.Bind(i++, static_cast<int64_t>(r.nodes_removed));
  s.Bind(i++, static_cast<int64_t>(r.node_count));
  if (r.place.has_value()) {
    s.Bind(i++, r.place->value());
  } else {
    s.BindNull(i++);
  }
  s.Bind(i++, static_cast<int64_t>(r.revisit));
  s.Bind(i++, static_cast<int64_t>(r.tracking));
  s.Bind(i++, r.run);
  if (r.content_digest.has_value()) {
    s.Bind(i++, static_cast<int64_t>(*r.content_digest));  // the same bits
  } else {
    s.BindNull(i++);
  }
}

template <typename S>
engine::IngestResult ReadResult(const S& s, int first, int64_t sequence) {
  engine::IngestResult r;
  int i = first;
  r.sequence = sequence;
  r.placed = s.ColumnInt(i++) != 0;
  r.odometry_pose = {s.ColumnDouble(i), s.ColumnDouble(i + 1),
                     s.ColumnDouble(i + 2)};
  i += 3;
  r.corrected_pose = {s.ColumnDouble(i), s.ColumnDouble(i + 1),
                      s.ColumnDouble(i + 2)};
  i += 3;
  r.odometry_ok = s.ColumnInt(i++) != 0;
  r.keypoints = static_cast<int>(s.ColumnInt(i++));
  r.odometry_matches = static_cast<int>(s.ColumnInt(i++));
  r.odometry_inliers = static_cast<int>(s.ColumnInt(i++));
  r.localized = s.ColumnInt(i++) != 0;
  r.localization_matches = static_cast<int>(s.ColumnInt(i++));
  r.localization_support = static_cast<int>(s.ColumnInt(i++));
  r.localization_confidence = s.ColumnDouble(i++);
  r.nodes_added = static_cast<int>(s.ColumnInt(i++));
  r.nodes_removed = static_cast<int>(s.ColumnInt(i++));
  r.node_count = static_cast<int>(s.ColumnInt(i++));
  if (!s.IsNull(i)) r.place = PlaceId(s.ColumnInt(i));
  ++i;
  r.revisit = s.ColumnInt(i++) != 0;
  const int64_t tracking = s.ColumnInt(i++);
  r.tracking = tracking >= 0 && tracking <= 3
                   ? static_cast<engine::TrackingState>(tracking)
                   : engine::TrackingState::kTracking;
  r.run = s.ColumnInt(i++);
  if (!s.IsNull(i)) r.content_digest = static_cast<uint64_t>(s.ColumnInt(i));
  ++i;
  return r;
}

}  // namespace

template <typename Db>
absl::StatusOr<int64_t> InsertFrame(Db& db, const MapId& map,
                                    const engine::FrameInput& frame,
                                    const std::vector<engine::Perception>& p,
                                    const engine::IngestResult& result) {
  TOPOMAP_ASSIGN_OR_RETURN(const Blob payload,
                           EncodeFramePayload(frame.observations, p));
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s,
      db.Cached(
          "INSERT INTO frames(map, vehicle, sequence, timestamp_us, "
          "prior_x, prior_y, prior_heading, payload, " TOPOMAP_RESULT_COLUMNS
          ", global_candidates) VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,"
          "?,?,?,?,?,?,?,?,?,?,?,?,?)"));
  static_assert(8 + kResultColumns + 1 == 32);
  s->Bind(1, map.value()).Bind(2, frame.vehicle.value());
  s->Bind(3, frame.sequence).Bind(4, frame.timestamp_us);
  if (frame.pose_prior.has_value()) {
    s->Bind(5, frame.pose_prior->x)
        .Bind(6, frame.pose_prior->y)
        .Bind(7, frame.pose_prior->heading);
  } else {
    s->BindNull(5).BindNull(6).BindNull(7);
  }
  s->BindBlob(8, payload);
  BindResult(*s, 9, result);
  // Bound by reference: kept alive until the statement has run.
  const Blob candidates = frame.global_candidates.has_value()
                              ? EncodeGlobalCandidates(*frame.global_candidates)
                              : Blob();
  if (frame.global_candidates.has_value()) {
    s->BindBlob(32, candidates);
  } else {
    s->BindNull(32);
  }
  absl::Status status = s->Run();
  if (absl::IsAlreadyExists(status)) {
    return absl::AlreadyExistsError(absl::StrCat(
        "frame ", frame.sequence, " of vehicle ", frame.vehicle.value(),
        " (run ", frame.run, ") is already logged for map ", map.value()));
  }
  TOPOMAP_RETURN_IF_ERROR(status);
  return db.LastInsertRowId();
}

template <typename Db>
absl::StatusOr<std::vector<std::pair<VehicleId, engine::IngestResult>>>
ReadHistory(Db& db, const MapId& map, int64_t through) {
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s,
      db.Cached(
          "SELECT vehicle, sequence, timestamp_us, " TOPOMAP_RESULT_COLUMNS
          " FROM frames WHERE map = ? AND log_id <= ? ORDER BY log_id"));
  s->Bind(1, map.value()).Bind(2, through);
  std::vector<std::pair<VehicleId, engine::IngestResult>> out;
  while (true) {
    TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
    if (!row) break;
    engine::IngestResult r = ReadResult(*s, 3, s->ColumnInt(1));
    r.timestamp_us = s->ColumnInt(2);
    out.emplace_back(VehicleId(s->ColumnText(0)), std::move(r));
  }
  return out;
}

template <typename Db>
absl::StatusOr<std::vector<engine::LoggedFrame>> ReadReplay(Db& db,
                                                            const MapId& map,
                                                            int64_t after) {
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s,
      db.Cached("SELECT log_id, vehicle, sequence, timestamp_us, prior_x, "
                "prior_y, prior_heading, payload, " TOPOMAP_RESULT_COLUMNS
                ", global_candidates FROM frames WHERE map = ? AND log_id > ? "
                "ORDER BY log_id"));
  s->Bind(1, map.value()).Bind(2, after);
  std::vector<engine::LoggedFrame> out;
  while (true) {
    TOPOMAP_ASSIGN_OR_RETURN(const bool row, s->Step());
    if (!row) break;
    engine::LoggedFrame f;
    f.log_id = s->ColumnInt(0);
    f.frame.map = map;
    f.frame.vehicle = VehicleId(s->ColumnText(1));
    f.frame.sequence = s->ColumnInt(2);
    f.frame.timestamp_us = s->ColumnInt(3);
    if (!s->IsNull(4)) {
      f.frame.pose_prior =
          Pose2d{s->ColumnDouble(4), s->ColumnDouble(5), s->ColumnDouble(6)};
    }
    if (s->IsNull(7)) {
      return absl::DataLossError(
          absl::StrCat("frame log id ", f.log_id, " of map ", map.value(),
                       " is after the checkpoint but has no payload"));
    }
    absl::StatusOr<std::vector<engine::SensorObservation>> obs =
        DecodeFramePayload(s->ColumnBlob(7));
    if (!obs.ok()) {
      return absl::DataLossError(absl::StrCat("frame log id ", f.log_id, ": ",
                                              obs.status().message()));
    }
    f.frame.observations = *std::move(obs);
    f.result = ReadResult(*s, 8, f.frame.sequence);
    constexpr int kCandidatesColumn = 8 + kResultColumns;
    if (!s->IsNull(kCandidatesColumn)) {
      absl::StatusOr<engine::GlobalCandidates> candidates =
          DecodeGlobalCandidates(s->ColumnBlob(kCandidatesColumn));
      if (!candidates.ok()) {
        return absl::DataLossError(absl::StrCat("frame log id ", f.log_id, ": ",
                                                candidates.status().message()));
      }
      f.frame.global_candidates = *std::move(candidates);
    }
    f.result.timestamp_us = f.frame.timestamp_us;
    f.frame.run = f.result.run;
    f.frame.content_digest = f.result.content_digest;
    out.push_back(std::move(f));
  }
  return out;
}

template <typename Db>
absl::Status DropPayloads(Db& db, const MapId& map, int64_t after,
                          int64_t through) {
  TOPOMAP_ASSIGN_OR_RETURN(
      auto s, db.Cached("UPDATE frames SET payload = NULL, global_candidates = "
                        "NULL WHERE map = ? AND log_id > ? AND log_id <= ? AND "
                        "payload IS NOT NULL"));
  s->Bind(1, map.value()).Bind(2, after).Bind(3, through);
  return s->Run();
}

// The two connection types the row code runs on.
#define TOPOMAP_FRAME_LOG_INSTANTIATE(Db)                                   \
  template absl::StatusOr<int64_t> InsertFrame<Db>(                         \
      Db&, const MapId&, const engine::FrameInput&,                         \
      const std::vector<engine::Perception>&, const engine::IngestResult&); \
  template absl::StatusOr<                                                  \
      std::vector<std::pair<VehicleId, engine::IngestResult>>>              \
  ReadHistory<Db>(Db&, const MapId&, int64_t);                              \
  template absl::StatusOr<std::vector<engine::LoggedFrame>> ReadReplay<Db>( \
      Db&, const MapId&, int64_t);                                          \
  template absl::Status DropPayloads<Db>(Db&, const MapId&, int64_t, int64_t);
TOPOMAP_FRAME_LOG_INSTANTIATE(Database)
TOPOMAP_FRAME_LOG_INSTANTIATE(PgDatabase)
#undef TOPOMAP_FRAME_LOG_INSTANTIATE

}  // namespace topomap::storage
