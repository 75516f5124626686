#include "core/engine/map_engine.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <map>
#include <opencv2/core.hpp>
#include <thread>

#include "core/features/image_gate.h"
#include "core/features/sift_extractor.h"
#include "core/features/visual_odometry.h"
#include "core/gcs/gcs_validator.h"
#include "core/testing/image_encoding.h"
#include "core/testing/synthetic_seabed.h"
#include "core/testing/trajectories.h"

namespace topomap::engine {
namespace {

constexpr double kMpp = 0.005;       // camera and mosaic: 5 mm per pixel
constexpr double kNoiseSigma = 8.0;  // grey levels

// `image` with Gaussian sensor noise of `sigma` grey levels.
cv::Mat WithNoise(cv::Mat image, uint64_t seed, double sigma) {
  cv::Mat noise(image.size(), CV_16S);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::NORMAL, 0, sigma);
  cv::Mat noisy;
  image.convertTo(noisy, CV_16S);
  noisy += noise;
  noisy.convertTo(image, CV_8U);
  return image;
}

class MapEngineTest : public ::testing::Test {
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
  }
  static void TearDownTestSuite() { delete seabed_; }

  static CameraModel Camera() {
    return CameraModel::FromMetresPerPixel(320, 240, kMpp);
  }

  void CreateMap(MapEngine& engine, const MapId& id) {
    ASSERT_TRUE(engine.CreateMap(id, MapOptions()).ok());
    ASSERT_TRUE(
        engine.AddSensor(id, SensorConfig::Camera(SensorId("cam"), Camera()))
            .ok());
  }

  FrameInput Frame(const MapId& map, const std::string& vehicle, int64_t seq,
                   const Pose2d& truth) const {
    FrameInput f;
    f.map = map;
    f.vehicle = VehicleId(vehicle);
    f.sequence = seq;
    f.timestamp_us = seq * 33'366;
    SensorObservation obs;
    obs.sensor = SensorId("cam");
    // Sensor noise, different in every frame, as a real camera has: without
    // it visual odometry on rendered frames is unrealistically exact.
    obs.image = testing::EncodeJpeg(
        WithNoise(seabed_->Render(truth, Camera()),
                  static_cast<uint64_t>(seq) * 7919 + vehicle.size(),
                  kNoiseSigma),
        92);
    f.observations.push_back(std::move(obs));
    return f;
  }

  static std::vector<Pose2d> Loop(int frames_per_loop, int loops) {
    return testing::LoopTrajectory({5.0, 5.0}, 1.5, frames_per_loop, loops);
  }

  // Flies a loop with a fast, blind stretch (which drifts, and the loop
  // corrects it) into two maps, the second set up by `setup` and given
  // `before` ahead of each frame, and expects every result, place and cell
  // of the two the same, bit for bit, after at least one loop closure.
  // `after`, when given, is called with both maps after every frame.
  void ExpectTheSameLoopClosedMaps(
      const std::function<void(MapState&)>& setup,
      const std::function<void(MapState&)>& before,
      const std::function<void(const MapState&, const MapState&)>& after =
          nullptr);

  static testing::SyntheticSeabed* seabed_;
};

testing::SyntheticSeabed* MapEngineTest::seabed_ = nullptr;

// Two exports of a map have the same places and the first sensor's cells,
// bit for bit.
void ExpectSamePlacesAndCells(const MapSnapshot& x, const MapSnapshot& y) {
  ASSERT_EQ(x.places.size(), y.places.size());
  for (size_t k = 0; k < x.places.size(); ++k) {
    ASSERT_EQ(x.places[k].pose.x, y.places[k].pose.x);
    ASSERT_EQ(x.places[k].pose.y, y.places[k].pose.y);
    ASSERT_EQ(x.places[k].pose.heading, y.places[k].pose.heading);
  }
  ASSERT_EQ(x.sensors[0].gcs.nodes.size(), y.sensors[0].gcs.nodes.size());
  for (size_t k = 0; k < x.sensors[0].gcs.nodes.size(); ++k) {
    ASSERT_EQ(x.sensors[0].gcs.nodes[k].id, y.sensors[0].gcs.nodes[k].id);
    ASSERT_EQ(x.sensors[0].gcs.nodes[k].position,
              y.sensors[0].gcs.nodes[k].position);
  }
}

// Compact cells (docs/EVALUATION.md, "Compact cells"): the same two loops
// with the camera's prototypes held as float32, float16 and uint8 (nearest
// and dithered rounding): the share of revisit frames localised within 5%
// of the image width, and the mean error of the revisit pass. float16
// stays within a point of float32 (the measured numbers are in the doc).
TEST_F(MapEngineTest, CompactPrototypesLocaliseTheRevisits) {
  const struct {
    gcs::PrototypePrecision precision;
    gcs::PrototypeRounding rounding;
    const char* name;
  } kCases[] = {
      {gcs::PrototypePrecision::kFloat32, gcs::PrototypeRounding::kNearest,
       "float32"},
      {gcs::PrototypePrecision::kFloat16, gcs::PrototypeRounding::kNearest,
       "float16 nearest"},
      {gcs::PrototypePrecision::kUint8, gcs::PrototypeRounding::kNearest,
       "uint8 nearest"},
      {gcs::PrototypePrecision::kUint8, gcs::PrototypeRounding::kDithered,
       "uint8 dithered"},
  };
  const int per_loop = 100;
  const std::vector<Pose2d> truth = Loop(per_loop, 2);
  const double tolerance = 0.05 * 320 * kMpp;
  double float32_share = 0.0;
  for (const auto& c : kCases) {
    SCOPED_TRACE(c.name);
    MapEngine engine;
    const MapId map("harbour");
    ASSERT_TRUE(engine.CreateMap(map, MapOptions()).ok());
    SensorConfig camera = SensorConfig::Camera(SensorId("cam"), Camera());
    camera.gcs.precision = c.precision;
    camera.gcs.rounding = c.rounding;
    ASSERT_TRUE(engine.AddSensor(map, camera).ok());
    int revisit_frames = 0, revisit_good = 0;
    double error = 0.0;
    for (int i = 0; i < static_cast<int>(truth.size()); ++i) {
      FrameInput f = Frame(map, "auv-1", i, truth[i]);
      if (i == 0) f.pose_prior = truth[0];
      auto r = engine.Ingest(f);
      ASSERT_TRUE(r.ok()) << "frame " << i << ": " << r.status();
      if (i >= per_loop) {
        ++revisit_frames;
        const double e = Distance(r->corrected_pose, truth[i]);
        if (r->localized && e <= tolerance) ++revisit_good;
        error += e;
      }
    }
    const double share = static_cast<double>(revisit_good) / revisit_frames;
    if (c.precision == gcs::PrototypePrecision::kFloat32) float32_share = share;
    std::printf(
        "%s: revisit frames localised %d/%d (%.1f%%), mean error "
        "%.4f m\n",
        c.name, revisit_good, revisit_frames, 100 * share,
        error / revisit_frames);
    if (c.precision == gcs::PrototypePrecision::kFloat16) {
      EXPECT_GE(share, float32_share - 0.01);
    }
  }
  EXPECT_GE(float32_share, 0.9);
}

// Maps a loop, then flies it again: the second pass must localise against
// the first pass's nodes, and the corrected trajectory must beat odometry.
TEST_F(MapEngineTest, RevisitsLocaliseAndCorrectOdometry) {
  MapEngine engine;
  const MapId map("harbour");
  CreateMap(engine, map);
  const int per_loop = 100;
  const std::vector<Pose2d> truth = Loop(per_loop, 2);

  // Visual odometry alone on the same frames, for the papers' comparison
  // (first paper, Table II: "visual odometry" against "SOM").
  const SensorConfig camera = SensorConfig::Camera(SensorId("cam"), Camera());
  auto sift = features::SiftExtractor::Create(camera.sift);
  ASSERT_TRUE(sift.ok());
  features::VisualOdometry odometry_only(Camera(), MapOptions().odometry,
                                         truth[0]);

  double odo_error = 0.0, corrected_error = 0.0;
  int revisit_frames = 0, revisit_good = 0, trail_fixes = 0;
  const double tolerance = 0.05 * 320 * kMpp;  // 5% of the image width
  for (int i = 0; i < static_cast<int>(truth.size()); ++i) {
    FrameInput f = Frame(map, "auv-1", i, truth[i]);
    if (i == 0) f.pose_prior = truth[0];  // the map's frame is the world's
    auto r = engine.Ingest(f);
    ASSERT_TRUE(r.ok()) << "frame " << i << ": " << r.status();
    EXPECT_TRUE(r->placed);
    auto grey = features::DecodeGrayscale(f.observations[0].image, {});
    ASSERT_TRUE(grey.ok());
    auto frame_features = sift->Extract(*grey);
    ASSERT_TRUE(frame_features.ok());
    (void)odometry_only.AddFrame(*std::move(frame_features));
    // The first 3 m (under two footprints) see only the vehicle's own
    // trail, laid down by the odometry itself: no fix there.
    if (i > 0 && i < 30 && r->localized) ++trail_fixes;
    if (i >= per_loop) {
      ++revisit_frames;
      const double e = Distance(r->corrected_pose, truth[i]);
      if (r->localized && e <= tolerance) ++revisit_good;
      odo_error += Distance(odometry_only.pose(), truth[i]);
      corrected_error += e;
    }
  }
  const double share = static_cast<double>(revisit_good) / revisit_frames;
  std::printf("revisit frames localised within %.3f m: %d/%d (%.1f%%)\n",
              tolerance, revisit_good, revisit_frames, 100 * share);
  std::printf(
      "mean error on the revisit pass: odometry %.4f m, corrected %.4f m\n",
      odo_error / revisit_frames, corrected_error / revisit_frames);
  EXPECT_GE(share, 0.9);
  EXPECT_LT(corrected_error, odo_error);
  EXPECT_EQ(trail_fixes, 0);

  auto info = engine.Describe(map);
  ASSERT_TRUE(info.ok());
  EXPECT_GT(info->places, 10);
  EXPECT_GE(info->place_edges, info->places - 1);
  ASSERT_TRUE(engine
                  .Read(map,
                        [](const MapState& state) {
                          EXPECT_TRUE(
                              gcs::ValidateGraph(state.sensors()[0]->gcs).ok());
                          int revisits = 0;
                          for (const auto& e : state.places().edges()) {
                            if (e.kind == map::EdgeKind::kRevisit) ++revisits;
                          }
                          EXPECT_GT(revisits, 0);
                        })
                  .ok());

  // A new vehicle is placed by its first frame alone.
  const Pose2d start = truth[37];
  auto first = engine.Ingest(Frame(map, "auv-2", 0, start));
  ASSERT_TRUE(first.ok()) << first.status();
  EXPECT_TRUE(first->placed);
  EXPECT_TRUE(first->localized);
  EXPECT_LT(Distance(first->corrected_pose, start), tolerance);
  EXPECT_LT(std::abs(WrapAngle(first->corrected_pose.heading - start.heading)),
            0.05);

  // Read-only localisation does not change the map.
  const int nodes_before = engine.Describe(map)->nodes;
  LocalizeRequest request;
  request.map = map;
  request.observations = Frame(map, "x", 0, truth[150]).observations;
  auto fix = engine.Localize(request);
  ASSERT_TRUE(fix.ok()) << fix.status();
  EXPECT_LT(Distance(fix->pose, truth[150]), tolerance);
  ASSERT_TRUE(fix->nearest_place.has_value());
  EXPECT_EQ(engine.Describe(map)->nodes, nodes_before);

  // A path across the map, to a position.
  PlanRequest plan;
  plan.map = map;
  plan.from = PathEndpoint::AtVehicle(VehicleId("auv-1"));
  plan.to = PathEndpoint::AtPosition(truth[50].translation());
  auto path = engine.Plan(plan);
  ASSERT_TRUE(path.ok()) << path.status();
  EXPECT_GT(path->places.size(), 1u);
  EXPECT_GT(path->cost, 0.0);

  // The same goal given as what the camera would see there (a visual goal,
  // first paper section 3) ends at a place near that position.
  plan.to = PathEndpoint::AtView(Frame(map, "x", 1, truth[50]).observations);
  auto visual = engine.Plan(plan);
  ASSERT_TRUE(visual.ok()) << visual.status();
  EXPECT_LT((visual->positions.back() - truth[50].translation()).norm(),
            MapOptions().place_distance_m + tolerance);
}

// A frame the camera sees nothing in: an even grey floor with sensor noise
// (a sand flat at night, a silt cloud).
FrameInput Blind(FrameInput f, int64_t seq) {
  f.observations[0].image =
      testing::EncodeJpeg(WithNoise(cv::Mat(240, 320, CV_8UC1, cv::Scalar(128)),
                                    static_cast<uint64_t>(seq) * 104729, 3.0),
                          92);
  return f;
}

// What MapEngine::Prepare perceives of `f` on `state`'s sensors, for tests
// that drive MapState directly.
std::vector<Perception> Perceive(const MapState& state, const FrameInput& f) {
  std::vector<Perception> out;
  for (const SensorObservation& obs : f.observations) {
    out.push_back(*state.sensor(obs.sensor)->pipeline->Perceive(obs));
  }
  return out;
}

// A short drop-out coasts on the motion model (the pose keeps moving, it
// does not stand still) and tracking resumes; a long one loses the vehicle,
// which then teaches the map nothing and is found again, over the whole
// map, within a few frames of seeing mapped seabed again.
TEST_F(MapEngineTest, CoastsThroughADropOutAndRelocalisesWhenLost) {
  MapEngine engine;
  const MapId map("dropout");
  CreateMap(engine, map);
  const int per_loop = 100;
  const std::vector<Pose2d> truth = Loop(per_loop, 2);
  auto ingest = [&](FrameInput f) {
    auto r = engine.Ingest(f);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? *r : IngestResult{};
  };
  int i = 0;
  for (; i < 40; ++i) {
    FrameInput f = Frame(map, "auv", i, truth[i]);
    if (i == 0) f.pose_prior = truth[0];
    EXPECT_EQ(ingest(f).tracking, TrackingState::kTracking) << i;
  }
  // Three blind frames: coasting, and the pose follows the vehicle.
  for (; i < 43; ++i) {
    IngestResult r = ingest(Blind(Frame(map, "auv", i, truth[i]), i));
    EXPECT_FALSE(r.odometry_ok);
    EXPECT_EQ(r.tracking, TrackingState::kCoasting) << i;
    EXPECT_LT(Distance(r.corrected_pose, truth[i]),
              0.5 * Distance(truth[39], truth[i]))
        << "frame " << i << " stood still";
  }
  for (; i < per_loop + 10; ++i) {
    IngestResult r = ingest(Frame(map, "auv", i, truth[i]));
    if (i >= 46) EXPECT_EQ(r.tracking, TrackingState::kTracking) << i;
  }
  // Twenty blind frames: lost, and the map does not grow from them.
  bool lost = false;
  for (; i < per_loop + 30; ++i) {
    IngestResult r = ingest(Blind(Frame(map, "auv", i, truth[i]), i));
    if (r.tracking == TrackingState::kLost) {
      lost = true;
      EXPECT_EQ(r.nodes_added, 0) << i;
      EXPECT_FALSE(r.place.has_value()) << i;
    }
  }
  ASSERT_TRUE(lost);
  auto info = engine.Describe(map);
  ASSERT_TRUE(info.ok());
  ASSERT_EQ(info->vehicles.size(), 1u);
  EXPECT_EQ(info->vehicles[0].tracking, TrackingState::kLost);
  // Back over mapped seabed: relocalised within 5 frames, where it really is.
  int found = -1;
  for (int k = 0; k < 5 && found < 0; ++k, ++i) {
    IngestResult r = ingest(Frame(map, "auv", i, truth[i]));
    if (r.tracking == TrackingState::kRelocalized) {
      found = k;
      EXPECT_LT(Distance(r.corrected_pose, truth[i]), 0.03);
    }
  }
  ASSERT_GE(found, 0) << "not relocalised within 5 frames";
  IngestResult next = ingest(Frame(map, "auv", i, truth[i]));
  EXPECT_EQ(next.tracking, TrackingState::kTracking);
  EXPECT_LT(Distance(next.corrected_pose, truth[i]), 0.03);
}

// A vehicle lost while its odometry holds is looked for within its
// odometry's reach, not over the whole map. The seabed here has a copy 20 m
// away (the same stretch mapped there by a second vehicle whose first frame
// carried that prior, as a seabed composed of repeated photographs has
// one). Searched for over the whole map, the lost vehicle was placed on
// the copy, 20.0 m off. Near its odometry it is found where it is.
TEST_F(MapEngineTest, ALostVehicleWithItsOdometryIsFoundNearItNotAtALookAlike) {
  MapEngine engine;
  const MapId map("lookalike");
  CreateMap(engine, map);
  auto truth = [](int i) { return Pose2d{2.0 + 0.1 * i, 5.0, 0.0}; };
  auto ingest = [&](FrameInput f) {
    auto r = engine.Ingest(f);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? *r : IngestResult{};
  };
  for (const auto& [vehicle, dy] :
       {std::pair<std::string, double>{"surveyor", 0.0}, {"copier", 20.0}}) {
    for (int i = 0; i < 40; ++i) {
      FrameInput f = Frame(map, vehicle, i, truth(i));
      if (i == 0) f.pose_prior = Pose2d{truth(0).x, truth(0).y + dy, 0.0};
      ingest(std::move(f));
    }
  }
  // The vehicle starts with a prior 1.2 m off (more than half a footprint):
  // its fixes are refused, and with three refusals in a row it is lost,
  // while its odometry goes on.
  bool lost = false;
  int found = -1;
  for (int i = 5; i < 40 && found < 0; ++i) {
    FrameInput f = Frame(map, "auv", i, truth(i));
    if (i == 5) f.pose_prior = Pose2d{truth(i).x, truth(i).y + 1.2, 0.0};
    const IngestResult r = ingest(std::move(f));
    EXPECT_LT(Distance(r.corrected_pose, truth(i)), 5.0)
        << "frame " << i << " placed on the copy";
    if (r.tracking == TrackingState::kLost) lost = true;
    if (lost && r.tracking == TrackingState::kRelocalized) {
      found = i;
      EXPECT_LT(Distance(r.corrected_pose, truth(i)), 0.05) << "frame " << i;
    }
  }
  EXPECT_TRUE(lost);
  EXPECT_GE(found, 0) << "the lost vehicle was never found";
}

// Seabed reached only across a blind stretch longer than the footprint is
// mapped in itself but placed in the map's frame only as well as the coast
// across the stretch: Localize answers there NOT_FOUND, saying why, unless
// the map's bound allows it; on the seabed before the stretch it answers.
TEST_F(MapEngineTest, LocalizeRefusesSeabedJoinedOnlyByDeadReckoning) {
  for (double bad : {0.0, -1.0, std::nan("")}) {
    MapOptions o;
    o.localize_max_map_sigma_m = bad;
    EXPECT_EQ(o.Validate().code(), absl::StatusCode::kInvalidArgument) << bad;
  }
  for (const bool bounded : {true, false}) {
    SCOPED_TRACE(bounded ? "default bound" : "no bound");
    MapEngine engine;
    const MapId map("blind");
    MapOptions options;
    if (!bounded) {
      options.localize_max_map_sigma_m =
          std::numeric_limits<double>::infinity();
    }
    ASSERT_TRUE(engine.CreateMap(map, options).ok());
    ASSERT_TRUE(
        engine.AddSensor(map, SensorConfig::Camera(SensorId("cam"), Camera()))
            .ok());
    // A straight run, 0.3 m a frame; frames 10-15 (1.8 m, more than the
    // 1.6 m footprint) are blind, so nothing seen after them overlaps
    // anything seen before.
    auto truth = [](int i) { return Pose2d{1.0 + 0.3 * i, 5.0, 0.0}; };
    for (int i = 0; i < 26; ++i) {
      FrameInput f = Frame(map, "auv", i, truth(i));
      if (i == 0) f.pose_prior = truth(0);
      if (i >= 10 && i < 16) f = Blind(std::move(f), i);
      auto r = engine.Ingest(f);
      ASSERT_TRUE(r.ok()) << r.status();
      if (i >= 10 && i < 16) {
        ASSERT_EQ(r->tracking, TrackingState::kCoasting) << i;
      }
    }
    auto localize = [&](const Pose2d& at) {
      LocalizeRequest request;
      request.map = map;
      request.observations = Frame(map, "x", 1000, at).observations;
      return engine.Localize(request);
    };
    auto before = localize({2.6, 5.0, 0.0});
    ASSERT_TRUE(before.ok()) << before.status();
    EXPECT_LT(Distance(before->pose, Pose2d{2.6, 5.0, 0.0}), 0.05);
    EXPECT_LT(before->map_position_sigma_m, 0.05);
    auto after = localize({7.3, 5.0, 0.0});
    if (bounded) {
      ASSERT_EQ(after.status().code(), absl::StatusCode::kNotFound)
          << after.status();
      EXPECT_NE(after.status().message().find("dead reckoning"),
                std::string::npos)
          << after.status();
    } else {
      ASSERT_TRUE(after.ok()) << after.status();
      EXPECT_GT(after->map_position_sigma_m, 0.25);
    }
  }
}

// A vehicle placed by a pose prior on every frame (another system says
// where it is) breaks its odometry chain at each of them: each of its
// places is a root of the position bounds, so Localize answers there.
TEST_F(MapEngineTest, LocalizeAnswersOnAMapLaidAtPosePriors) {
  MapEngine engine;
  const MapId map("priors");
  CreateMap(engine, map);
  for (int i = 0; i < 12; ++i) {
    const Pose2d at{1.0 + 0.2 * i, 5.0, 0.0};
    FrameInput f = Frame(map, "auv", i, at);
    f.pose_prior = at;
    ASSERT_TRUE(engine.Ingest(f).ok());
  }
  LocalizeRequest request;
  request.map = map;
  request.observations = Frame(map, "x", 1000, {2.2, 5.0, 0.0}).observations;
  auto fix = engine.Localize(request);
  ASSERT_TRUE(fix.ok()) << fix.status();
  EXPECT_LT(Distance(fix->pose, Pose2d{2.2, 5.0, 0.0}), 0.05);
  EXPECT_LT(fix->map_position_sigma_m, 0.01);
}

// False revisits injected into a real run (issue 15), the two kinds the
// issue names, during the second lap: two frames in a row that show the
// seabed 0.93 m back along the loop (a frame of one place labelled as
// another: the map believes both), or one frame whose pose prior is 0.5 m
// off (the map's own fix outweighs it), or 3 m off, farther than the
// footprint (the map's fix near the vehicle's track refuses it: taken, it
// put the vehicle 3 m off, exact, for the rest of the run, and it mapped
// the seabed a second time there). The map's places end at least as well
// placed as in the clean run: the final mean error grows by less than 10%.
TEST_F(MapEngineTest, FalseRevisitsInARealRunBarelyMoveTheMap) {
  const int per_loop = 100;
  const std::vector<Pose2d> truth = Loop(per_loop, 2);
  enum class Inject { kNone, kLookAlike, kWrongPrior, kFarPrior };
  auto run = [&](Inject inject) {
    MapEngine engine;
    const MapId map("m");
    CreateMap(engine, map);
    std::map<int64_t, Pose2d> laid;  // place -> truth of the frame
    int taken = 0;                   // injected frames the map believed
    for (int i = 0; i < static_cast<int>(truth.size()); ++i) {
      const bool look_alike =
          inject == Inject::kLookAlike && (i == 140 || i == 141);
      FrameInput f =
          Frame(map, "auv", i, look_alike ? truth[i - 10] : truth[i]);
      if (i == 0) f.pose_prior = truth[0];
      const bool wrong_prior =
          (inject == Inject::kWrongPrior || inject == Inject::kFarPrior) &&
          i == 140;
      if (wrong_prior) {
        f.pose_prior =
            Compose(truth[i],
                    Pose2d{0.0, inject == Inject::kFarPrior ? 3.0 : 0.5, 0.0});
      }
      auto r = engine.Ingest(f);
      EXPECT_TRUE(r.ok()) << r.status();
      if (!r.ok()) continue;
      if (look_alike) {
        taken += Distance(r->corrected_pose, truth[i]) > 0.3;
      } else if (wrong_prior) {
        // The map's strong fix outweighs a prior that disagrees with it.
        EXPECT_LT(Distance(r->corrected_pose, truth[i]), 0.05);
      } else if (r->place) {
        laid.emplace(r->place->value(), truth[i]);
      }
    }
    if (inject == Inject::kLookAlike) EXPECT_EQ(taken, 2);
    double sum = 0.0;
    int n = 0;
    EXPECT_TRUE(engine
                    .Read(map,
                          [&](const MapState& state) {
                            for (const auto& [id, t] : laid) {
                              const map::Place* p =
                                  state.places().place(PlaceId(id));
                              if (p == nullptr) continue;
                              sum += Distance(p->pose, t);
                              ++n;
                            }
                          })
                    .ok());
    return n > 0 ? sum / n : 1e9;
  };
  const double clean = run(Inject::kNone);
  const double look_alike = run(Inject::kLookAlike);
  const double wrong_prior = run(Inject::kWrongPrior);
  const double far_prior = run(Inject::kFarPrior);
  std::printf(
      "final mean place error: clean %.4f m, look-alike frames %.4f m, "
      "a wrong prior %.4f m, a prior 3 m off %.4f m\n",
      clean, look_alike, wrong_prior, far_prior);
  EXPECT_LT(clean, 0.05);
  // Within 10% of the clean map, or 2 mm: the clean map is now a few
  // millimetres off (4.6 mm), where 10% is a fraction of a millimetre;
  // before the guard a wrong prior took it to 0.87 m.
  const double bound = std::max(1.1 * clean, clean + 0.002);
  EXPECT_LT(look_alike, bound);
  EXPECT_LT(wrong_prior, bound);
  EXPECT_LT(far_prior, bound);
}

TEST_F(MapEngineTest, DuplicateSequenceReturnsStoredResult) {
  MapEngine engine;
  const MapId map("m");
  CreateMap(engine, map);
  const std::vector<Pose2d> truth = Loop(100, 1);
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(engine.Ingest(Frame(map, "v", i, truth[i])).ok());
  }
  const int nodes = engine.Describe(map)->nodes;
  auto again = engine.Ingest(Frame(map, "v", 1, truth[1]));
  ASSERT_TRUE(again.ok());
  EXPECT_TRUE(again->duplicate);
  EXPECT_EQ(again->sequence, 1);
  EXPECT_EQ(engine.Describe(map)->nodes, nodes);
  EXPECT_EQ(engine.Describe(map)->frames, 3);
}

// Issue 14 item 9: a vehicle that counts from 0 again (a reboot) used to
// get duplicate = true and the old result for every new frame, its images
// dropped. The frame's digest tells a resend from a reused sequence, and a
// new run restarts the sequences while keeping the old run.
TEST_F(MapEngineTest, AReusedSequenceIsRefusedAndANewRunStartsAfresh) {
  MapEngine engine;
  const MapId map("m");
  CreateMap(engine, map);
  const std::vector<Pose2d> truth = Loop(100, 1);
  std::vector<FrameInput> sent;
  for (int i = 0; i < 3; ++i) {
    sent.push_back(Frame(map, "v", i, truth[i]));
    ASSERT_TRUE(engine.Ingest(sent.back()).ok());
  }
  const int nodes = engine.Describe(map)->nodes;

  // Sequence 1 again, but another image: refused, nothing changes.
  absl::StatusOr<IngestResult> reused =
      engine.Ingest(Frame(map, "v", 1, truth[4]));
  EXPECT_EQ(reused.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(reused.status().message(),
            "sequence 1 of v was already used for a different frame; start "
            "a new run (Frame.run 1) if the vehicle counts from 0 again");
  EXPECT_EQ(engine.Describe(map)->frames, 3);
  EXPECT_EQ(engine.Describe(map)->nodes, nodes);
  // The very frame again is a resend, even stamped anew (the timestamp is
  // not part of the digest).
  FrameInput resend = sent[1];
  resend.timestamp_us += 1;
  absl::StatusOr<IngestResult> dup = engine.Ingest(resend);
  ASSERT_TRUE(dup.ok()) << dup.status();
  EXPECT_TRUE(dup->duplicate);
  // The digest the caller set is not trusted: Prepare computes its own.
  FrameInput forged = Frame(map, "v", 2, truth[5]);
  forged.content_digest = sent[2].content_digest;
  EXPECT_EQ(engine.Ingest(forged).status().code(),
            absl::StatusCode::kFailedPrecondition);

  // Run 1 starts at sequence 0 again.
  FrameInput next = Frame(map, "v", 0, truth[3]);
  next.run = 1;
  absl::StatusOr<IngestResult> r = engine.Ingest(next);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->duplicate);
  EXPECT_EQ(r->run, 1);
  EXPECT_EQ(r->sequence, 0);
  const MapInfo info = *engine.Describe(map);
  EXPECT_EQ(info.frames, 4);
  ASSERT_EQ(info.vehicles.size(), 1u);
  EXPECT_EQ(info.vehicles[0].last_run, 1);
  EXPECT_EQ(info.vehicles[0].last_sequence, 0);
  EXPECT_EQ(info.vehicles[0].frames, 4);  // the old run's trajectory kept
  // The old run's frames are still answered, as resends.
  absl::StatusOr<IngestResult> old = engine.Ingest(sent[2]);
  ASSERT_TRUE(old.ok()) << old.status();
  EXPECT_TRUE(old->duplicate);
  EXPECT_EQ(old->run, 0);
  // A frame of an older run that was never sent is refused.
  FrameInput back = Frame(map, "v", 3, truth[3]);
  EXPECT_EQ(engine.Ingest(back).status().code(),
            absl::StatusCode::kFailedPrecondition);
  FrameInput negative = Frame(map, "v", 1, truth[4]);
  negative.run = -1;
  EXPECT_EQ(engine.Ingest(negative).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(MapEngineTest, PrepareThenCommitIsIngest) {
  MapEngine split, whole;
  const MapId map("m");
  CreateMap(split, map);
  CreateMap(whole, map);
  const std::vector<Pose2d> truth = Loop(100, 1);
  // The next frame is prepared before the previous one is committed, as a
  // stream's read-ahead does.
  absl::StatusOr<MapEngine::PreparedFrame> next =
      split.Prepare(Frame(map, "v", 0, truth[0]));
  ASSERT_TRUE(next.ok()) << next.status();
  for (int i = 0; i < 6; ++i) {
    MapEngine::PreparedFrame current = *std::move(next);
    if (i + 1 < 6) {
      next = split.Prepare(Frame(map, "v", i + 1, truth[i + 1]));
      ASSERT_TRUE(next.ok()) << next.status();
    }
    absl::StatusOr<IngestResult> a = split.Commit(std::move(current));
    absl::StatusOr<IngestResult> b = whole.Ingest(Frame(map, "v", i, truth[i]));
    ASSERT_TRUE(a.ok()) << a.status();
    ASSERT_TRUE(b.ok()) << b.status();
    EXPECT_EQ(a->node_count, b->node_count) << "frame " << i;
    EXPECT_EQ(a->corrected_pose.x, b->corrected_pose.x) << "frame " << i;
    EXPECT_EQ(a->corrected_pose.y, b->corrected_pose.y) << "frame " << i;
  }
  EXPECT_EQ(split.Describe(map)->frames, 6);
  // A retry is answered by Prepare from the stored result.
  absl::StatusOr<MapEngine::PreparedFrame> retry =
      split.Prepare(Frame(map, "v", 2, truth[2]));
  ASSERT_TRUE(retry.ok());
  absl::StatusOr<IngestResult> again = split.Commit(*std::move(retry));
  ASSERT_TRUE(again.ok());
  EXPECT_TRUE(again->duplicate);
  EXPECT_EQ(split.Describe(map)->frames, 6);
}

TEST_F(MapEngineTest, CommitNotWantedChangesNothing) {
  MapEngine engine;
  const MapId map("m");
  CreateMap(engine, map);
  const std::vector<Pose2d> truth = Loop(100, 1);
  ASSERT_TRUE(engine.Ingest(Frame(map, "v", 0, truth[0])).ok());
  const MapInfo before = *engine.Describe(map);

  // The caller gave up (deadline passed) while the frame waited for the
  // map's lock: it is not applied, and the status is the caller's.
  auto prepared = engine.Prepare(Frame(map, "v", 1, truth[1]));
  ASSERT_TRUE(prepared.ok());
  int asked = 0;
  absl::StatusOr<IngestResult> r =
      engine.Commit(*std::move(prepared), nullptr, [&] {
        ++asked;
        return absl::DeadlineExceededError("deadline passed");
      });
  EXPECT_EQ(r.status().code(), absl::StatusCode::kDeadlineExceeded);
  EXPECT_EQ(asked, 1);
  const MapInfo after = *engine.Describe(map);
  EXPECT_EQ(after.frames, before.frames);
  EXPECT_EQ(after.nodes, before.nodes);

  // The frame was never ingested: sending it again applies it.
  absl::StatusOr<IngestResult> resent =
      engine.Ingest(Frame(map, "v", 1, truth[1]));
  ASSERT_TRUE(resent.ok()) << resent.status();
  EXPECT_FALSE(resent->duplicate);
  EXPECT_EQ(engine.Describe(map)->frames, before.frames + 1);
}

TEST_F(MapEngineTest, CommitAfterDeleteIsNotFound) {
  MapEngine engine;
  const MapId map("m");
  CreateMap(engine, map);
  auto prepared = engine.Prepare(Frame(map, "v", 0, Loop(100, 1)[0]));
  ASSERT_TRUE(prepared.ok());
  ASSERT_TRUE(engine.DeleteMap(map).ok());
  // Re-created under the same id: the frame was perceived for the old map.
  CreateMap(engine, map);
  absl::StatusOr<IngestResult> r = engine.Commit(*std::move(prepared));
  EXPECT_EQ(r.status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(engine.Describe(map)->frames, 0);
}

TEST_F(MapEngineTest, BadInputGivesClearStatuses) {
  MapEngine engine;
  const MapId map("m");
  CreateMap(engine, map);
  const Pose2d pose{5, 5, 0};

  EXPECT_EQ(engine.Ingest(Frame(MapId("nope"), "v", 0, pose)).status().code(),
            absl::StatusCode::kNotFound);
  FrameInput no_vehicle = Frame(map, "", 0, pose);
  EXPECT_EQ(engine.Ingest(no_vehicle).status().code(),
            absl::StatusCode::kInvalidArgument);
  FrameInput unknown_sensor = Frame(map, "v", 0, pose);
  unknown_sensor.observations[0].sensor = SensorId("sonar");
  EXPECT_EQ(engine.Ingest(unknown_sensor).status().code(),
            absl::StatusCode::kNotFound);
  FrameInput garbage = Frame(map, "v", 0, pose);
  garbage.observations[0].image = {0x01, 0x02, 0x03, 0x04, 0x05};
  auto bad = engine.Ingest(garbage);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("image gate"), std::string::npos)
      << bad.status();
  FrameInput wrong_dim = Frame(map, "v", 0, pose);
  wrong_dim.observations[0].image.clear();
  wrong_dim.observations[0].descriptors = DescriptorMatrix::Zero(10, 64);
  EXPECT_EQ(engine.Ingest(wrong_dim).status().code(),
            absl::StatusCode::kInvalidArgument);
  FrameInput nan = Frame(map, "v", 0, pose);
  nan.observations[0].image.clear();
  nan.observations[0].descriptors = DescriptorMatrix::Zero(10, 128);
  nan.observations[0].descriptors(3, 3) = NAN;
  EXPECT_EQ(engine.Ingest(nan).status().code(),
            absl::StatusCode::kInvalidArgument);
  FrameInput empty = Frame(map, "v", 0, pose);
  empty.observations.clear();
  EXPECT_EQ(engine.Ingest(empty).status().code(),
            absl::StatusCode::kInvalidArgument);

  ASSERT_TRUE(engine.Ingest(Frame(map, "v", 5, pose)).ok());
  EXPECT_EQ(engine.Ingest(Frame(map, "v", 4, pose)).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(engine.Describe(map)->frames, 1);  // nothing bad was applied

  EXPECT_EQ(engine.CreateMap(map, MapOptions()).code(),
            absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(
      engine.AddSensor(map, SensorConfig::Camera(SensorId("cam"), Camera()))
          .code(),
      absl::StatusCode::kAlreadyExists);
  PlanRequest plan;
  plan.map = map;
  plan.from = PathEndpoint::AtPlace(PlaceId(1));
  plan.to = PathEndpoint::AtPlace(PlaceId(999));
  EXPECT_EQ(engine.Plan(plan).status().code(), absl::StatusCode::kNotFound);
  EXPECT_TRUE(engine.DeleteMap(map).ok());
  EXPECT_EQ(engine.Describe(map).status().code(), absl::StatusCode::kNotFound);
}

// Issue 14 item 6: an image's declared size is checked against the camera
// and priced from its header before anything decodes it; what does not fit
// in the perception budget is ResourceExhausted and changes nothing, and
// every reservation is given back.
TEST_F(MapEngineTest, PerceptionBudgetRefusesFramesThatDoNotFit) {
  const int64_t frame_bytes = kPerceptionBytesPerPixel * 320 * 240;
  EngineOptions roomy;
  roomy.perception_memory_bytes = frame_bytes;  // exactly one frame
  MapEngine engine(nullptr, roomy);
  const MapId map("m");
  CreateMap(engine, map);
  const Pose2d pose{5, 5, 0};
  ASSERT_TRUE(engine.Ingest(Frame(map, "v", 0, pose)).ok());
  EXPECT_EQ(engine.perception_budget().used(), 0);

  FrameInput wrong_size = Frame(map, "v", 1, pose);
  wrong_size.observations[0].image =
      testing::EncodeJpeg(cv::Mat(480, 640, CV_8UC1, cv::Scalar(128)));
  auto r = engine.Ingest(wrong_size);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("image is 640x480 but the camera is "
                                      "320x240"),
            std::string::npos)
      << r.status();

  // A camera no frame could fit: refused when it is added, before its
  // undistortion tables (6 B/px) are made.
  CameraModel huge = CameraModel::FromMetresPerPixel(50000, 50000, kMpp);
  huge.distortion = {0.1, 0, 0, 0, 0};
  const absl::Status added =
      engine.AddSensor(map, SensorConfig::Camera(SensorId("huge"), huge));
  EXPECT_EQ(added.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(added.message().find("camera of 50000x50000 is outside"),
            std::string::npos)
      << added;

  EngineOptions tight;
  tight.perception_memory_bytes = frame_bytes - 1;
  MapEngine small(nullptr, tight);
  CreateMap(small, map);
  r = small.Ingest(Frame(map, "v", 0, pose));
  EXPECT_EQ(r.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(r.status().message().find("decoding and SIFT of a 320x240 frame"),
            std::string::npos)
      << r.status();
  EXPECT_NE(r.status().message().find("more than all of the perception "
                                      "memory budget"),
            std::string::npos)
      << r.status();
  LocalizeRequest look;
  look.map = map;
  look.observations = Frame(map, "v", 0, pose).observations;
  EXPECT_EQ(small.Localize(look).status().code(),
            absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(small.Describe(map)->frames, 0);
  EXPECT_EQ(small.perception_budget().used(), 0);

  EngineOptions none;
  none.perception_memory_bytes = 0;
  EXPECT_FALSE(none.Validate().ok());
}

// Two vehicles map one area from two threads while a reader localises and
// plans: the graph stays valid, both trajectories are complete, and every
// path the reader sees is a real path of the graph at that moment.
TEST_F(MapEngineTest, ConcurrentVehiclesAndReader) {
  MapEngine engine;
  const MapId map("shared");
  CreateMap(engine, map);
  const std::vector<Pose2d> a = Loop(60, 1);
  std::vector<Pose2d> b;
  for (const Pose2d& p : testing::LoopTrajectory({5.5, 5.0}, 1.2, 60, 1)) {
    b.push_back(p);
  }
  // Vehicle a starts first so the map has a frame to place b in.
  ASSERT_TRUE(engine.Ingest(Frame(map, "a", 0, a[0])).ok());

  std::atomic<bool> done{false};
  std::atomic<int> failures{0};
  auto fly = [&](const std::string& name, const std::vector<Pose2d>& path,
                 int first) {
    for (int i = first; i < static_cast<int>(path.size()); ++i) {
      if (!engine.Ingest(Frame(map, name, i, path[i])).ok()) ++failures;
    }
  };
  std::atomic<int> reads{0};
  std::thread reader([&] {
    int last_places = 0;
    while (!done) {
      auto info = engine.Describe(map);
      if (!info.ok() || info->places < last_places) ++failures;
      last_places = info->places;
      ASSERT_TRUE(
          engine
              .Read(map,
                    [&](const MapState& state) {
                      if (!gcs::ValidateGraph(state.sensors()[0]->gcs).ok()) {
                        ++failures;
                      }
                      if (state.places().size() < 2) return;
                      PlanRequest plan;
                      plan.map = map;
                      plan.from = PathEndpoint::AtPlace(PlaceId(1));
                      plan.to = PathEndpoint::AtPlace(
                          state.places().IdAt(state.places().size() - 1));
                      auto path = state.Plan(plan);
                      if (!path.ok()) return;  // b may be disconnected
                      double cost = 0.0;
                      for (size_t k = 1; k < path->places.size(); ++k) {
                        cost += Distance(
                            state.places().place(path->places[k - 1])->pose,
                            state.places().place(path->places[k])->pose);
                      }
                      if (std::abs(cost - path->cost) > 1e-9) ++failures;
                    })
              .ok());
      ++reads;
    }
  });
  std::thread ta(fly, "a", a, 1);
  std::thread tb(fly, "b", b, 0);
  ta.join();
  tb.join();
  done = true;
  reader.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_GT(reads.load(), 0);

  auto info = engine.Describe(map);
  ASSERT_TRUE(info.ok());
  ASSERT_EQ(info->vehicles.size(), 2u);
  EXPECT_EQ(info->vehicles[0].frames, static_cast<int>(a.size()));
  EXPECT_EQ(info->vehicles[1].frames, static_cast<int>(b.size()));
  EXPECT_EQ(info->frames, static_cast<int64_t>(a.size() + b.size()));
  ASSERT_TRUE(engine
                  .Read(map,
                        [](const MapState& state) {
                          EXPECT_TRUE(
                              gcs::ValidateGraph(state.sensors()[0]->gcs).ok());
                        })
                  .ok());
}

// Two sensors of different precision and trust (second paper, II.C): the
// fused localisation is closer to the truth than the less-trusted sensor
// alone.
TEST_F(MapEngineTest, FusionBeatsTheLessTrustedSensor) {
  MapEngine engine;
  const MapId map("fused");
  ASSERT_TRUE(engine.CreateMap(map, MapOptions()).ok());
  SensorConfig precise = SensorConfig::Camera(SensorId("cam"), Camera());
  precise.trust = 0.9;
  // A second, noisier camera delivering ready-made SIFT: its keypoints are
  // off by 3 px (sigma), as a cheaper sensor's would be.
  SensorConfig noisy = SensorConfig::Camera(SensorId("cam2"), Camera());
  noisy.kind = SensorKind::kDescriptors;
  noisy.trust = 0.3;
  noisy.localizer.inlier_radius_m = 12 * kMpp;
  ASSERT_TRUE(engine.AddSensor(map, precise).ok());
  ASSERT_TRUE(engine.AddSensor(map, noisy).ok());
  auto sift = features::SiftExtractor::Create(noisy.sift);
  ASSERT_TRUE(sift.ok());
  cv::RNG rng(42);
  auto second_look = [&](const FrameInput& f) {
    auto grey = features::DecodeGrayscale(f.observations[0].image, {});
    auto feats = sift->Extract(*grey);
    SensorObservation obs;
    obs.sensor = SensorId("cam2");
    obs.descriptors = feats->descriptors;
    obs.keypoints = feats->keypoints;
    for (int k = 0; k < obs.keypoints.rows(); ++k) {
      obs.keypoints(k, 0) += rng.gaussian(3.0);
      obs.keypoints(k, 1) += rng.gaussian(3.0);
    }
    return obs;
  };

  const std::vector<Pose2d> truth = Loop(60, 2);
  double fused_error = 0.0, noisy_error = 0.0;
  int n = 0;
  for (int i = 0; i < static_cast<int>(truth.size()); ++i) {
    FrameInput f = Frame(map, "v", i, truth[i]);
    f.observations.push_back(second_look(f));
    if (i == 0) f.pose_prior = truth[0];
    if (i < 60) {
      ASSERT_TRUE(engine.Ingest(f).ok());
      continue;
    }
    // Second pass: localise without mapping, fused and noisy-only.
    LocalizeRequest both;
    both.map = map;
    both.observations = f.observations;
    LocalizeRequest alone = both;
    alone.observations.erase(alone.observations.begin());
    auto fused = engine.Localize(both);
    auto single = engine.Localize(alone);
    if (!fused.ok() || !single.ok()) continue;
    fused_error += Distance(fused->pose, truth[i]);
    noisy_error += Distance(single->pose, truth[i]);
    ++n;
  }
  ASSERT_GT(n, 50);
  std::printf(
      "mean localisation error over %d frames: noisy sensor %.4f m, "
      "fused %.4f m\n",
      n, noisy_error / n, fused_error / n);
  EXPECT_LT(fused_error, noisy_error);
  auto info = engine.Describe(map);
  ASSERT_EQ(info->sensors.size(), 2u);
  EXPECT_GT(info->sensors[0].nodes, 0);
  EXPECT_GT(info->sensors[1].nodes, 0);
}

// A map exported mid-run and rebuilt from its snapshot continues exactly
// like the original: the same results, bit for bit, and the same state.
TEST_F(MapEngineTest, SnapshotContinuesBitForBit) {
  auto original = MapState::Create(MapId("m"), MapOptions());
  ASSERT_TRUE(original.ok());
  ASSERT_TRUE((*original)
                  ->AddSensor(SensorConfig::Camera(SensorId("cam"), Camera()))
                  .ok());
  const std::vector<Pose2d> truth = Loop(40, 1);
  std::unique_ptr<MapState> copy;
  for (int i = 0; i < static_cast<int>(truth.size()); ++i) {
    const FrameInput f = Frame(MapId("m"), "v", i, truth[i]);
    if (i == 20) {
      auto restored = MapState::FromSnapshot((*original)->Export());
      ASSERT_TRUE(restored.ok()) << restored.status();
      copy = *std::move(restored);
    }
    auto a = (*original)->Apply(f, Perceive(**original, f), nullptr);
    ASSERT_TRUE(a.ok()) << a.status();
    if (copy) {
      auto b = copy->Apply(f, Perceive(*copy, f), nullptr);
      ASSERT_TRUE(b.ok()) << b.status();
      EXPECT_EQ(a->corrected_pose.x, b->corrected_pose.x) << "frame " << i;
      EXPECT_EQ(a->corrected_pose.y, b->corrected_pose.y) << "frame " << i;
      EXPECT_EQ(a->corrected_pose.heading, b->corrected_pose.heading);
      EXPECT_EQ(a->node_count, b->node_count);
      EXPECT_EQ(a->place, b->place);
    }
  }
  const MapSnapshot x = (*original)->Export();
  const MapSnapshot y = copy->Export();
  ASSERT_EQ(x.sensors[0].gcs.nodes.size(), y.sensors[0].gcs.nodes.size());
  for (size_t k = 0; k < x.sensors[0].gcs.nodes.size(); ++k) {
    const gcs::Node& n = x.sensors[0].gcs.nodes[k];
    const gcs::Node& m = y.sensors[0].gcs.nodes[k];
    ASSERT_EQ(n.id, m.id);
    ASSERT_EQ(0, std::memcmp(n.prototype.data(), m.prototype.data(),
                             n.prototype.size() * sizeof(float)));
    ASSERT_EQ(n.position, m.position);
    ASSERT_EQ(n.neighbours, m.neighbours);
  }
  EXPECT_EQ(x.places.size(), y.places.size());
  EXPECT_EQ(x.edges.size(), y.edges.size());
  EXPECT_EQ(x.frames, y.frames);
}

// A drop-out while the vehicle speeds up leaves the rest of the first pass
// behind and turned (the motion model coasts at the old speed): every place
// laid after it is off. Coming back over the start closes the loop; the
// optimised place graph moves the places and the cells back where they
// were seen, and a copy restored from a snapshot while the first solve ran
// continues bit for bit (issue 15, items 2-5).
TEST_F(MapEngineTest, ClosingTheLoopMovesTheDriftedFirstPassBack) {
  auto original = MapState::Create(MapId("m"), MapOptions());
  ASSERT_TRUE(original.ok());
  ASSERT_TRUE((*original)
                  ->AddSensor(SensorConfig::Camera(SensorId("cam"), Camera()))
                  .ok());
  const std::vector<Pose2d> loop = Loop(100, 2);
  std::vector<Pose2d> truth;
  std::vector<bool> blind;
  for (int k = 0; k < static_cast<int>(loop.size()); ++k) {
    if (k > 40 && k < 52 && k % 2 == 0) continue;  // twice as fast ...
    truth.push_back(loop[k]);
    blind.push_back(k > 40 && k < 52);  // ... and blind
  }
  const int drifted_begin = 47, second_pass = 94;  // loop[52], loop[100]
  std::unique_ptr<MapState> copy;
  std::vector<std::optional<PlaceId>> place_of(truth.size());
  double ingest_error = 0.0;
  int optimized_at = -1;
  for (int i = 0; i < static_cast<int>(truth.size()); ++i) {
    FrameInput f = Frame(MapId("m"), "v", i, truth[i]);
    if (blind[i]) f = Blind(std::move(f), i);
    if (i == 0) f.pose_prior = truth[0];
    auto a = (*original)->Apply(f, Perceive(**original, f), nullptr);
    ASSERT_TRUE(a.ok()) << a.status();
    place_of[i] = a->place;
    if (i >= drifted_begin && i < second_pass) {
      ingest_error += Distance(a->corrected_pose, truth[i]);
    }
    if (copy) {
      auto b = copy->Apply(f, Perceive(*copy, f), nullptr);
      ASSERT_TRUE(b.ok()) << b.status();
      ASSERT_EQ(a->corrected_pose.x, b->corrected_pose.x) << "frame " << i;
      ASSERT_EQ(a->corrected_pose.y, b->corrected_pose.y) << "frame " << i;
      ASSERT_EQ(a->corrected_pose.heading, b->corrected_pose.heading);
      ASSERT_EQ(a->map_optimized, b->map_optimized) << "frame " << i;
      ASSERT_EQ(a->place, b->place);
    }
    if (a->map_optimized && optimized_at < 0) optimized_at = i;
    // Restored while the first solve runs: it starts again in the copy.
    if (!copy && (*original)->loops().pending()) {
      auto restored = MapState::FromSnapshot((*original)->Export());
      ASSERT_TRUE(restored.ok()) << restored.status();
      copy = *std::move(restored);
    }
  }
  ingest_error /= second_pass - drifted_begin;
  // The loop closes once the footprint (1.6 m wide) reaches the first
  // frames' cells again, some frames before the start itself.
  ASSERT_GE(optimized_at, second_pass - 20) << "optimised before the loop";
  ASSERT_NE(copy, nullptr) << "the loop never closed";

  double place_error = 0.0;
  int places = 0;
  const map::PlaceGraph& graph = (*original)->places();
  for (int i = drifted_begin; i < second_pass; ++i) {
    if (!place_of[i]) continue;
    place_error += Distance(graph.place(*place_of[i])->pose, truth[i]);
    ++places;
  }
  ASSERT_GT(places, 10);
  place_error /= places;
  const LoopClosureStats& stats = (*original)->loops().state().stats;
  std::printf(
      "drifted stretch of pass 1: %.3f m when ingested, places %.3f m at the "
      "end; first optimisation at frame %d, %lld in all, last kept %lld "
      "loops and rejected %lld\n",
      ingest_error, place_error, optimized_at,
      static_cast<long long>(stats.optimizations),
      static_cast<long long>(stats.loops_accepted),
      static_cast<long long>(stats.loops_rejected));
  EXPECT_GT(ingest_error, 0.2);  // the drop-out did leave the pass off
  EXPECT_LT(place_error, 0.25 * ingest_error);
  EXPECT_GT(stats.loops_accepted, 0);

  // The cells moved with their places: a view of the drifted stretch
  // localises where it was taken.
  const FrameInput look = Frame(MapId("m"), "x", 1000, truth[70]);
  auto fix = (*original)->Localize(Perceive(**original, look), std::nullopt);
  ASSERT_TRUE(fix.ok()) << fix.status();
  EXPECT_LT(Distance(fix->pose, truth[70]), 0.25 * ingest_error);

  // The copy restored during the first solve ends identical.
  const MapSnapshot x = (*original)->Export();
  const MapSnapshot y = copy->Export();
  ExpectSamePlacesAndCells(x, y);
  EXPECT_EQ(EncodeLoopClosureState(x.loop_closure),
            EncodeLoopClosureState(y.loop_closure));
}

void MapEngineTest::ExpectTheSameLoopClosedMaps(
    const std::function<void(MapState&)>& setup,
    const std::function<void(MapState&)>& before,
    const std::function<void(const MapState&, const MapState&)>& after) {
  std::unique_ptr<MapState> maps[2];
  for (int m = 0; m < 2; ++m) {
    auto state = MapState::Create(MapId("m"), MapOptions());
    ASSERT_TRUE(state.ok());
    ASSERT_TRUE((*state)
                    ->AddSensor(SensorConfig::Camera(SensorId("cam"), Camera()))
                    .ok());
    maps[m] = *std::move(state);
  }
  setup(*maps[1]);
  const std::vector<Pose2d> loop = Loop(100, 2);
  int optimizations = 0;
  for (int k = 0; k < static_cast<int>(loop.size()); ++k) {
    if (k > 40 && k < 52 && k % 2 == 0) continue;
    FrameInput f = Frame(MapId("m"), "v", k, loop[k]);
    if (k > 40 && k < 52) f = Blind(std::move(f), k);
    if (k == 0) f.pose_prior = loop[0];
    auto a = maps[0]->Apply(f, Perceive(*maps[0], f), nullptr);
    before(*maps[1]);
    auto b = maps[1]->Apply(f, Perceive(*maps[1], f), nullptr);
    ASSERT_TRUE(a.ok() && b.ok()) << a.status() << b.status();
    ASSERT_EQ(a->map_optimized, b->map_optimized) << "frame " << k;
    ASSERT_EQ(a->corrected_pose.x, b->corrected_pose.x) << "frame " << k;
    ASSERT_EQ(a->corrected_pose.y, b->corrected_pose.y) << "frame " << k;
    ASSERT_EQ(a->corrected_pose.heading, b->corrected_pose.heading);
    optimizations += a->map_optimized ? 1 : 0;
    if (after) after(*maps[0], *maps[1]);
  }
  ASSERT_GT(optimizations, 0) << "no loop closed";
  const MapSnapshot x = maps[0]->Export();
  const MapSnapshot y = maps[1]->Export();
  ExpectSamePlacesAndCells(x, y);
  EXPECT_EQ(EncodeLoopClosureState(x.loop_closure),
            EncodeLoopClosureState(y.loop_closure));
}

// The frame that applies a solve takes the cells' moves the background
// thread worked out (from the cells as they were when the solve started);
// the map it leaves is bit for bit the one of working out every move under
// the lock, as before: the moves are a function of the map and the frames,
// not of what was prepared.
TEST_F(MapEngineTest, PreparedLoopClosureMovesLeaveTheMapOfMovesUnderTheLock) {
  ExpectTheSameLoopClosedMaps(
      [](MapState& m) { m.SetPreparedMovesForTesting(false); },
      [](MapState&) {});
}

// Every cell of `m` in its spatial grid where it is, and no other.
void ExpectEveryCellFiledWhereItIs(const MapState& m) {
  const gcs::GrowingCellStructures& g = m.sensors()[0]->gcs;
  const gcs::WorldBox everything{{-1e6, -1e6}, {1e6, 1e6}};
  ASSERT_EQ(g.CellsIn(everything), g.node_ids());
  for (NodeId id : g.node_ids()) {
    const std::vector<NodeId> at =
        g.CellsIn(gcs::WorldBox::Around(g.node(id)->position, 1e-9));
    ASSERT_TRUE(std::find(at.begin(), at.end(), id) != at.end())
        << "cell " << id.value() << " is not filed where it is";
  }
}

// The solve's thread also builds the spatial grid of the moved cells
// (GrowingCellStructures::GridAfter), which the move swaps in, correcting
// it for the cells trained, created or not copied since. After every move
// the grid holds every cell where it is, and answers as the grid of the
// map whose moves were all worked out under the lock (re-filed one by one):
// with the cells copied in full, and with only some of them fed (the copy
// three slices a frame, the rest inserted under the lock).
TEST_F(MapEngineTest, SwappedInCellGridHoldsEveryCellWhereItIs) {
  int compared = 0;
  int64_t seen = 0;
  ExpectTheSameLoopClosedMaps(
      [](MapState& m) { m.SetPreparedMovesForTesting(false); },
      [](MapState&) {},
      [&](const MapState& swapped, const MapState& refiled) {
        // After each move (the frames in between keep the grid up to date
        // cell by cell, with or without a swap before them).
        const int64_t moves = swapped.loops().state().stats.optimizations;
        if (moves == seen) return;
        seen = moves;
        ExpectEveryCellFiledWhereItIs(swapped);
        const gcs::GrowingCellStructures& a = swapped.sensors()[0]->gcs;
        const gcs::GrowingCellStructures& b = refiled.sensors()[0]->gcs;
        for (NodeId id : a.node_ids()) {
          const gcs::WorldBox box =
              gcs::WorldBox::Around(a.node(id)->position, 0.7);
          ASSERT_EQ(a.CellsIn(box), b.CellsIn(box)) << "cell " << id.value();
        }
        ++compared;
      });
  EXPECT_GT(compared, 0);
  int steps = 0;
  int64_t seen_fed = 0;
  ExpectTheSameLoopClosedMaps(
      [](MapState& m) { m.SetLoopClosureCopiesDeferred(true); },
      [&steps](MapState& m) {
        for (int i = 0; i < 3 && m.LoopClosureCopyPending(); ++i) {
          m.CopyForLoopClosure(64);
          ++steps;
        }
      },
      [&](const MapState& full, const MapState& fed) {
        const int64_t moves = fed.loops().state().stats.optimizations;
        if (moves == seen_fed) return;
        seen_fed = moves;
        ExpectEveryCellFiledWhereItIs(full);
        ExpectEveryCellFiledWhereItIs(fed);
      });
  EXPECT_GT(steps, 3);
}

// MapEngine moves the map with a finished solve before the frame, under a
// lock hold of its own (CloseLoopsBeforeFrame): the same map and results,
// the optimisation reported by that frame, as when the frame moves it.
TEST_F(MapEngineTest, MovingTheMapBeforeTheFrameLeavesTheSameMap) {
  int moved = 0;
  ExpectTheSameLoopClosedMaps([](MapState&) {},
                              [&moved](MapState& m) {
                                if (!m.LoopClosureDue()) return;
                                m.CloseLoopsBeforeFrame();
                                EXPECT_FALSE(m.LoopClosureDue());
                                ++moved;
                              });
  EXPECT_GT(moved, 0);
}

// MapEngine copies what a started solve needs after the frame's hold, a
// step per reader-lock hold (MapState::CopyForLoopClosure: the graph, then
// slices of cells), while later frames are applied between the steps. What
// the solve computes depends on none of that: copied in full before the
// next frame, a few steps before each frame (so that the frame collecting
// it finds only some of the cells fed), or never (the collecting frame
// copies the graph itself), the map and every result are bit for bit those
// of the copy inside the starting frame's Apply.
TEST_F(MapEngineTest, CopyingTheSolveAfterTheFrameLeavesTheSameMap) {
  for (int steps_per_frame : {1000000, 3, 0}) {
    SCOPED_TRACE(steps_per_frame);
    int steps = 0;
    ExpectTheSameLoopClosedMaps(
        [](MapState& m) { m.SetLoopClosureCopiesDeferred(true); },
        [&](MapState& m) {
          for (int i = 0; i < steps_per_frame && m.LoopClosureCopyPending();
               ++i) {
            m.CopyForLoopClosure(64);
            ++steps;
          }
        });
    if (steps_per_frame > 3) EXPECT_GT(steps, 3);  // the cells took slices
    if (steps_per_frame == 0) EXPECT_EQ(steps, 0);
  }
}

}  // namespace
}  // namespace topomap::engine
