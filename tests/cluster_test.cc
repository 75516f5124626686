// Issue 18 items 1-3: three topomapd replicas (--replica-id) on one
// PostgreSQL server of the test's own, behind a real nginx (Debian's, run in
// the foreground with a temporary prefix) configured from
// docker/nginx-cluster.conf.in. Vehicles stream into several maps through
// nginx, retrying on UNAVAILABLE; one replica after another is killed with
// SIGKILL during ingest and started again. Afterwards every acknowledged
// frame is in PostgreSQL exactly once, and no frame is there that was not
// acknowledged; after each kill the killed replica's maps are served again
// within 10 s.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "client/topomap_client.h"
#include "storage/pg_db.h"
#include "storage/pg_test_server.h"
#include "tests/nginx_process.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

using Clock = std::chrono::steady_clock;

constexpr int kReplicas = 3;
constexpr int kMaps = 6;
constexpr int kKills = 10;
// Short leases, so a killed replica's maps move within seconds (the
// default is 10 s); renewed every third.
constexpr char kLeaseTtl[] = "2";
// A replica back after a kill gets its maps back once the replica that
// took them over saw no call on them for this long.
constexpr char kLeaseIdle[] = "2";
// The acceptance bound of the issue.
constexpr double kFailoverBoundSeconds = 10.0;

absl::StatusOr<std::unique_ptr<ServerProcess>> StartReplica(
    const std::string& uri, int index, int port) {
  ServerProcess::Options o;
  o.default_args = false;
  o.port = port;
  o.drain_seconds = 1;
  o.args = {"--listen",
            absl::StrCat("127.0.0.1:", port),
            "--db",
            uri,
            "--replica-id",
            absl::StrCat("r", index),
            "--lease-ttl-seconds",
            kLeaseTtl,
            "--lease-idle-seconds",
            kLeaseIdle,
            "--drain-seconds",
            "1",
            "--log-level",
            "info",
            "--log-summary-seconds",
            "0"};
  return ServerProcess::Start(o);
}

std::unique_ptr<grpc::ClientContext> MapCtx(const std::string& map,
                                            int seconds = 15) {
  auto c = std::make_unique<grpc::ClientContext>();
  c->set_deadline(std::chrono::system_clock::now() +
                  std::chrono::seconds(seconds));
  c->AddMetadata("topomap-map", map);  // what nginx routes on
  return c;
}

bool Retryable(const grpc::Status& s) {
  return s.error_code() == grpc::StatusCode::UNAVAILABLE ||
         s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED;
}

// One vehicle on one map: frames one after another, each resent (the same
// request) until it is acknowledged.
struct Vehicle {
  std::string map, id;
  std::mutex mu;
  std::vector<std::pair<int64_t, Clock::time_point>> acks;  // under mu
  int64_t retries = 0;                                      // under mu
  std::vector<std::string> errors;                          // under mu

  // The time of the first acknowledgement after `t`, if any.
  std::optional<Clock::time_point> FirstAckAfter(Clock::time_point t) {
    std::lock_guard lock(mu);
    for (auto it = acks.rbegin(); it != acks.rend(); ++it) {
      if (it->second <= t) {
        if (it == acks.rbegin()) return std::nullopt;
        return std::prev(it)->second;
      }
    }
    if (acks.empty()) return std::nullopt;
    return acks.front().second;
  }
  size_t Acked() {
    std::lock_guard lock(mu);
    return acks.size();
  }
};

void Drive(Vehicle& v, const std::string& address, int lane,
           const std::atomic<bool>& stop) {
  auto channel =
      grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
  auto mapping = v1::MappingService::NewStub(channel);
  std::mt19937 rng(100 + lane);
  const auto give_up = Clock::now() + std::chrono::minutes(10);
  for (int64_t seq = 0; !stop.load(); ++seq) {
    const v1::IngestFrameRequest request = TestScene::SonarFrame(
        v.map, v.id, seq, Pose2d{1.0 + 0.01 * (seq % 300), 1.0, 0.0}, rng);
    for (;;) {
      v1::IngestFrameResponse response;
      const grpc::Status s =
          mapping->IngestFrame(MapCtx(v.map).get(), request, &response);
      if (s.ok()) {
        std::lock_guard lock(v.mu);
        v.acks.emplace_back(seq, Clock::now());
        break;
      }
      if (!Retryable(s) || Clock::now() > give_up) {
        std::lock_guard lock(v.mu);
        v.errors.push_back(absl::StrCat("frame ", seq, ": ", s.error_code(),
                                        " ", s.error_message()));
        return;
      }
      {
        std::lock_guard lock(v.mu);
        ++v.retries;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

double Seconds(Clock::duration d) {
  return std::chrono::duration<double>(d).count();
}

// Waits (at most `limit`) until every vehicle has an acknowledgement after
// `t`; returns the longest wait over the vehicles, or -1 on the limit.
double AllServedAfter(std::vector<std::unique_ptr<Vehicle>>& vehicles,
                      Clock::time_point t, std::chrono::seconds limit) {
  const auto deadline = Clock::now() + limit;
  while (Clock::now() < deadline) {
    double longest = 0;
    bool all = true;
    for (auto& v : vehicles) {
      std::optional<Clock::time_point> first = v->FirstAckAfter(t);
      if (!first) {
        all = false;
        break;
      }
      longest = std::max(longest, Seconds(*first - t));
    }
    if (all) return longest;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return -1;
}

TEST(ClusterTest, KilledReplicasLoseNoAcknowledgedFrame) {
  storage::testing::PgTestServer* pg = storage::testing::PgTestServer::Shared();
  ASSERT_NE(pg, nullptr);
  absl::StatusOr<std::string> uri = pg->CreateDatabase();
  ASSERT_TRUE(uri.ok()) << uri.status();

  std::vector<int> ports;
  std::vector<std::unique_ptr<ServerProcess>> replicas, killed;
  for (int i = 0; i < kReplicas; ++i) {
    ports.push_back(FreePort());
    auto r = StartReplica(*uri, i, ports.back());
    ASSERT_TRUE(r.ok()) << r.status();
    replicas.push_back(*std::move(r));
  }
  auto nginx = NginxProcess::Start(ports);
  ASSERT_TRUE(nginx.ok()) << nginx.status();
  const std::string front = (*nginx)->address();
  auto dump_logs = [&] {
    std::string all = absl::StrCat("nginx error.log:\n", (*nginx)->ErrorLog());
    for (auto* list : {&killed, &replicas}) {
      for (auto& r : *list) {
        if (r != nullptr) absl::StrAppend(&all, "--- replica:\n", r->Log());
      }
    }
    return all;
  };

  // The maps, created through the front door (any replica may create).
  auto maps = v1::MapService::NewStub(
      grpc::CreateChannel(front, grpc::InsecureChannelCredentials()));
  std::vector<std::unique_ptr<Vehicle>> vehicles;
  for (int m = 0; m < kMaps; ++m) {
    const std::string id = absl::StrCat("reef-", m);
    v1::CreateMapResponse created;
    grpc::Status s;
    for (int attempt = 0; attempt < 100; ++attempt) {
      s = maps->CreateMap(MapCtx(id).get(), TestScene::NewMap(id), &created);
      if (!Retryable(s)) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ASSERT_TRUE(s.ok()) << s.error_message();
    auto v = std::make_unique<Vehicle>();
    v->map = id;
    v->id = absl::StrCat("auv-", m);
    vehicles.push_back(std::move(v));
  }
  // ListMaps from any replica lists them all (the shared catalog).
  for (int i = 0; i < kReplicas; ++i) {
    auto direct = v1::MapService::NewStub(replicas[i]->channel());
    v1::ListMapsResponse listed;
    ASSERT_TRUE(
        direct->ListMaps(Ctx().get(), v1::ListMapsRequest(), &listed).ok());
    EXPECT_EQ(listed.map_ids_size(), kMaps);
  }

  std::atomic<bool> stop{false};
  std::vector<std::thread> drivers;
  for (int i = 0; i < kMaps; ++i) {
    drivers.emplace_back([&, i] { Drive(*vehicles[i], front, i, stop); });
  }
  ASSERT_GE(AllServedAfter(vehicles, Clock::now(), std::chrono::seconds(30)), 0)
      << dump_logs();

  std::vector<double> failovers;
  for (int kill = 0; kill < kKills; ++kill) {
    const int victim = kill % kReplicas;
    // Let ingest run a moment, so that frames are in flight at the kill.
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    const auto killed_at = Clock::now();
    ASSERT_EQ(::kill(replicas[victim]->pid(), SIGKILL), 0);
    killed.push_back(std::move(replicas[victim]));
    // Every map, the killed replica's included, is acknowledged again.
    const double failover =
        AllServedAfter(vehicles, killed_at, std::chrono::seconds(30));
    ASSERT_GE(failover, 0) << "kill " << kill << ": a map was not served "
                           << "again within 30 s\n"
                           << dump_logs();
    failovers.push_back(failover);
    EXPECT_LT(failover, kFailoverBoundSeconds) << "kill " << kill;

    // The replica comes back on its port; nginx routes its maps to it
    // again once its fail_timeout (2 s) is over, and it takes them once
    // their holder, which then sees no call on them, released them
    // (--lease-idle-seconds). The next kill comes after that, so that it
    // hits a replica serving its own maps.
    auto back = StartReplica(*uri, victim, ports[victim]);
    ASSERT_TRUE(back.ok()) << back.status();
    replicas[victim] = *std::move(back);
    std::this_thread::sleep_for(std::chrono::seconds(5));
    ASSERT_GE(AllServedAfter(vehicles, Clock::now(), std::chrono::seconds(30)),
              0)
        << dump_logs();
  }
  stop = true;
  for (auto& t : drivers) t.join();

  // What the vehicles were told. The longest a map went without an
  // acknowledgement, kills and a replica's return (its maps moving back)
  // included.
  std::set<std::tuple<std::string, std::string, int64_t>> acked;
  int64_t retries = 0;
  double longest_gap = 0;
  for (auto& v : vehicles) {
    std::lock_guard lock(v->mu);
    EXPECT_TRUE(v->errors.empty()) << v->map << ": " << v->errors.front();
    for (size_t i = 0; i < v->acks.size(); ++i) {
      EXPECT_TRUE(acked.emplace(v->map, v->id, v->acks[i].first).second);
      if (i > 0) {
        longest_gap = std::max(
            longest_gap, Seconds(v->acks[i].second - v->acks[i - 1].second));
      }
    }
    retries += v->retries;
  }
  EXPECT_LT(longest_gap, kFailoverBoundSeconds);
  // What PostgreSQL holds: every acknowledged frame once, nothing else.
  auto db = storage::PgDatabase::Open(*uri);
  ASSERT_TRUE(db.ok()) << db.status();
  auto rows = (*db)->Cached(
      "SELECT map, vehicle, sequence, count(*) FROM frames "
      "GROUP BY map, vehicle, sequence");
  ASSERT_TRUE(rows.ok()) << rows.status();
  std::set<std::tuple<std::string, std::string, int64_t>> stored;
  int64_t duplicated = 0;
  for (;;) {
    absl::StatusOr<bool> row = (*rows)->Step();
    ASSERT_TRUE(row.ok()) << row.status();
    if (!*row) break;
    stored.emplace((*rows)->ColumnText(0), (*rows)->ColumnText(1),
                   (*rows)->ColumnInt(2));
    if ((*rows)->ColumnInt(3) != 1) ++duplicated;
  }
  EXPECT_EQ(duplicated, 0);
  EXPECT_EQ(stored.size(), acked.size());
  EXPECT_TRUE(stored == acked) << "stored and acknowledged frames differ";

  // And what the replicas serve, through the front door.
  for (auto& v : vehicles) {
    v1::DescribeMapRequest d;
    d.set_map_id(v->map);
    v1::MapDescription desc;
    grpc::Status s;
    for (int attempt = 0; attempt < 200; ++attempt) {
      s = maps->DescribeMap(MapCtx(v->map).get(), d, &desc);
      if (!Retryable(s)) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(desc.frames(), static_cast<int64_t>(v->Acked())) << v->map;
  }

  std::sort(failovers.begin(), failovers.end());
  std::printf(
      "cluster: %zu frames acknowledged over %d kills, %lld retries; "
      "failover (kill -> every map acknowledged again) min %.2f s, median "
      "%.2f s, max %.2f s; longest a map went unacknowledged: %.2f s\n",
      acked.size(), kKills, static_cast<long long>(retries), failovers.front(),
      failovers[failovers.size() / 2], failovers.back(), longest_gap);
  for (auto& r : replicas) EXPECT_EQ(r->Stop(), 0) << r->Log();
}

// The client library sets topomap-map on every map-scoped call, so all of
// a map's calls reach one replica through nginx (its access log names the
// map and the replica of each call), and its retries ride out a replica
// that does not serve the map yet.
TEST(ClusterTest, TheClientLibraryRoutesEveryCallOfAMapToOneReplica) {
  storage::testing::PgTestServer* pg = storage::testing::PgTestServer::Shared();
  ASSERT_NE(pg, nullptr);
  absl::StatusOr<std::string> uri = pg->CreateDatabase();
  ASSERT_TRUE(uri.ok()) << uri.status();
  std::vector<int> ports;
  std::vector<std::unique_ptr<ServerProcess>> replicas;
  for (int i = 0; i < kReplicas; ++i) {
    ports.push_back(FreePort());
    auto r = StartReplica(*uri, i, ports.back());
    ASSERT_TRUE(r.ok()) << r.status();
    replicas.push_back(*std::move(r));
  }
  auto nginx = NginxProcess::Start(ports);
  ASSERT_TRUE(nginx.ok()) << nginx.status();

  client::ClientOptions o;
  o.server = (*nginx)->address();
  o.max_retries = 10;
  auto c = client::TopomapClient::Create(o);
  ASSERT_TRUE(c.ok()) << c.status();
  const std::vector<std::string> ids = {"north", "south", "east", "west"};
  std::mt19937 rng(5);
  for (const std::string& id : ids) {
    ASSERT_TRUE((*c)->CreateMap(TestScene::NewMap(id)).ok());
    for (int seq = 0; seq < 3; ++seq) {
      const v1::IngestFrameRequest f = TestScene::SonarFrame(
          id, "auv", seq, Pose2d{1.0 + 0.01 * seq, 1.0, 0.0}, rng);
      absl::StatusOr<v1::IngestResult> r = (*c)->IngestFrame(id, f.frame());
      ASSERT_TRUE(r.ok()) << r.status();
    }
    absl::StatusOr<v1::MapDescription> d = (*c)->DescribeMap(id);
    ASSERT_TRUE(d.ok()) << d.status();
    EXPECT_EQ(d->frames(), 3);
    ASSERT_TRUE((*c)->GetMapGraph(id, true, 0).ok());
  }
  absl::StatusOr<std::vector<std::string>> listed = (*c)->ListMaps();
  ASSERT_TRUE(listed.ok()) << listed.status();
  EXPECT_EQ(listed->size(), ids.size());

  for (auto& r : replicas) EXPECT_EQ(r->Stop(), 0) << r->Log();
  // nginx writes a call's line when the call ends: every call has ended.
  const std::string log = (*nginx)->AccessLog();
  std::map<std::string, std::set<std::string>> upstreams;  // by map
  std::map<std::string, int> calls;
  for (absl::string_view line : absl::StrSplit(log, '\n', absl::SkipEmpty())) {
    const size_t m = line.find(" map=");
    const size_t u = line.find(" upstream=");
    ASSERT_NE(m, absl::string_view::npos) << line;
    ASSERT_NE(u, absl::string_view::npos) << line;
    const std::string map(line.substr(m + 5, u - m - 5));
    if (line.find("ListMaps") != absl::string_view::npos) {
      EXPECT_EQ(map, "-") << line;  // not map-scoped: nginx logs "-"
      continue;
    }
    ++calls[map];
    upstreams[map].emplace(line.substr(u + 10));
  }
  for (const std::string& id : ids) {
    // CreateMap, 3 x IngestFrame, DescribeMap, GetMapGraph.
    EXPECT_GE(calls[id], 6) << id << "\n" << log;
    EXPECT_EQ(upstreams[id].size(), 1u) << id << "\n" << log;
  }
  EXPECT_EQ(calls.count("-"), 0u) << "a map-scoped call without topomap-map\n"
                                  << log;
}

// A WatchMap stream holds its map on its replica (a watched map is not
// idle), and when the replica loses the map's lease anyway it is told so:
// the stream ends UNAVAILABLE naming the replica, where it used to get
// no more changes and no word.
TEST(ClusterTest, AWatcherKeepsItsMapAndIsToldWhenItsReplicaLosesIt) {
  storage::testing::PgTestServer* pg = storage::testing::PgTestServer::Shared();
  ASSERT_NE(pg, nullptr);
  absl::StatusOr<std::string> uri = pg->CreateDatabase();
  ASSERT_TRUE(uri.ok()) << uri.status();
  const int p0 = FreePort(), p1 = FreePort();
  auto r0 = StartReplica(*uri, 0, p0);
  ASSERT_TRUE(r0.ok()) << r0.status();
  auto r1 = StartReplica(*uri, 1, p1);
  ASSERT_TRUE(r1.ok()) << r1.status();
  const std::string map = "watched";
  auto maps = v1::MapService::NewStub((*r0)->channel());
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps->CreateMap(MapCtx(map).get(), TestScene::NewMap(map), &created)
          .ok());
  auto mapping = v1::MappingService::NewStub((*r0)->channel());
  std::mt19937 rng(4);
  auto ingest = [&](int64_t seq) {
    v1::IngestFrameResponse result;
    return mapping->IngestFrame(
        MapCtx(map).get(),
        TestScene::SonarFrame(map, "auv", seq,
                              Pose2d{1.0 + 0.01 * seq, 1.0, 0.0}, rng),
        &result);
  };
  ASSERT_TRUE(ingest(0).ok());

  auto inspect = v1::InspectionService::NewStub((*r0)->channel());
  v1::WatchMapRequest w;
  w.set_map_id(map);
  auto watch_ctx = MapCtx(map, 120);
  auto watcher = inspect->WatchMap(watch_ctx.get(), w);
  watcher->WaitForInitialMetadata();
  // Three idle periods (kLeaseIdle) with only the watcher on the map: r0
  // still serves it, so the watcher gets the next frame's change.
  std::this_thread::sleep_for(std::chrono::seconds(6));
  ASSERT_TRUE(ingest(1).ok());
  v1::MapChange change;
  ASSERT_TRUE(watcher->Read(&change));
  EXPECT_EQ(change.sequence(), 1);

  // r1 takes the lease (expired by SQL, as a stalled r0 would leave it):
  // r0's next renewal fails, it unloads the map and ends the watcher.
  auto db = storage::PgDatabase::Open(*uri);
  ASSERT_TRUE(db.ok()) << db.status();
  auto describe = v1::MapService::NewStub((*r1)->channel());
  bool taken = false;
  for (int attempt = 0; attempt < 200 && !taken; ++attempt) {
    ASSERT_TRUE((*db)
                    ->Exec("UPDATE map_leases SET expires_at = now() - "
                           "interval '1 second'")
                    .ok());
    v1::DescribeMapRequest d;
    d.set_map_id(map);
    v1::MapDescription info;
    taken = describe->DescribeMap(MapCtx(map).get(), d, &info).ok();
    if (!taken) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_TRUE(taken);
  while (watcher->Read(&change)) {
  }
  const grpc::Status ended = watcher->Finish();
  EXPECT_EQ(ended.error_code(), grpc::StatusCode::UNAVAILABLE)
      << ended.error_message();
  EXPECT_NE(ended.error_message().find("no longer served by replica r0"),
            std::string::npos)
      << ended.error_message();
  EXPECT_NE(ended.error_message().find("watch again"), std::string::npos);
  EXPECT_EQ((*r0)->Stop(), 0) << (*r0)->Log();
  EXPECT_EQ((*r1)->Stop(), 0) << (*r1)->Log();
}

}  // namespace
}  // namespace topomap::tests
