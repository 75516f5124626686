#include "server/map_ownership.h"

#include <unistd.h>

#include <algorithm>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "server/log_safe.h"

namespace topomap::server {

absl::Status MapOwnershipOptions::Validate() const {
  if (replica_id.empty()) {
    return absl::InvalidArgumentError("replica-id must not be empty");
  }
  if (lease_ttl <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError("lease-ttl-seconds must be > 0");
  }
  if (renew_interval <= absl::ZeroDuration() ||
      renew_interval > lease_ttl / 2) {
    return absl::InvalidArgumentError(
        "the lease renew interval must be in (0, ttl / 2]");
  }
  if (idle_release <= absl::ZeroDuration()) {
    return absl::InvalidArgumentError("lease-idle-seconds must be > 0");
  }
  return absl::OkStatus();
}

MapOwnership::MapOwnership(engine::MapLeases* leases, engine::MapStore* catalog,
                           engine::MapEngine* engine,
                           MapOwnershipOptions options,
                           std::shared_ptr<spdlog::logger> logger)
    : leases_(leases),
      catalog_(catalog),
      engine_(engine),
      options_(std::move(options)),
      logger_(std::move(logger)) {}

MapOwnership::~MapOwnership() { Stop(); }

std::string MapOwnership::LeaseOwnerName(const std::string& replica_id) {
  return absl::StrCat(replica_id, "/", getpid(), "/",
                      absl::ToUnixMillis(absl::Now()));
}

void MapOwnership::Start() {
  std::lock_guard lock(mu_);
  if (renewer_.joinable() || stopping_) return;
  renewer_ = std::thread([this] { RenewLoop(); });
}

void MapOwnership::Stop() {
  std::vector<std::pair<MapId, std::shared_ptr<Entry>>> held;
  {
    std::lock_guard lock(mu_);
    if (stopping_) return;
    stopping_ = true;
    for (auto& [id, entry] : entries_) {
      if (entry->served) held.emplace_back(id, entry);
      entry->served = false;
    }
  }
  stop_cv_.notify_all();
  if (renewer_.joinable()) renewer_.join();
  for (auto& [id, entry] : held) {
    std::lock_guard load(entry->load_mu);
    if (absl::Status s = leases_->ReleaseLease(id); !s.ok()) {
      logger_->warn("releasing the lease of map {}: {}", LogSafe(id.value()),
                    s.ToString());
    }
  }
}

std::shared_ptr<MapOwnership::Entry> MapOwnership::EntryFor(const MapId& map) {
  std::lock_guard lock(mu_);
  std::shared_ptr<Entry>& entry = entries_[map];
  if (entry == nullptr) entry = std::make_shared<Entry>();
  return entry;
}

bool MapOwnership::Serving(const MapId& map) const {
  std::lock_guard lock(mu_);
  auto it = entries_.find(map);
  return it != entries_.end() && it->second->served;
}

absl::StatusOr<int64_t> MapOwnership::Acquire(const MapId& map) {
  absl::StatusOr<int64_t> token =
      leases_->AcquireLease(map, options_.lease_ttl);
  if (absl::IsFailedPrecondition(token.status())) {
    return absl::UnavailableError(absl::StrCat(
        "map ", map.value(), " is not served by replica ", options_.replica_id,
        ": ", token.status().message(), "; retry"));
  }
  return token;
}

absl::Status MapOwnership::Serve(const MapId& map) {
  std::shared_ptr<Entry> entry;
  {
    std::lock_guard lock(mu_);
    if (stopping_) {
      return absl::UnavailableError(absl::StrCat(
          "replica ", options_.replica_id, " is shutting down; retry"));
    }
    auto it = entries_.find(map);
    if (it != entries_.end() && it->second->served) {
      it->second->last_use = std::chrono::steady_clock::now();
      return absl::OkStatus();  // the common case: one lookup
    }
  }
  entry = EntryFor(map);
  std::lock_guard load(entry->load_mu);
  {
    std::lock_guard lock(mu_);
    if (entry->served) {
      entry->last_use = std::chrono::steady_clock::now();
      return absl::OkStatus();  // loaded by the call we waited for
    }
  }
  absl::StatusOr<int64_t> token = Acquire(map);
  TOPOMAP_RETURN_IF_ERROR(token.status());
  absl::Status loaded = engine_->LoadMap(map);
  if (absl::IsAlreadyExists(loaded)) loaded = absl::OkStatus();
  if (!loaded.ok()) {
    (void)leases_->ReleaseLease(map);
    return loaded;
  }
  // The renewal thread renews served maps only: a load that outlasted the
  // ttl may have lost the lease meanwhile (its writes would be fenced).
  if (absl::Status renewed = leases_->RenewLease(map, options_.lease_ttl);
      !renewed.ok()) {
    (void)engine_->UnloadMap(map);
    return absl::UnavailableError(
        absl::StrCat("map ", map.value(), " was taken over while replica ",
                     options_.replica_id, " loaded it (", renewed.message(),
                     "; a lease ttl shorter than the load?); retry"));
  }
  logger_->info("map {} taken over by replica {} (lease token {})",
                LogSafe(map.value()), LogSafe(options_.replica_id), *token);
  std::lock_guard lock(mu_);
  entry->served = true;
  entry->last_use = std::chrono::steady_clock::now();
  return absl::OkStatus();
}

absl::Status MapOwnership::Create(const MapId& map,
                                  const std::function<absl::Status()>& create) {
  {
    std::lock_guard lock(mu_);
    if (stopping_) {
      return absl::UnavailableError(absl::StrCat(
          "replica ", options_.replica_id, " is shutting down; retry"));
    }
  }
  std::shared_ptr<Entry> entry = EntryFor(map);
  std::lock_guard load(entry->load_mu);
  {
    std::lock_guard lock(mu_);
    if (entry->served) {
      return absl::AlreadyExistsError(
          absl::StrCat("map '", map.value(), "' already exists"));
    }
  }
  absl::StatusOr<int64_t> token = Acquire(map);
  TOPOMAP_RETURN_IF_ERROR(token.status());
  absl::Status created = create();
  if (!created.ok()) {
    (void)leases_->ReleaseLease(map);
    return created;
  }
  std::lock_guard lock(mu_);
  entry->served = true;
  entry->last_use = std::chrono::steady_clock::now();
  return absl::OkStatus();
}

void MapOwnership::Deleted(const MapId& map) {
  std::shared_ptr<Entry> entry = EntryFor(map);
  std::lock_guard load(entry->load_mu);
  {
    std::lock_guard lock(mu_);
    entry->served = false;
  }
  (void)leases_->ReleaseLease(map);
}

void MapOwnership::DropLocked(const MapId& map, Entry& entry, bool release,
                              const std::string& why) {
  {
    std::lock_guard lock(mu_);
    if (!entry.served) return;
    entry.served = false;  // new calls take the lease again first
  }
  // Waits for the write in flight; calls already in the engine then find
  // no map (NotFound, made Unavailable by Explain).
  (void)engine_->UnloadMap(map);
  if (release) (void)leases_->ReleaseLease(map);
  logger_->info("map {} no longer served by replica {}: {}",
                LogSafe(map.value()), LogSafe(options_.replica_id), why);
  if (options_.on_dropped) options_.on_dropped(map, why);
}

absl::Status MapOwnership::Explain(const MapId& map, absl::Status status) {
  if (status.ok() || map.value().empty()) return status;
  if (absl::IsFailedPrecondition(status) && Serving(map)) {
    // Also a frame's own precondition (a reused sequence): only a lease
    // that does not renew means the map moved.
    if (leases_->RenewLease(map, options_.lease_ttl).ok()) return status;
    std::shared_ptr<Entry> entry = EntryFor(map);
    std::lock_guard load(entry->load_mu);
    DropLocked(map, *entry, /*release=*/false, "its lease was taken over");
  }
  if ((absl::IsFailedPrecondition(status) || absl::IsNotFound(status)) &&
      !Serving(map)) {
    // NotFound of a map the catalog holds means it was unloaded under the
    // call; of one it does not hold, it stays NotFound.
    if (absl::IsNotFound(status)) {
      absl::StatusOr<std::vector<MapId>> maps = Catalog();
      if (!maps.ok() ||
          std::find(maps->begin(), maps->end(), map) == maps->end()) {
        return status;
      }
    }
    return absl::UnavailableError(absl::StrCat(
        "map ", map.value(), " moved off replica ", options_.replica_id,
        " during the call (", status.message(), "); retry"));
  }
  return status;
}

absl::StatusOr<std::vector<MapId>> MapOwnership::Catalog() const {
  return catalog_->ListMaps();
}

std::vector<MapId> MapOwnership::Served() const {
  std::lock_guard lock(mu_);
  std::vector<MapId> ids;
  for (const auto& [id, entry] : entries_) {
    if (entry->served) ids.push_back(id);
  }
  return ids;
}

void MapOwnership::RenewLoop() {
  const auto interval = absl::ToChronoMilliseconds(options_.renew_interval);
  std::unique_lock lock(mu_);
  while (!stop_cv_.wait_for(lock, interval, [&] { return stopping_; })) {
    lock.unlock();
    RenewOnce();
    lock.lock();
  }
}

void MapOwnership::RenewOnce() {
  const auto now = std::chrono::steady_clock::now();
  const auto idle = absl::ToChronoMilliseconds(options_.idle_release);
  std::vector<std::pair<MapId, std::shared_ptr<Entry>>> renew, release;
  {
    std::lock_guard lock(mu_);
    for (const auto& [id, entry] : entries_) {
      if (!entry->served) continue;
      // A watched map is in use now.
      if (options_.in_use && options_.in_use(id)) entry->last_use = now;
      (now - entry->last_use >= idle ? release : renew).emplace_back(id, entry);
    }
  }
  for (auto& [id, entry] : renew) {
    absl::Status s = leases_->RenewLease(id, options_.lease_ttl);
    if (s.ok()) continue;
    std::lock_guard load(entry->load_mu);
    DropLocked(id, *entry, /*release=*/false,
               absl::StrCat("the lease did not renew: ", s.ToString()));
  }
  for (auto& [id, entry] : release) {
    std::lock_guard load(entry->load_mu);
    {
      std::lock_guard lock(mu_);
      if (std::chrono::steady_clock::now() - entry->last_use < idle) continue;
    }
    DropLocked(id, *entry, /*release=*/true, "idle");
  }
}

}  // namespace topomap::server
