// What the service adds on top of the engine: frames per second through
// gRPC (320 x 240 JPEG, 1 and 4 vehicles, one map, IngestStream, SQLite)
// against the engine in-process on the same frames (no database), called
// one frame at a time (BM_EngineIngest) and reading ahead as a stream does
// (BM_EngineIngestReadAhead); and localisation latency p50 / p99. The
// ingest benchmarks also give the CPU time per frame (topomapd's alone for
// gRPC, the client's apart).
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <algorithm>
#include <ctime>
#include <fstream>
#include <opencv2/core.hpp>
#include <sstream>
#include <thread>

#include "core/engine/map_engine.h"
#include "core/features/allocator_tuning.h"
#include "server/ingest_queue.h"
#include "server/proto_conversion.h"
#include "storage/pg_test_server.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

constexpr int kFramesPerVehicle = 40;

// CPU seconds used so far by this process (every thread).
double ProcessCpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec + t.tv_nsec * 1e-9;
}

// CPU seconds (user + system) used so far by process `pid`, from
// /proc/<pid>/stat (fields 14 and 15, in clock ticks).
double ProcessCpuSeconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  std::getline(in, line);
  // The command name (field 2) may hold spaces; fields resume after ')'.
  std::istringstream rest(line.substr(line.rfind(')') + 2));
  std::string field;
  double ticks = 0.0;
  for (int i = 3; i <= 15 && rest >> field; ++i) {
    if (i >= 14) ticks += std::stod(field);
  }
  return ticks / sysconf(_SC_CLK_TCK);
}

// CPU cost per frame: less noisy than frames per second on a shared
// machine, and what decides throughput once every core is busy.
benchmark::Counter MsPerFrame(double cpu_seconds, int64_t frames) {
  return benchmark::Counter(frames > 0 ? 1e3 * cpu_seconds / frames : 0.0);
}

// Vehicle v's frames: a lane along x, 5 cm steps.
std::vector<v1::IngestFrameRequest> Frames(const std::string& map, int v) {
  std::vector<v1::IngestFrameRequest> out;
  for (int i = 0; i < kFramesPerVehicle; ++i) {
    out.push_back(TestScene::Get().ImageFrame(
        map, "auv" + std::to_string(v), i,
        Pose2d{0.8 + 0.05 * i, 0.8 + 0.9 * v, 0.0}));
  }
  return out;
}

// One vehicle's frames through the engine, one call at a time.
void IngestEach(engine::MapEngine& engine,
                const std::vector<v1::IngestFrameRequest>& frames) {
  const server::RequestLimits limits;
  for (const auto& f : frames) {
    auto in = server::FrameFromProto(f.map_id(), f.frame(),
                                     engine::ApiFrame::kImage, limits);
    if (!engine.Ingest(*in).ok()) std::abort();
  }
}

// The same, as topomapd drives a stream: a second thread prepares
// (decodes, SIFT) the next frames, one queued at most, while this one
// commits (server::IngestQueue, as IngestStream uses it).
void IngestReadingAhead(engine::MapEngine& engine,
                        const std::vector<v1::IngestFrameRequest>& frames) {
  server::IngestQueue queue(nullptr, 1);
  std::thread reader([&] {
    const server::RequestLimits limits;
    for (const auto& f : frames) {
      auto in = server::FrameFromProto(f.map_id(), f.frame(),
                                       engine::ApiFrame::kImage, limits);
      auto prepared = engine.Prepare(*std::move(in));
      if (!prepared.ok()) std::abort();
      auto pending = std::make_unique<server::PendingFrame>();
      pending->prepared.emplace(*std::move(prepared));
      if (!queue.Push(pending)) std::abort();
    }
    queue.Done();
  });
  while (auto pending = queue.Pop()) {
    if (!engine.Commit(*std::move(pending->prepared)).ok()) std::abort();
  }
  reader.join();
}

// state.range(0) vehicles ingesting into one in-process map (no database)
// at once, each with `ingest`.
void RunEngine(benchmark::State& state,
               void (*ingest)(engine::MapEngine&,
                              const std::vector<v1::IngestFrameRequest>&)) {
  // The same allocator settings as topomapd, so the comparison is fair.
  features::TuneAllocatorForFrames();
  cv::setNumThreads(1);
  const int vehicles = state.range(0);
  std::vector<std::vector<v1::IngestFrameRequest>> frames;
  for (int v = 0; v < vehicles; ++v) frames.push_back(Frames("m", v));
  int64_t total = 0;
  double cpu = 0.0;
  for (auto _ : state) {
    const double cpu0 = ProcessCpuSeconds();
    engine::MapEngine engine;
    const v1::CreateMapRequest spec = TestScene::NewMap("m");
    engine.CreateMap(MapId("m"), engine::MapOptions()).IgnoreError();
    for (const auto& s : spec.sensors()) {
      engine.AddSensor(MapId("m"), *server::SensorFromProto(s)).IgnoreError();
    }
    std::vector<std::thread> threads;
    for (int v = 0; v < vehicles; ++v) {
      threads.emplace_back([&, v] { ingest(engine, frames[v]); });
    }
    for (auto& t : threads) t.join();
    total += vehicles * kFramesPerVehicle;
    cpu += ProcessCpuSeconds() - cpu0;
  }
  state.counters["frames_per_s"] =
      benchmark::Counter(total, benchmark::Counter::kIsRate);
  state.counters["cpu_ms_per_frame"] = MsPerFrame(cpu, total);
}

void BM_EngineIngest(benchmark::State& state) { RunEngine(state, IngestEach); }
BENCHMARK(BM_EngineIngest)
    ->Arg(1)
    ->Arg(4)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(2);

// The fair reference for BM_GrpcIngest, whose streams read ahead the same
// way.
void BM_EngineIngestReadAhead(benchmark::State& state) {
  RunEngine(state, IngestReadingAhead);
}
BENCHMARK(BM_EngineIngestReadAhead)
    ->Arg(1)
    ->Arg(4)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(2);

// topomapd on its default SQLite file, or (`postgres`) on a database of a
// PostgreSQL server of the benchmark's own (storage/pg_test_server.h).
void GrpcIngest(benchmark::State& state, bool postgres) {
  const int vehicles = state.range(0);
  ServerProcess::Options options;
  if (postgres) {
    storage::testing::PgTestServer* pg =
        storage::testing::PgTestServer::Shared();
    absl::StatusOr<std::string> uri =
        pg == nullptr ? absl::UnavailableError("no PostgreSQL")
                      : pg->CreateDatabase();
    if (!uri.ok()) {
      state.SkipWithError("no PostgreSQL test server");
      return;
    }
    options.default_args = false;
    options.args = {"--listen", "127.0.0.1:0",     "--db", *uri, "--log-level",
                    "info",     "--drain-seconds", "10"};
  }
  auto server = ServerProcess::Start(options);
  if (!server.ok()) {
    state.SkipWithError("topomapd did not start");
    return;
  }
  int64_t total = 0, run = 0;
  double server_cpu = 0.0, client_cpu = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    const std::string map = "m" + std::to_string(run++);
    std::vector<std::vector<v1::IngestFrameRequest>> frames;
    for (int v = 0; v < vehicles; ++v) frames.push_back(Frames(map, v));
    auto maps = v1::MapService::NewStub((*server)->channel());
    v1::CreateMapResponse created;
    maps->CreateMap(Ctx().get(), TestScene::NewMap(map), &created);
    const double server0 = ProcessCpuSeconds((*server)->pid());
    const double client0 = ProcessCpuSeconds();
    state.ResumeTiming();
    std::vector<std::thread> threads;
    for (int v = 0; v < vehicles; ++v) {
      threads.emplace_back([&, v] {
        auto mapping = v1::MappingService::NewStub((*server)->NewChannel());
        grpc::ClientContext ctx;
        auto stream = mapping->IngestStream(&ctx);
        std::thread reader([&] {
          v1::IngestAck a;
          while (stream->Read(&a)) {
            if (a.code() != 0) std::abort();
          }
        });
        for (const auto& f : frames[v]) stream->Write(f);
        stream->WritesDone();
        reader.join();
        stream->Finish();
      });
    }
    for (auto& t : threads) t.join();
    total += vehicles * kFramesPerVehicle;
    server_cpu += ProcessCpuSeconds((*server)->pid()) - server0;
    client_cpu += ProcessCpuSeconds() - client0;
  }
  state.counters["frames_per_s"] =
      benchmark::Counter(total, benchmark::Counter::kIsRate);
  state.counters["cpu_ms_per_frame"] = MsPerFrame(server_cpu, total);
  state.counters["client_cpu_ms_per_frame"] = MsPerFrame(client_cpu, total);
  (*server)->Stop();
}

void BM_GrpcIngest(benchmark::State& state) { GrpcIngest(state, false); }
BENCHMARK(BM_GrpcIngest)
    ->Arg(1)
    ->Arg(4)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(2);

// The same through topomapd --db postgresql://... (issue 18).
void BM_GrpcIngestPostgres(benchmark::State& state) { GrpcIngest(state, true); }
BENCHMARK(BM_GrpcIngestPostgres)
    ->Arg(1)
    ->Arg(4)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(2);

// Localisation latency, p50 / p99 over the calls of the run. Arg 0: JPEG
// images against a camera-mapped strip (SIFT runs on the server); arg 1:
// ready-made uint8 descriptors of the 16-D sonar sensor against a
// sonar-mapped strip (no SIFT).
void BM_GrpcLocalize(benchmark::State& state) {
  const bool images = state.range(0) == 0;
  auto server = ServerProcess::Start();
  if (!server.ok()) {
    state.SkipWithError("topomapd did not start");
    return;
  }
  auto maps = v1::MapService::NewStub((*server)->channel());
  auto mapping = v1::MappingService::NewStub((*server)->channel());
  auto nav = v1::NavigationService::NewStub((*server)->channel());
  v1::CreateMapResponse created;
  maps->CreateMap(Ctx().get(), TestScene::NewMap("m"), &created);
  std::mt19937 rng(1);
  std::vector<v1::Observation> sonar_looks;
  for (int i = 0; i < kFramesPerVehicle; ++i) {
    const Pose2d pose{0.8 + 0.05 * i, 0.8, 0.0};
    v1::IngestFrameResponse r;
    if (images) {
      mapping->IngestFrame(Ctx().get(),
                           TestScene::Get().ImageFrame("m", "a", i, pose), &r);
    } else {
      v1::IngestFrameRequest f = TestScene::SonarFrame("m", "a", i, pose, rng);
      sonar_looks.push_back(f.frame().observations(0));
      mapping->IngestFrame(Ctx().get(), f, &r);
    }
  }
  std::vector<v1::LocalizeRequest> queries;
  for (int i = 0; i < 20; ++i) {
    v1::LocalizeRequest q;
    q.set_map_id("m");
    *q.add_observations() = images ? TestScene::Get().CameraObservation(
                                         Pose2d{0.82 + 0.09 * i, 0.81, 0.0})
                                   : sonar_looks[(i * 7) % sonar_looks.size()];
    queries.push_back(q);
  }
  std::vector<double> ms;
  size_t k = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    v1::LocalizeResponse r;
    nav->Localize(Ctx().get(), queries[k++ % queries.size()], &r);
    ms.push_back(std::chrono::duration<double, std::milli>(
                     std::chrono::steady_clock::now() - t0)
                     .count());
  }
  std::sort(ms.begin(), ms.end());
  state.counters["p50_ms"] = ms[ms.size() / 2];
  state.counters["p99_ms"] = ms[std::min(ms.size() - 1, ms.size() * 99 / 100)];
  (*server)->Stop();
}
BENCHMARK(BM_GrpcLocalize)
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(200);

}  // namespace
}  // namespace topomap::tests
