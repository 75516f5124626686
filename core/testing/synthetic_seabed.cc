#include "core/testing/synthetic_seabed.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "absl/strings/str_cat.h"

namespace topomap::testing {
namespace {

// Natural photographs with dense, non-periodic texture.
const char* const kDefaultPhotos[] = {
    "aero1.jpg",        "aero3.jpg",        "baboon.jpg",
    "building.jpg",     "fruits.jpg",       "graf1.png",
    "graf3.png",        "messi5.jpg",       "starry_night.jpg",
    "orange.jpg",       "butterfly.jpg",    "HappyFish.jpg",
    "board.jpg",        "box_in_scene.png", "aloeL.jpg",
    "rubberwhale1.png", "squirrel_cls.jpg", "blox.jpg",
    "leuvenA.jpg",      "leuvenB.jpg",      "home.jpg",
    "apple.jpg",        "basketball1.png",
};

constexpr int kGridStepPx = 128;  // one patch centre per cell
constexpr double kMinSidePx = 200, kMaxSidePx = 360;  // pasted patch side
constexpr double kMinScale = 0.6, kMaxScale = 1.5;
constexpr double kFeatherPx = 12;  // soft edge so seams are not straight cuts
// A crop is redrawn when more than this fraction of it is flat (local grey
// std dev under kFlatStdDev in a kFlatWindowPx window): SIFT finds nothing
// in sky, walls or studio backgrounds.
constexpr double kMaxFlatFraction = 0.03;
constexpr double kFlatStdDev = 8.0;
constexpr int kFlatWindowPx = 32;
constexpr int kCropAttempts = 20;

struct Photo {
  cv::Mat grey;      // CV_8UC1
  cv::Mat flat_sum;  // integral image of the flat mask, CV_32S

  explicit Photo(cv::Mat g) : grey(std::move(g)) {
    cv::Mat f, mean, sq;
    grey.convertTo(f, CV_32F);
    const cv::Size win(kFlatWindowPx, kFlatWindowPx);
    cv::boxFilter(f, mean, -1, win);
    cv::boxFilter(f.mul(f), sq, -1, win);
    cv::Mat var = sq - mean.mul(mean);
    cv::Mat flat = var < kFlatStdDev * kFlatStdDev;
    cv::integral(flat / 255, flat_sum, CV_32S);
  }
  double FlatFraction(const cv::Rect& r) const {
    const int s = flat_sum.at<int>(r.br()) - flat_sum.at<int>(r.y, r.br().x) -
                  flat_sum.at<int>(r.br().y, r.x) + flat_sum.at<int>(r.tl());
    return static_cast<double>(s) / r.area();
  }
};

class Paster {
 public:
  Paster(std::vector<Photo> photos, cv::Mat* canvas, cv::Mat* coverage,
         uint32_t seed)
      : photos_(std::move(photos)),
        canvas_(canvas),
        coverage_(coverage),
        rng_(seed) {
    // Pick photos in proportion to their area, so a small photo is not
    // pasted as often as a large one: every source pixel is reused about
    // equally, which keeps repeated content (place aliasing) rare.
    double total = 0;
    for (const Photo& p : photos_)
      cumulative_area_.push_back(total += p.grey.total());
  }

  // Pastes one random patch centred at `centre` (canvas pixels).
  void Paste(cv::Point2d centre) {
    const double side = Uniform(kMinSidePx, kMaxSidePx);
    const double scale = Uniform(kMinScale, kMaxScale);
    const Photo* photo = nullptr;
    cv::Rect rect;
    for (int attempt = 0; attempt < kCropAttempts; ++attempt) {
      const size_t k =
          std::upper_bound(cumulative_area_.begin(), cumulative_area_.end(),
                           Uniform(0, cumulative_area_.back())) -
          cumulative_area_.begin();
      photo = &photos_[std::min(k, photos_.size() - 1)];
      const int crop = std::clamp(static_cast<int>(side / scale), 16,
                                  std::min(photo->grey.cols, photo->grey.rows));
      rect = cv::Rect(
          static_cast<int>(Uniform(0, photo->grey.cols - crop + 1 - 1e-9)),
          static_cast<int>(Uniform(0, photo->grey.rows - crop + 1 - 1e-9)),
          crop, crop);
      if (photo->FlatFraction(rect) <= kMaxFlatFraction) break;
    }
    const int crop = rect.width;
    cv::Mat patch;
    photo->grey(rect).convertTo(patch, CV_32F, Uniform(0.7, 1.3),
                                Uniform(-20, 20));
    if (Uniform(0, 1) < 0.5) cv::flip(patch, patch, 1);

    const double s = side / crop;
    const double a = Uniform(0, 2 * M_PI);
    const double half = side * M_SQRT1_2 + 2;
    const cv::Rect roi = cv::Rect(static_cast<int>(std::floor(centre.x - half)),
                                  static_cast<int>(std::floor(centre.y - half)),
                                  static_cast<int>(2 * half) + 1,
                                  static_cast<int>(2 * half) + 1) &
                         cv::Rect(0, 0, canvas_->cols, canvas_->rows);
    if (roi.empty()) return;
    // Patch pixel q -> roi pixel: (centre - roi.tl) + s R(a) (q - qc).
    const double c = std::cos(a) * s, sn = std::sin(a) * s;
    const double qc = (crop - 1) / 2.0;
    const double tx = centre.x - roi.x - (c * qc - sn * qc);
    const double ty = centre.y - roi.y - (sn * qc + c * qc);
    const cv::Matx23d m(c, -sn, tx, sn, c, ty);

    cv::Mat warped, alpha;
    cv::warpAffine(patch, warped, m, roi.size(), cv::INTER_LINEAR,
                   cv::BORDER_CONSTANT, 0);
    cv::warpAffine(Feather(crop), alpha, m, roi.size(), cv::INTER_LINEAR,
                   cv::BORDER_CONSTANT, 0);
    cv::Mat dst = (*canvas_)(roi);
    cv::Mat cov = (*coverage_)(roi);
    // dst = dst * (1 - alpha) + warped * alpha
    dst += (warped - dst).mul(alpha);
    cv::max(cov, alpha, cov);
  }

  double Uniform(double lo, double hi) {
    return std::uniform_real_distribution<double>(lo, hi)(rng_);
  }

 private:
  const cv::Mat& Feather(int crop) {
    if (feather_.rows != crop) {
      feather_.create(crop, crop, CV_32F);
      for (int y = 0; y < crop; ++y) {
        for (int x = 0; x < crop; ++x) {
          const double d = std::min({x, y, crop - 1 - x, crop - 1 - y});
          feather_.at<float>(y, x) =
              static_cast<float>(std::min(1.0, d / kFeatherPx));
        }
      }
    }
    return feather_;
  }

  std::vector<Photo> photos_;
  std::vector<double> cumulative_area_;
  cv::Mat* canvas_;
  cv::Mat* coverage_;
  // Same seed -> same stream on every platform: mt19937 is fully specified,
  // but uniform_real_distribution is not; libstdc++ is what we build with.
  std::mt19937 rng_;
  cv::Mat feather_;
};

// The grey of bare sand, and the ripple's correlation length in mosaic
// pixels: smooth enough that the difference of Gaussians rarely passes
// SIFT's contrast threshold.
constexpr float kSandGrey = 120.0f;
constexpr double kRippleSigmaPx = 3.0;
constexpr double kRegionFeather = 0.2;  // share of the radius

// Lays `region` over the float canvas.
void DrawRegion(const SeabedRegion& region, const SeabedOptions& options,
                int index, cv::Mat* canvas) {
  const double m = options.metres_per_pixel;
  const double cx = region.centre_m.x() / m, cy = region.centre_m.y() / m;
  const double radius = region.radius_m / m;
  const cv::Rect box = cv::Rect(static_cast<int>(std::floor(cx - radius)),
                                static_cast<int>(std::floor(cy - radius)),
                                static_cast<int>(2 * radius) + 2,
                                static_cast<int>(2 * radius) + 2) &
                       cv::Rect(0, 0, canvas->cols, canvas->rows);
  if (box.empty()) return;
  cv::Mat alpha(box.size(), CV_32F);
  for (int y = 0; y < box.height; ++y) {
    float* row = alpha.ptr<float>(y);
    for (int x = 0; x < box.width; ++x) {
      const double d = std::hypot(box.x + x - cx, box.y + y - cy) / radius;
      row[x] =
          static_cast<float>(std::clamp((1.0 - d) / kRegionFeather, 0.0, 1.0));
    }
  }
  cv::Mat dst = (*canvas)(box);
  if (region.kind == SeabedRegion::Kind::kDark) {
    cv::Mat factor = 1.0f - alpha * static_cast<float>(1.0 - options.dark_gain);
    cv::multiply(dst, factor, dst);  // in place: the canvas's own pixels
    return;
  }
  cv::Mat ripple(box.size(), CV_32F);
  cv::RNG rng(static_cast<uint64_t>(options.seed) * 7919ULL + index + 1);
  rng.fill(ripple, cv::RNG::NORMAL, 0.0, 1.0);
  cv::GaussianBlur(ripple, ripple, cv::Size(), kRippleSigmaPx);
  cv::Scalar mean, stddev;
  cv::meanStdDev(ripple, mean, stddev);
  const double k = stddev[0] > 0 ? options.sand_texture / stddev[0] : 0.0;
  cv::Mat sand = ripple * static_cast<float>(k) + kSandGrey;
  // Scattered shells and pebbles: the few features a sandy floor offers,
  // each a small ellipse of its own size, shape and shade.
  cv::Mat pebbles(box.size(), CV_32F, cv::Scalar(0));
  const int count = static_cast<int>(std::lround(
      options.sand_pebbles_per_m2 * M_PI * region.radius_m * region.radius_m));
  for (int i = 0; i < count; ++i) {
    const double a = rng.uniform(0.0, 2 * M_PI);
    const double d = radius * std::sqrt(rng.uniform(0.0, 1.0));
    const cv::Point2d at(cx - box.x + d * std::cos(a),
                         cy - box.y + d * std::sin(a));
    const cv::Size2d axes(rng.uniform(0.03, 0.08) / m,
                          rng.uniform(0.02, 0.05) / m);
    const double shade =
        (rng.uniform(0, 2) ? 1.0 : -1.0) * rng.uniform(25.0, 60.0);
    cv::ellipse(pebbles, cv::RotatedRect(at, axes, rng.uniform(0.0, 180.0)),
                cv::Scalar(shade), cv::FILLED, cv::LINE_AA);
  }
  cv::GaussianBlur(pebbles, pebbles, cv::Size(), 1.0);
  sand += pebbles;
  dst += (sand - dst).mul(alpha);
}

}  // namespace

absl::Status SeabedOptions::Validate() const {
  if (width_px < 64 || width_px > 16384 || height_px < 64 ||
      height_px > 16384) {
    return absl::InvalidArgumentError(
        absl::StrCat("seabed size must be in [64, 16384] px, got ", width_px,
                     " x ", height_px));
  }
  if (!(metres_per_pixel > 0.0) || !std::isfinite(metres_per_pixel)) {
    return absl::InvalidArgumentError("seabed metres_per_pixel must be > 0");
  }
  if (data_dir.empty()) {
    return absl::InvalidArgumentError("seabed data_dir is required");
  }
  if (!(sand_texture >= 0.0) || !(sand_pebbles_per_m2 >= 0.0) ||
      !(dark_gain > 0.0 && dark_gain <= 1.0)) {
    return absl::InvalidArgumentError(
        "seabed sand_texture and sand_pebbles_per_m2 must be >= 0, dark_gain "
        "in (0, 1]");
  }
  for (const SeabedRegion& r : regions) {
    if (!(r.radius_m > 0.0) || !r.centre_m.allFinite()) {
      return absl::InvalidArgumentError(
          "seabed region needs a finite centre and radius_m > 0");
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<SyntheticSeabed> SyntheticSeabed::Create(
    const SeabedOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  std::vector<std::string> names = options.photos;
  if (names.empty())
    names.assign(std::begin(kDefaultPhotos), std::end(kDefaultPhotos));
  std::vector<Photo> photos;
  for (const std::string& name : names) {
    cv::Mat img;
    try {
      img = cv::imread(options.data_dir + "/" + name, cv::IMREAD_GRAYSCALE);
    } catch (const cv::Exception&) {
      continue;
    }
    if (img.cols >= 64 && img.rows >= 64) photos.emplace_back(img);
  }
  if (photos.size() < 4) {
    return absl::NotFoundError(
        absl::StrCat("seabed: only ", photos.size(), " of ", names.size(),
                     " photos could be read from '", options.data_dir,
                     "'; need at least 4"));
  }

  const int w = options.width_px, h = options.height_px;
  cv::Mat canvas(h, w, CV_32F, cv::Scalar(110));
  cv::Mat coverage(h, w, CV_32F, cv::Scalar(0));
  Paster paster(std::move(photos), &canvas, &coverage, options.seed);

  // Jittered grid centres, pasted in random order so that no patch is
  // systematically on top of its neighbours.
  std::vector<cv::Point2d> centres;
  for (int y = 0; y < h + kGridStepPx / 2; y += kGridStepPx) {
    for (int x = 0; x < w + kGridStepPx / 2; x += kGridStepPx) {
      centres.emplace_back(x + paster.Uniform(-32, 32),
                           y + paster.Uniform(-32, 32));
    }
  }
  for (size_t i = centres.size(); i > 1; --i) {
    std::swap(centres[i - 1],
              centres[static_cast<size_t>(paster.Uniform(0, i - 1e-9))]);
  }
  for (const cv::Point2d& c : centres) paster.Paste(c);

  // Fill any bare spot (coverage < 1) with a patch centred on it. Pasting at
  // a hole covers it, so one pass over the holes found up front suffices.
  std::vector<cv::Point> holes;
  cv::findNonZero(coverage < 0.999f, holes);
  for (const cv::Point& p : holes) {
    if (coverage.at<float>(p) < 0.999f) paster.Paste(cv::Point2d(p));
  }

  for (size_t i = 0; i < options.regions.size(); ++i) {
    DrawRegion(options.regions[i], options, static_cast<int>(i), &canvas);
  }

  cv::Mat mosaic;
  canvas.convertTo(mosaic, CV_8U);
  return SyntheticSeabed(std::move(mosaic), options.metres_per_pixel);
}

cv::Mat SyntheticSeabed::FrameToMosaic(const Pose2d& pose,
                                       const CameraModel& camera) const {
  // mosaic = (t + s R (p - c)) / m = (s/m) R p + (t - s R c) / m
  const double k = camera.MetresPerPixel() / metres_per_pixel_;
  const Eigen::Matrix2d a = k * pose.rotation();
  const Eigen::Vector2d b =
      pose.translation() / metres_per_pixel_ - a * camera.PrincipalPoint();
  return (cv::Mat_<double>(2, 3) << a(0, 0), a(0, 1), b.x(), a(1, 0), a(1, 1),
          b.y());
}

cv::Mat SyntheticSeabed::Render(const Pose2d& pose,
                                const CameraModel& camera) const {
  cv::Mat frame;
  cv::warpAffine(mosaic_, frame, FrameToMosaic(pose, camera),
                 cv::Size(camera.width, camera.height),
                 cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT,
                 0);
  return frame;
}

bool SyntheticSeabed::Contains(const Pose2d& pose,
                               const CameraModel& camera) const {
  const cv::Mat m = FrameToMosaic(pose, camera);
  for (double px : {0.0, camera.width - 1.0}) {
    for (double py : {0.0, camera.height - 1.0}) {
      const double u = m.at<double>(0, 0) * px + m.at<double>(0, 1) * py +
                       m.at<double>(0, 2);
      const double v = m.at<double>(1, 0) * px + m.at<double>(1, 1) * py +
                       m.at<double>(1, 2);
      if (!(u >= 0 && v >= 0 && u <= mosaic_.cols - 1 &&
            v <= mosaic_.rows - 1)) {
        return false;
      }
    }
  }
  return true;
}

}  // namespace topomap::testing
