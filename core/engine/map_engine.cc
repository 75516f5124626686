#include "core/engine/map_engine.h"

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "core/engine/frame_digest.h"

namespace topomap::engine {

absl::Status EngineOptions::Validate() const {
  if (checkpoint_every_frames < 1) {
    return absl::InvalidArgumentError("checkpoint_every_frames must be >= 1");
  }
  if (!(checkpoint_delta_max_share >= 0.0 &&
        checkpoint_delta_max_share <= 1.0)) {
    return absl::InvalidArgumentError(
        "checkpoint_delta_max_share must be in [0, 1]");
  }
  if (max_sensors_per_map < 1) {
    return absl::InvalidArgumentError("max_sensors_per_map must be >= 1");
  }
  if (perception_memory_bytes < 1) {
    return absl::InvalidArgumentError("perception_memory_bytes must be >= 1");
  }
  return absl::OkStatus();
}

MapEngine::MapEngine(MapStore* store, const EngineOptions& options)
    : store_(store),
      options_(options),
      perception_budget_(options.perception_memory_bytes,
                         "the perception memory budget") {}

absl::Status MapEngine::NoMap(const MapId& id) {
  return absl::NotFoundError(absl::StrCat("no map '", id.value(), "'"));
}

absl::StatusOr<std::shared_ptr<MapEngine::Slot>> MapEngine::Find(
    const MapId& id) const {
  std::lock_guard lock(mu_);
  auto it = maps_.find(id);
  if (it == maps_.end()) {
    if (auto bad = unavailable_.find(id); bad != unavailable_.end()) {
      return Unloadable(id, bad->second);
    }
    return NoMap(id);
  }
  return it->second;
}

absl::Status MapEngine::Unloadable(const MapId& id, const absl::Status& why) {
  return absl::FailedPreconditionError(
      absl::StrCat("map '", id.value(), "' failed to load at start-up (",
                   absl::StatusCodeToString(why.code()), ": ", why.message(),
                   "); restore it from a backup or delete it"));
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

absl::Status MapEngine::CreateMap(const MapId& id, const MapOptions& options,
                                  const std::vector<SensorConfig>& sensors) {
  if (static_cast<int>(sensors.size()) > options_.max_sensors_per_map) {
    return absl::InvalidArgumentError(
        absl::StrCat(sensors.size(), " sensors; a map has at most ",
                     options_.max_sensors_per_map));
  }
  TOPOMAP_ASSIGN_OR_RETURN(auto state, MapState::Create(id, options));
  // Every sensor is checked (MapState::AddSensor refuses a duplicate id)
  // before anything is stored.
  for (const SensorConfig& c : sensors) {
    TOPOMAP_RETURN_IF_ERROR(c.Validate());
    if (state->sensor(c.id) != nullptr) {
      return absl::InvalidArgumentError(
          absl::StrCat("sensor '", c.id.value(), "' is given twice"));
    }
    TOPOMAP_RETURN_IF_ERROR(state->AddSensor(c));
  }
  std::lock_guard lock(mu_);
  if (maps_.count(id) != 0) {
    return absl::AlreadyExistsError(
        absl::StrCat("map '", id.value(), "' already exists"));
  }
  if (auto bad = unavailable_.find(id); bad != unavailable_.end()) {
    return absl::AlreadyExistsError(Unloadable(id, bad->second).message());
  }
  if (store_ != nullptr) {
    TOPOMAP_RETURN_IF_ERROR(store_->CreateMapWithSensors(id, options, sensors));
  }
  auto slot = std::make_shared<Slot>();
  slot->state = std::move(state);
  PublishPipelines(*slot);
  maps_.emplace(id, std::move(slot));
  return absl::OkStatus();
}

absl::Status MapEngine::DeleteMap(const MapId& id) {
  std::lock_guard lock(mu_);
  auto it = maps_.find(id);
  if (it == maps_.end()) {
    // A map that failed to load is only in the store: delete it there.
    if (unavailable_.count(id) == 0) return NoMap(id);
    if (store_ != nullptr) TOPOMAP_RETURN_IF_ERROR(store_->DeleteMap(id));
    unavailable_.erase(id);
    return absl::OkStatus();
  }
  // A reference of our own: erase() below drops the registry's, and the
  // slot's mutex must outlive map_lock (declared after, so unlocked first).
  const std::shared_ptr<Slot> slot = it->second;
  // Writers in flight on this map finish first; later ones find no map.
  std::unique_lock map_lock(slot->mu);
  std::unique_lock store_lock(slot->store_mu);  // after the write in flight
  if (store_ != nullptr) TOPOMAP_RETURN_IF_ERROR(store_->DeleteMap(id));
  slot->state.reset();  // callers already holding the slot see NotFound
  PublishPipelines(*slot);
  maps_.erase(it);
  store_lock.unlock();
  map_lock.unlock();
  // A build in flight sees the flag within one insertion, and the map gone.
  StopIndexBuild(*slot);
  return absl::OkStatus();
}

absl::Status MapEngine::AddSensor(const MapId& id, const SensorConfig& config) {
  TOPOMAP_ASSIGN_OR_RETURN(auto slot, Find(id));
  std::unique_lock lock(slot->mu);
  if (slot->state == nullptr) return NoMap(id);
  std::lock_guard store_lock(slot->store_mu);  // after the write in flight
  if (slot->store_failed) RecoverLocked(*slot);
  TOPOMAP_RETURN_IF_ERROR(config.Validate());
  if (slot->state->sensor(config.id) != nullptr) {
    return absl::AlreadyExistsError(absl::StrCat(
        "map '", id.value(), "' already has sensor '", config.id.value(), "'"));
  }
  if (static_cast<int>(slot->state->sensors().size()) >=
      options_.max_sensors_per_map) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "map '", id.value(), "' has ", options_.max_sensors_per_map,
        " sensors, the most a map may have"));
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
  TOPOMAP_ASSIGN_OR_RETURN(auto lock, ReadLock(*slot, id));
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
    TOPOMAP_ASSIGN_OR_RETURN(
        Perception p,
        pipelines[i]->Perceive(observations[i], &perception_budget_));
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

// The stored result of (vehicle, run, sequence), marked as a duplicate, if
// that frame was already ingested; FailedPrecondition if another frame was
// (its digest differs: a vehicle that counts from 0 again after a reboot).
// A frame logged before digests existed has none and counts as the same.
absl::StatusOr<std::optional<IngestResult>> StoredResult(
    const MapState& state, const FrameInput& frame) {
  auto it = state.vehicles().find(frame.vehicle);
  if (it == state.vehicles().end()) return std::nullopt;
  const IngestResult* r = it->second.FindFrame(frame.run, frame.sequence);
  if (r == nullptr) return std::nullopt;
  if (r->content_digest.has_value() && frame.content_digest.has_value() &&
      *r->content_digest != *frame.content_digest) {
    return absl::FailedPreconditionError(absl::StrCat(
        "sequence ", frame.sequence, " of ", frame.vehicle.value(),
        frame.run != 0 ? absl::StrCat(" in run ", frame.run) : "",
        " was already used for a different frame; start a new run (Frame.run ",
        it->second.last_run + 1, ") if the vehicle counts from 0 again"));
  }
  std::optional<IngestResult> copy = *r;
  copy->duplicate = true;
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
  if (frame.run < 0) return absl::InvalidArgumentError("run must be >= 0");
  // What tells a resend from another frame under the same sequence.
  frame.content_digest = FrameDigest(frame.observations);
  frame.global_candidates.reset();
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
      absl::StatusOr<std::optional<IngestResult>> stored =
          StoredResult(*prepared.slot_->state, f);
      if (!stored.ok() || stored->has_value()) {
        // Answered only once durable: its write may be in flight. If that
        // failed, Commit recovers and decides.
        std::lock_guard store_lock(prepared.slot_->store_mu);
        if (!prepared.slot_->store_failed) {
          if (!stored.ok()) return stored.status();
          prepared.stored_ = *std::move(stored);
          return prepared;
        }
      }
    }
  }
  TOPOMAP_ASSIGN_OR_RETURN(prepared.perceptions_,
                           Perceive(*prepared.slot_, f.map, f.observations));
  // A new or lost vehicle is searched for through the global index here,
  // under the reader lock, and Apply scores the cells found: the frame
  // carries them, so a replay scores the same cells without an index
  // (docs/ARCHITECTURE.md, "Global search").
  // A tracked vehicle's frame, the common case, does not wait for the
  // update in progress to find out that it needs no search.
  bool tracked = false;
  {
    std::lock_guard lock(prepared.slot_->pipelines_mu);
    tracked = prepared.slot_->tracked.contains(f.vehicle);
  }
  if (!tracked && !f.pose_prior) {
    bool index_wanted = false;
    {
      std::shared_lock lock(prepared.slot_->mu);
      if (prepared.slot_->state == nullptr) return NoMap(f.map);
      prepared.frame_.global_candidates = prepared.slot_->state->SearchGlobally(
          f, prepared.perceptions_, &index_wanted);
    }
    // Without its index this frame is scanned exactly in Apply; the index
    // is built off the lock for the frames after it.
    if (index_wanted) StartIndexBuild(*prepared.slot_, f.map);
  }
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
  // A loop closure's solve moves the map under a hold of the lock of its
  // own: readers and the other vehicles wait for the move or for this
  // frame, never for both. Only the frame that finds a solve due takes the
  // lock twice.
  if (!slot->store_failed && !slot->diverged && slot->state->LoopClosureDue()) {
    std::optional<LoopCloser::Outcome> spent =
        slot->state->CloseLoopsBeforeFrame();
    lock.unlock();
    spent.reset();  // the old grids and the moves, freed off the lock
    lock.lock();
    if (slot->state == nullptr) return NoMap(frame.map);
  }
  // Frames applied after a failed write are gone from the store: back to
  // what it holds before anything else.
  if (slot->store_failed) SettleLocked(*slot);
  // Sent twice while the first was being applied or written: answered once
  // that write is done (and if it failed, applied afresh).
  {
    absl::StatusOr<std::optional<IngestResult>> stored =
        StoredResult(*slot->state, frame);
    if (!stored.ok() || stored->has_value()) {
      SettleLocked(*slot);
      TOPOMAP_ASSIGN_OR_RETURN(std::optional<IngestResult> again,
                               StoredResult(*slot->state, frame));
      if (again) return *again;
    }
  }
  auto it = slot->state->vehicles().find(frame.vehicle);
  if (it != slot->state->vehicles().end()) {
    const VehicleState& v = it->second;
    if (frame.run < v.last_run) {
      return absl::FailedPreconditionError(absl::StrCat(
          "vehicle '", frame.vehicle.value(), "' sent a frame of run ",
          frame.run, " after run ", v.last_run, "; runs must not go back"));
    }
    if (frame.run == v.last_run && frame.sequence <= v.last_sequence) {
      return absl::FailedPreconditionError(absl::StrCat(
          "vehicle '", frame.vehicle.value(), "' sent sequence ",
          frame.sequence, " after ", v.last_sequence,
          frame.run != 0 ? absl::StrCat(" in run ", frame.run) : "",
          "; frames must arrive in order (start a new run, Frame.run ",
          v.last_run + 1, ", if the vehicle counts from 0 again)"));
    }
  }
  if (still_wanted) TOPOMAP_RETURN_IF_ERROR(still_wanted());
  if (slot->diverged) {
    return absl::UnavailableError(absl::StrCat(
        "map '", frame.map.value(),
        "' lost contact with its store and is read-only until a restart"));
  }
  FrameChanges local_changes;
  if (changes == nullptr) changes = &local_changes;
  // A loop closure's solve that this frame starts copies the graph and the
  // cells after the frame's hold, under reader-lock holds of their own
  // (CopyForLoopClosure below).
  slot->state->SetLoopClosureCopiesDeferred(true);
  absl::StatusOr<IngestResult> result =
      slot->state->Apply(frame, perceptions, changes);
  const bool copy_wanted = result.ok() && slot->state->LoopClosureCopyPending();
  if (result.ok()) {
    const bool tracked = slot->state->Tracked(frame.vehicle);
    std::lock_guard pipelines_lock(slot->pipelines_mu);
    if (tracked) {
      slot->tracked.insert(frame.vehicle);
    } else {
      slot->tracked.erase(frame.vehicle);
    }
  }
  if (store_ == nullptr) {
    if (result.ok() && listener_) {
      listener_(frame.map, frame.vehicle, *result, *changes);
    }
    lock.unlock();
    if (copy_wanted) CopyForLoopClosure(*slot);
    return result;
  }
  // Writes go in apply order: this one after the previous frame's.
  std::unique_lock store_lock(slot->store_mu);
  if (!result.ok()) {
    // Apply may have stopped half-way: nothing of it may stay.
    RecoverLocked(*slot);
    return result.status();
  }
  // Every so many frames the state is checkpointed: what changed since the
  // last checkpoint is copied now, under the map's lock, and written after
  // this frame, without it.
  std::optional<MapCheckpoint> checkpoint;
  if (++slot->frames_since_checkpoint >= options_.checkpoint_every_frames &&
      !slot->store_failed) {
    checkpoint = TakeCheckpointLocked(*slot);
  }
  lock.unlock();  // the next frame applies meanwhile
  absl::StatusOr<int64_t> log_id =
      slot->store_failed
          ? absl::UnavailableError(absl::StrCat(
                "map '", frame.map.value(),
                "': an earlier frame could not be stored, so this one was "
                "not either; send it again"))
          : store_->CommitFrame(frame.map, frame, perceptions, *result);
  if (log_id.ok()) {
    slot->last_log_id = *log_id;
    if (listener_) listener_(frame.map, frame.vehicle, *result, *changes);
    // The frame is durable already; a failed checkpoint is retried on the
    // next frame and costs only a longer replay.
    if (checkpoint) WriteCheckpoint(*slot, *checkpoint, *log_id).IgnoreError();
    store_lock.unlock();  // never mu while holding store_mu
    if (copy_wanted) CopyForLoopClosure(*slot);
    return result;
  }
  // The memory is ahead of what is durable, by this frame and any applied
  // after it (their writes see the flag and fail too): go back to the
  // store's state, unless one of them already has.
  slot->store_failed = true;
  store_lock.unlock();
  lock.lock();
  if (slot->state != nullptr) SettleLocked(*slot);
  return log_id.status();
}

void MapEngine::TouchSpare(
    std::vector<gcs::GrowingCellStructures::PositionMove>& spare, int cells) {
  spare.clear();
  spare.resize(static_cast<size_t>(cells));  // writes every page
  spare.clear();                             // keeps them
}

void MapEngine::CopyForLoopClosure(Slot& slot) {
  // A step per hold of the reader lock: the frames waiting for the writer
  // lock go between them. Replaced or deleted meanwhile, the state has
  // nothing deferred (a restored one copies at once), and the loop ends.
  // Each slice's buffer is allocated and paged in with no lock held: on
  // this project's VM a fresh page costs far more than the copy into it.
  std::vector<gcs::GrowingCellStructures::PositionMove> spare;
  for (bool done = false; !done;) {
    TouchSpare(spare, kLoopCopySliceCells);
    std::shared_lock lock(slot.mu);
    if (slot.state == nullptr) return;
    done = slot.state->CopyForLoopClosure(kLoopCopySliceCells, &spare);
  }
}

absl::StatusOr<LocalizeResult> MapEngine::Localize(
    const LocalizeRequest& request) const {
  TOPOMAP_ASSIGN_OR_RETURN(auto slot, Find(request.map));
  TOPOMAP_ASSIGN_OR_RETURN(std::vector<Perception> perceptions,
                           Perceive(*slot, request.map, request.observations));
  bool index_wanted = false;
  absl::StatusOr<LocalizeResult> result;
  {
    TOPOMAP_ASSIGN_OR_RETURN(auto lock, ReadLock(*slot, request.map));
    result = slot->state->Localize(perceptions, request.heading_prior,
                                   &index_wanted);
  }
  if (index_wanted) StartIndexBuild(*slot, request.map);
  return result;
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
  TOPOMAP_ASSIGN_OR_RETURN(auto lock, ReadLock(*slot, request.map));
  return slot->state->Plan(resolved);
}

absl::Status MapEngine::Read(
    const MapId& id, const std::function<void(const MapState&)>& reader) const {
  TOPOMAP_ASSIGN_OR_RETURN(auto slot, Find(id));
  TOPOMAP_ASSIGN_OR_RETURN(auto lock, ReadLock(*slot, id));
  reader(*slot->state);
  return absl::OkStatus();
}

MapEngine::~MapEngine() {
  std::map<MapId, std::shared_ptr<Slot>> maps;
  {
    std::lock_guard lock(mu_);
    maps = maps_;
  }
  for (auto& [id, slot] : maps) StopIndexBuild(*slot);
}

void MapEngine::StartIndexBuild(Slot& slot, const MapId& id) const {
  std::lock_guard lock(slot.index_mu);
  if (slot.index_running || slot.index_stopped) return;
  if (slot.index_thread.joinable()) slot.index_thread.join();  // finished
  slot.index_running = true;
  slot.index_thread = std::thread(
      &MapEngine::BuildIndex, std::ref(slot), id,
      IndexHooks{index_build_hook_, index_slice_hook_, index_slice_cells_});
}

void MapEngine::BuildIndex(Slot& slot, const MapId& id, IndexHooks hooks) {
  // Cells changed while the build ran are caught up under the reader lock
  // (a copy of the few changed rows) and inserted with no lock, for a few
  // rounds, until so few are left that the writer lock's final catch-up
  // and swap take about a frame's training upkeep.
  constexpr int kCatchUpRounds = 8;
  constexpr int kCellsUnderWriterLock = 64;
  const std::atomic<bool>& cancel = slot.index_cancel;
  MapState::GlobalIndexBuild build;
  bool copied = false;
  {
    std::shared_lock lock(slot.mu);
    if (slot.state != nullptr && !cancel) {
      // The records start; the rows' room is allocated, not paged in.
      build = slot.state->StartGlobalIndexBuild(0);
      copied = std::all_of(build.sensors.begin(), build.sensors.end(),
                           [](const auto& s) { return s.second.copied; });
    }
  }
  // Paged in with no lock held (512 MB at 1M cells): on this project's VM
  // a fresh page costs far more than the copy into it.
  build.Prefault();
  // The rest of the copy, a slice per hold of the reader lock: the frames
  // waiting for the writer lock go between slices.
  for (bool first = true; !build.sensors.empty() && !copied; first = false) {
    if (!first && hooks.between_slices) hooks.between_slices(id, cancel);
    std::shared_lock lock(slot.mu);
    if (slot.state == nullptr || cancel) break;
    copied = slot.state->CopyGlobalIndexCells(build, hooks.slice_cells);
  }
  if (!build.sensors.empty()) {
    if (copied && hooks.after_copy) hooks.after_copy(id, cancel);
    bool built = copied && build.Run(&cancel);
    for (int round = 0; built && round < kCatchUpRounds; ++round) {
      int cells = 0;
      std::vector<gcs::AnnChanges> changes;
      {
        std::shared_lock lock(slot.mu);
        if (slot.state == nullptr || cancel) {
          built = false;
          break;
        }
        changes = slot.state->TakeGlobalIndexChanges(build, &cells);
      }
      build.CatchUp(changes);
      if (cells <= kCellsUnderWriterLock) break;
    }
    if (built && !cancel) {
      // A state rebuilt meanwhile (a failed store write) did not start this
      // build and refuses it; the next search starts another.
      std::unique_lock lock(slot.mu);
      if (slot.state != nullptr) {
        slot.state->FinishGlobalIndexBuild(std::move(build));
      }
    } else {
      std::shared_lock lock(slot.mu);
      if (slot.state != nullptr) slot.state->AbandonGlobalIndexBuild(build);
    }
  }
  {
    std::lock_guard lock(slot.index_mu);
    slot.index_running = false;
  }
  slot.index_cv.notify_all();
}

void MapEngine::StopIndexBuild(Slot& slot) {
  std::thread thread;
  {
    std::lock_guard lock(slot.index_mu);
    slot.index_stopped = true;
    slot.index_cancel = true;
    thread = std::move(slot.index_thread);
  }
  slot.index_cancel.notify_all();  // a test hook may wait for it
  if (thread.joinable()) thread.join();
}

absl::Status MapEngine::WaitForIndexBuildForTesting(const MapId& id) const {
  TOPOMAP_ASSIGN_OR_RETURN(auto slot, Find(id));
  std::unique_lock lock(slot->index_mu);
  slot->index_cv.wait(lock, [&] { return !slot->index_running; });
  return absl::OkStatus();
}

bool MapEngine::IndexBuildRunningForTesting(const MapId& id) const {
  auto slot = Find(id);
  if (!slot.ok()) return false;
  std::lock_guard lock((*slot)->index_mu);
  return (*slot)->index_running;
}

absl::Status MapEngine::SetAnnMinCellsForTesting(const MapId& id, int cells) {
  TOPOMAP_ASSIGN_OR_RETURN(auto slot, Find(id));
  std::unique_lock lock(slot->mu);
  if (slot->state == nullptr) return NoMap(id);
  slot->state->SetAnnMinCellsForTesting(cells);
  return absl::OkStatus();
}

}  // namespace topomap::engine
