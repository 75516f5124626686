#include "core/engine/map_engine.h"

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"

namespace topomap::engine {

absl::Status EngineOptions::Validate() const {
  if (checkpoint_every_frames < 1) {
    return absl::InvalidArgumentError("checkpoint_every_frames must be >= 1");
  }
  return absl::OkStatus();
}

MapEngine::MapEngine(MapStore* store, const EngineOptions& options)
    : store_(store), options_(options) {}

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
    TOPOMAP_ASSIGN_OR_RETURN(StoredMap stored, store_->LoadMap(id));
    auto slot = std::make_shared<Slot>();
    TOPOMAP_ASSIGN_OR_RETURN(slot->state,
                             Rebuild(stored, &summary, &slot->last_log_id));
    slot->frames_since_checkpoint = static_cast<int>(stored.replay.size());
    PublishPipelines(*slot);
    std::lock_guard lock(mu_);
    maps_[id] = std::move(slot);
    ++summary.maps;
  }
  return summary;
}

absl::Status MapEngine::CheckpointLocked(Slot& slot) {
  TOPOMAP_RETURN_IF_ERROR(
      store_->WriteCheckpoint(slot.state->Export(), slot.last_log_id));
  slot.frames_since_checkpoint = 0;
  return absl::OkStatus();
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
    if (slot->state == nullptr || slot->diverged ||
        slot->frames_since_checkpoint == 0) {
      continue;
    }
    absl::Status s = CheckpointLocked(*slot);
    if (first.ok()) first = s;
  }
  return first;
}

namespace {

absl::Status NoMap(const MapId& id) {
  return absl::NotFoundError(absl::StrCat("no map '", id.value(), "'"));
}

}  // namespace

absl::StatusOr<std::shared_ptr<MapEngine::Slot>> MapEngine::Find(
    const MapId& id) const {
  std::lock_guard lock(mu_);
  auto it = maps_.find(id);
  if (it == maps_.end()) return NoMap(id);
  return it->second;
}

void MapEngine::PublishPipelines(Slot& slot) {
  std::map<SensorId, std::shared_ptr<const SensorPipeline>> pipelines;
  if (slot.state != nullptr) {
    for (const auto& sensor : slot.state->sensors()) {
      pipelines[sensor->config.id] = sensor->pipeline;
    }
  }
  std::lock_guard lock(slot.pipelines_mu);
  slot.pipelines = std::move(pipelines);
  slot.live = slot.state != nullptr;
}

absl::Status MapEngine::CreateMap(const MapId& id, const MapOptions& options) {
  TOPOMAP_ASSIGN_OR_RETURN(auto state, MapState::Create(id, options));
  std::lock_guard lock(mu_);
  if (maps_.count(id) != 0) {
    return absl::AlreadyExistsError(
        absl::StrCat("map '", id.value(), "' already exists"));
  }
  if (store_ != nullptr)
    TOPOMAP_RETURN_IF_ERROR(store_->CreateMap(id, options));
  auto slot = std::make_shared<Slot>();
  slot->state = std::move(state);
  PublishPipelines(*slot);
  maps_.emplace(id, std::move(slot));
  return absl::OkStatus();
}

absl::Status MapEngine::DeleteMap(const MapId& id) {
  std::lock_guard lock(mu_);
  auto it = maps_.find(id);
  if (it == maps_.end()) return NoMap(id);
  // A reference of our own: erase() below drops the registry's, and the
  // slot's mutex must outlive map_lock (declared after, so unlocked first).
  const std::shared_ptr<Slot> slot = it->second;
  // Writers in flight on this map finish first; later ones find no map.
  std::unique_lock map_lock(slot->mu);
  if (store_ != nullptr) TOPOMAP_RETURN_IF_ERROR(store_->DeleteMap(id));
  slot->state.reset();  // callers already holding the slot see NotFound
  PublishPipelines(*slot);
  maps_.erase(it);
  return absl::OkStatus();
}

absl::Status MapEngine::AddSensor(const MapId& id, const SensorConfig& config) {
  TOPOMAP_ASSIGN_OR_RETURN(auto slot, Find(id));
  std::unique_lock lock(slot->mu);
  if (slot->state == nullptr) return NoMap(id);
  TOPOMAP_RETURN_IF_ERROR(config.Validate());
  if (slot->state->sensor(config.id) != nullptr) {
    return absl::AlreadyExistsError(absl::StrCat(
        "map '", id.value(), "' already has sensor '", config.id.value(), "'"));
  }
  if (store_ != nullptr) TOPOMAP_RETURN_IF_ERROR(store_->AddSensor(id, config));
  absl::Status added = slot->state->AddSensor(config);
  PublishPipelines(*slot);
  return added;
}

std::vector<MapId> MapEngine::ListMaps() const {
  std::lock_guard lock(mu_);
  std::vector<MapId> ids;
  for (const auto& [id, slot] : maps_) ids.push_back(id);
  return ids;
}

absl::StatusOr<MapInfo> MapEngine::Describe(const MapId& id) const {
  TOPOMAP_ASSIGN_OR_RETURN(auto slot, Find(id));
  std::shared_lock lock(slot->mu);
  if (slot->state == nullptr) return NoMap(id);
  return slot->state->Describe();
}

absl::StatusOr<std::vector<Perception>> MapEngine::Perceive(
    const Slot& slot, const MapId& id,
    const std::vector<SensorObservation>& observations) const {
  if (observations.empty()) {
    return absl::InvalidArgumentError(
        "no observations: send an image or "
        "descriptors for at least one sensor");
  }
  std::vector<std::shared_ptr<const SensorPipeline>> pipelines;
  {
    // Not the map's lock: the update in progress is not waited for.
    std::lock_guard lock(slot.pipelines_mu);
    if (!slot.live) return NoMap(id);  // deleted since it was found
    for (const SensorObservation& obs : observations) {
      auto it = slot.pipelines.find(obs.sensor);
      if (it == slot.pipelines.end()) {
        return absl::NotFoundError(absl::StrCat(
            "map '", id.value(), "' has no sensor '", obs.sensor.value(), "'"));
      }
      pipelines.push_back(it->second);
    }
  }
  // Decoding and SIFT: the costly part, outside the map's lock, so that
  // vehicles of one map extract features in parallel.
  std::vector<Perception> perceptions;
  for (size_t i = 0; i < observations.size(); ++i) {
    TOPOMAP_ASSIGN_OR_RETURN(Perception p,
                             pipelines[i]->Perceive(observations[i]));
    for (const Perception& q : perceptions) {
      if (q.sensor == p.sensor) {
        return absl::InvalidArgumentError(absl::StrCat(
            "sensor '", p.sensor.value(), "' appears twice in one frame"));
      }
    }
    perceptions.push_back(std::move(p));
  }
  return perceptions;
}

namespace {

// The stored result of (vehicle, sequence), marked as a duplicate, if that
// frame was already ingested.
std::optional<IngestResult> StoredResult(const MapState& state,
                                         const FrameInput& frame) {
  auto it = state.vehicles().find(frame.vehicle);
  if (it == state.vehicles().end()) return std::nullopt;
  const IngestResult* r = it->second.FindFrame(frame.sequence);
  if (r == nullptr) return std::nullopt;
  IngestResult copy = *r;
  copy.duplicate = true;
  return copy;
}

}  // namespace

absl::StatusOr<IngestResult> MapEngine::Ingest(const FrameInput& frame,
                                               FrameChanges* changes) {
  TOPOMAP_ASSIGN_OR_RETURN(PreparedFrame prepared, Prepare(frame));
  return Commit(std::move(prepared), changes);
}

absl::StatusOr<MapEngine::PreparedFrame> MapEngine::Prepare(
    FrameInput frame) const {
  if (frame.vehicle.value().empty()) {
    return absl::InvalidArgumentError("vehicle id must not be empty");
  }
  if (frame.sequence < 0) {
    return absl::InvalidArgumentError("sequence number must be >= 0");
  }
  PreparedFrame prepared;
  TOPOMAP_ASSIGN_OR_RETURN(prepared.slot_, Find(frame.map));
  prepared.frame_ = std::move(frame);
  const FrameInput& f = prepared.frame_;
  {
    // A retry is answered from the trajectory without extracting anything,
    // if the map is free to look: waiting for the update in progress would
    // keep this frame's SIFT from overlapping it (Commit checks again).
    std::shared_lock lock(prepared.slot_->mu, std::try_to_lock);
    if (lock.owns_lock()) {
      if (prepared.slot_->state == nullptr) return NoMap(f.map);
      prepared.stored_ = StoredResult(*prepared.slot_->state, f);
      if (prepared.stored_) return prepared;
    }
  }
  TOPOMAP_ASSIGN_OR_RETURN(prepared.perceptions_,
                           Perceive(*prepared.slot_, f.map, f.observations));
  return prepared;
}

absl::StatusOr<IngestResult> MapEngine::Commit(
    PreparedFrame prepared, FrameChanges* changes,
    const StillWanted& still_wanted) {
  if (prepared.slot_ == nullptr) {
    return absl::FailedPreconditionError("the frame was not prepared");
  }
  if (prepared.stored_) return *prepared.stored_;
  Slot* const slot = prepared.slot_.get();
  const FrameInput& frame = prepared.frame_;
  const std::vector<Perception>& perceptions = prepared.perceptions_;
  std::unique_lock lock(slot->mu);
  if (slot->state == nullptr) return NoMap(frame.map);
  // Sent twice while the first was being applied.
  if (auto r = StoredResult(*slot->state, frame)) return *r;
  auto it = slot->state->vehicles().find(frame.vehicle);
  if (it != slot->state->vehicles().end() &&
      frame.sequence <= it->second.last_sequence) {
    return absl::FailedPreconditionError(absl::StrCat(
        "vehicle '", frame.vehicle.value(), "' sent sequence ", frame.sequence,
        " after ", it->second.last_sequence, "; frames must arrive in order"));
  }
  if (still_wanted) TOPOMAP_RETURN_IF_ERROR(still_wanted());
  if (slot->diverged) {
    return absl::UnavailableError(absl::StrCat(
        "map '", frame.map.value(),
        "' lost contact with its store and is read-only until a restart"));
  }
  FrameChanges local_changes;
  if (changes == nullptr) changes = &local_changes;
  absl::StatusOr<IngestResult> result =
      slot->state->Apply(frame, perceptions, changes);
  absl::Status committed = result.status();
  if (store_ != nullptr && result.ok()) {
    absl::StatusOr<int64_t> log_id =
        store_->CommitFrame(frame.map, frame, perceptions, *result);
    committed = log_id.status();
    if (log_id.ok()) slot->last_log_id = *log_id;
  }
  if (!committed.ok()) {
    // The memory is ahead of what is durable (or Apply stopped half-way):
    // go back to the store's state, so that nothing unacknowledged stays.
    if (store_ != nullptr) {
      absl::StatusOr<StoredMap> stored = store_->LoadMap(frame.map);
      int64_t last = 0;
      absl::StatusOr<std::unique_ptr<MapState>> state =
          stored.ok()
              ? Rebuild(*stored, nullptr, &last)
              : absl::StatusOr<std::unique_ptr<MapState>>(stored.status());
      if (state.ok()) {
        slot->state = *std::move(state);
        PublishPipelines(*slot);
        slot->last_log_id = last;
        slot->frames_since_checkpoint = static_cast<int>(stored->replay.size());
      } else {
        slot->diverged = true;
      }
    }
    return committed;
  }
  if (store_ != nullptr &&
      ++slot->frames_since_checkpoint >= options_.checkpoint_every_frames) {
    // The frame is durable already; a failed checkpoint is retried on the
    // next frame and costs only a longer replay.
    CheckpointLocked(*slot).IgnoreError();
  }
  if (listener_) listener_(frame.map, frame.vehicle, *result, *changes);
  return result;
}

absl::StatusOr<LocalizeResult> MapEngine::Localize(
    const LocalizeRequest& request) const {
  TOPOMAP_ASSIGN_OR_RETURN(auto slot, Find(request.map));
  TOPOMAP_ASSIGN_OR_RETURN(std::vector<Perception> perceptions,
                           Perceive(*slot, request.map, request.observations));
  std::shared_lock lock(slot->mu);
  if (slot->state == nullptr) return NoMap(request.map);
  return slot->state->Localize(perceptions, request.heading_prior);
}

absl::StatusOr<planning::PathResult> MapEngine::Plan(
    const PlanRequest& request) const {
  TOPOMAP_ASSIGN_OR_RETURN(auto slot, Find(request.map));
  // A visual goal (or start) is the place nearest to where it localises.
  PlanRequest resolved = request;
  for (PathEndpoint* e : {&resolved.from, &resolved.to}) {
    if (e->kind != PathEndpoint::Kind::kVisual) continue;
    LocalizeRequest look;
    look.map = request.map;
    look.observations = std::move(e->observations);
    TOPOMAP_ASSIGN_OR_RETURN(LocalizeResult fix, Localize(look));
    if (!fix.nearest_place) {
      return absl::FailedPreconditionError(
          absl::StrCat("map '", request.map.value(), "' has no places yet"));
    }
    *e = PathEndpoint::AtPlace(*fix.nearest_place);
  }
  std::shared_lock lock(slot->mu);
  if (slot->state == nullptr) return NoMap(request.map);
  return slot->state->Plan(resolved);
}

absl::Status MapEngine::Read(
    const MapId& id, const std::function<void(const MapState&)>& reader) const {
  TOPOMAP_ASSIGN_OR_RETURN(auto slot, Find(id));
  std::shared_lock lock(slot->mu);
  if (slot->state == nullptr) return NoMap(id);
  reader(*slot->state);
  return absl::OkStatus();
}

}  // namespace topomap::engine
