#ifndef TOPOMAP_SERVER_SERVER_OPTIONS_H_
#define TOPOMAP_SERVER_SERVER_OPTIONS_H_

#include <algorithm>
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
  // True when `db` names a PostgreSQL database rather than a SQLite file.
  bool DbIsPostgres() const;
  std::string listen = "127.0.0.1:50051";  // HOST:PORT
  // The SQLite file, or a PostgreSQL URI ("postgresql://..." or
  // "postgres://...", issue 18): the maps in PostgresStore instead.
  std::string db = "./topomap.db";
  // Non-empty (only with a postgresql:// db): this topomapd is one of
  // several replicas sharing the database (issue 18, docs/SCALING.md). It
  // serves a map only while it holds the map's lease (server/
  // map_ownership.h); unique per replica.
  std::string replica_id;
  // A replica's lease of a map lasts this long without renewal: the
  // longest a killed replica's maps stay unserved. Renewed every third.
  double lease_ttl_seconds = 10.0;
  // A replica unloads a map and releases its lease after this long
  // without a call on it (so the replica the front door routes it to now
  // can take it).
  double lease_idle_seconds = 30.0;
  int64_t max_message_bytes = 16 << 20;  // per message, both ways
  int max_image_width = 4096;            // pixels, encoded frames
  int max_image_height = 4096;
  int max_keypoints_per_frame = 4096;  // descriptors per observation
  int threads = 64;                    // most rpc threads (sync server quota)
  int max_inflight_ingests = 32;       // beyond: RESOURCE_EXHAUSTED
  // MiB that decoding and SIFT may take at once, shared by every call that
  // perceives (ingest, Localize, PlanPath's visual ends); a frame reserves
  // 274 B per pixel its header declares, and one that does not fit is
  // RESOURCE_EXHAUSTED (engine::EngineOptions::perception_memory_bytes).
  int64_t perception_memory_mb = 2048;
  int watch_queue = 100000;             // buffered changes per watcher
  int64_t watch_queue_bytes = 8 << 20;  // and their bytes
  // Long-lived calls open at once (streams and watchers, health Watch
  // included): overall (0 = half of `threads`; at most threads - 2, so
  // that other calls keep threads), per client address and per token
  // (0 = no cap of that kind).
  int max_streams = 0;
  int max_streams_per_peer = 16;
  int max_streams_per_token = 16;
  // An IngestStream with no frame for this long is cancelled; 0 = never.
  double stream_idle_seconds = 300.0;
  // HTTP/2 keepalive pings to idle connections, so a vanished client's
  // calls end; 0 = off.
  double keepalive_seconds = 60.0;
  double drain_seconds = 10.0;      // shutdown grace for calls in flight
  std::string log_level = "info";   // spdlog level name
  std::string log_format = "text";  // text | json (json_log_format.h)
  // The per-map ingest line at info (frames themselves are at debug)
  // every this many seconds; 0 = never.
  double log_summary_seconds = 60.0;
  // HOST:PORT of the Prometheus endpoint (/metrics, plain HTTP, no
  // tokens); empty = off.
  std::string metrics_listen;
  // HOST:PORT of the operator page and its JSON API (server/web/, plain
  // HTTP; read tokens when --tokens is given); empty = off.
  std::string http_listen;
  std::string tokens;  // tokens file; empty = no auth
  // BackupMap writes its files here, by plain name, mode 0600; empty =
  // BackupMap is off (FAILED_PRECONDITION; DownloadBackup still works).
  std::string backup_dir;
  std::string tls_cert, tls_key, tls_client_ca;  // PEM files
  bool reflection = false;                       // gRPC server reflection
  // Serve without tokens on an address reachable from the network
  // (listen_policy.h); off = such a start is refused.
  bool allow_insecure = false;

  // OK, or InvalidArgument naming the first bad option.
  absl::Status Validate() const;
  // max_streams, or its automatic value.
  int EffectiveMaxStreams() const {
    return max_streams > 0 ? max_streams : std::max(1, threads / 2);
  }
};

// Parses argv into options (CLI11). Returns the exit code to use when the
// program must stop now: 0 after --help, 2 for a bad flag or option value
// (the message is on stderr); 0 after --version too. Otherwise fills *options
// and returns -1.
int ParseServerOptions(int argc, char** argv, ServerOptions* options);

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_SERVER_OPTIONS_H_
