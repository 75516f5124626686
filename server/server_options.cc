#include "server/server_options.h"

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "server/listen_policy.h"
#include "server/tls_files.h"

namespace topomap::server {
namespace {

absl::Status Bad(absl::string_view flag, absl::string_view why) {
  return absl::InvalidArgumentError(absl::StrCat("--", flag, ": ", why));
}

bool Readable(const std::string& path) {
  return access(path.c_str(), R_OK) == 0;
}

}  // namespace

absl::Status ServerOptions::Validate() const {
  const size_t colon = listen.rfind(':');
  int port = -1;
  if (colon == std::string::npos || colon == 0 ||
      !absl::SimpleAtoi(listen.substr(colon + 1), &port) || port < 0 ||
      port > 65535) {
    return Bad("listen", absl::StrCat("'", listen, "' is not HOST:PORT"));
  }
  if (db.empty()) return Bad("db", "must not be empty");
  if (!DbIsPostgres()) {
    const std::filesystem::path parent =
        std::filesystem::absolute(db).parent_path();
    if (!std::filesystem::is_directory(parent)) {
      return Bad("db",
                 absl::StrCat("folder ", parent.string(), " does not exist"));
    }
  }
  if (!replica_id.empty()) {
    if (!DbIsPostgres()) {
      return Bad("replica-id",
                 "needs --db postgresql://... (a shared database)");
    }
    if (replica_id.size() > 64) return Bad("replica-id", "at most 64 bytes");
  }
  if (!(lease_ttl_seconds >= 0.3 && lease_ttl_seconds <= 3600.0)) {
    return Bad("lease-ttl-seconds", "must be in [0.3, 3600]");
  }
  if (!(lease_idle_seconds >= 0.1 && lease_idle_seconds <= 86400.0)) {
    return Bad("lease-idle-seconds", "must be in [0.1, 86400]");
  }
  if (max_message_bytes < 1024 || max_message_bytes > (1LL << 30)) {
    return Bad("max-message-bytes", "must be in [1024, 1 GiB]");
  }
  if (max_image_width < 32 || max_image_width > 16384 ||
      max_image_height < 32 || max_image_height > 16384) {
    return Bad("max-image-width/height", "must be in [32, 16384]");
  }
  if (max_keypoints_per_frame < 1 || max_keypoints_per_frame > 100000) {
    return Bad("max-keypoints-per-frame", "must be in [1, 100000]");
  }
  if (threads < 2 || threads > 1024)
    return Bad("threads", "must be in [2, 1024]");
  if (max_inflight_ingests < 1)
    return Bad("max-inflight-ingests", "must be >= 1");
  if (perception_memory_mb < 16 || perception_memory_mb > (1LL << 30)) {
    return Bad("perception-memory-mb", "must be in [16, 2^30]");
  }
  if (watch_queue < 16) return Bad("watch-queue", "must be >= 16");
  if (watch_queue_bytes < 65536 || watch_queue_bytes > (1LL << 32)) {
    return Bad("watch-queue-bytes", "must be in [64 KiB, 4 GiB]");
  }
  if (max_streams < 0 || max_streams > threads - 2) {
    return Bad("max-streams",
               absl::StrCat("must be in [0, --threads - 2 = ", threads - 2,
                            "] (0 = half of --threads), so that health and "
                            "unary calls keep threads"));
  }
  if (max_streams_per_peer < 0) {
    return Bad("max-streams-per-peer", "must be >= 0");
  }
  if (max_streams_per_token < 0) {
    return Bad("max-streams-per-token", "must be >= 0");
  }
  if (!(stream_idle_seconds >= 0.0 && stream_idle_seconds <= 86400.0)) {
    return Bad("stream-idle-seconds", "must be in [0, 86400]");
  }
  if (!(keepalive_seconds == 0.0 ||
        (keepalive_seconds >= 1.0 && keepalive_seconds <= 86400.0))) {
    return Bad("keepalive-seconds", "must be 0 or in [1, 86400]");
  }
  if (!(drain_seconds >= 0.0 && drain_seconds <= 600.0)) {
    return Bad("drain-seconds", "must be in [0, 600]");
  }
  static const char* kLevels[] = {"trace", "debug",    "info", "warn",
                                  "error", "critical", "off"};
  if (std::find(std::begin(kLevels), std::end(kLevels), log_level) ==
      std::end(kLevels)) {
    return Bad("log-level",
               "must be trace, debug, info, warn, error, critical or off");
  }
  if (log_format != "text" && log_format != "json") {
    return Bad("log-format", "must be text or json");
  }
  if (!(log_summary_seconds >= 0.0 && log_summary_seconds <= 86400.0)) {
    return Bad("log-summary-seconds", "must be in [0, 86400]");
  }
  if (!metrics_listen.empty()) {
    const size_t c = metrics_listen.rfind(':');
    int p = -1;
    if (c == std::string::npos || c == 0 ||
        !absl::SimpleAtoi(metrics_listen.substr(c + 1), &p) || p < 0 ||
        p > 65535) {
      return Bad("metrics-listen",
                 absl::StrCat("'", metrics_listen, "' is not HOST:PORT"));
    }
  }
  if (!http_listen.empty()) {
    const size_t c = http_listen.rfind(':');
    int p = -1;
    if (c == std::string::npos || c == 0 ||
        !absl::SimpleAtoi(http_listen.substr(c + 1), &p) || p < 0 ||
        p > 65535) {
      return Bad("http-listen",
                 absl::StrCat("'", http_listen, "' is not HOST:PORT"));
    }
    if (absl::Status s = CheckListenPolicy(http_listen, !tokens.empty(),
                                           allow_insecure, "--http-listen");
        !s.ok()) {
      return s;
    }
  }
  if (!tokens.empty() && !Readable(tokens)) {
    return Bad("tokens", absl::StrCat("cannot read ", tokens));
  }
  if (!backup_dir.empty()) {
    if (!std::filesystem::is_directory(backup_dir)) {
      return Bad("backup-dir", absl::StrCat(backup_dir, " is not a folder"));
    }
    if (access(backup_dir.c_str(), W_OK) != 0) {
      return Bad("backup-dir", absl::StrCat("cannot write to ", backup_dir));
    }
  }
  if (absl::Status s =
          CheckListenPolicy(listen, !tokens.empty(), allow_insecure);
      !s.ok()) {
    return s;
  }
  return CheckTlsFiles(tls_cert, tls_key, tls_client_ca);
}

bool ServerOptions::DbIsPostgres() const {
  return absl::StartsWith(db, "postgresql://") ||
         absl::StartsWith(db, "postgres://");
}

int ParseServerOptions(int argc, char** argv, ServerOptions* o) {
  CLI::App app{"topomapd: topological maps for underwater vehicles over gRPC"};
  app.set_config("--config", "", "Read options from this TOML/INI file");
  // A misspelt key in the file must stop the start, not be ignored.
  app.allow_config_extras(CLI::config_extras_mode::error);
  app.add_option("--listen", o->listen, "HOST:PORT to listen on")
      ->capture_default_str();
  app.add_option("--db", o->db,
                 "SQLite database file, or a postgresql:// URI (PostgreSQL)")
      ->capture_default_str();
  app.add_option("--replica-id", o->replica_id,
                 "Serve as this replica of several sharing a postgresql:// "
                 "--db: a map only while holding its lease; unset = one "
                 "server");
  app.add_option("--lease-ttl-seconds", o->lease_ttl_seconds,
                 "A replica's lease of a map lasts this long unrenewed (the "
                 "failover time of a killed replica)")
      ->capture_default_str();
  app.add_option("--lease-idle-seconds", o->lease_idle_seconds,
                 "A replica releases a map after this long without a call")
      ->capture_default_str();
  app.add_option("--max-message-bytes", o->max_message_bytes,
                 "Largest gRPC message accepted or sent, bytes")
      ->capture_default_str();
  app.add_option("--max-image-width", o->max_image_width,
                 "Widest encoded frame accepted, pixels")
      ->capture_default_str();
  app.add_option("--max-image-height", o->max_image_height,
                 "Tallest encoded frame accepted, pixels")
      ->capture_default_str();
  app.add_option("--max-keypoints-per-frame", o->max_keypoints_per_frame,
                 "Most descriptors in one observation")
      ->capture_default_str();
  app.add_option("--threads", o->threads, "Most rpc threads")
      ->capture_default_str();
  app.add_option("--max-inflight-ingests", o->max_inflight_ingests,
                 "Ingests processed at once; more get RESOURCE_EXHAUSTED")
      ->capture_default_str();
  app.add_option("--perception-memory-mb", o->perception_memory_mb,
                 "MiB that image decoding and SIFT may take at once, over "
                 "all calls; a frame reserves 274 B per pixel, one that does "
                 "not fit gets RESOURCE_EXHAUSTED")
      ->capture_default_str();
  app.add_option("--watch-queue", o->watch_queue,
                 "Changes buffered per WatchMap stream")
      ->capture_default_str();
  app.add_option("--watch-queue-bytes", o->watch_queue_bytes,
                 "Bytes of changes buffered per WatchMap stream")
      ->capture_default_str();
  app.add_option("--max-streams", o->max_streams,
                 "Streams and watchers open at once; 0 = half of --threads")
      ->capture_default_str();
  app.add_option("--max-streams-per-peer", o->max_streams_per_peer,
                 "Streams open at once per client address; 0 = no cap")
      ->capture_default_str();
  app.add_option("--max-streams-per-token", o->max_streams_per_token,
                 "Streams open at once per token; 0 = no cap")
      ->capture_default_str();
  app.add_option("--stream-idle-seconds", o->stream_idle_seconds,
                 "Cancel an IngestStream without a frame this long; 0 = never")
      ->capture_default_str();
  app.add_option("--keepalive-seconds", o->keepalive_seconds,
                 "HTTP/2 keepalive ping interval; 0 = off")
      ->capture_default_str();
  app.add_option("--drain-seconds", o->drain_seconds,
                 "Grace period for calls in flight at shutdown")
      ->capture_default_str();
  app.add_option("--log-level", o->log_level,
                 "trace|debug|info|warn|error|critical|off")
      ->capture_default_str();
  app.add_option("--log-format", o->log_format,
                 "text, or json: one JSON object per line")
      ->capture_default_str();
  app.add_option("--log-summary-seconds", o->log_summary_seconds,
                 "A per-map ingest summary at info this often (frames are "
                 "logged at debug); 0 = never")
      ->capture_default_str();
  app.add_option("--metrics-listen", o->metrics_listen,
                 "HOST:PORT for Prometheus metrics at /metrics (plain HTTP, "
                 "no tokens); unset = off");
  app.add_option("--http-listen", o->http_listen,
                 "HOST:PORT for the operator page in a browser and its JSON "
                 "API (plain HTTP; read tokens with --tokens); unset = off");
  app.add_option("--tokens", o->tokens,
                 "Tokens file, lines '<token> read|write'; enables auth");
  app.add_option("--backup-dir", o->backup_dir,
                 "Folder for BackupMap's files (plain names, mode 0600); "
                 "unset = BackupMap off");
  app.add_option("--tls-cert", o->tls_cert, "Server certificate (PEM)");
  app.add_option("--tls-key", o->tls_key, "Server private key (PEM)");
  app.add_option("--tls-client-ca", o->tls_client_ca,
                 "CA of client certificates (PEM): requires mutual TLS");
  app.add_flag("--reflection", o->reflection, "Enable gRPC server reflection");
  app.add_flag("--allow-insecure", o->allow_insecure,
               "Serve without --tokens on an address other than loopback "
               "(refused otherwise)");
  app.set_version_flag("--version", "topomapd " TOPOMAP_VERSION);
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    std::cout << app.help();
    return 0;
  } catch (const CLI::CallForVersion& e) {
    std::cout << e.what() << "\n";
    return 0;
  } catch (const CLI::ParseError& e) {
    std::cerr << "topomapd: " << e.what() << "\n";
    return 2;
  }
  if (absl::Status s = o->Validate(); !s.ok()) {
    std::cerr << "topomapd: " << s.message() << "\n";
    return 2;
  }
  return -1;
}

}  // namespace topomap::server
