#include "server/open_streams.h"

namespace topomap::server {

std::unique_ptr<OpenStreams::Handle> OpenStreams::Open(
    grpc::ServerContext* context) {
  std::lock_guard lock(mu_);
  if (stopping_) return nullptr;
  busy_[context] = State{0, std::chrono::steady_clock::now()};
  return std::unique_ptr<Handle>(new Handle(this, context));
}

void OpenStreams::Shutdown() {
  std::lock_guard lock(mu_);
  if (stopping_) return;
  stopping_ = true;
  // Under the lock: a handle unregisters (before its context dies) only
  // after taking it, so every context here is alive.
  for (auto& [context, state] : busy_) {
    if (state.busy == 0) context->TryCancel();
  }
}

int OpenStreams::CancelIdle(std::chrono::steady_clock::duration idle) {
  const auto now = std::chrono::steady_clock::now();
  int cancelled = 0;
  std::lock_guard lock(mu_);
  for (auto& [context, state] : busy_) {
    if (state.busy == 0 && now - state.since >= idle) {
      context->TryCancel();
      state.since = now;  // once per period, not on every call
      ++cancelled;
    }
  }
  return cancelled;
}

OpenStreams::Handle::~Handle() {
  std::lock_guard lock(owner_->mu_);
  owner_->busy_.erase(context_);
}

bool OpenStreams::Handle::Busy() {
  std::lock_guard lock(owner_->mu_);
  if (owner_->stopping_) return false;
  State& state = owner_->busy_[context_];
  ++state.busy;
  state.since = std::chrono::steady_clock::now();
  return true;
}

bool OpenStreams::Handle::Idle() {
  std::lock_guard lock(owner_->mu_);
  State& state = owner_->busy_[context_];
  if (state.busy > 0) --state.busy;
  state.since = std::chrono::steady_clock::now();
  return !owner_->stopping_;
}

}  // namespace topomap::server
