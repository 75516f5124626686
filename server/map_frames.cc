#include "server/map_frames.h"

namespace topomap::server {

absl::StatusOr<engine::ApiFrame> MapFrames::Get(const MapId& map) {
  {
    std::lock_guard lock(mu_);
    if (auto it = frames_.find(map); it != frames_.end()) return it->second;
  }
  if (engine_ == nullptr) return engine::ApiFrame::kImage;
  // Outside the mutex: Describe waits for the map's lock.
  absl::StatusOr<engine::MapInfo> info = engine_->Describe(map);
  if (!info.ok()) return info.status();
  Put(map, info->options.api_frame);
  return info->options.api_frame;
}

engine::ApiFrame MapFrames::Peek(const MapId& map) const {
  std::lock_guard lock(mu_);
  auto it = frames_.find(map);
  return it == frames_.end() ? engine::ApiFrame::kImage : it->second;
}

void MapFrames::Put(const MapId& map, engine::ApiFrame frame) {
  std::lock_guard lock(mu_);
  frames_[map] = frame;
}

void MapFrames::Forget(const MapId& map) {
  std::lock_guard lock(mu_);
  frames_.erase(map);
}

}  // namespace topomap::server
