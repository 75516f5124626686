#ifndef TOPOMAP_SERVER_LISTEN_POLICY_H_
#define TOPOMAP_SERVER_LISTEN_POLICY_H_

#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"

namespace topomap::server {

// True when HOST of a HOST:PORT listen address only accepts connections
// from this machine: 127.0.0.0/8, ::1 (bracketed or not), "localhost", or
// a unix: socket. 0.0.0.0, [::] and every other address are reachable from
// the network.
bool IsLoopbackListen(absl::string_view listen);

// topomapd's start-up rule (issue 17 item 5): a server reachable from the
// network must ask for tokens. OK when `listen` is loopback, when tokens are
// on, or when the operator said --allow-insecure; otherwise
// FailedPrecondition with a message naming the flag (`flag`: --listen, or
// --http-listen for the operator page), the address and both ways out.
absl::Status CheckListenPolicy(absl::string_view listen, bool tokens_enabled,
                               bool allow_insecure,
                               absl::string_view flag = "--listen");

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_LISTEN_POLICY_H_
