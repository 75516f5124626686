#include "core/engine/map_engine.h"

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"

namespace topomap::engine {

MapEngine::MapEngine(MapStore* store) : store_(store) {}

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
  maps_.emplace(id, std::move(slot));
  return absl::OkStatus();
}

absl::Status MapEngine::DeleteMap(const MapId& id) {
  std::lock_guard lock(mu_);
  auto it = maps_.find(id);
  if (it == maps_.end()) return NoMap(id);
  // Writers in flight on this map finish first; later ones find no map.
  std::unique_lock map_lock(it->second->mu);
  if (store_ != nullptr) TOPOMAP_RETURN_IF_ERROR(store_->DeleteMap(id));
  it->second->state.reset();  // callers already holding the slot see NotFound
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
  return slot->state->AddSensor(config);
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
    std::shared_lock lock(slot.mu);
    if (slot.state == nullptr) return NoMap(id);
    for (const SensorObservation& obs : observations) {
      const SensorMap* s = slot.state->sensor(obs.sensor);
      if (s == nullptr) {
        return absl::NotFoundError(absl::StrCat(
            "map '", id.value(), "' has no sensor '", obs.sensor.value(), "'"));
      }
      pipelines.push_back(s->pipeline);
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

absl::StatusOr<IngestResult> MapEngine::Ingest(const FrameInput& frame,
                                               FrameChanges* changes) {
  if (frame.vehicle.value().empty()) {
    return absl::InvalidArgumentError("vehicle id must not be empty");
  }
  if (frame.sequence < 0) {
    return absl::InvalidArgumentError("sequence number must be >= 0");
  }
  TOPOMAP_ASSIGN_OR_RETURN(auto slot, Find(frame.map));

  // A retry is answered from the trajectory without extracting anything.
  auto stored = [&](const MapState& state) -> std::optional<IngestResult> {
    auto it = state.vehicles().find(frame.vehicle);
    if (it == state.vehicles().end()) return std::nullopt;
    const IngestResult* r = it->second.FindFrame(frame.sequence);
    if (r == nullptr) return std::nullopt;
    IngestResult copy = *r;
    copy.duplicate = true;
    return copy;
  };
  {
    std::shared_lock lock(slot->mu);
    if (slot->state == nullptr) return NoMap(frame.map);
    if (auto r = stored(*slot->state)) return *r;
  }
  TOPOMAP_ASSIGN_OR_RETURN(std::vector<Perception> perceptions,
                           Perceive(*slot, frame.map, frame.observations));

  std::unique_lock lock(slot->mu);
  if (slot->state == nullptr) return NoMap(frame.map);
  if (auto r = stored(*slot->state)) return *r;
  auto it = slot->state->vehicles().find(frame.vehicle);
  if (it != slot->state->vehicles().end() &&
      frame.sequence <= it->second.last_sequence) {
    return absl::FailedPreconditionError(absl::StrCat(
        "vehicle '", frame.vehicle.value(), "' sent sequence ", frame.sequence,
        " after ", it->second.last_sequence, "; frames must arrive in order"));
  }
  std::vector<Perception> logged;
  if (store_ != nullptr) logged = perceptions;
  TOPOMAP_ASSIGN_OR_RETURN(
      IngestResult result,
      slot->state->Apply(frame, std::move(perceptions), changes));
  if (store_ != nullptr) {
    // TODO(storage): on a failed commit the in-memory map is ahead of the
    // store; the storage issue reloads the map from its last durable state.
    TOPOMAP_RETURN_IF_ERROR(
        store_->CommitFrame(frame.map, frame, logged, result));
  }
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
