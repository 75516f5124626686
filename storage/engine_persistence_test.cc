// MapEngine over SqliteStore and PostgresStore: a map reloaded from the
// database (checkpoint + replayed log) continues exactly as if the process
// had never stopped.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include "core/engine/map_engine.h"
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
    const engine::SensorConfig& camera = CameraConfig()) {
  std::vector<engine::IngestResult> want;
  engine::MapEngine engine;
  EXPECT_TRUE(engine.CreateMap(kMap, {}).ok());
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
    const engine::SensorConfig& camera = CameraConfig()) {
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
    ASSERT_TRUE(engine.CreateMap(kMap, {}).ok());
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

// On SQLite and on PostgreSQL (issue 18).
class EnginePersistenceTest : public ::testing::TestWithParam<Backend> {};

INSTANTIATE_TEST_SUITE_P(Stores, EnginePersistenceTest,
                         ::testing::Values(Backend::kSqlite,
                                           Backend::kPostgres),
                         testing::BackendName);

TEST_P(EnginePersistenceTest, ReloadedMapContinuesBitForBit) {
  cv::setNumThreads(1);
  // A lap and a fifth: the loop closes near frame 28.
  const std::vector<engine::FrameInput> frames = MakeFrames(36, false);
  ASSERT_EQ(frames.size(), 36u);
  const std::vector<engine::IngestResult> want = RunUninterrupted(frames);
  ASSERT_EQ(want.size(), frames.size());
  // Checkpoints after 7, 14, 21 and 28 frames, then 4 to replay (the loop
  // closes in them), then 4 more after the restart.
  constexpr int kStop = 32;
  // The lap closes its loop among the frames to replay: the replay must
  // optimise exactly as the first run did.
  int optimized = 0;
  for (int i = 28; i < kStop; ++i) optimized += want[i].map_optimized;
  EXPECT_GT(optimized, 0);
  ExpectReloadContinuesBitForBit(frames, want, kStop, GetParam());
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

}  // namespace
}  // namespace topomap::storage
