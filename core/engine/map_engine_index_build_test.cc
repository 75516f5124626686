// The global index built off the map's lock (docs/ARCHITECTURE.md, "Global
// search"): MapEngine builds a large map's index on a thread of the map's
// own while frames are applied, catches it up and swaps it in; until then
// a new vehicle is scanned exactly. A test hook holds the build back, so
// that "writers do not wait" is shown by frames applied while it is held,
// not by timing.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <future>
#include <map>
#include <opencv2/core.hpp>
#include <random>
#include <string>

#include "core/engine/map_engine.h"
#include "core/engine/snapshot_test_util.h"
#include "core/testing/image_encoding.h"
#include "core/testing/synthetic_seabed.h"
#include "core/testing/trajectories.h"

namespace topomap::engine {
namespace {

constexpr double kMpp = 0.005;
const MapId kMap("index");
const SensorId kCam("cam");

class MapEngineIndexBuildTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    cv::setNumThreads(1);
    testing::SeabedOptions options;
    options.width_px = 2048;
    options.height_px = 2048;
    options.metres_per_pixel = kMpp;
    options.data_dir = TOPOMAP_OPENCV_DATA_DIR;
    auto seabed = testing::SyntheticSeabed::Create(options);
    ASSERT_TRUE(seabed.ok()) << seabed.status();
    seabed_ = new testing::SyntheticSeabed(*std::move(seabed));
    truth_ = new std::vector<Pose2d>(
        testing::LoopTrajectory({5.0, 5.0}, 1.5, 100, 1));
  }
  static void TearDownTestSuite() {
    delete seabed_;
    delete truth_;
  }

  static CameraModel Camera() {
    return CameraModel::FromMetresPerPixel(320, 240, kMpp);
  }

  // A map whose index is used at any size, surveyed by a vehicle placed by
  // a prior on its first frame (tracked from then on: none of its frames
  // asks for a global search).
  void CreateSurveyedMap(MapEngine& engine, int frames) {
    ASSERT_TRUE(engine.CreateMap(kMap, MapOptions()).ok());
    ASSERT_TRUE(
        engine.AddSensor(kMap, SensorConfig::Camera(kCam, Camera())).ok());
    ASSERT_TRUE(engine.SetAnnMinCellsForTesting(kMap, 0).ok());
    for (int k = 0; k < frames; ++k) Survey(engine, k);
  }

  void Survey(MapEngine& engine, int k) {
    FrameInput f = Frame("surveyor", k, (*truth_)[k]);
    if (k == 0) f.pose_prior = (*truth_)[0];
    auto r = engine.Ingest(f);
    ASSERT_TRUE(r.ok()) << k << ": " << r.status();
  }

  static FrameInput Frame(const std::string& vehicle, int64_t seq,
                          const Pose2d& at) {
    FrameInput f;
    f.map = kMap;
    f.vehicle = VehicleId(vehicle);
    f.sequence = seq;
    f.timestamp_us = (seq + 1) * 33'366;
    f.observations.push_back(Observation(at));
    return f;
  }

  static SensorObservation Observation(const Pose2d& at) {
    SensorObservation obs;
    obs.sensor = kCam;
    obs.image = testing::EncodePng(seabed_->Render(at, Camera()));
    return obs;
  }

  // A look at the surveyed stretch from another heading.
  static Pose2d Look(int k) {
    const Pose2d& a = (*truth_)[k];
    return {a.x, a.y, WrapAngle(a.heading + 0.7)};
  }

  static LocalizeRequest Request(const Pose2d& at) {
    LocalizeRequest request;
    request.map = kMap;
    request.observations.push_back(Observation(at));
    return request;
  }

  static bool IndexBuilt(const MapEngine& engine) {
    bool built = false;
    EXPECT_TRUE(engine
                    .Read(kMap,
                          [&](const MapState& s) {
                            built = s.sensor(kCam)->gcs.ann_index_built();
                          })
                    .ok());
    return built;
  }

  static testing::SyntheticSeabed* seabed_;
  static std::vector<Pose2d>* truth_;
};

testing::SyntheticSeabed* MapEngineIndexBuildTest::seabed_ = nullptr;
std::vector<Pose2d>* MapEngineIndexBuildTest::truth_ = nullptr;

// A hook that holds the build until released (or cancelled).
struct HeldBuild {
  std::promise<void> entered;
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::atomic<bool> saw_cancel{false};

  MapEngine::IndexBuildHook Hook() {
    return [this](const MapId&, const std::atomic<bool>& cancel) {
      entered.set_value();
      released.wait();
      saw_cancel = cancel.load();
    };
  }
};

// While the index is being built (held by the hook, its cells copied),
// the surveyor's frames are applied and a newcomer is relocalised by the
// exact scan: nobody waits for the build. Once released, the build catches
// up with those frames' cells and is swapped in: every cell of the map is
// indexed, deleted ones are not, it finds the exact best cell of real SIFT
// descriptors as often as an index built from scratch on the same cells,
// and the next newcomer's frame carries its candidates.

// The map's index holds exactly its cells, each within the drift that
// triggers a re-index.
void ExpectEveryCellIndexed(const gcs::GrowingCellStructures& map) {
  const gcs::AnnIndex& index = map.ann_index();
  EXPECT_EQ(index.size(), map.size());
  map.ForEachNode([&](const gcs::Node& n) {
    const double drift = index.IndexedDistance2(n.id, n.prototype.data());
    EXPECT_GE(drift, 0.0) << n.id.value() << " not indexed";
    EXPECT_LE(drift, index.reindex_threshold2() + 1e-9);
  });
}

TEST_F(MapEngineIndexBuildTest, WritersDoNotWaitForTheIndexBuild) {
  MapEngine engine;
  HeldBuild held;
  engine.SetIndexBuildHookForTesting(held.Hook());
  CreateSurveyedMap(engine, 6);
  EXPECT_FALSE(engine.IndexBuildRunningForTesting(kMap));
  // A Localize with no prior: answered by the exact scan, and the build
  // starts.
  auto exact = engine.Localize(Request(Look(2)));
  ASSERT_TRUE(exact.ok()) << exact.status();
  EXPECT_LT(Distance(exact->pose, Look(2)), 0.05);
  held.entered.get_future().wait();  // the cells are copied
  EXPECT_TRUE(engine.IndexBuildRunningForTesting(kMap));
  int cells_at_copy = 0;
  ASSERT_TRUE(engine
                  .Read(kMap,
                        [&](const MapState& s) {
                          cells_at_copy = s.sensor(kCam)->gcs.size();
                        })
                  .ok());
  // Writers while the build is held: the frames are applied.
  for (int k = 6; k < 12; ++k) Survey(engine, k);
  auto prepared = engine.Prepare(Frame("newcomer", 0, Look(4)));
  ASSERT_TRUE(prepared.ok()) << prepared.status();
  EXPECT_FALSE(prepared->frame().global_candidates.has_value());
  auto found = engine.Commit(*std::move(prepared));
  ASSERT_TRUE(found.ok()) << found.status();
  EXPECT_TRUE(found->localized);
  EXPECT_LT(Distance(found->corrected_pose, Look(4)), 0.05);
  EXPECT_FALSE(IndexBuilt(engine));
  EXPECT_TRUE(engine.IndexBuildRunningForTesting(kMap));
  int pending = 0, cells_now = 0;
  ASSERT_TRUE(engine
                  .Read(kMap,
                        [&](const MapState& s) {
                          pending = s.sensor(kCam)->gcs.ann_changes_pending();
                          cells_now = s.sensor(kCam)->gcs.size();
                        })
                  .ok());
  EXPECT_GT(cells_now, cells_at_copy);
  EXPECT_GT(pending, cells_now - cells_at_copy);  // created and retrained

  held.release.set_value();
  ASSERT_TRUE(engine.WaitForIndexBuildForTesting(kMap).ok());
  EXPECT_FALSE(held.saw_cancel);
  ASSERT_TRUE(IndexBuilt(engine));
  // The swapped-in index against one built from scratch on the same cells.
  const std::vector<Pose2d> looks = {Look(1), Look(3), Look(5), Look(8),
                                     Look(10)};
  std::vector<Perception> seen;
  for (const Pose2d& at : looks) {
    auto p = engine.Read(kMap, [&](const MapState& s) {
      auto perceived = s.sensor(kCam)->pipeline->Perceive(Observation(at));
      ASSERT_TRUE(perceived.ok()) << perceived.status();
      seen.push_back(*std::move(perceived));
    });
    ASSERT_TRUE(p.ok());
  }
  ASSERT_TRUE(engine
                  .Read(kMap,
                        [&](const MapState& s) {
                          const gcs::GrowingCellStructures& map =
                              s.sensor(kCam)->gcs;
                          ExpectEveryCellIndexed(map);
                          gcs::GrowingCellStructures fresh =
                              map;  // builds its own
                          fresh.set_ann_min_cells(0);
                          int exact_found = 0, swapped = 0, scratch = 0;
                          for (const Perception& p : seen) {
                            const auto& q = p.features.descriptors;
                            const auto e = map.FindBestMatches(q);
                            const auto a = map.FindBestMatchesIndexed(q);
                            const auto b = fresh.FindBestMatchesIndexed(q);
                            for (size_t i = 0; i < e.size(); ++i) {
                              ++exact_found;
                              swapped += a[i].best == e[i].best;
                              scratch += b[i].best == e[i].best;
                            }
                          }
                          ASSERT_GT(exact_found, 500);
                          EXPECT_GE(swapped, 0.9 * exact_found)
                              << swapped << " of " << exact_found;
                          EXPECT_GE(swapped, scratch - 0.02 * exact_found)
                              << swapped << " vs a fresh build's " << scratch;
                        })
                  .ok());
  // The next newcomer goes through the index, and is placed from it.
  auto next = engine.Prepare(Frame("second", 0, Look(7)));
  ASSERT_TRUE(next.ok()) << next.status();
  ASSERT_TRUE(next->frame().global_candidates.has_value());
  auto placed = engine.Commit(*std::move(next));
  ASSERT_TRUE(placed.ok()) << placed.status();
  EXPECT_TRUE(placed->localized);
  EXPECT_LT(Distance(placed->corrected_pose, Look(7)), 0.05);
  EXPECT_FALSE(engine.IndexBuildRunningForTesting(kMap));
}

// The cells are copied a slice at a time, each slice under a hold of the
// reader lock of its own (at 1M cells one copy held it 1.6 s). A hook runs
// between slices, with no lock held, and applies frames there (not a
// timing: the frames run between two given slices): they create cells
// (ids above every copied one), retrain copied and not yet copied ones and
// may delete some. The build catches all of it up: the swapped-in index
// holds exactly the map's cells, each within the drift threshold of where
// it is, and finds the exact best cell as often as an index built from
// scratch on the final cells. The index changes no map: the frames, with
// the global candidates their Prepare logged, replayed from scratch give
// the same map bit for bit.
TEST_F(MapEngineIndexBuildTest, CellsChangedBetweenCopySlicesAreCaughtUp) {
  MapEngine engine;
  // Every frame of the map as it was committed (global candidates and all),
  // for the replay below.
  std::vector<FrameInput> log;
  auto commit = [&](FrameInput f) {
    auto prepared = engine.Prepare(std::move(f));
    ASSERT_TRUE(prepared.ok()) << prepared.status();
    FrameInput logged = prepared->frame();
    auto r = engine.Commit(*std::move(prepared));
    ASSERT_TRUE(r.ok()) << r.status();
    log.push_back(std::move(logged));
  };
  ASSERT_TRUE(engine.CreateMap(kMap, MapOptions()).ok());
  ASSERT_TRUE(
      engine.AddSensor(kMap, SensorConfig::Camera(kCam, Camera())).ok());
  ASSERT_TRUE(engine.SetAnnMinCellsForTesting(kMap, 0).ok());
  for (int k = 0; k < 6; ++k) {
    FrameInput f = Frame("surveyor", k, (*truth_)[k]);
    if (k == 0) f.pose_prior = (*truth_)[0];
    commit(std::move(f));
  }
  // The cells before the build, by id.
  std::map<int64_t, Eigen::VectorXf> at_start;
  ASSERT_TRUE(engine
                  .Read(kMap,
                        [&](const MapState& s) {
                          s.sensor(kCam)->gcs.ForEachNode(
                              [&](const gcs::Node& n) {
                                at_start[n.id.value()] = n.prototype;
                              });
                        })
                  .ok());
  ASSERT_GT(at_start.size(), 400u);
  // Four slices or so; two frames of the surveyor between each two.
  const int slice = static_cast<int>(at_start.size() / 4) + 1;
  const int64_t first_slice_end = std::next(at_start.begin(), slice)->first;
  int between = 0;
  int next = 6;
  engine.SetIndexCopySlicesForTesting(
      slice, [&](const MapId&, const std::atomic<bool>&) {
        ++between;
        for (int i = 0; i < 2; ++i, ++next) {
          commit(Frame("surveyor", next, (*truth_)[next]));
        }
      });
  // A newcomer's Localize with no prior starts the build.
  ASSERT_TRUE(engine.Localize(Request(Look(2))).ok());
  ASSERT_TRUE(engine.WaitForIndexBuildForTesting(kMap).ok());
  ASSERT_TRUE(IndexBuilt(engine));
  EXPECT_GE(between, 3);
  int created = 0, moved = 0, moved_in_first_slice = 0, removed = 0;
  ASSERT_TRUE(
      engine
          .Read(kMap,
                [&](const MapState& s) {
                  const gcs::GrowingCellStructures& map = s.sensor(kCam)->gcs;
                  std::map<int64_t, bool> seen;
                  map.ForEachNode([&](const gcs::Node& n) {
                    auto it = at_start.find(n.id.value());
                    if (it == at_start.end()) {
                      ++created;
                    } else if (it->second != n.prototype) {
                      ++moved;
                      moved_in_first_slice += n.id.value() < first_slice_end;
                    }
                    seen[n.id.value()] = true;
                  });
                  for (const auto& [id, unused] : at_start) {
                    removed += !seen.contains(id);
                  }
                  ExpectEveryCellIndexed(map);
                  const gcs::AnnIndex& index = map.ann_index();
                  // Recall of the right cell: each cell's own prototype
                  // finds it, as through an index built from scratch.
                  gcs::GrowingCellStructures fresh = map;  // builds its own
                  const gcs::AnnIndex& scratch = fresh.ann_index();
                  int swapped_found = 0, scratch_found = 0;
                  std::vector<int64_t> out;
                  map.ForEachNode([&](const gcs::Node& n) {
                    index.Search(n.prototype.data(), out);
                    swapped_found += std::find(out.begin(), out.end(),
                                               n.id.value()) != out.end();
                    scratch.Search(n.prototype.data(), out);
                    scratch_found += std::find(out.begin(), out.end(),
                                               n.id.value()) != out.end();
                  });
                  EXPECT_GE(swapped_found, 0.95 * map.size())
                      << swapped_found << " of " << map.size();
                  EXPECT_GE(swapped_found, scratch_found - 0.01 * map.size())
                      << swapped_found << " vs a fresh build's "
                      << scratch_found;
                })
          .ok());
  // The frames between slices changed cells of every kind the catch-up
  // must see: new ones, and retrained ones already copied.
  EXPECT_GT(created, 0);
  EXPECT_GT(moved, 0);
  EXPECT_GT(moved_in_first_slice, 0);
  RecordProperty("removed", removed);
  // A newcomer through the index, logged with its candidates.
  {
    auto prepared = engine.Prepare(Frame("newcomer", 0, Look(7)));
    ASSERT_TRUE(prepared.ok()) << prepared.status();
    ASSERT_TRUE(prepared->frame().global_candidates.has_value());
    FrameInput logged = prepared->frame();
    auto placed = engine.Commit(*std::move(prepared));
    ASSERT_TRUE(placed.ok()) << placed.status();
    EXPECT_TRUE(placed->localized);
    log.push_back(std::move(logged));
  }
  // The replay, without any index, as MapEngine::Rebuild does it.
  auto replayed = MapState::Create(kMap, MapOptions());
  ASSERT_TRUE(replayed.ok()) << replayed.status();
  ASSERT_TRUE(
      (*replayed)->AddSensor(SensorConfig::Camera(kCam, Camera())).ok());
  for (const FrameInput& f : log) {
    std::vector<Perception> perceptions;
    for (const SensorObservation& obs : f.observations) {
      auto p = (*replayed)->sensor(obs.sensor)->pipeline->Perceive(obs);
      ASSERT_TRUE(p.ok()) << p.status();
      perceptions.push_back(*std::move(p));
    }
    ASSERT_TRUE((*replayed)->Apply(f, perceptions, nullptr).ok());
  }
  MapSnapshot live;
  ASSERT_TRUE(
      engine.Read(kMap, [&](const MapState& s) { live = s.Export(); }).ok());
  ExpectSameSnapshot(live, (*replayed)->Export());
}

// DeleteMap during a build: the build sees the cancel flag, stops, and is
// joined before DeleteMap returns; the map is gone and no build is left.
TEST_F(MapEngineIndexBuildTest, DeletingAMapStopsItsIndexBuild) {
  MapEngine engine;
  std::promise<void> entered;
  std::atomic<bool> saw_cancel{false};
  engine.SetIndexBuildHookForTesting(
      [&](const MapId&, const std::atomic<bool>& cancel) {
        entered.set_value();
        cancel.wait(false);  // until DeleteMap stops it
        saw_cancel = true;
      });
  CreateSurveyedMap(engine, 4);
  ASSERT_TRUE(engine.Localize(Request(Look(1))).ok());
  entered.get_future().wait();
  ASSERT_TRUE(engine.IndexBuildRunningForTesting(kMap));
  ASSERT_TRUE(engine.DeleteMap(kMap).ok());
  EXPECT_TRUE(saw_cancel);
  EXPECT_TRUE(absl::IsNotFound(engine.Localize(Request(Look(1))).status()));
  EXPECT_FALSE(engine.IndexBuildRunningForTesting(kMap));
  // A new map of the same id builds its own.
  std::promise<void> again;
  engine.SetIndexBuildHookForTesting(
      [&](const MapId&, const std::atomic<bool>&) { again.set_value(); });
  CreateSurveyedMap(engine, 4);
  ASSERT_TRUE(engine.Localize(Request(Look(1))).ok());
  ASSERT_TRUE(engine.WaitForIndexBuildForTesting(kMap).ok());
  again.get_future().wait();
  EXPECT_TRUE(IndexBuilt(engine));
}

// Destroying the engine during a build stops it and joins it.
TEST_F(MapEngineIndexBuildTest, ShuttingDownStopsTheIndexBuild) {
  auto engine = std::make_unique<MapEngine>();
  std::promise<void> entered;
  std::atomic<bool> saw_cancel{false};
  engine->SetIndexBuildHookForTesting(
      [&](const MapId&, const std::atomic<bool>& cancel) {
        entered.set_value();
        cancel.wait(false);
        saw_cancel = true;
      });
  CreateSurveyedMap(*engine, 4);
  ASSERT_TRUE(engine->Localize(Request(Look(1))).ok());
  entered.get_future().wait();
  EXPECT_FALSE(saw_cancel);
  engine.reset();
  EXPECT_TRUE(saw_cancel);
}

}  // namespace
}  // namespace topomap::engine
