// storage_crash_child DB_PATH FIRST_SEQUENCE
//
// Opens the store (creating map "m" with sensor "cam" if needed) and commits
// frames FIRST_SEQUENCE, FIRST_SEQUENCE + 1, ... forever, printing
// "ACK <seq>" and flushing after each CommitFrame that returned OK (or
// AlreadyExists: that frame is durable from an earlier run). Every 16th
// frame it also writes a small checkpoint through it, so kills land inside
// checkpoints too. The parent (crash_safety_test) SIGKILLs it at random.
#include <cstdio>
#include <cstdlib>
#include <string>

#include "storage/sqlite_store.h"
#include "storage/test_frames.h"

namespace {

int Fail(const char* what, const absl::Status& status) {
  std::fprintf(stderr, "%s: %s\n", what, status.ToString().c_str());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace topomap;
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s DB_PATH FIRST_SEQUENCE\n", argv[0]);
    return 1;
  }
  storage::StoreOptions options;
  options.path = argv[1];
  auto store = storage::SqliteStore::Open(options);
  if (!store.ok()) return Fail("open", store.status());
  const MapId map("m");
  absl::Status status = (*store)->CreateMap(map, {});
  if (!status.ok() && !absl::IsAlreadyExists(status)) {
    return Fail("create", status);
  }
  status = (*store)->AddSensor(
      map, engine::SensorConfig::Descriptors(SensorId("cam"), 128, 1.0));
  if (!status.ok() && !absl::IsAlreadyExists(status)) {
    return Fail("sensor", status);
  }
  const VehicleId vehicle("auv");
  for (int64_t seq = std::atoll(argv[2]);; ++seq) {
    storage::testing::TestFrame t =
        storage::testing::MakeFrame(map, vehicle, seq, 100);
    absl::StatusOr<int64_t> log_id =
        (*store)->CommitFrame(map, t.frame, t.perceptions, t.result);
    if (!log_id.ok() && !absl::IsAlreadyExists(log_id.status())) {
      return Fail("commit", log_id.status());
    }
    std::printf("ACK %lld\n", static_cast<long long>(seq));
    std::fflush(stdout);
    if (log_id.ok() && seq % 16 == 15) {
      engine::MapSnapshot snap;
      snap.id = map;
      engine::SensorSnapshot sensor;
      sensor.config.id = SensorId("cam");
      sensor.gcs.dimension = 4;
      for (int i = 0; i < 50; ++i) {
        gcs::Node n;
        n.id = NodeId(i);
        n.prototype = Eigen::VectorXf::Constant(4, static_cast<float>(seq));
        if (i > 0) n.neighbours.push_back(NodeId(i - 1));
        if (i < 49) n.neighbours.push_back(NodeId(i + 1));
        sensor.gcs.nodes.push_back(std::move(n));
      }
      sensor.gcs.next_id = 50;
      snap.sensors.push_back(std::move(sensor));
      snap.frames = seq + 1;
      status = (*store)->WriteCheckpoint(snap, *log_id);
      if (!status.ok()) return Fail("checkpoint", status);
    }
  }
}
