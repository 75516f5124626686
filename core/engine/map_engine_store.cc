// MapEngine and its store: opening the maps it holds, checkpoints, going
// back to what it holds after a failed write, and the read lock that waits
// for the write in flight. The write itself is in Commit (map_engine.cc).
#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "core/engine/map_engine.h"

namespace topomap::engine {

namespace {

// Results are compared on what a client sees; doubles exactly, since the
// replay runs the same deterministic code.
bool SameResult(const IngestResult& a, const IngestResult& b) {
  auto same_pose = [](const Pose2d& p, const Pose2d& q) {
    return p.x == q.x && p.y == q.y && p.heading == q.heading;
  };
  return a.sequence == b.sequence && a.placed == b.placed &&
         same_pose(a.odometry_pose, b.odometry_pose) &&
         same_pose(a.corrected_pose, b.corrected_pose) &&
         a.localized == b.localized && a.nodes_added == b.nodes_added &&
         a.nodes_removed == b.nodes_removed && a.node_count == b.node_count &&
         a.place == b.place && a.revisit == b.revisit;
}

}  // namespace

absl::StatusOr<std::unique_ptr<MapState>> MapEngine::Rebuild(
    const StoredMap& stored, OpenSummary* summary, int64_t* last_log_id) const {
  std::unique_ptr<MapState> state;
  if (stored.checkpoint) {
    TOPOMAP_ASSIGN_OR_RETURN(state, MapState::FromSnapshot(*stored.checkpoint));
  } else {
    TOPOMAP_ASSIGN_OR_RETURN(state,
                             MapState::Create(stored.id, stored.options));
  }
  for (const SensorConfig& config : stored.sensors) {
    if (state->sensor(config.id) == nullptr) {
      TOPOMAP_RETURN_IF_ERROR(state->AddSensor(config));
    }
  }
  for (const auto& [vehicle, result] : stored.history) {
    state->RestoreFrameResult(vehicle, result);
  }
  *last_log_id = stored.checkpoint_log_id;
  for (const LoggedFrame& logged : stored.replay) {
    std::vector<Perception> perceptions;
    for (const SensorObservation& obs : logged.frame.observations) {
      const SensorMap* s = state->sensor(obs.sensor);
      if (s == nullptr) {
        return absl::DataLossError(absl::StrCat(
            "map '", stored.id.value(), "': logged frame ", logged.log_id,
            " names unknown sensor '", obs.sensor.value(), "'"));
      }
      TOPOMAP_ASSIGN_OR_RETURN(Perception p, s->pipeline->Perceive(obs));
      perceptions.push_back(std::move(p));
    }
    TOPOMAP_ASSIGN_OR_RETURN(IngestResult result,
                             state->Apply(logged.frame, perceptions, nullptr));
    if (summary != nullptr) {
      ++summary->frames_replayed;
      if (!SameResult(result, logged.result)) ++summary->replay_mismatches;
    }
    *last_log_id = logged.log_id;
  }
  return state;
}

absl::StatusOr<OpenSummary> MapEngine::Open() {
  if (store_ == nullptr) {
    return absl::FailedPreconditionError("the engine has no store to open");
  }
  TOPOMAP_ASSIGN_OR_RETURN(std::vector<MapId> ids, store_->ListMaps());
  OpenSummary summary;
  for (const MapId& id : ids) {
    // One bad map must not keep the others (or the server) down.
    auto load = [&]() -> absl::StatusOr<std::shared_ptr<Slot>> {
      TOPOMAP_ASSIGN_OR_RETURN(StoredMap stored, store_->LoadMap(id));
      auto slot = std::make_shared<Slot>();
      OpenSummary counts;
      TOPOMAP_ASSIGN_OR_RETURN(slot->state,
                               Rebuild(stored, &counts, &slot->last_log_id));
      slot->frames_since_checkpoint = static_cast<int>(stored.replay.size());
      // The checkpoint loaded is what the changes of the replayed frames
      // are relative to (MapState::FromSnapshot).
      summary.frames_replayed += counts.frames_replayed;
      summary.replay_mismatches += counts.replay_mismatches;
      return slot;
    };
    absl::StatusOr<std::shared_ptr<Slot>> slot = load();
    std::lock_guard lock(mu_);
    if (!slot.ok()) {
      unavailable_[id] = slot.status();
      summary.unavailable.emplace_back(id, slot.status());
      continue;
    }
    PublishPipelines(**slot);
    maps_[id] = *std::move(slot);
    ++summary.maps;
  }
  return summary;
}

absl::Status MapEngine::LoadMap(const MapId& id) {
  if (store_ == nullptr) {
    return absl::FailedPreconditionError(
        "the engine has no store to load from");
  }
  {
    std::lock_guard lock(mu_);
    if (maps_.count(id) != 0) {
      return absl::AlreadyExistsError(
          absl::StrCat("map '", id.value(), "' is loaded already"));
    }
  }
  // Read and replayed outside the registry's lock: other maps go on.
  TOPOMAP_ASSIGN_OR_RETURN(StoredMap stored, store_->LoadMap(id));
  auto slot = std::make_shared<Slot>();
  TOPOMAP_ASSIGN_OR_RETURN(slot->state,
                           Rebuild(stored, nullptr, &slot->last_log_id));
  slot->frames_since_checkpoint = static_cast<int>(stored.replay.size());
  PublishPipelines(*slot);
  std::lock_guard lock(mu_);
  if (!maps_.emplace(id, std::move(slot)).second) {
    return absl::AlreadyExistsError(
        absl::StrCat("map '", id.value(), "' is loaded already"));
  }
  unavailable_.erase(id);
  return absl::OkStatus();
}

absl::Status MapEngine::UnloadMap(const MapId& id) {
  std::shared_ptr<Slot> slot;
  {
    std::lock_guard lock(mu_);
    auto it = maps_.find(id);
    if (it == maps_.end()) return NoMap(id);
    slot = it->second;
    maps_.erase(it);  // later calls find no map
  }
  // Writers in flight on this map finish first; callers already holding
  // the slot then see NotFound.
  {
    std::unique_lock map_lock(slot->mu);
    std::lock_guard store_lock(slot->store_mu);
    slot->state.reset();
    PublishPipelines(*slot);
  }
  StopIndexBuild(*slot);  // it sees the flag, and the map gone
  return absl::OkStatus();
}

std::vector<std::pair<MapId, absl::Status>> MapEngine::UnavailableMaps() const {
  std::lock_guard lock(mu_);
  return {unavailable_.begin(), unavailable_.end()};
}

MapCheckpoint MapEngine::TakeCheckpointLocked(Slot& slot) const {
  MapCheckpoint checkpoint = slot.state->TakeCheckpoint(
      slot.full_checkpoint_next, options_.checkpoint_delta_max_share);
  slot.full_checkpoint_next = false;
  slot.frames_since_checkpoint = 0;
  return checkpoint;
}

absl::Status MapEngine::WriteCheckpoint(Slot& slot,
                                        const MapCheckpoint& checkpoint,
                                        int64_t through_log_id) const {
  absl::Status s =
      checkpoint.full
          ? store_->WriteCheckpoint(*checkpoint.full, through_log_id)
          : store_->WriteCheckpointDelta(checkpoint.delta, through_log_id);
  if (!s.ok()) {
    // The changes it carried are forgotten by the state, and the store may
    // or may not hold them (an I/O error): the next checkpoint, on the
    // next frame, rewrites the whole map. The frames are durable already;
    // a failed checkpoint costs only a longer replay.
    slot.full_checkpoint_next = true;
    slot.frames_since_checkpoint = options_.checkpoint_every_frames;
  }
  return s;
}

void MapEngine::RecoverLocked(Slot& slot) const {
  slot.store_failed = false;
  absl::StatusOr<StoredMap> stored = store_->LoadMap(slot.state->id());
  int64_t last = 0;
  absl::StatusOr<std::unique_ptr<MapState>> state =
      stored.ok() ? Rebuild(*stored, nullptr, &last)
                  : absl::StatusOr<std::unique_ptr<MapState>>(stored.status());
  if (!state.ok()) {
    slot.diverged = true;
    return;
  }
  slot.state = *std::move(state);
  PublishPipelines(slot);
  slot.last_log_id = last;
  slot.frames_since_checkpoint = static_cast<int>(stored->replay.size());
}

void MapEngine::SettleLocked(Slot& slot) const {
  std::lock_guard store_lock(slot.store_mu);
  if (slot.store_failed) RecoverLocked(slot);
}

absl::StatusOr<std::shared_lock<std::shared_mutex>> MapEngine::ReadLock(
    Slot& slot, const MapId& id) const {
  for (;;) {
    std::shared_lock lock(slot.mu);
    if (slot.state == nullptr) return NoMap(id);
    {
      // The write of the last frame applied may still be in flight.
      std::lock_guard store_lock(slot.store_mu);
      if (!slot.store_failed) return lock;
    }
    lock.unlock();
    std::unique_lock unique(slot.mu);
    if (slot.state == nullptr) return NoMap(id);
    SettleLocked(slot);
  }
}

absl::Status MapEngine::CheckpointAll() {
  if (store_ == nullptr) return absl::OkStatus();
  absl::Status first;
  std::vector<std::shared_ptr<Slot>> slots;
  {
    std::lock_guard lock(mu_);
    for (const auto& [id, slot] : maps_) slots.push_back(slot);
  }
  for (const auto& slot : slots) {
    std::unique_lock lock(slot->mu);
    if (slot->state == nullptr) continue;
    std::lock_guard store_lock(slot->store_mu);
    if (slot->store_failed) RecoverLocked(*slot);
    if (slot->diverged || slot->frames_since_checkpoint == 0) continue;
    const MapCheckpoint checkpoint = TakeCheckpointLocked(*slot);
    lock.unlock();  // written without the map's lock, in store order
    absl::Status s = WriteCheckpoint(*slot, checkpoint, slot->last_log_id);
    if (first.ok()) first = s;
  }
  return first;
}

}  // namespace topomap::engine
