// Issue 14 item 4, "memory returns after they leave": watchers that never
// read hold up to --watch-queue-bytes of changes each while a vehicle
// ingests; once they have gone, the server's resident memory must come
// back near where it was before they came, not stay at its peak (glibc
// keeps freed heap for reuse unless told to give it back).
//
// The map is first grown with nobody watching (the frames' own transient
// memory is then with the allocator already), so what the watched frames
// add on top of that is mostly the watchers' queues; the map's own growth
// from them is a few MiB (measured: 50 watchers of 1500 frames took the
// server from 65 to ~110 MiB, and it stayed there after they left).
#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <iostream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

constexpr int kWatchers = 50;
constexpr int kWarmUpFrames = 300;
constexpr int kWatchedFrames = 1500;

// Long ids make every queued change a few hundred bytes.
const std::string kMap(120, 'm');
const std::string kVehicle(120, 'v');

// VmRSS of `pid` in KiB; -1 when it cannot be read.
int64_t RssKib(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stoll(line.substr(6));
  }
  return -1;
}

// Occurrences of `what` in `text`.
int Count(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t at = text.find(what); at != std::string::npos;
       at = text.find(what, at + what.size())) {
    ++n;
  }
  return n;
}

TEST(WatchMemoryTest, MemoryReturnsAfterSlowWatchersLeave) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  // The topomapd beside it is instrumented too; its allocator keeps freed
  // memory in quarantine, so resident size says nothing about glibc's.
  GTEST_SKIP() << "the sanitizer's allocator replaces glibc's malloc";
#endif
  auto started = ServerProcess::Start(
      "", {"--max-streams", "60", "--max-streams-per-peer", "60"});
  ASSERT_TRUE(started.ok()) << started.status();
  std::unique_ptr<ServerProcess> server = *std::move(started);
  auto maps = v1::MapService::NewStub(server->channel());
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps->CreateMap(Ctx().get(), TestScene::NewMap(kMap), &created).ok());
  auto mapping = v1::MappingService::NewStub(server->channel());
  std::mt19937 rng(5);
  ASSERT_EQ(StreamSonarFrames(*mapping, kMap, kVehicle, 0, kWarmUpFrames, rng),
            absl::OkStatus());
  const int64_t before = RssKib(server->pid());

  // All the watchers on one connection of their own, none reading, whose
  // receive window does not grow (no BDP probing): the changes then wait
  // in the server's queues, not in this process.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  auto inspect = v1::InspectionService::NewStub(grpc::CreateCustomChannel(
      server->address(), grpc::InsecureChannelCredentials(), args));
  v1::WatchMapRequest w;
  w.set_map_id(kMap);
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<v1::MapChange>>> watchers;
  for (int i = 0; i < kWatchers; ++i) {
    contexts.push_back(Ctx());
    watchers.push_back(inspect->WatchMap(contexts.back().get(), w));
  }
  for (auto& r : watchers) r->WaitForInitialMetadata();  // all subscribed
  ASSERT_EQ(StreamSonarFrames(*mapping, kMap, kVehicle, kWarmUpFrames,
                              kWarmUpFrames + kWatchedFrames, rng),
            absl::OkStatus());
  const int64_t peak = RssKib(server->pid());
  // Otherwise the test measures nothing.
  ASSERT_GT(peak - before, 24 << 10)
      << "the watchers' queues did not grow the server: " << before
      << " KiB before, " << peak << " KiB with them";

  for (auto& c : contexts) c->TryCancel();
  for (auto& r : watchers) {
    EXPECT_EQ(r->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  // The event: every WatchMap call has ended on the server (its log line
  // is written once the watcher has left and its queue is freed), and a
  // release has run; it may be one from before the last watcher left, and
  // the next is at most a second later, so the bound is waited for too.
  const int64_t bound = before + (peak - before) / 2;
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::seconds(20);
  int64_t after = peak;
  while (std::chrono::steady_clock::now() < deadline) {
    const std::string log = server->Log();
    if (Count(log, "WatchMap map=") == kWatchers &&
        Count(log, "heap returned to the system") > 0) {
      after = RssKib(server->pid());
      if (after <= bound) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  std::cout << "VmRSS before the watchers " << before / 1024 << " MiB, with "
            << kWatchers << " of them holding queues " << peak / 1024
            << " MiB, after they left " << after / 1024 << " MiB\n";
  EXPECT_LE(after, bound) << "resident KiB: " << before << " before, " << peak
                          << " with the watchers, " << after
                          << " after they left";
  const std::string log = server->Log();
  for (size_t at = log.find("watch queues freed"); at != std::string::npos;
       at = log.find("watch queues freed", at + 1)) {
    std::cout << log.substr(at, log.find('\n', at) - at) << "\n";
  }
  EXPECT_EQ(Count(log, "WatchMap map="), kWatchers);
  EXPECT_GT(Count(log, "heap returned to the system"), 0);

  EXPECT_EQ(server->Stop(), 0);
}

}  // namespace
}  // namespace topomap::tests
