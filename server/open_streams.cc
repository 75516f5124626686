#include "server/open_streams.h"

namespace topomap::server {

std::unique_ptr<OpenStreams::Handle> OpenStreams::Open(
    grpc::ServerContext* context) {
  std::lock_guard lock(mu_);
  if (stopping_) return nullptr;
  busy_[context] = 0;
  return std::unique_ptr<Handle>(new Handle(this, context));
}

void OpenStreams::Shutdown() {
  std::lock_guard lock(mu_);
  if (stopping_) return;
  stopping_ = true;
  // Under the lock: a handle unregisters (before its context dies) only
  // after taking it, so every context here is alive.
  for (auto& [context, busy] : busy_) {
    if (busy == 0) context->TryCancel();
  }
}

OpenStreams::Handle::~Handle() {
  std::lock_guard lock(owner_->mu_);
  owner_->busy_.erase(context_);
}

bool OpenStreams::Handle::Busy() {
  std::lock_guard lock(owner_->mu_);
  if (owner_->stopping_) return false;
  ++owner_->busy_[context_];
  return true;
}

bool OpenStreams::Handle::Idle() {
  std::lock_guard lock(owner_->mu_);
  int& busy = owner_->busy_[context_];
  if (busy > 0) --busy;
  return !owner_->stopping_;
}

}  // namespace topomap::server
