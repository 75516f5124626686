// What the scale-out costs (issue 18, docs/SCALING.md): frames per second
// and CPU per acknowledged frame of ingest on PostgreSQL by
//   arg 0: one topomapd (no --replica-id), direct;
//   arg 1: one replica (--replica-id: leases, fencing), direct;
//   arg 2: three replicas behind nginx (docker/nginx-cluster.conf.in),
//          the maps spread by the topomap-map hash.
// kMaps vehicles, one per map, each on an IngestStream of kFrames 320 x 240
// JPEG frames. CPU is that of the topomapd processes and nginx's (master
// and worker), from /proc; PostgreSQL's (the same work in every case) and
// the client's are left out.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <fstream>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "storage/pg_test_server.h"
#include "tests/nginx_process.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

constexpr int kMaps = 4;
constexpr int kFrames = 40;

// CPU seconds (user + system) used so far by `pid`, and by its children
// still running when `children` (nginx's worker).
double CpuSeconds(pid_t pid, bool children = false) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  std::getline(in, line);
  if (line.empty()) return 0.0;
  std::istringstream rest(line.substr(line.rfind(')') + 2));
  std::string field;
  double ticks = 0.0;
  for (int i = 3; i <= 15 && rest >> field; ++i) {
    if (i >= 14) ticks += std::stod(field);
  }
  double seconds = ticks / sysconf(_SC_CLK_TCK);
  if (children) {
    std::ifstream kids("/proc/" + std::to_string(pid) + "/task/" +
                       std::to_string(pid) + "/children");
    pid_t kid;
    while (kids >> kid) seconds += CpuSeconds(kid);
  }
  return seconds;
}

absl::StatusOr<std::unique_ptr<ServerProcess>> StartOn(const std::string& uri,
                                                       const std::string& id,
                                                       int port) {
  ServerProcess::Options o;
  o.default_args = false;
  o.port = port;
  o.args = {"--listen",
            absl::StrCat("127.0.0.1:", port),
            "--db",
            uri,
            "--log-level",
            "warn",
            "--drain-seconds",
            "1"};
  if (!id.empty()) {
    o.args.insert(o.args.end(), {"--replica-id", id});
  }
  return ServerProcess::Start(o);
}

std::unique_ptr<grpc::ClientContext> MapCtx(const std::string& map) {
  auto c = std::make_unique<grpc::ClientContext>();
  c->set_deadline(std::chrono::system_clock::now() + std::chrono::minutes(5));
  c->AddMetadata("topomap-map", map);
  return c;
}

// One vehicle's frames on one IngestStream; the count acknowledged OK.
int StreamFrames(const std::shared_ptr<grpc::Channel>& channel,
                 const std::string& map,
                 const std::vector<v1::IngestFrameRequest>& frames) {
  auto mapping = v1::MappingService::NewStub(channel);
  auto ctx = MapCtx(map);
  auto stream = mapping->IngestStream(ctx.get());
  std::thread writer([&] {
    for (const auto& f : frames) {
      if (!stream->Write(f)) break;
    }
    stream->WritesDone();
  });
  int ok = 0;
  v1::IngestAck ack;
  while (stream->Read(&ack)) {
    if (ack.code() == 0) ++ok;
  }
  writer.join();
  stream->Finish().ok();
  return ok;
}

void BM_ClusterIngest(benchmark::State& state) {
  const int mode = state.range(0);
  storage::testing::PgTestServer* pg = storage::testing::PgTestServer::Shared();
  if (pg == nullptr) {
    state.SkipWithError("no PostgreSQL test server");
    return;
  }
  std::vector<std::vector<v1::IngestFrameRequest>> frames(kMaps);
  for (int m = 0; m < kMaps; ++m) {
    for (int i = 0; i < kFrames; ++i) {
      frames[m].push_back(TestScene::Get().ImageFrame(
          absl::StrCat("m", m), absl::StrCat("auv", m), i,
          Pose2d{0.8 + 0.05 * i, 0.8 + 0.9 * (m % 4), 0.0}));
    }
  }
  int64_t acked = 0;
  double cpu = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    absl::StatusOr<std::string> uri = pg->CreateDatabase();
    if (!uri.ok()) {
      state.SkipWithError("no database");
      return;
    }
    std::vector<std::unique_ptr<ServerProcess>> servers;
    std::vector<int> ports;
    const int count = mode == 2 ? 3 : 1;
    for (int i = 0; i < count; ++i) {
      ports.push_back(FreePort());
      auto s =
          StartOn(*uri, mode == 0 ? "" : absl::StrCat("r", i), ports.back());
      if (!s.ok()) {
        state.SkipWithError("topomapd did not start");
        return;
      }
      servers.push_back(*std::move(s));
    }
    std::unique_ptr<NginxProcess> nginx;
    std::string address = servers[0]->address();
    if (mode == 2) {
      auto n = NginxProcess::Start(ports);
      if (!n.ok()) {
        state.SkipWithError("nginx did not start");
        return;
      }
      nginx = *std::move(n);
      address = nginx->address();
    }
    std::vector<std::shared_ptr<grpc::Channel>> channels;
    auto maps = v1::MapService::NewStub(
        grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
    for (int m = 0; m < kMaps; ++m) {
      const std::string id = absl::StrCat("m", m);
      v1::CreateMapResponse created;
      if (!maps->CreateMap(MapCtx(id).get(), TestScene::NewMap(id), &created)
               .ok()) {
        state.SkipWithError("CreateMap failed");
        return;
      }
      channels.push_back(
          grpc::CreateChannel(address, grpc::InsecureChannelCredentials()));
    }
    auto cpu_now = [&] {
      double s = 0.0;
      for (auto& p : servers) s += CpuSeconds(p->pid());
      if (nginx != nullptr) s += CpuSeconds(nginx->pid(), true);
      return s;
    };
    const double cpu0 = cpu_now();
    state.ResumeTiming();
    std::vector<std::thread> vehicles;
    std::vector<int> ok(kMaps, 0);
    for (int m = 0; m < kMaps; ++m) {
      vehicles.emplace_back([&, m] {
        ok[m] = StreamFrames(channels[m], absl::StrCat("m", m), frames[m]);
      });
    }
    for (auto& t : vehicles) t.join();
    state.PauseTiming();
    cpu += cpu_now() - cpu0;
    for (int n : ok) acked += n;
    for (auto& s : servers) s->Stop();
    state.ResumeTiming();
  }
  state.counters["frames_per_s"] =
      benchmark::Counter(acked, benchmark::Counter::kIsRate);
  state.counters["cpu_ms_per_frame"] =
      benchmark::Counter(acked > 0 ? 1e3 * cpu / acked : 0.0);
  state.counters["acked"] = acked;
}
BENCHMARK(BM_ClusterIngest)
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(2);

}  // namespace
}  // namespace topomap::tests
