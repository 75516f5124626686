#include "storage/options_codec.h"

#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <type_traits>

#include "absl/container/flat_hash_map.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace topomap::storage {
namespace {

// One field list per struct, walked by both the encoder and the decoder, so
// the two can never disagree on the set of keys.
template <typename V>
void VisitMapOptions(engine::MapOptions& o, V& v) {
  v("image_gate.min_width", o.image_gate.min_width);
  v("image_gate.min_height", o.image_gate.min_height);
  v("image_gate.max_width", o.image_gate.max_width);
  v("image_gate.max_height", o.image_gate.max_height);
  v("image_gate.max_bytes", o.image_gate.max_bytes);
  v("odometry.matcher.ratio", o.odometry.matcher.ratio);
  v("odometry.matcher.cross_check", o.odometry.matcher.cross_check);
  v("odometry.motion.model", o.odometry.motion.model);
  v("odometry.motion.method", o.odometry.motion.method);
  v("odometry.motion.reprojection_threshold_px",
    o.odometry.motion.reprojection_threshold_px);
  v("odometry.motion.min_inliers", o.odometry.motion.min_inliers);
  v("odometry.motion.max_iterations", o.odometry.motion.max_iterations);
  v("odometry.motion.confidence", o.odometry.motion.confidence);
  v("odometry.motion.max_scale_change", o.odometry.motion.max_scale_change);
  v("odometry.motion.max_perspective", o.odometry.motion.max_perspective);
  v("odometry.altitude_reversion", o.odometry.altitude_reversion);
  v("place_graph.grid_cell_size_m", o.place_graph.grid_cell_size_m);
  v("place_distance_m", o.place_distance_m);
  v("place_angle_rad", o.place_angle_rad);
  v("min_localization_confidence", o.min_localization_confidence);
  v("localize_max_map_sigma_m", o.localize_max_map_sigma_m);
  v("odometry_sigma_m", o.odometry_sigma_m);
  v("odometry_sigma_fraction", o.odometry_sigma_fraction);
  v("odometry_sigma_rad", o.odometry_sigma_rad);
  v("lost_step_sigma_m", o.lost_step_sigma_m);
  v("lost_step_sigma_rad", o.lost_step_sigma_rad);
  v("localization_sigma_floor_m", o.localization_sigma_floor_m);
  v("localization_sigma_floor_rad", o.localization_sigma_floor_rad);
  v("pose_prior_sigma_m", o.pose_prior_sigma_m);
  v("max_correction_m", o.max_correction_m);
  v("correction_gate_footprints", o.correction_gate_footprints);
  v("strong_fix_support", o.strong_fix_support);
  v("strong_fix_confidence", o.strong_fix_confidence);
  v("max_coast_frames", o.max_coast_frames);
  v("lost_sigma_footprints", o.lost_sigma_footprints);
  v("max_rejected_fixes", o.max_rejected_fixes);
  v("untrusted_position_sigma_m", o.untrusted_position_sigma_m);
  v("trail_footprints", o.trail_footprints);
  v("revisit_radius_m", o.revisit_radius_m);
  v("revisit_skip_recent", o.revisit_skip_recent);
  v("max_descriptors_per_frame", o.max_descriptors_per_frame);
  v("loop_closure.enabled", o.loop_closure.enabled);
  v("loop_closure.trigger_chi2", o.loop_closure.trigger_chi2);
  v("loop_closure.min_new_place_fraction",
    o.loop_closure.min_new_place_fraction);
  // Missing (maps made before the option): kImage.
  v("api_frame", o.api_frame);
}

template <typename V>
void VisitSensorConfig(engine::SensorConfig& c, V& v) {
  v("kind", c.kind);
  v("descriptor_dimension", c.descriptor_dimension);
  v("trust", c.trust);
  v("camera.width", c.camera.width);
  v("camera.height", c.camera.height);
  v("camera.fx", c.camera.fx);
  v("camera.fy", c.camera.fy);
  v("camera.cx", c.camera.cx);
  v("camera.cy", c.camera.cy);
  v("camera.distortion.0", c.camera.distortion[0]);
  v("camera.distortion.1", c.camera.distortion[1]);
  v("camera.distortion.2", c.camera.distortion[2]);
  v("camera.distortion.3", c.camera.distortion[3]);
  v("camera.distortion.4", c.camera.distortion[4]);
  v("camera.altitude_m", c.camera.altitude_m);
  v("camera.metres_per_pixel", c.camera.metres_per_pixel);
  v("preprocess.undistort", c.preprocess.undistort);
  // ContrastMode: stored 0 (the old "off" default) reads as kAuto, the
  // new default; 1 is kOn in both.
  v("preprocess.equalize", c.preprocess.contrast);
  v("preprocess.clahe_clip_limit", c.preprocess.clahe_clip_limit);
  v("preprocess.clahe_tile_grid", c.preprocess.clahe_tile_grid);
  v("sift.max_keypoints", c.sift.max_keypoints);
  v("sift.octave_layers", c.sift.octave_layers);
  v("sift.contrast_threshold", c.sift.contrast_threshold);
  v("sift.edge_threshold", c.sift.edge_threshold);
  v("sift.sigma", c.sift.sigma);
  v("sift.min_keypoints", c.sift.min_keypoints);
  v("sift.min_contrast_threshold", c.sift.min_contrast_threshold);
  v("sift.bucket_grid", c.sift.bucket_grid);
  v("gcs.dimension", c.gcs.dimension);
  v("gcs.eps_b", c.gcs.eps_b);
  v("gcs.eps_n", c.gcs.eps_n);
  v("gcs.neighbourhood", c.gcs.neighbourhood);
  v("gcs.gaussian_sigma_hops", c.gcs.gaussian_sigma_hops);
  v("gcs.gaussian_radius_hops", c.gcs.gaussian_radius_hops);
  v("gcs.lambda", c.gcs.lambda);
  v("gcs.partner", c.gcs.partner);
  v("gcs.insertion_distance", c.gcs.insertion_distance);
  v("gcs.alpha", c.gcs.alpha);
  v("gcs.beta", c.gcs.beta);
  v("gcs.deletion_interval", c.gcs.deletion_interval);
  v("gcs.max_nodes", c.gcs.max_nodes);
  v("gcs.position_update", c.gcs.position_update);
  v("gcs.position_rate", c.gcs.position_rate);
  v("gcs.precision", c.gcs.precision);  // missing (older maps): kFloat32
  v("gcs.rounding", c.gcs.rounding);
  v("localizer.max_descriptor_distance", c.localizer.max_descriptor_distance);
  v("localizer.ratio", c.localizer.ratio);
  v("localizer.min_matches", c.localizer.min_matches);
  v("localizer.min_inliers", c.localizer.min_inliers);
  v("localizer.inlier_radius_m", c.localizer.inlier_radius_m);
  v("localizer.ransac_iterations", c.localizer.ransac_iterations);
  v("localizer.seed", c.localizer.seed);
  v("localizer.max_heading_deviation", c.localizer.max_heading_deviation);
  v("localizer.max_scale_mismatch", c.localizer.max_scale_mismatch);
}

class Encoder {
 public:
  template <typename T>
  void operator()(const char* key, const T& value) {
    char buf[64];
    if constexpr (std::is_same_v<T, bool>) {
      std::snprintf(buf, sizeof(buf), "%d", value ? 1 : 0);
    } else if constexpr (std::is_same_v<T, double>) {
      std::snprintf(buf, sizeof(buf), "%.17g", value);
    } else if constexpr (std::is_same_v<T, float>) {
      std::snprintf(buf, sizeof(buf), "%.9g", static_cast<double>(value));
    } else if constexpr (std::is_enum_v<T>) {
      std::snprintf(buf, sizeof(buf), "%lld",
                    static_cast<long long>(static_cast<int64_t>(value)));
    } else if constexpr (std::is_unsigned_v<T>) {
      std::snprintf(buf, sizeof(buf), "%llu",
                    static_cast<unsigned long long>(value));
    } else {
      std::snprintf(buf, sizeof(buf), "%lld", static_cast<long long>(value));
    }
    absl::StrAppend(&out, key, "=", buf, "\n");
  }
  std::string out;
};

class Decoder {
 public:
  explicit Decoder(absl::flat_hash_map<std::string, std::string> values)
      : values_(std::move(values)) {}

  template <typename T>
  void operator()(const char* key, T& value) {
    auto it = values_.find(key);
    if (it == values_.end() || !status.ok()) return;  // missing: default
    const std::string& s = it->second;
    char* end = nullptr;
    errno = 0;
    if constexpr (std::is_same_v<T, double>) {
      value = std::strtod(s.c_str(), &end);
    } else if constexpr (std::is_same_v<T, float>) {
      value = std::strtof(s.c_str(), &end);
    } else if constexpr (std::is_unsigned_v<T> && !std::is_same_v<T, bool>) {
      const unsigned long long v = std::strtoull(s.c_str(), &end, 10);
      value = static_cast<T>(v);
      if (v > std::numeric_limits<T>::max()) errno = ERANGE;
    } else {
      const long long v = std::strtoll(s.c_str(), &end, 10);
      if constexpr (std::is_same_v<T, bool>) {
        if (v != 0 && v != 1) errno = ERANGE;
        value = v != 0;
      } else if constexpr (std::is_enum_v<T>) {
        value = static_cast<T>(v);
      } else {
        if (v < std::numeric_limits<T>::min() ||
            v > std::numeric_limits<T>::max()) {
          errno = ERANGE;
        }
        value = static_cast<T>(v);
      }
    }
    // ERANGE on a float parse is a denormal or overflow that strtod already
    // rounded as the encoder's printf would; only reject it for integers.
    const bool range_error = errno == ERANGE && !std::is_floating_point_v<T>;
    if (s.empty() || end == nullptr || *end != '\0' || range_error) {
      status = absl::InvalidArgumentError(
          absl::StrCat("options: bad value for ", key, ": '", s, "'"));
    }
  }

  absl::Status status;

 private:
  absl::flat_hash_map<std::string, std::string> values_;
};

absl::StatusOr<absl::flat_hash_map<std::string, std::string>> ParseLines(
    absl::string_view text) {
  absl::flat_hash_map<std::string, std::string> values;
  for (absl::string_view line : absl::StrSplit(text, '\n', absl::SkipEmpty())) {
    const size_t eq = line.find('=');
    if (eq == absl::string_view::npos || eq == 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("options: malformed line '", line, "'"));
    }
    values[std::string(line.substr(0, eq))] = std::string(line.substr(eq + 1));
  }
  return values;
}

}  // namespace

std::string EncodeMapOptions(const engine::MapOptions& options) {
  engine::MapOptions copy = options;
  Encoder e;
  VisitMapOptions(copy, e);
  return e.out;
}

absl::StatusOr<engine::MapOptions> DecodeMapOptions(absl::string_view text) {
  absl::StatusOr<absl::flat_hash_map<std::string, std::string>> values =
      ParseLines(text);
  if (!values.ok()) return values.status();
  engine::MapOptions options;
  Decoder d(*std::move(values));
  VisitMapOptions(options, d);
  if (!d.status.ok()) return d.status;
  return options;
}

std::string EncodeSensorConfig(const engine::SensorConfig& config) {
  engine::SensorConfig copy = config;
  Encoder e;
  VisitSensorConfig(copy, e);
  return e.out;
}

absl::StatusOr<engine::SensorConfig> DecodeSensorConfig(
    absl::string_view text) {
  absl::StatusOr<absl::flat_hash_map<std::string, std::string>> values =
      ParseLines(text);
  if (!values.ok()) return values.status();
  engine::SensorConfig config;
  Decoder d(*std::move(values));
  VisitSensorConfig(config, d);
  if (!d.status.ok()) return d.status;
  return config;
}

}  // namespace topomap::storage
