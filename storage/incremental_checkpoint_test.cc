// Incremental checkpoints (MapState::TakeCheckpoint, WriteCheckpointDelta)
// through MapEngine over SqliteStore and PostgresStore: after any number of
// deltas the stored checkpoint is, bit for bit, the map as it was then, and a
// restart loads and continues exactly as an engine that never checkpointed or
// stopped.
#include <gtest/gtest.h>

#include <cstring>
#include <opencv2/core.hpp>

#include "core/engine/map_engine.h"
#include "core/gcs/gcs_test_util.h"
#include "storage/blob_codec.h"
#include "storage/sqlite_store.h"
#include "storage/test_dir.h"
#include "storage/test_loop_frames.h"
#include "storage/test_store_backend.h"

namespace topomap::storage {
namespace {

constexpr double kMpp = 0.005;
using testing::Backend;

const MapId kMap("m");

CameraModel Camera() { return CameraModel::FromMetresPerPixel(320, 240, kMpp); }

// Two laps of 30 frames round a 1.5 m circle over the photographs (the
// loop closes in the second), with sensor noise.
std::vector<engine::FrameInput> MakeFrames(int count) {
  return testing::LoopFrames(kMap, count, kMpp, /*sand=*/false);
}

// SqliteStore, counting the checkpoints of each kind, the largest delta,
// and failing the `fail_delta`-th delta (1-based; 0: none) as a full disk
// would.
class CountingStore final : public engine::MapStore {
 public:
  explicit CountingStore(engine::MapStore* store) : store_(store) {}

  int full = 0;
  int deltas = 0;
  int64_t smallest_delta_cells = -1;
  int64_t cells_moved = 0;  // cells only moved, over every delta stored
  int fail_delta = 0;
  int full_after_failure = 0;  // full checkpoints written after the failure
  int written = 0;             // checkpoints stored

  absl::Status CreateMap(const MapId& id,
                         const engine::MapOptions& options) override {
    return store_->CreateMap(id, options);
  }
  absl::Status AddSensor(const MapId& id,
                         const engine::SensorConfig& config) override {
    return store_->AddSensor(id, config);
  }
  absl::Status CreateMapWithSensors(
      const MapId& id, const engine::MapOptions& options,
      const std::vector<engine::SensorConfig>& sensors) override {
    return store_->CreateMapWithSensors(id, options, sensors);
  }
  absl::Status DeleteMap(const MapId& id) override {
    return store_->DeleteMap(id);
  }
  absl::StatusOr<int64_t> CommitFrame(
      const MapId& id, const engine::FrameInput& frame,
      const std::vector<engine::Perception>& perceptions,
      const engine::IngestResult& result) override {
    return store_->CommitFrame(id, frame, perceptions, result);
  }
  absl::Status WriteCheckpoint(const engine::MapSnapshot& snapshot,
                               int64_t through_log_id) override {
    ++full;
    if (failed_) ++full_after_failure;
    absl::Status s = store_->WriteCheckpoint(snapshot, through_log_id);
    written += s.ok();
    return s;
  }
  absl::Status WriteCheckpointDelta(const engine::MapDelta& delta,
                                    int64_t through_log_id) override {
    ++deltas;
    if (deltas == fail_delta) {
      failed_ = true;
      return absl::ResourceExhaustedError("injected: the disk is full");
    }
    if (smallest_delta_cells < 0 || delta.cells() < smallest_delta_cells) {
      smallest_delta_cells = delta.cells();
    }
    absl::Status s = store_->WriteCheckpointDelta(delta, through_log_id);
    written += s.ok();
    if (s.ok()) cells_moved += delta.moved();
    return s;
  }
  absl::StatusOr<std::vector<MapId>> ListMaps() override {
    return store_->ListMaps();
  }
  absl::StatusOr<engine::StoredMap> LoadMap(const MapId& id) override {
    return store_->LoadMap(id);
  }

 private:
  engine::MapStore* const store_;
  bool failed_ = false;
};

template <typename T>
bool SameBits(const T& a, const T& b) {
  return std::memcmp(&a, &b, sizeof(T)) == 0;
}

void ExpectSamePose(const Pose2d& a, const Pose2d& b) {
  EXPECT_TRUE(SameBits(a.x, b.x));
  EXPECT_TRUE(SameBits(a.y, b.y));
  EXPECT_TRUE(SameBits(a.heading, b.heading));
}

// Every field of two snapshots, floating point bit for bit (the
// snapshot read back lists only sensors with cells stored). Without
// `scales`, the keypoint scales of the vehicles' odometry references are
// not compared: the frame log keeps no scales, so a reference replayed
// from it has 0s (engine/perception.cc), which no result depends on; that
// is the replay's, not the checkpoints', and the next camera frame
// replaces the reference.
void ExpectSameSnapshot(const engine::MapSnapshot& want,
                        const engine::MapSnapshot& got, bool scales = true) {
  ASSERT_EQ(want.sensors.size(), got.sensors.size());
  for (size_t i = 0; i < want.sensors.size(); ++i) {
    EXPECT_EQ(want.sensors[i].config.id, got.sensors[i].config.id);
    gcs::testing_util::ExpectStatesIdentical(want.sensors[i].gcs,
                                             got.sensors[i].gcs);
  }
  ASSERT_EQ(want.places.size(), got.places.size());
  for (size_t i = 0; i < want.places.size(); ++i) {
    const map::Place& p = want.places[i];
    const map::Place& q = got.places[i];
    SCOPED_TRACE(p.id.value());
    EXPECT_EQ(p.id, q.id);
    ExpectSamePose(p.pose, q.pose);
    EXPECT_EQ(p.vehicle, q.vehicle);
    EXPECT_EQ(p.timestamp, q.timestamp);
    EXPECT_EQ(p.observed_nodes, q.observed_nodes);
  }
  ASSERT_EQ(want.edges.size(), got.edges.size());
  for (size_t i = 0; i < want.edges.size(); ++i) {
    EXPECT_EQ(want.edges[i].a, got.edges[i].a);
    EXPECT_EQ(want.edges[i].b, got.edges[i].b);
    EXPECT_TRUE(SameBits(want.edges[i].weight, got.edges[i].weight));
    EXPECT_EQ(want.edges[i].kind, got.edges[i].kind);
  }
  EXPECT_EQ(want.next_place_id, got.next_place_id);
  ASSERT_EQ(want.place_views.size(), got.place_views.size());
  for (size_t i = 0; i < want.place_views.size(); ++i) {
    EXPECT_EQ(want.place_views[i].first, got.place_views[i].first);
    EXPECT_TRUE(SameBits(want.place_views[i].second.metres_per_pixel,
                         got.place_views[i].second.metres_per_pixel));
    EXPECT_EQ(EncodeTexture(want.place_views[i].second.texture),
              EncodeTexture(got.place_views[i].second.texture));
  }
  ASSERT_EQ(want.vehicles.size(), got.vehicles.size());
  for (size_t i = 0; i < want.vehicles.size(); ++i) {
    const engine::VehicleSnapshot& v = want.vehicles[i];
    const engine::VehicleSnapshot& w = got.vehicles[i];
    EXPECT_EQ(v.id, w.id);
    EXPECT_EQ(v.placed, w.placed);
    ExpectSamePose(v.pose, w.pose);
    EXPECT_TRUE(SameBits(v.position_variance, w.position_variance));
    EXPECT_TRUE(SameBits(v.heading_variance, w.heading_variance));
    EXPECT_EQ(v.tracking.Encode(), w.tracking.Encode());
    EXPECT_EQ(v.last_run, w.last_run);
    EXPECT_EQ(v.last_sequence, w.last_sequence);
    EXPECT_EQ(v.last_place, w.last_place);
    EXPECT_EQ(v.recent_places, w.recent_places);
    EXPECT_EQ(v.has_odometry, w.has_odometry);
    EXPECT_EQ(v.odometry_sensor, w.odometry_sensor);
    ExpectSamePose(v.odometry_pose, w.odometry_pose);
    const auto expect_same_frame =
        [scales](const std::optional<features::FrameFeatures>& a,
                 const std::optional<features::FrameFeatures>& b) {
          ASSERT_EQ(a.has_value(), b.has_value());
          if (!a) return;
          EXPECT_TRUE(a->keypoints == b->keypoints);
          EXPECT_TRUE(a->descriptors == b->descriptors);
          if (scales) {
            EXPECT_EQ(a->scales, b->scales);
          }
          EXPECT_EQ(a->image_width, b->image_width);
          EXPECT_EQ(a->image_height, b->image_height);
          EXPECT_EQ(EncodeTexture(a->texture), EncodeTexture(b->texture));
        };
    expect_same_frame(v.odometry_reference, w.odometry_reference);
    expect_same_frame(v.odometry_keyframe, w.odometry_keyframe);
    EXPECT_TRUE(SameBits(v.odometry_keyframe_metres_per_pixel,
                         w.odometry_keyframe_metres_per_pixel));
    EXPECT_EQ(v.odometry_inliers, w.odometry_inliers);
    EXPECT_EQ(v.odometry_failures, w.odometry_failures);
  }
  EXPECT_EQ(want.frames, got.frames);
  const std::vector<double> a =
      engine::EncodeLoopClosureState(want.loop_closure);
  const std::vector<double> b =
      engine::EncodeLoopClosureState(got.loop_closure);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size() * sizeof(double)), 0);
}

engine::MapSnapshot ExportOf(const engine::MapEngine& engine) {
  engine::MapSnapshot snap;
  EXPECT_TRUE(
      engine
          .Read(kMap,
                [&](const engine::MapState& state) { snap = state.Export(); })
          .ok());
  return snap;
}

struct RunOptions {
  engine::SensorConfig camera =
      engine::SensorConfig::Camera(SensorId("cam"), Camera());
  double max_delta_share = 1.0;
  int checkpoint_every = 5;
  int fail_delta = 0;
  int frames = 60;
  int stop = 52;  // frames before the "crash"; not a checkpoint's
  Backend backend = Backend::kSqlite;
};

struct RunCounts {
  int full = 0;
  int deltas = 0;
  int64_t smallest_delta_cells = -1;
  int full_after_failure = 0;
  int nodes_removed = 0;
  int map_optimized = 0;
  int max_cells = 0;
  int64_t cells_moved = 0;
  // The most gcs_positions rows stored after a checkpoint.
  int64_t most_position_chunks = 0;
};

// Frames [0, stop) into an engine over the store (SQLite or PostgreSQL)
// that checkpoints every
// `checkpoint_every` frames and, beside it, into one without a store: after
// every checkpoint the stored one is the reference's Export bit for bit.
// Then a "crash" (no CheckpointAll), a reopen that replays the tail, and
// the remaining frames: every result and the final map the same bits as
// the reference's.
void RunAgainstReference(const RunOptions& o, RunCounts* counts) {
  const std::vector<engine::FrameInput> frames = MakeFrames(o.frames);
  ASSERT_EQ(static_cast<int>(frames.size()), o.frames);
  engine::MapEngine reference;
  ASSERT_TRUE(reference.CreateMap(kMap, {}, {o.camera}).ok());

  const testing::TestStoreLocation location(o.backend);
  engine::EngineOptions engine_options;
  engine_options.checkpoint_every_frames = o.checkpoint_every;
  engine_options.checkpoint_delta_max_share = o.max_delta_share;
  {
    std::unique_ptr<engine::MapStore> backing = location.Open();
    ASSERT_NE(backing, nullptr);
    CountingStore store(backing.get());
    store.fail_delta = o.fail_delta;
    engine::MapEngine engine(&store, engine_options);
    ASSERT_TRUE(engine.Open().ok());
    ASSERT_TRUE(engine.CreateMap(kMap, {}, {o.camera}).ok());
    int checkpoints_seen = 0;
    for (int i = 0; i < o.stop; ++i) {
      auto want = reference.Ingest(frames[i]);
      ASSERT_TRUE(want.ok()) << want.status();
      auto got = engine.Ingest(frames[i]);
      ASSERT_TRUE(got.ok()) << got.status();
      testing::ExpectSameIngestResult(*want, *got, i);
      counts->nodes_removed += want->nodes_removed;
      counts->map_optimized += want->map_optimized;
      counts->max_cells = std::max(counts->max_cells, want->node_count);
      if (store.written == checkpoints_seen) continue;
      checkpoints_seen = store.written;
      SCOPED_TRACE(::testing::Message() << "checkpoint after frame " << i);
      auto stored = backing->LoadMap(kMap);
      ASSERT_TRUE(stored.ok()) << stored.status();
      ASSERT_TRUE(stored->checkpoint.has_value());
      EXPECT_TRUE(stored->replay.empty());
      ExpectSameSnapshot(ExportOf(reference), *stored->checkpoint);
      if (::testing::Test::HasFatalFailure()) return;
      absl::StatusOr<int64_t> chunks =
          location.QueryInt("SELECT count(*) FROM gcs_positions");
      ASSERT_TRUE(chunks.ok()) << chunks.status();
      counts->most_position_chunks =
          std::max(counts->most_position_chunks, *chunks);
    }
    counts->full = store.full;
    counts->deltas = store.deltas;
    counts->smallest_delta_cells = store.smallest_delta_cells;
    counts->full_after_failure = store.full_after_failure;
    counts->cells_moved = store.cells_moved;
  }  // "crash": the tail is only in the log

  std::unique_ptr<engine::MapStore> backing = location.Open();
  ASSERT_NE(backing, nullptr);
  engine::MapEngine engine(backing.get(), engine_options);
  auto summary = engine.Open();
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->maps, 1);
  EXPECT_GT(summary->frames_replayed, 0);
  EXPECT_EQ(summary->replay_mismatches, 0);
  {
    SCOPED_TRACE("reopened");
    ExpectSameSnapshot(ExportOf(reference), ExportOf(engine), false);
  }
  for (int i = o.stop; i < o.frames; ++i) {
    auto want = reference.Ingest(frames[i]);
    ASSERT_TRUE(want.ok()) << want.status();
    auto got = engine.Ingest(frames[i]);
    ASSERT_TRUE(got.ok()) << got.status();
    testing::ExpectSameIngestResult(*want, *got, i);
  }
  {
    SCOPED_TRACE("after the last frame");
    ExpectSameSnapshot(ExportOf(reference), ExportOf(engine));
  }
  // And once more from a checkpoint only, written as a delta at shutdown.
  ASSERT_TRUE(engine.CheckpointAll().ok());
  auto stored = backing->LoadMap(kMap);
  ASSERT_TRUE(stored.ok()) << stored.status();
  ASSERT_TRUE(stored->checkpoint.has_value());
  EXPECT_TRUE(stored->replay.empty());
  SCOPED_TRACE("checkpoint at shutdown");
  ExpectSameSnapshot(ExportOf(reference), *stored->checkpoint);
}

// On SQLite and on PostgreSQL (issue 18).
class IncrementalCheckpointTest : public ::testing::TestWithParam<Backend> {
 protected:
  RunOptions Options() const {
    RunOptions o;
    o.backend = GetParam();
    return o;
  }
};

INSTANTIATE_TEST_SUITE_P(Stores, IncrementalCheckpointTest,
                         ::testing::Values(Backend::kSqlite,
                                           Backend::kPostgres),
                         testing::BackendName);

TEST_P(IncrementalCheckpointTest, ManyDeltasThenRestartEqualNoCheckpoints) {
  cv::setNumThreads(1);
  RunCounts counts;
  RunAgainstReference(Options(), &counts);
  // Ten checkpoints, every one a delta (share 1: even the first, over an
  // empty store), some of them far smaller than the map.
  EXPECT_EQ(counts.full, 0);
  EXPECT_EQ(counts.deltas, 10);
  EXPECT_GE(counts.smallest_delta_cells, 0);
  EXPECT_LT(counts.smallest_delta_cells, counts.max_cells / 2);
  // The second lap closed the loop: places and cells moved in a delta,
  // and the moved cells' positions went to position chunks (which the
  // loads above overlaid on the rows, bit for bit).
  EXPECT_GT(counts.map_optimized, 0);
  EXPECT_GT(counts.cells_moved, 0);
  EXPECT_GT(counts.most_position_chunks, 0);
}

TEST_P(IncrementalCheckpointTest, DefaultShareMixesFullAndDeltaCheckpoints) {
  cv::setNumThreads(1);
  RunOptions o = Options();
  o.max_delta_share = 0.5;
  RunCounts counts;
  RunAgainstReference(o, &counts);
  EXPECT_GE(counts.full, 1);  // the first: every cell is new
  EXPECT_GE(counts.deltas, 1);
  EXPECT_EQ(counts.full + counts.deltas, 10);
}

// A cap of 3000 cells, reached in the first lap: from then on every frame
// deletes about as many cells as it adds (13k removed in 51 frames), so
// the deltas, one every 2 frames, are mostly removals and insertions.
TEST_P(IncrementalCheckpointTest, DeleteHeavyRunStaysBitForBit) {
  cv::setNumThreads(1);
  RunOptions o = Options();
  o.camera.gcs.max_nodes = 3000;
  o.checkpoint_every = 2;
  o.stop = 51;
  RunCounts counts;
  RunAgainstReference(o, &counts);
  // Most are deltas (a few intervals churn more than the map: full ones).
  EXPECT_EQ(counts.full + counts.deltas, 25);
  EXPECT_GE(counts.deltas, 15);
  EXPECT_GT(counts.nodes_removed, 3 * counts.max_cells);
  EXPECT_LE(counts.max_cells, 3000);
}

// A delta that fails to store (its changes are gone from the map's
// tracking) makes the next checkpoint a full one, and every later one is
// still exact.
TEST_P(IncrementalCheckpointTest, AFailedDeltaIsFollowedByAFullCheckpoint) {
  cv::setNumThreads(1);
  RunOptions o = Options();
  o.fail_delta = 3;
  RunCounts counts;
  RunAgainstReference(o, &counts);
  EXPECT_EQ(counts.full_after_failure, 1);
  EXPECT_EQ(counts.full, 1);
  EXPECT_GE(counts.deltas, 8);
}

}  // namespace
}  // namespace topomap::storage
