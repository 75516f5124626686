// topomapd: the topomap gRPC server. See server/server_options.h for the
// flags and proto/topomap/v1/topomap.proto for the API.

#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <cstdlib>
#include <iostream>
#include <opencv2/core.hpp>
#include <string>

#include "core/features/allocator_tuning.h"
#include "server/json_log_format.h"
#include "server/server_options.h"
#include "server/topomap_server.h"
#include "spdlog/sinks/stdout_color_sinks.h"
#include "spdlog/spdlog.h"

namespace {

constexpr char kPixelsEnv[] = "OPENCV_IO_MAX_IMAGE_PIXELS";

// OpenCV 4.6 reads OPENCV_IO_MAX_IMAGE_PIXELS in a static initialiser of
// libopencv_imgcodecs, i.e. before main() runs: a setenv() here alone would
// be too late (checked: decoding still used the 2^30 default). So main sets
// it and re-executes itself once; the image gate in front of every decode
// stays the first line of defence either way.
void EnsurePixelLimit(const topomap::server::ServerOptions& o, char** argv) {
  const std::string want = std::to_string(
      static_cast<int64_t>(o.max_image_width) * o.max_image_height);
  const char* have = std::getenv(kPixelsEnv);
  if (have != nullptr && want == have) return;
  if (have != nullptr && std::getenv("TOPOMAPD_REEXECED") != nullptr) return;
  setenv(kPixelsEnv, want.c_str(), 1);
  setenv("TOPOMAPD_REEXECED", "1", 1);
  execv("/proc/self/exe", argv);
  std::cerr << "topomapd: warning: cannot re-execute to apply " << kPixelsEnv
            << "; relying on the image gate\n";
}

}  // namespace

int main(int argc, char** argv) {
  topomap::features::TuneAllocatorForFrames();
  topomap::server::ServerOptions options;
  if (int code = topomap::server::ParseServerOptions(argc, argv, &options);
      code >= 0) {
    return code;
  }
  EnsurePixelLimit(options, argv);
  // One SIFT per rpc thread: OpenCV's own pool would oversubscribe the
  // cores the rpc threads already use.
  cv::setNumThreads(1);

  auto logger = spdlog::stderr_color_mt("topomapd");
  if (options.log_format == "json") topomap::server::UseJsonLogFormat(*logger);
  logger->set_level(spdlog::level::from_str(options.log_level));
  logger->flush_on(spdlog::level::info);

  // A write past RLIMIT_FSIZE must fail with EFBIG (a failed call, health
  // NOT_SERVING) instead of killing the process with everything in flight.
  signal(SIGXFSZ, SIG_IGN);

  // SIGINT/SIGTERM are taken by sigwait below, never by a handler, so the
  // shutdown sequence runs on the main thread with no async-signal limits.
  // Blocked before any thread starts, so every thread inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  auto server = topomap::server::TopomapServer::Start(options, logger);
  if (!server.ok()) {
    logger->critical("cannot start: {}", server.status().ToString());
    return 1;
  }
  int sig = 0;
  sigwait(&signals, &sig);
  logger->info("received {}", sig == SIGTERM ? "SIGTERM" : "SIGINT");
  (*server)->Shutdown();
  return 0;
}
