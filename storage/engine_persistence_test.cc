// MapEngine over SqliteStore and PostgresStore: a map reloaded from the
// database (checkpoint + replayed log) continues exactly as if the process
// had never stopped.
#include <gtest/gtest.h>

#include <atomic>
#include <cstring>
#include <opencv2/core.hpp>

#include "core/engine/map_engine.h"
#include "core/engine/snapshot_test_util.h"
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

// Laps of 30 frames round a 1.5 m circle, over the photographs or over
// sand (storage/test_loop_frames.h).
std::vector<engine::FrameInput> MakeFrames(int count, bool sand) {
  return testing::LoopFrames(kMap, count, kMpp, sand);
}

// The results of `frames` through one engine, never stopped, no store.
// The camera, with its prototypes at `precision` (docs/EVALUATION.md,
// "Compact cells").
engine::SensorConfig CameraConfig(
    gcs::PrototypePrecision precision = gcs::PrototypePrecision::kFloat32,
    gcs::PrototypeRounding rounding = gcs::PrototypeRounding::kNearest) {
  engine::SensorConfig c =
      engine::SensorConfig::Camera(SensorId("cam"), Camera());
  c.gcs.precision = precision;
  c.gcs.rounding = rounding;
  return c;
}

std::vector<engine::IngestResult> RunUninterrupted(
    const std::vector<engine::FrameInput>& frames,
    const engine::SensorConfig& camera = CameraConfig(),
    const engine::MapOptions& options = {}) {
  std::vector<engine::IngestResult> want;
  engine::MapEngine engine;
  EXPECT_TRUE(engine.CreateMap(kMap, options).ok());
  EXPECT_TRUE(engine.AddSensor(kMap, camera).ok());
  for (const engine::FrameInput& f : frames) {
    auto r = engine.Ingest(f);
    EXPECT_TRUE(r.ok()) << r.status();
    if (r.ok()) want.push_back(*r);
  }
  return want;
}

// Ingests frames[0, stop) into a stored engine that checkpoints every 7
// frames, "crashes", reopens, and ingests the rest: every result the same
// bits as `want`'s.
void ExpectReloadContinuesBitForBit(
    const std::vector<engine::FrameInput>& frames,
    const std::vector<engine::IngestResult>& want, int stop, Backend backend,
    const engine::SensorConfig& camera = CameraConfig(),
    const engine::MapOptions& options = {}) {
  ASSERT_EQ(want.size(), frames.size());
  const int kStop = stop;

  const testing::TestStoreLocation location(backend);
  engine::EngineOptions engine_options;
  engine_options.checkpoint_every_frames = 7;
  {
    std::unique_ptr<engine::MapStore> store = location.Open();
    ASSERT_NE(store, nullptr);
    engine::MapEngine engine(store.get(), engine_options);
    ASSERT_TRUE(engine.Open().ok());
    ASSERT_TRUE(engine.CreateMap(kMap, options).ok());
    ASSERT_TRUE(engine.AddSensor(kMap, camera).ok());
    for (int i = 0; i < kStop; ++i) {
      auto r = engine.Ingest(frames[i]);
      ASSERT_TRUE(r.ok()) << r.status();
      testing::ExpectSameIngestResult(want[i], *r, i);
    }
  }  // "crash": no CheckpointAll, the tail is only in the log

  std::unique_ptr<engine::MapStore> store = location.Open();
  ASSERT_NE(store, nullptr);
  {
    auto stored = store->LoadMap(kMap);
    ASSERT_TRUE(stored.ok()) << stored.status();
    EXPECT_TRUE(stored->checkpoint.has_value());
    EXPECT_FALSE(stored->replay.empty());
    EXPECT_EQ(stored->history.size() + stored->replay.size(),
              static_cast<size_t>(kStop));
  }
  engine::MapEngine engine(store.get(), engine_options);
  auto summary = engine.Open();
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->maps, 1);
  EXPECT_GT(summary->frames_replayed, 0);
  EXPECT_EQ(summary->replay_mismatches, 0);
  // A retry of an acknowledged frame gets the stored result.
  auto retry = engine.Ingest(frames[kStop - 1]);
  ASSERT_TRUE(retry.ok()) << retry.status();
  EXPECT_TRUE(retry->duplicate);
  testing::ExpectSameIngestResult(want[kStop - 1], *retry, kStop - 1);
  for (int i = kStop; i < static_cast<int>(frames.size()); ++i) {
    auto r = engine.Ingest(frames[i]);
    ASSERT_TRUE(r.ok()) << r.status();
    testing::ExpectSameIngestResult(want[i], *r, i);
  }
}

// A loop closure's trigger low enough that the small lap's closing edges
// start a solve.
constexpr double kLowTriggerChi2 = 1.0;

// On SQLite and on PostgreSQL (issue 18).
class EnginePersistenceTest : public ::testing::TestWithParam<Backend> {};

INSTANTIATE_TEST_SUITE_P(Stores, EnginePersistenceTest,
                         ::testing::Values(Backend::kSqlite,
                                           Backend::kPostgres),
                         testing::BackendName);

TEST_P(EnginePersistenceTest, ReloadedMapContinuesBitForBit) {
  cv::setNumThreads(1);
  // A lap and a fifth: the loop closes near frame 28. The odometry over the
  // photographs is good enough that the closing edges disagree with the
  // graph by less than the default trigger, so the trigger is lowered: the
  // test is of the replay of a solve, not of when one is due.
  const std::vector<engine::FrameInput> frames = MakeFrames(36, false);
  ASSERT_EQ(frames.size(), 36u);
  engine::MapOptions options;
  options.loop_closure.trigger_chi2 = kLowTriggerChi2;
  const std::vector<engine::IngestResult> want =
      RunUninterrupted(frames, CameraConfig(), options);
  ASSERT_EQ(want.size(), frames.size());
  // Checkpoints after 7, 14, 21 and 28 frames, then 4 to replay (the loop
  // closes in them), then 4 more after the restart.
  constexpr int kStop = 32;
  // The lap closes its loop among the frames to replay: the replay must
  // optimise exactly as the first run did.
  int optimized = 0;
  for (int i = 28; i < kStop; ++i) optimized += want[i].map_optimized;
  EXPECT_GT(optimized, 0);
  ExpectReloadContinuesBitForBit(frames, want, kStop, GetParam(),
                                 CameraConfig(), options);
}

// The same with uint8 prototypes and dithered rounding: the rounding is a
// function of the state and the frame only, so replay after the crash
// gives the same bits; and the precision is stored with the sensor.
TEST(EnginePersistenceCompactTest, ReloadedCompactMapContinuesBitForBit) {
  cv::setNumThreads(1);
  const std::vector<engine::FrameInput> frames = MakeFrames(36, false);
  const engine::SensorConfig camera = CameraConfig(
      gcs::PrototypePrecision::kUint8, gcs::PrototypeRounding::kDithered);
  const std::vector<engine::IngestResult> want =
      RunUninterrupted(frames, camera);
  ASSERT_EQ(want.size(), frames.size());
  ExpectReloadContinuesBitForBit(frames, want, 32, Backend::kSqlite, camera);
}

// Over sand the second lap localises against the first lap's place views;
// the checkpoints carry the views, so a reloaded map goes on localising
// against them exactly as before.
TEST_P(EnginePersistenceTest, ReloadedSandMapLocalisesAgainstTheSameViews) {
  cv::setNumThreads(1);
  const std::vector<engine::FrameInput> frames = MakeFrames(75, true);
  ASSERT_EQ(frames.size(), 75u);
  const std::vector<engine::IngestResult> want = RunUninterrupted(frames);
  ASSERT_EQ(want.size(), frames.size());
  // Checkpoints every 7 frames, the last after 63; 4 to replay, 8 after.
  constexpr int kStop = 67;
  int by_views = 0;
  for (int i = 56; i < 75; ++i) {
    by_views += want[i].localized && want[i].localization_support == 0;
  }
  EXPECT_GT(by_views, 5);
  ExpectReloadContinuesBitForBit(frames, want, kStop, GetParam());
}

// A frame that shows the camera nothing (grey, with noise): no features.
void Blind(engine::FrameInput& f) {
  cv::Mat image(240, 320, CV_8UC1, cv::Scalar(128));
  cv::Mat noise(image.size(), CV_16S);
  cv::RNG rng(static_cast<uint64_t>(f.sequence) * 104729);
  rng.fill(noise, cv::RNG::NORMAL, 0, 3.0);
  cv::Mat noisy;
  image.convertTo(noisy, CV_16S);
  noisy += noise;
  noisy.convertTo(image, CV_8U);
  f.observations[0].image = ::topomap::testing::EncodeJpeg(image, 92);
}

engine::MapSnapshot Export(const engine::MapEngine& engine) {
  engine::MapSnapshot out;
  EXPECT_TRUE(
      engine.Read(kMap, [&](const engine::MapState& s) { out = s.Export(); })
          .ok());
  return out;
}

// Issue 16 item 2: a vehicle lost over a map at or above its global
// index's cell count (lowered here) is relocalised through the index:
// MapEngine::Prepare searches its frames (outside the write lock) and the
// cells found travel with each frame into Apply and the log. After a crash
// the checkpoint plus those logged frames replay bit for bit (the engine
// compares every replayed result with the acknowledged one) without any
// index, and the map comes back exactly as it was.
// With `index_held`, the map's index build (started by the first frame of
// the new vehicle) is held back by the engine's test hook until the
// "crash": every frame is searched by the exact scan, carries no cells, and
// replays as exactly. Without, the test waits for that build after the
// first frame, and the lost frames go through the index.
void LostVehicleRelocalisesAndReplays(
    const testing::TestStoreLocation& location, bool index_held) {
  cv::setNumThreads(1);
  std::vector<engine::FrameInput> frames = MakeFrames(60, false);
  // A lap and a fifth, then 15 blind frames (lost after 8), then the first
  // lap's seabed again.
  constexpr int kBlindFrom = 36, kBlindTo = 51, kCheckpointAfter = 40;
  for (int i = kBlindFrom; i < kBlindTo; ++i) Blind(frames[i]);
  // Where the frames were taken, in the map's frame (the first frame's
  // pose, as it had no prior).
  std::vector<Pose2d> truth =
      ::topomap::testing::LoopTrajectory({5.0, 5.0}, 1.5, 30, 3);
  const Pose2d origin = truth[0];
  for (Pose2d& p : truth) p = Between(origin, p);
  engine::EngineOptions engine_options;
  engine_options.checkpoint_every_frames = 1000;  // CheckpointAll below
  std::vector<engine::IngestResult> live;
  int relocalised = -1, lost = 0;
  engine::MapSnapshot before;
  std::atomic<bool> build_cancelled{false};  // outlives the engine's hook
  {
    std::unique_ptr<engine::MapStore> store = location.Open();
    ASSERT_NE(store, nullptr);
    engine::MapEngine engine(store.get(), engine_options);
    if (index_held) {
      engine.SetIndexBuildHookForTesting(
          [&](const MapId&, const std::atomic<bool>& cancel) {
            cancel.wait(false);  // until the engine is destroyed
            build_cancelled = true;
          });
    }
    ASSERT_TRUE(engine.Open().ok());
    ASSERT_TRUE(engine.CreateMap(kMap, {}).ok());
    ASSERT_TRUE(engine.AddSensor(kMap, CameraConfig()).ok());
    ASSERT_TRUE(engine.SetAnnMinCellsForTesting(kMap, 0).ok());
    for (int i = 0; i < static_cast<int>(frames.size()); ++i) {
      auto r = engine.Ingest(frames[i]);
      ASSERT_TRUE(r.ok()) << i << ": " << r.status();
      live.push_back(*r);
      if (i == 0) {
        // The first frame (a new vehicle) started the index build.
        if (index_held) {
          ASSERT_TRUE(engine.IndexBuildRunningForTesting(kMap));
        } else {
          ASSERT_TRUE(engine.WaitForIndexBuildForTesting(kMap).ok());
        }
        bool built = false;
        ASSERT_TRUE(engine
                        .Read(kMap,
                              [&](const engine::MapState& s) {
                                built = s.sensors()[0]->gcs.ann_index_built();
                              })
                        .ok());
        ASSERT_EQ(built, !index_held);
      }
      lost += r->tracking == engine::TrackingState::kLost;
      if (i == kCheckpointAfter) ASSERT_TRUE(engine.CheckpointAll().ok());
      if (relocalised < 0 && i >= kBlindTo &&
          r->tracking == engine::TrackingState::kRelocalized) {
        relocalised = i;
        EXPECT_LT(Distance(r->corrected_pose, truth[i]), 0.03);
      }
      // Three tracked frames after it, then the "crash".
      if (relocalised >= 0 && i == relocalised + 3) break;
    }
    ASSERT_GT(lost, 0);
    ASSERT_GE(relocalised, kBlindTo) << "never relocalised";
    for (int i = relocalised + 1; i < static_cast<int>(live.size()); ++i) {
      EXPECT_EQ(live[i].tracking, engine::TrackingState::kTracking) << i;
    }
    before = Export(engine);
    EXPECT_EQ(engine.IndexBuildRunningForTesting(kMap), index_held);
  }  // "crash": no CheckpointAll, the tail is only in the log
  // The held build was stopped by the engine's destructor.
  EXPECT_EQ(build_cancelled.load(), index_held);
  const int stop = static_cast<int>(live.size());

  std::unique_ptr<engine::MapStore> store = location.Open();
  ASSERT_NE(store, nullptr);
  {
    auto stored = store->LoadMap(kMap);
    ASSERT_TRUE(stored.ok()) << stored.status();
    ASSERT_TRUE(stored->checkpoint.has_value());
    ASSERT_EQ(stored->replay.size(),
              static_cast<size_t>(stop - kCheckpointAfter - 1));
    // The lost frames carry the index's cells (the blind ones too, for the
    // noise's few features), up to the one that relocalised; the tracked
    // frames after it carry none.
    int with_cells = 0;
    for (const engine::LoggedFrame& f : stored->replay) {
      const int i = static_cast<int>(f.frame.sequence);
      if (i > relocalised) {
        EXPECT_FALSE(f.frame.global_candidates.has_value()) << i;
        continue;
      }
      if (index_held) {
        EXPECT_FALSE(f.frame.global_candidates.has_value()) << i;
        continue;
      }
      if (i >= kBlindTo) {
        ASSERT_TRUE(f.frame.global_candidates.has_value()) << i;
      }
      if (!f.frame.global_candidates) continue;
      ++with_cells;
      ASSERT_EQ(f.frame.global_candidates->cells.size(), 1u);
      EXPECT_FALSE(f.frame.global_candidates->cells[0].empty());
    }
    if (!index_held) EXPECT_GE(with_cells, relocalised - kBlindTo + 1);
  }
  engine::MapEngine engine(store.get(), engine_options);
  auto summary = engine.Open();
  ASSERT_TRUE(summary.ok()) << summary.status();
  EXPECT_EQ(summary->frames_replayed, stop - kCheckpointAfter - 1);
  EXPECT_EQ(summary->replay_mismatches, 0);
  ExpectSameSnapshot(before, Export(engine));
  auto retry = engine.Ingest(frames[relocalised]);
  ASSERT_TRUE(retry.ok()) << retry.status();
  EXPECT_TRUE(retry->duplicate);
  testing::ExpectSameIngestResult(live[relocalised], *retry, relocalised);
  // The vehicle goes on tracking from the replayed map.
  for (int i = stop; i < static_cast<int>(frames.size()); ++i) {
    auto r = engine.Ingest(frames[i]);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->tracking, engine::TrackingState::kTracking) << i;
    EXPECT_LT(Distance(r->corrected_pose, truth[i]), 0.03) << i;
  }
}

TEST_P(EnginePersistenceTest, LostVehicleRelocalisedThroughTheIndexReplays) {
  const testing::TestStoreLocation location(GetParam());
  LostVehicleRelocalisesAndReplays(location, /*index_held=*/false);
}

// Issue 16 item 2, the index built off the map's lock: while it is not
// ready, a lost vehicle's frames are scanned exactly (no cells logged) and
// replay as exactly as the indexed ones.
TEST_P(EnginePersistenceTest, LostVehicleScannedWhileTheIndexBuildsReplays) {
  const testing::TestStoreLocation location(GetParam());
  LostVehicleRelocalisesAndReplays(location, /*index_held=*/true);
}

}  // namespace
}  // namespace topomap::storage
