#include "server/stream_limiter.h"

#include "absl/strings/str_cat.h"

namespace topomap::server {

StreamLimiter::Slot::~Slot() { owner_->Release(peer_, token_); }

std::string StreamLimiter::PeerHost(absl::string_view peer) {
  const size_t colon = peer.rfind(':');
  const size_t scheme = peer.find(':');
  // "unix:/path" and friends have no port after the scheme's colon.
  if (colon == absl::string_view::npos || colon == scheme) {
    return std::string(peer);
  }
  return std::string(peer.substr(0, colon));
}

absl::StatusOr<std::unique_ptr<StreamLimiter::Slot>> StreamLimiter::Acquire(
    absl::string_view peer, absl::string_view token) {
  std::string host = PeerHost(peer);
  std::string key(token);
  std::lock_guard lock(mu_);
  if (limits_.max_streams > 0 && open_ >= limits_.max_streams) {
    return absl::ResourceExhaustedError(
        absl::StrCat("the server has ", limits_.max_streams,
                     " streams open, its limit (--max-streams); retry later"));
  }
  if (limits_.max_streams_per_peer > 0 &&
      per_peer_[host] >= limits_.max_streams_per_peer) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "this client address has ", limits_.max_streams_per_peer,
        " streams open, the limit per address (--max-streams-per-peer); "
        "close one or retry later"));
  }
  if (!key.empty() && limits_.max_streams_per_token > 0 &&
      per_token_[key] >= limits_.max_streams_per_token) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "this token has ", limits_.max_streams_per_token,
        " streams open, the limit per token (--max-streams-per-token); "
        "close one or retry later"));
  }
  ++open_;
  ++per_peer_[host];
  if (!key.empty()) ++per_token_[key];
  return std::unique_ptr<Slot>(new Slot(this, std::move(host), std::move(key)));
}

void StreamLimiter::Release(const std::string& peer, const std::string& token) {
  std::lock_guard lock(mu_);
  --open_;
  if (--per_peer_[peer] <= 0) per_peer_.erase(peer);
  if (!token.empty() && --per_token_[token] <= 0) per_token_.erase(token);
}

int StreamLimiter::open() const {
  std::lock_guard lock(mu_);
  return open_;
}

}  // namespace topomap::server
