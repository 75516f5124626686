// SQLite and PostgreSQL storage costs (storage/). Numbers are per frame / per
// checkpoint on this machine's disk; see TOPOMAP_BENCH_DIR in
// bench/storage.cmake.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "storage/blob_codec.h"
#include "storage/checkpoint_io.h"
#include "storage/frame_log.h"
#include "storage/pg_test_server.h"
#include "storage/postgres_store.h"
#include "storage/schema.h"
#include "storage/sqlite_db.h"
#include "storage/sqlite_store.h"
#include "storage/test_frames.h"

namespace topomap::storage {
namespace {

std::string BenchFile(const std::string& name) {
  const char* dir = std::getenv("TOPOMAP_BENCH_DIR");
  const std::string path = std::string(dir != nullptr ? dir : "/tmp") +
                           "/topomap_" + name + "_" + std::to_string(getpid()) +
                           ".db";
  for (const char* suffix : {"", "-wal", "-shm"}) {
    std::filesystem::remove(path + suffix);
  }
  return path;
}

void RemoveDb(const std::string& path) {
  for (const char* suffix : {"", "-wal", "-shm"}) {
    std::filesystem::remove(path + suffix);
  }
}

const MapId kMap("bench");

std::unique_ptr<SqliteStore> OpenStore(const std::string& path,
                                       Synchronous sync) {
  StoreOptions options;
  options.path = path;
  options.synchronous = sync;
  auto store = SqliteStore::Open(options);
  if (!store.ok()) std::abort();
  if (!(*store)->CreateMap(kMap, {}).ok()) std::abort();
  return *std::move(store);
}

// One ingested 320 x 240 frame: 500 SIFT descriptors (uint8-able), their
// keypoints and the result, committed through SqliteStore::CommitFrame (one
// transaction each). Arg 0: 0 = FULL, 1 = NORMAL.
void BM_CommitFrame(benchmark::State& state) {
  const Synchronous sync =
      state.range(0) == 0 ? Synchronous::kFull : Synchronous::kNormal;
  const std::string path = BenchFile("commit");
  {
    auto store = OpenStore(path, sync);
    int64_t seq = 0;
    // Frames are made outside the timed region.
    testing::TestFrame t = testing::MakeFrame(kMap, VehicleId("v"), 0, 500);
    for (auto _ : state) {
      t.frame.sequence = t.result.sequence = seq++;
      auto id = store->CommitFrame(kMap, t.frame, t.perceptions, t.result);
      if (!id.ok()) state.SkipWithError(id.status().ToString().c_str());
    }
    state.SetItemsProcessed(state.iterations());
    state.counters["payload_bytes"] = static_cast<double>(
        EncodeFramePayload(t.frame.observations, t.perceptions)->size());
  }
  RemoveDb(path);
}
BENCHMARK(BM_CommitFrame)->Arg(0)->Arg(1)->ArgName("normal")->UseRealTime();

// Group commit for reference: Arg(1) frames per transaction (same INSERT as
// CommitFrame), FULL or NORMAL by Arg(0). Time is per frame.
void BM_GroupCommit(benchmark::State& state) {
  const std::string path = BenchFile("group");
  const int group = static_cast<int>(state.range(1));
  {
    auto store = OpenStore(path, Synchronous::kFull);  // creates the schema
  }
  absl::StatusOr<Database> db = Database::Open(path, {});
  if (!db.ok()) std::abort();
  db->Exec("PRAGMA journal_mode = WAL").IgnoreError();
  db->Exec(state.range(0) == 0 ? "PRAGMA synchronous = FULL"
                               : "PRAGMA synchronous = NORMAL")
      .IgnoreError();
  testing::TestFrame t = testing::MakeFrame(kMap, VehicleId("v"), 0, 500);
  int64_t seq = 0;
  for (auto _ : state) {
    auto txn = Transaction::Begin(*db);
    if (!txn.ok()) std::abort();
    for (int i = 0; i < group; ++i) {
      t.frame.sequence = t.result.sequence = seq++;
      if (!InsertFrame(*db, kMap, t.frame, t.perceptions, t.result).ok()) {
        std::abort();
      }
    }
    if (!txn->Commit().ok()) std::abort();
  }
  state.SetItemsProcessed(state.iterations() * group);
  state.counters["us_per_frame"] = benchmark::Counter(
      static_cast<double>(state.iterations() * group),
      benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  RemoveDb(path);
}
BENCHMARK(BM_GroupCommit)
    ->Args({0, 1})
    ->Args({0, 4})
    ->Args({0, 16})
    ->Args({1, 1})
    ->Args({1, 16})
    ->ArgNames({"normal", "group"})
    ->UseRealTime();

// A map of `nodes` 128-D cells (a ring with chords: 6 neighbours each) and
// `places` places with 5 node links each and an odometry chain.
engine::MapSnapshot BigSnapshot(const engine::SensorConfig& camera, int nodes,
                                int places) {
  engine::MapSnapshot s;
  s.id = kMap;
  engine::SensorSnapshot cam{camera, {}};
  cam.gcs.dimension = 128;
  cam.gcs.nodes.resize(nodes);
  uint32_t x = 1;
  for (int i = 0; i < nodes; ++i) {
    gcs::Node& n = cam.gcs.nodes[i];
    n.id = NodeId(i);
    n.prototype.resize(128);
    for (int d = 0; d < 128; ++d) {
      x = x * 1664525u + 1013904223u;
      n.prototype[d] = static_cast<float>(x >> 8) / 65536.0f;
    }
    n.position = {0.01 * i, 0.02 * i};
    n.win_count = i;
    n.signal_counter = 0.5;
    n.error = 1.25;
    n.last_update = i;
    for (int k : {1, 2, 3}) {
      n.neighbours.push_back(NodeId((i - k + nodes) % nodes));
      n.neighbours.push_back(NodeId((i + k) % nodes));
    }
    std::sort(n.neighbours.begin(), n.neighbours.end());
  }
  cam.gcs.next_id = nodes;
  s.sensors.push_back(std::move(cam));
  for (int i = 1; i <= places; ++i) {
    map::Place p;
    p.id = PlaceId(i);
    p.pose = {0.1 * i, 0.0, 0.0};
    p.vehicle = VehicleId("v");
    p.timestamp = i;
    for (int k = 0; k < 5; ++k) {
      p.observed_nodes.emplace_back(SensorId("cam"),
                                    NodeId((i * 5 + k) % nodes));
    }
    s.places.push_back(std::move(p));
    if (i > 1) s.edges.push_back({PlaceId(i - 1), PlaceId(i), 0.1});
  }
  s.next_place_id = places + 1;
  s.frames = 1;
  return s;
}

// The design the log replaces, for comparison: each frame's transaction
// also rewrites the Arg(0) GCS nodes the frame moved (winners and their
// neighbours: prototype, position, counters), on a map of 20k nodes. FULL.
void BM_CommitFrameWithNodes(benchmark::State& state) {
  const std::string path = BenchFile("nodes");
  const int moved = static_cast<int>(state.range(0));
  constexpr int kNodes = 20000;
  const engine::SensorConfig camera =
      engine::SensorConfig::Camera(SensorId("cam"), CameraModel());
  {
    auto store = OpenStore(path, Synchronous::kFull);
    if (!store->AddSensor(kMap, camera).ok()) std::abort();
    testing::TestFrame t = testing::MakeFrame(kMap, VehicleId("v"), 0, 500);
    const int64_t log_id =
        *store->CommitFrame(kMap, t.frame, t.perceptions, t.result);
    if (!store->WriteCheckpoint(BigSnapshot(camera, kNodes, 10), log_id).ok()) {
      std::abort();
    }
  }
  absl::StatusOr<Database> db = Database::Open(path, {});
  if (!db.ok()) std::abort();
  db->Exec("PRAGMA synchronous = FULL").IgnoreError();
  testing::TestFrame t = testing::MakeFrame(kMap, VehicleId("v"), 0, 500);
  const Blob proto = EncodeFloats(std::vector<float>(128, 1.5f));
  int64_t seq = 1;
  uint32_t x = 7;
  for (auto _ : state) {
    auto txn = Transaction::Begin(*db);
    if (!txn.ok()) std::abort();
    t.frame.sequence = t.result.sequence = seq++;
    if (!InsertFrame(*db, kMap, t.frame, t.perceptions, t.result).ok()) {
      std::abort();
    }
    auto s = db->Cached(
        "UPDATE gcs_nodes SET prototype = ?, x = ?, y = ?, win_count = "
        "win_count + 1, signal_counter = ?, error = ?, last_update = ? "
        "WHERE map = ? AND sensor = 'cam' AND id = ?");
    if (!s.ok()) std::abort();
    for (int i = 0; i < moved; ++i) {
      x = x * 1664525u + 1013904223u;
      (*s)->Reset();
      (*s)->BindBlob(1, proto).Bind(2, 0.5).Bind(3, 0.25).Bind(4, 0.1);
      (*s)->Bind(5, 2.0).Bind(6, seq).Bind(7, kMap.value());
      (*s)->Bind(8, static_cast<int64_t>(x % kNodes));
      if (!(*s)->Run().ok()) std::abort();
    }
    if (!txn->Commit().ok()) std::abort();
  }
  state.SetItemsProcessed(state.iterations());
  RemoveDb(path);
}
BENCHMARK(BM_CommitFrameWithNodes)
    ->Arg(500)
    ->Arg(2000)
    ->ArgName("nodes")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Writes (Arg 0 = 0) or loads (Arg 0 = 1) a checkpoint of 100k nodes and
// 20k places; reports database bytes per node.
void BM_Checkpoint100k(benchmark::State& state) {
  const bool load = state.range(0) == 1;
  const std::string path = BenchFile("checkpoint");
  {
    auto store = OpenStore(path, Synchronous::kFull);
    const engine::SensorConfig camera =
        engine::SensorConfig::Camera(SensorId("cam"), CameraModel());
    if (!store->AddSensor(kMap, camera).ok()) std::abort();
    testing::TestFrame t = testing::MakeFrame(kMap, VehicleId("v"), 0, 500);
    const int64_t log_id =
        *store->CommitFrame(kMap, t.frame, t.perceptions, t.result);
    const engine::MapSnapshot snap = BigSnapshot(camera, 100000, 20000);
    if (!store->WriteCheckpoint(snap, log_id).ok()) std::abort();
    for (auto _ : state) {
      if (load) {
        auto m = store->LoadMap(kMap);
        if (!m.ok() || m->checkpoint->sensors[0].gcs.nodes.size() != 100000) {
          state.SkipWithError("load failed");
        }
        benchmark::DoNotOptimize(m);
      } else {
        if (!store->WriteCheckpoint(snap, log_id).ok()) {
          state.SkipWithError("write failed");
        }
      }
    }
  }
  // Fold the WAL into the file, then measure it.
  absl::StatusOr<Database> db = Database::Open(path, {});
  if (db.ok()) {
    db->Exec("PRAGMA wal_checkpoint(TRUNCATE)").IgnoreError();
    const int64_t pages = *db->QueryInt("PRAGMA page_count");
    const int64_t free_pages = *db->QueryInt("PRAGMA freelist_count");
    const int64_t page = *db->QueryInt("PRAGMA page_size");
    state.counters["db_bytes_per_node"] =
        static_cast<double>((pages - free_pages) * page) / 100000.0;
    absl::StatusOr<int64_t> node_bytes = db->QueryInt(
        "SELECT sum(pgsize) FROM dbstat WHERE name IN ('gcs_nodes', "
        "'sqlite_autoindex_gcs_nodes_1', 'gcs_edges')");
    if (node_bytes.ok()) {
      state.counters["gcs_bytes_per_node"] =
          static_cast<double>(*node_bytes) / 100000.0;
    }
  }
  RemoveDb(path);
}
BENCHMARK(BM_Checkpoint100k)
    ->Arg(0)
    ->Arg(1)
    ->ArgName("load")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(3);

// A map of `nodes` cells in a SqliteStore on disk (FULL), for the delta
// checkpoint benchmarks below; `log_id` is its one logged frame.
struct DeltaFixture {
  std::string path;
  std::unique_ptr<SqliteStore> store;
  engine::SensorConfig camera =
      engine::SensorConfig::Camera(SensorId("cam"), CameraModel());
  int64_t log_id = 0;
};
DeltaFixture MakeDeltaFixture(const std::string& name, int nodes) {
  DeltaFixture f;
  f.path = BenchFile(name);
  f.store = OpenStore(f.path, Synchronous::kFull);
  if (!f.store->AddSensor(kMap, f.camera).ok()) std::abort();
  testing::TestFrame t = testing::MakeFrame(kMap, VehicleId("v"), 0, 500);
  f.log_id = *f.store->CommitFrame(kMap, t.frame, t.perceptions, t.result);
  if (!f.store
           ->WriteCheckpoint(BigSnapshot(f.camera, nodes, nodes / 5), f.log_id)
           .ok()) {
    std::abort();
  }
  return f;
}

// What a loop closure leaves for the next checkpoint: every one of the
// `nodes` cells only moved (gcs::GcsChanges::moved), nothing else changed.
engine::MapDelta AllMovedDelta(const engine::SensorConfig& camera, int nodes,
                               int round) {
  engine::MapDelta d;
  d.id = kMap;
  engine::SensorDelta& s = d.sensors.emplace_back();
  s.config = camera;
  s.gcs.dimension = 128;
  s.gcs.next_id = nodes;
  s.gcs.moved.reserve(nodes);
  for (int i = 0; i < nodes; ++i) {
    s.gcs.moved.emplace_back(
        NodeId(i), Eigen::Vector2d(0.01 * i + 1e-3 * round, 0.02 * i));
  }
  d.places.next_id = nodes / 5 + 1;
  d.frames = 1;
  return d;
}

// One delta checkpoint (SqliteStore::WriteCheckpointDelta, one
// transaction, FULL) in which every cell of an Arg(0)-cell map has only
// moved: the checkpoint after a loop closure (issue 16 item 4).
void BM_DeltaCheckpointAllMoved(benchmark::State& state) {
  const int nodes = static_cast<int>(state.range(0));
  DeltaFixture f = MakeDeltaFixture("delta_moved", nodes);
  int round = 0;
  for (auto _ : state) {
    state.PauseTiming();
    const engine::MapDelta d = AllMovedDelta(f.camera, nodes, ++round);
    state.ResumeTiming();
    if (!f.store->WriteCheckpointDelta(d, f.log_id).ok()) {
      state.SkipWithError("delta failed");
    }
  }
  state.SetItemsProcessed(state.iterations() * nodes);
  f.store.reset();
  RemoveDb(f.path);
}
BENCHMARK(BM_DeltaCheckpointAllMoved)
    ->Arg(10000)
    ->Arg(100000)
    ->ArgName("cells")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(5);

// What BM_DeltaCheckpointAllMoved's write is made of, on the same file:
// the position statements of every moved cell (`statements_ms`) and the
// commit with its fsyncs (`commit_ms`), timed apart in one transaction.
// Arg(1) = 0: one `UPDATE gcs_nodes SET x, y` per cell (what
// WriteGcsDelta did before the position chunks); 1: the store's own
// WriteCheckpointDelta rows (checkpoint_io.cc) as they are now.
void BM_DeltaCheckpointAllMovedParts(benchmark::State& state) {
  const int nodes = static_cast<int>(state.range(0));
  const bool per_row = state.range(1) == 0;
  DeltaFixture f = MakeDeltaFixture("delta_parts", nodes);
  f.store.reset();
  absl::StatusOr<Database> db = Database::Open(f.path, {});
  if (!db.ok()) std::abort();
  db->Exec("PRAGMA journal_mode = WAL").IgnoreError();
  db->Exec("PRAGMA synchronous = FULL").IgnoreError();
  double statements_s = 0, commit_s = 0;
  int round = 0;
  for (auto _ : state) {
    const engine::MapDelta d = AllMovedDelta(f.camera, nodes, ++round);
    const auto t0 = std::chrono::steady_clock::now();
    auto txn = Transaction::Begin(*db);
    if (!txn.ok()) std::abort();
    if (per_row) {
      auto s = db->Cached(
          "UPDATE gcs_nodes SET x = ?4, y = ?5 WHERE map = ?1 AND "
          "sensor = ?2 AND id = ?3");
      if (!s.ok()) std::abort();
      for (const auto& [id, p] : d.sensors[0].gcs.moved) {
        (*s)->Reset();
        (*s)->Bind(1, kMap.value()).Bind(2, std::string("cam"));
        (*s)->Bind(3, id.value()).Bind(4, p.x()).Bind(5, p.y());
        if (!(*s)->Run().ok()) std::abort();
      }
    } else if (!WriteDeltaRows(*db, d, f.log_id, 0).ok()) {
      std::abort();
    }
    const auto t1 = std::chrono::steady_clock::now();
    if (!txn->Commit().ok()) std::abort();
    const auto t2 = std::chrono::steady_clock::now();
    statements_s += std::chrono::duration<double>(t1 - t0).count();
    commit_s += std::chrono::duration<double>(t2 - t1).count();
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["statements_ms"] = 1e3 * statements_s / n;
  state.counters["commit_ms"] = 1e3 * commit_s / n;
  db->Exec("PRAGMA wal_checkpoint(TRUNCATE)").IgnoreError();
  RemoveDb(f.path);
}
BENCHMARK(BM_DeltaCheckpointAllMovedParts)
    ->Args({10000, 0})
    ->Args({100000, 0})
    ->Args({10000, 1})
    ->Args({100000, 1})
    ->ArgNames({"cells", "store"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(5);

// LoadMap of an Arg(0)-cell map (SqliteStore) whose positions are all in
// the rows (Arg(1) = 0: after a full checkpoint) or all in position
// chunks (1: after a delta in which every cell moved), which the load
// overlays on the rows.
void BM_LoadAfterAllMoved(benchmark::State& state) {
  const int nodes = static_cast<int>(state.range(0));
  DeltaFixture f = MakeDeltaFixture("load_moved", nodes);
  if (state.range(1) == 1 &&
      !f.store
           ->WriteCheckpointDelta(AllMovedDelta(f.camera, nodes, 1), f.log_id)
           .ok()) {
    std::abort();
  }
  for (auto _ : state) {
    auto m = f.store->LoadMap(kMap);
    if (!m.ok() || m->checkpoint->sensors[0].gcs.nodes.size() !=
                       static_cast<size_t>(nodes)) {
      state.SkipWithError("load failed");
    }
    benchmark::DoNotOptimize(m);
  }
  f.store.reset();
  RemoveDb(f.path);
}
BENCHMARK(BM_LoadAfterAllMoved)
    ->Args({100000, 0})
    ->Args({100000, 1})
    ->ArgNames({"cells", "chunks"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(3);

// What the position chunks cost a delta that only changed cells: 1,000
// cells spread evenly over an Arg(0)-cell map (one in every N / 1000, the
// worst spread for the chunks: every chunk has a changed cell), retrained
// and moved a little (the rows rewritten whole, with their owned edges).
// Arg(1) = 0: no chunks yet (before any loop closure: the rows alone);
// 1: after a delta in which every cell moved (every chunk exists, and each
// is read and rewritten for its changed cells).
void BM_DeltaCheckpointChangedCells(benchmark::State& state) {
  const int nodes = static_cast<int>(state.range(0));
  DeltaFixture f = MakeDeltaFixture("delta_changed", nodes);
  if (state.range(1) == 1 &&
      !f.store
           ->WriteCheckpointDelta(AllMovedDelta(f.camera, nodes, 0), f.log_id)
           .ok()) {
    std::abort();
  }
  const engine::MapSnapshot snap = BigSnapshot(f.camera, nodes, 0);
  constexpr int kChanged = 1000;
  int round = 0;
  for (auto _ : state) {
    state.PauseTiming();
    engine::MapDelta d = AllMovedDelta(f.camera, nodes, 0);
    d.sensors[0].gcs.moved.clear();
    ++round;
    for (int i = 0; i < kChanged; ++i) {
      gcs::Node n = snap.sensors[0].gcs.nodes[i * (nodes / kChanged)];
      n.position.x() += 1e-3 * round;
      n.win_count += round;
      d.sensors[0].gcs.changed.push_back(std::move(n));
    }
    state.ResumeTiming();
    if (!f.store->WriteCheckpointDelta(d, f.log_id).ok()) {
      state.SkipWithError("delta failed");
    }
  }
  state.SetItemsProcessed(state.iterations() * kChanged);
  f.store.reset();
  RemoveDb(f.path);
}
BENCHMARK(BM_DeltaCheckpointChangedCells)
    ->Args({10000, 0})
    ->Args({10000, 1})
    ->Args({100000, 0})
    ->Args({100000, 1})
    ->ArgNames({"cells", "chunks"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(5);

// PostgresStore on the same work: $TOPOMAP_BENCH_PG_URI names a database
// to use (its topomap tables are dropped first), otherwise a server of the
// benchmark's own (storage/pg_test_server.h: initdb in /tmp, the server's
// defaults, fsync and synchronous_commit on) on loopback.
std::unique_ptr<PostgresStore> OpenPostgres() {
  std::string uri;
  const char* env = std::getenv("TOPOMAP_BENCH_PG_URI");
  if (env != nullptr && *env != '\0') {
    uri = env;
  } else {
    testing::PgTestServer* server = testing::PgTestServer::Shared();
    if (server == nullptr) std::abort();
    absl::StatusOr<std::string> made = server->CreateDatabase();
    if (!made.ok()) std::abort();
    uri = *made;
  }
  auto store = PostgresStore::Open({.uri = uri});
  if (!store.ok()) std::abort();
  // A database named by the environment may hold an earlier run's map.
  (*store)->DeleteMap(kMap).IgnoreError();
  if (!(*store)->CreateMap(kMap, {}).ok()) std::abort();
  return *std::move(store);
}

// BM_CommitFrame on PostgresStore: one transaction per frame, the payload
// sent as bytea hex.
void BM_PostgresCommitFrame(benchmark::State& state) {
  auto store = OpenPostgres();
  int64_t seq = 0;
  testing::TestFrame t = testing::MakeFrame(kMap, VehicleId("v"), 0, 500);
  for (auto _ : state) {
    t.frame.sequence = t.result.sequence = seq++;
    auto id = store->CommitFrame(kMap, t.frame, t.perceptions, t.result);
    if (!id.ok()) state.SkipWithError(id.status().ToString().c_str());
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_PostgresCommitFrame)->UseRealTime();

// BM_Checkpoint100k on PostgresStore (write: Arg 0 = 0, load: 1).
void BM_PostgresCheckpoint100k(benchmark::State& state) {
  const bool load = state.range(0) == 1;
  auto store = OpenPostgres();
  const engine::SensorConfig camera =
      engine::SensorConfig::Camera(SensorId("cam"), CameraModel());
  if (!store->AddSensor(kMap, camera).ok()) std::abort();
  testing::TestFrame t = testing::MakeFrame(kMap, VehicleId("v"), 0, 500);
  const int64_t log_id =
      *store->CommitFrame(kMap, t.frame, t.perceptions, t.result);
  const engine::MapSnapshot snap = BigSnapshot(camera, 100000, 20000);
  if (!store->WriteCheckpoint(snap, log_id).ok()) std::abort();
  for (auto _ : state) {
    if (load) {
      auto m = store->LoadMap(kMap);
      if (!m.ok() || m->checkpoint->sensors[0].gcs.nodes.size() != 100000) {
        state.SkipWithError("load failed");
      }
      benchmark::DoNotOptimize(m);
    } else if (!store->WriteCheckpoint(snap, log_id).ok()) {
      state.SkipWithError("write failed");
    }
  }
}
BENCHMARK(BM_PostgresCheckpoint100k)
    ->Arg(0)
    ->Arg(1)
    ->ArgName("load")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(3);

// BM_DeltaCheckpointAllMoved on PostgresStore: one delta in which every
// cell of an Arg(0)-cell map only moved.
void BM_PostgresDeltaCheckpointAllMoved(benchmark::State& state) {
  const int nodes = static_cast<int>(state.range(0));
  auto store = OpenPostgres();
  const engine::SensorConfig camera =
      engine::SensorConfig::Camera(SensorId("cam"), CameraModel());
  if (!store->AddSensor(kMap, camera).ok()) std::abort();
  testing::TestFrame t = testing::MakeFrame(kMap, VehicleId("v"), 0, 500);
  const int64_t log_id =
      *store->CommitFrame(kMap, t.frame, t.perceptions, t.result);
  if (!store->WriteCheckpoint(BigSnapshot(camera, nodes, nodes / 5), log_id)
           .ok()) {
    std::abort();
  }
  int round = 0;
  for (auto _ : state) {
    state.PauseTiming();
    const engine::MapDelta d = AllMovedDelta(camera, nodes, ++round);
    state.ResumeTiming();
    if (!store->WriteCheckpointDelta(d, log_id).ok()) {
      state.SkipWithError("delta failed");
    }
  }
  state.SetItemsProcessed(state.iterations() * nodes);
}
BENCHMARK(BM_PostgresDeltaCheckpointAllMoved)
    ->Arg(10000)
    ->Arg(100000)
    ->ArgName("cells")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(3);

}  // namespace
}  // namespace topomap::storage
