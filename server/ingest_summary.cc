#include "server/ingest_summary.h"

#include "server/log_safe.h"

namespace topomap::server {

IngestSummary::IngestSummary(std::shared_ptr<spdlog::logger> logger,
                             std::chrono::milliseconds period)
    : logger_(std::move(logger)),
      period_(period),
      since_(std::chrono::steady_clock::now()),
      thread_([this] { Run(); }) {}

IngestSummary::~IngestSummary() {
  {
    std::lock_guard lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
  Flush();
}

void IngestSummary::Record(const MapId& map, const VehicleId& vehicle,
                           const engine::IngestResult& result) {
  if (result.duplicate) return;
  std::lock_guard lock(mu_);
  Counts& c = counts_[map.value()];
  ++c.frames;
  c.localized += result.localized ? 1 : 0;
  c.places += result.place.has_value() ? 1 : 0;
  c.revisits += result.revisit ? 1 : 0;
  c.lost += result.tracking == engine::TrackingState::kLost ? 1 : 0;
  if (c.vehicles.size() < 10000) c.vehicles.insert(vehicle.value());
}

void IngestSummary::Flush() {
  std::map<std::string, Counts> counts;
  double seconds;
  {
    std::lock_guard lock(mu_);
    counts.swap(counts_);
    const auto now = std::chrono::steady_clock::now();
    seconds = std::chrono::duration<double>(now - since_).count();
    since_ = now;
  }
  for (const auto& [map, c] : counts) {
    logger_->info(
        "map {}: {} frames in {:.1f} s ({:.1f}/s) from {} vehicle(s), {} "
        "localised, {} new place(s), {} revisit(s), {} frame(s) lost",
        LogSafe(map), c.frames, seconds,
        seconds > 0 ? static_cast<double>(c.frames) / seconds : 0.0,
        c.vehicles.size(), c.localized, c.places, c.revisits, c.lost);
  }
}

void IngestSummary::Run() {
  std::unique_lock lock(mu_);
  while (!cv_.wait_for(lock, period_, [this] { return stop_; })) {
    lock.unlock();
    Flush();
    lock.lock();
  }
}

}  // namespace topomap::server
