// Speed of the vision front end on frames rendered from the synthetic
// seabed. cv::setNumThreads(1) throughout (override with the environment
// variable TOPOMAP_BENCH_CV_THREADS): the server runs one frame per worker
// thread, and OpenCV's internal threading inside one SIFT call measured
// slower than a single thread on the 2-core target.
#include <benchmark/benchmark.h>
#include <malloc.h>

#include <cstdlib>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>

#include "core/features/dense_registration.h"
#include "core/features/feature_matcher.h"
#include "core/features/homography_motion.h"
#include "core/features/image_data_check.h"
#include "core/features/image_gate.h"
#include "core/features/sift_extractor.h"
#include "core/features/visual_odometry.h"
#include "core/testing/image_encoding.h"
#include "core/testing/synthetic_seabed.h"
#include "core/testing/trajectories.h"

namespace topomap::features {
namespace {

// SIFT allocates tens of MB of pyramid per call. With glibc's default
// dynamic thresholds those buffers are sometimes served from fresh mmap'd
// pages, and the page faults dominate: 640 x 480 SIFT measured 58 ms alone,
// 139 ms after other benchmarks, 263 ms with MALLOC_MMAP_THRESHOLD_=131072.
// Pinning the thresholds makes the numbers independent of benchmark order
// (TOPOMAP_BENCH_DEFAULT_MALLOC=1 keeps glibc's defaults).
const bool kMallocPinned = [] {
  if (std::getenv("TOPOMAP_BENCH_DEFAULT_MALLOC") != nullptr) return false;
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  return true;
}();

const testing::SyntheticSeabed& Seabed() {
  static const testing::SyntheticSeabed* seabed = [] {
    // Set once per process: changing it between benchmarks disturbs the
    // TBB arena and the timings. TOPOMAP_BENCH_CV_THREADS=2 measures
    // OpenCV's internal threading for comparison.
    const char* env = std::getenv("TOPOMAP_BENCH_CV_THREADS");
    cv::setNumThreads(env != nullptr ? std::atoi(env) : 1);
    testing::SeabedOptions o;
    o.width_px = 4096;
    o.height_px = 4096;
    o.data_dir = TOPOMAP_OPENCV_DATA_DIR;
    return new testing::SyntheticSeabed(*testing::SyntheticSeabed::Create(o));
  }();
  return *seabed;
}

CameraModel Camera(int width) {
  return CameraModel::FromMetresPerPixel(width, width * 3 / 4,
                                         0.005 * 320.0 / width);
}

const SiftExtractor& Sift() {
  static const SiftExtractor sift = *SiftExtractor::Create({});
  return sift;
}

// Args: frame width. Run with 1 and 2 benchmark threads: one frame at a
// time vs two frames at once (the server's two workers). Real time, so that
// OpenCV's own workers count when TOPOMAP_BENCH_CV_THREADS > 1.
void BM_SiftExtract(benchmark::State& state) {
  const CameraModel cam = Camera(static_cast<int>(state.range(0)));
  const cv::Mat frame = Seabed().Render({10.0, 10.0, 0.4}, cam);
  int keypoints = 0;
  for (auto _ : state) {
    FrameFeatures f = *Sift().Extract(frame);
    keypoints = f.size();
    benchmark::DoNotOptimize(f);
  }
  state.counters["keypoints"] =
      benchmark::Counter(keypoints, benchmark::Counter::kAvgThreads);
  state.counters["malloc_pinned"] =
      benchmark::Counter(kMallocPinned, benchmark::Counter::kAvgThreads);
  state.counters["frames_per_s"] =
      benchmark::Counter(state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_SiftExtract)
    ->Arg(320)
    ->Arg(640)
    ->Threads(1)
    ->Threads(2)
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// Two overlapping frames' features. Pair 0 is a typical odometry step
// (6 cm, 1.5 deg: ~98% inlier matches); pair 1 a hard one (40 cm, 20 deg:
// less overlap, a larger outlier share) where the estimators differ more.
struct FramePair {
  FrameFeatures previous, current;
  std::vector<FeatureMatch> matches;
};
const FramePair& Pair(int which = 0) {
  static const std::vector<FramePair>* pairs = [] {
    const CameraModel cam = Camera(320);
    auto* v = new std::vector<FramePair>;
    const Pose2d a{10.0, 10.0, 0.4};
    for (const Pose2d& d : {Pose2d{0.06, 0.01, 1.5 * M_PI / 180},
                            Pose2d{0.40, 0.15, 20 * M_PI / 180}}) {
      FramePair p;
      p.previous = *Sift().Extract(Seabed().Render(a, cam));
      p.current = *Sift().Extract(Seabed().Render(Compose(a, d), cam));
      p.matches =
          MatchFeatures(p.current.descriptors, p.previous.descriptors, {});
      v->push_back(std::move(p));
    }
    return v;
  }();
  return (*pairs)[which];
}

void BM_MatchBruteForce(benchmark::State& state) {
  const FramePair& p = Pair();
  size_t n = 0;
  for (auto _ : state) {
    auto m = MatchFeatures(p.current.descriptors, p.previous.descriptors, {});
    n = m.size();
    benchmark::DoNotOptimize(m);
  }
  state.counters["query"] = p.current.size();
  state.counters["train"] = p.previous.size();
  state.counters["matches"] = n;
}
BENCHMARK(BM_MatchBruteForce)->Unit(benchmark::kMillisecond);

// For the record: FLANN with default parameters, index built per call as a
// per-frame matcher would.
void BM_MatchFlannDefault(benchmark::State& state) {
  const FramePair& p = Pair();
  const cv::Mat q(p.current.size(), 128, CV_32F,
                  const_cast<float*>(p.current.descriptors.data()));
  const cv::Mat t(p.previous.size(), 128, CV_32F,
                  const_cast<float*>(p.previous.descriptors.data()));
  size_t n = 0;
  for (auto _ : state) {
    cv::FlannBasedMatcher flann;
    std::vector<std::vector<cv::DMatch>> knn;
    flann.knnMatch(q, t, knn, 2);
    n = 0;
    for (const auto& m : knn)
      n += m.size() == 2 && m[0].distance < 0.8f * m[1].distance;
    benchmark::DoNotOptimize(knn);
  }
  state.counters["matches"] = n;
}
BENCHMARK(BM_MatchFlannDefault)->Unit(benchmark::kMillisecond);

void BM_Homography(benchmark::State& state) {
  const FramePair& p = Pair(static_cast<int>(state.range(1)));
  const CameraModel cam = Camera(320);
  MotionOptions o;
  o.method = static_cast<HomographyMethod>(state.range(0));
  state.SetLabel(std::string(HomographyMethodName(o.method)));
  int inliers = 0;
  for (auto _ : state) {
    auto m = EstimatePlanarMotion(p.previous.keypoints, p.current.keypoints,
                                  p.matches, cam, o);
    if (!m.ok()) {
      state.SkipWithError(std::string(m.status().message()).c_str());
      break;
    }
    inliers = m->inliers;
    benchmark::DoNotOptimize(m);
  }
  state.counters["inliers"] = inliers;
  state.counters["matches"] = p.matches.size();
}
// Args: {HomographyMethod, pair}.
BENCHMARK(BM_Homography)
    ->ArgsProduct({benchmark::CreateDenseRange(0, 5, 1), {0, 1}})
    ->Unit(benchmark::kMicrosecond);

// One whole odometry step from rendered frame to pose: SIFT + matching +
// homography + composition (the frame render is excluded).
void BM_OdometryStep(benchmark::State& state) {
  const CameraModel cam = Camera(320);
  const auto path = testing::LoopTrajectory({10.24, 10.24}, 3.0, 300, 1);
  std::vector<cv::Mat> frames;
  // The whole loop, so that wrapping around is an ordinary step too.
  for (const Pose2d& pose : path) frames.push_back(Seabed().Render(pose, cam));
  VisualOdometry vo(cam, {}, path[0]);
  size_t i = 0;
  for (auto _ : state) {
    auto step = vo.AddFrame(*Sift().Extract(frames[i++ % frames.size()]));
    benchmark::DoNotOptimize(step);
  }
  state.counters["failures"] = vo.failures();
}
BENCHMARK(BM_OdometryStep)->Unit(benchmark::kMillisecond);

// The dense texture every camera frame carries (MakeDenseTexture), and one
// registration of two consecutive frames' textures (RegisterDense), the
// odometry's fallback where the key points fail or are few. Args: width.
void BM_MakeDenseTexture(benchmark::State& state) {
  const CameraModel cam = Camera(static_cast<int>(state.range(0)));
  const cv::Mat frame = Seabed().Render({10.24, 10.24, 0.3}, cam);
  for (auto _ : state) {
    DenseTexture t = MakeDenseTexture(frame);
    benchmark::DoNotOptimize(t);
  }
}
BENCHMARK(BM_MakeDenseTexture)
    ->Arg(320)
    ->Arg(640)
    ->Unit(benchmark::kMillisecond);

void BM_RegisterDense(benchmark::State& state) {
  const CameraModel cam = Camera(320);
  const Pose2d a{10.24, 10.24, 0.3};
  const DenseTexture previous = MakeDenseTexture(Seabed().Render(a, cam));
  const DenseTexture current =
      MakeDenseTexture(Seabed().Render(Compose(a, {0.32, 0.02, 0.1}), cam));
  for (auto _ : state) {
    auto m = RegisterDense(previous, current);
    benchmark::DoNotOptimize(m);
  }
}
BENCHMARK(BM_RegisterDense)->Unit(benchmark::kMillisecond);

// A place's view seen again on a later pass, 6% higher and turned by 12
// degrees (MapState::MatchPlaces): nine starts instead of five.
void BM_RegisterDenseNear(benchmark::State& state) {
  const Pose2d a{10.24, 10.24, 0.3};
  const DenseTexture view = MakeDenseTexture(Seabed().Render(a, Camera(320)));
  CameraModel higher = Camera(320);
  higher.metres_per_pixel = 1.06 * higher.MetresPerPixel();
  const DenseTexture current =
      MakeDenseTexture(Seabed().Render(Compose(a, {0.2, -0.1, 0.21}), higher));
  for (auto _ : state) {
    auto m = RegisterDenseNear(view, current, 0.2, 1.05);
    benchmark::DoNotOptimize(m);
  }
}
BENCHMARK(BM_RegisterDenseNear)->Unit(benchmark::kMillisecond);

// What the image gate's scan of a JPEG's entropy-coded data (1/8 scale,
// CheckImageData) costs next to the whole DecodeGrayscale that includes it.
// Args: frame width, 0 = CheckImageData alone, 1 = DecodeGrayscale.
void BM_JpegDataCheck(benchmark::State& state) {
  const CameraModel cam = Camera(static_cast<int>(state.range(0)));
  const std::vector<uint8_t> jpeg =
      testing::EncodeJpeg(Seabed().Render({10.0, 10.0, 0.4}, cam), 90);
  const ImageGateOptions gate;
  const ImageInfo info = *InspectImage(jpeg, gate);
  for (auto _ : state) {
    if (state.range(1) == 0) {
      benchmark::DoNotOptimize(CheckImageData(jpeg, info));
    } else {
      benchmark::DoNotOptimize(DecodeGrayscale(jpeg, gate));
    }
  }
  state.counters["bytes"] = jpeg.size();
}
BENCHMARK(BM_JpegDataCheck)
    ->ArgsProduct({{320, 1280, 4096}, {0, 1}})
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace topomap::features
