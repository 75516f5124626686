#ifndef TOPOMAP_SERVER_SERVER_OPTIONS_H_
#define TOPOMAP_SERVER_SERVER_OPTIONS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace topomap::server {

// Everything topomapd is configured with, from flags and an optional
// config file (--config, TOML/INI as CLI11 reads it). Validated once at
// start-up.
struct ServerOptions {
  std::string listen = "127.0.0.1:50051";  // HOST:PORT
  std::string db = "./topomap.db";         // the SQLite file
  int64_t max_message_bytes = 16 << 20;    // per message, both ways
  int max_image_width = 4096;              // pixels, encoded frames
  int max_image_height = 4096;
  int max_keypoints_per_frame = 4096;  // descriptors per observation
  int threads = 64;                    // most rpc threads (sync server quota)
  int max_inflight_ingests = 32;       // beyond: RESOURCE_EXHAUSTED
  int watch_queue = 100000;            // buffered changes per watcher
  double drain_seconds = 10.0;         // shutdown grace for calls in flight
  std::string log_level = "info";      // spdlog level name
  std::string tokens;                  // tokens file; empty = no auth
  std::string tls_cert, tls_key, tls_client_ca;  // PEM files
  bool reflection = false;                       // gRPC server reflection

  // OK, or InvalidArgument naming the first bad option.
  absl::Status Validate() const;
};

// Parses argv into options (CLI11). Returns the exit code to use when the
// program must stop now: 0 after --help, 2 for a bad flag or option value
// (the message is on stderr). Otherwise fills *options and returns -1.
int ParseServerOptions(int argc, char** argv, ServerOptions* options);

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_SERVER_OPTIONS_H_
