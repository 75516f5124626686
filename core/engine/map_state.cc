#include "core/engine/map_state.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"
#include "core/fusion/integration_function.h"
#include "core/localization/localizer.h"

namespace topomap::engine {
namespace {

// How far a jump's confirming fix may turn from the first one carried
// through the odometry: a few degrees, far above the fixes' own noise
// (about 0.1 degree) and far below what a look-alike place gives.
constexpr double kConfirmHeadingRad = 0.1;
// How far beyond its gate a tracked vehicle may be placed, in footprints
// (MapState::Apply's judge).
constexpr double kMaxTrackedJumpFootprints = 0.5;

// Whether a pose prior sent to a vehicle that is tracked contradicts both
// its own track and the map: the prior lies more than a footprint (and 3
// sigma of the two) from the vehicle's last pose, and the frame localises
// within a footprint of that pose on strong support, against cells laid
// before its own trail. Such a prior is the frame of one place labelled
// as another (issue 15): taken, it broke the vehicle's chain of places and
// the vehicle, exact at the wrong place, mapped the rest of its run there,
// a second copy of the seabed 10 m off that no loop joins to the first
// (eval "falseloop": the final map's mean error 0.01 -> 5 m). A prior far
// from a track the map does not confirm (new ground, a drifted coast) is
// taken, as before.
bool PriorContradictsTrack(
    const std::vector<std::unique_ptr<SensorMap>>& sensors,
    const MapOptions& options, const VehicleState& vehicle, double footprint,
    const Pose2d& prior, const std::vector<Perception>& perceptions) {
  const TrackingMemory& memory = vehicle.tracking;
  if (!vehicle.placed || memory.state != TrackingState::kTracking) {
    return false;
  }
  const double sigma = std::sqrt(
      2.0 * (vehicle.position_variance +
             options.pose_prior_sigma_m * options.pose_prior_sigma_m));
  if (Distance(prior, vehicle.pose) <= std::max(footprint, 3.0 * sigma)) {
    return false;
  }
  const double ratio =
      vehicle.odometry ? vehicle.odometry->altitude_ratio() : 1.0;
  for (const Perception& p : perceptions) {
    const SensorMap* s = nullptr;
    size_t index = 0;
    for (size_t i = 0; i < sensors.size(); ++i) {
      if (sensors[i]->config.id == p.sensor) s = sensors[i].get(), index = i;
    }
    if (s == nullptr || s->gcs.size() == 0) continue;
    const bool rescale = ratio != 1.0 && !p.altitude_m && p.has_keypoints &&
                         s->config.kind == SensorKind::kCamera;
    const localization::OffsetMatrix offsets =
        rescale ? localization::OffsetMatrix(p.offsets * ratio) : p.offsets;
    const localization::LocalizerOptions& lo = s->config.localizer;
    const NodeId before = index < memory.trail_start.size()
                              ? NodeId(memory.trail_start[index])
                              : gcs::kAnyNode;
    auto matched = localization::FindCandidates(
        s->gcs, p.features.descriptors, offsets, lo, before,
        localization::LocalSearchBox(vehicle.pose.translation(), offsets,
                                     footprint, lo));
    if (!matched.ok()) continue;
    localization::LocalizerOptions near = lo;
    near.max_heading_deviation = std::max(
        near.max_heading_deviation, 3.0 * std::sqrt(vehicle.heading_variance));
    auto fix = localization::Place(*matched, vehicle.pose.heading, near);
    if (fix.ok() && fix->supporting_matches >= options.strong_fix_support &&
        fix->confidence >= options.strong_fix_confidence &&
        Distance(fix->pose, vehicle.pose) <= footprint) {
      return true;
    }
  }
  return false;
}

// Per frame, how much of its speed a lost vehicle's motion model keeps: it
// goes on about four more steps in all, then rests.
constexpr double kLostVelocityDecay = 0.8;

// SearchGlobally searches a placed, not lost vehicle's frame from this
// share of the lost_sigma_footprints bound on: Apply's decision is taken
// after the prediction, which grows the variance, and a frame that Apply
// searches without the index's cells falls back to the exact scan.
constexpr double kSearchAheadShare = 0.5;

// Place views (place_views.h): a frame the cells did not localise tries the
// views of at most this many places near its prediction, nearest first,
// within this share of the footprint's width (the registration's starts
// reach about a third of the texture either way).
constexpr int kPlaceViewTries = 2;
constexpr double kPlaceViewRadiusFootprints = 0.2;
// A view's registration, as a fix: the accepted ones were within 0.3
// texture pixels and 0.2 degrees (dense_registration.h), so 2 full-size
// pixels and 0.5 degrees are generous.
constexpr double kPlaceViewSigmaPx = 2.0;
constexpr double kPlaceViewSigmaRad = 0.5 * std::numbers::pi / 180.0;
// How far the registered scale may be from the guessed one: the search
// covers 8% either side of it, and the altitude does not jump.
constexpr double kPlaceViewMaxScaleError = 0.12;

// World positions of a perception's observations at `pose`: W = t + R o.
std::vector<Eigen::Vector2d> WorldPositions(
    const localization::OffsetMatrix& offsets, const Pose2d& pose) {
  const Eigen::Matrix2d r = pose.rotation();
  const Eigen::Vector2d t = pose.translation();
  std::vector<Eigen::Vector2d> out(offsets.rows());
  for (int i = 0; i < offsets.rows(); ++i) {
    out[i] = t + r * offsets.row(i).transpose();
  }
  return out;
}

// Buckets of a sensor map's spatial index: a camera's footprint width (a
// local search's box spans a few of them), 1 m for other sensors.
double IndexBucket(const SensorConfig& config) {
  if (config.kind != SensorKind::kCamera) return 1.0;
  return config.camera.width * config.camera.MetresPerPixel();
}

std::vector<NodeId> Unique(std::vector<NodeId> ids) {
  std::sort(ids.begin(), ids.end());
  ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
  return ids;
}

}  // namespace

const IngestResult* VehicleState::FindFrame(int64_t run,
                                            int64_t sequence) const {
  const std::pair<int64_t, int64_t> key(run, sequence);
  auto it = std::lower_bound(frames.begin(), frames.end(), key,
                             [](const IngestResult& r, const auto& k) {
                               return std::make_pair(r.run, r.sequence) < k;
                             });
  if (it == frames.end() || it->run != run || it->sequence != sequence) {
    return nullptr;
  }
  return &*it;
}

VehicleInfo VehicleState::Info() const {
  VehicleInfo info;
  info.id = id;
  info.placed = placed;
  info.tracking = tracking.state;
  info.position_sigma_m = std::sqrt(position_variance);
  info.pose = pose;
  info.last_run = last_run;
  info.last_sequence = last_sequence;
  info.last_place = last_place;
  info.frames = static_cast<int>(frames.size());
  return info;
}

MapState::MapState(const MapId& id, const MapOptions& options)
    : id_(id),
      options_(options),
      places_(options.place_graph),
      loops_(options.loop_closure) {}

absl::StatusOr<std::unique_ptr<MapState>> MapState::Create(
    const MapId& id, const MapOptions& options) {
  if (id.value().empty()) {
    return absl::InvalidArgumentError("map id must not be empty");
  }
  TOPOMAP_RETURN_IF_ERROR(options.Validate());
  return std::unique_ptr<MapState>(new MapState(id, options));
}

absl::Status MapState::AddSensor(const SensorConfig& config) {
  if (sensor(config.id) != nullptr) {
    return absl::AlreadyExistsError(absl::StrCat("map '", id_.value(),
                                                 "' already has sensor '",
                                                 config.id.value(), "'"));
  }
  TOPOMAP_ASSIGN_OR_RETURN(
      auto pipeline,
      SensorPipeline::Create(config, options_.image_gate,
                             options_.max_descriptors_per_frame));
  TOPOMAP_ASSIGN_OR_RETURN(auto network,
                           gcs::GrowingCellStructures::Create(config.gcs));
  network.SetIndexBucket(IndexBucket(config));
  loops_.SetGridBucket(sensors_.size(), network.index_bucket());
  sensors_.push_back(std::make_unique<SensorMap>(
      SensorMap{config, std::move(pipeline), std::move(network)}));
  return absl::OkStatus();
}

const SensorMap* MapState::sensor(const SensorId& id) const {
  for (const auto& s : sensors_) {
    if (s->config.id == id) return s.get();
  }
  return nullptr;
}

SensorMap* MapState::mutable_sensor(const SensorId& id) {
  return const_cast<SensorMap*>(sensor(id));
}

int MapState::node_count() const {
  int n = 0;
  for (const auto& s : sensors_) n += s->gcs.size();
  return n;
}

absl::StatusOr<Pose2d> MapState::Predict(
    VehicleState& vehicle, const FrameInput& frame,
    const std::vector<Perception>& perceptions,
    std::vector<localization::OffsetMatrix>* offsets, bool* coasted,
    IngestResult* result) {
  Pose2d predicted = vehicle.pose;
  TrackingMemory& memory = vehicle.tracking;
  *coasted = false;
  for (const Perception& p : perceptions) {
    const SensorMap* s = sensor(p.sensor);
    if (s->config.kind != SensorKind::kCamera || !p.has_keypoints) continue;
    if (!vehicle.odometry) {
      vehicle.odometry = std::make_unique<features::VisualOdometry>(
          s->config.camera, options_.odometry, vehicle.pose);
      vehicle.odometry_sensor = s->config.id;
    }
    if (vehicle.odometry_sensor != s->config.id) continue;
    auto step = vehicle.odometry->AddFrame(p.features, p.altitude_m);
    if (step.ok()) {
      result->odometry_ok = !step->first_frame;
      result->odometry_matches = step->matches;
      result->odometry_inliers = step->inliers;
      predicted = step->pose;
      if (!step->first_frame) {
        RecordStep(step->motion.delta, frame.timestamp_us, &memory);
        if (memory.chain_m >= 0) {
          memory.chain_m += step->motion.delta.translation().norm();
        }
      }
      const double sigma = options_.odometry_sigma_m +
                           options_.odometry_sigma_fraction *
                               step->motion.delta.translation().norm();
      vehicle.position_variance += sigma * sigma;
      vehicle.heading_variance +=
          options_.odometry_sigma_rad * options_.odometry_sigma_rad;
    } else {
      // Coast: the motion model stands in for the failed step, and the
      // pose's uncertainty grows by a lost step plus half the modelled one.
      // A lost vehicle's model slows down frame by frame: after that many
      // blind frames its guess would only carry the pose away (on murky
      // seabeds, tens of metres), so the pose comes to rest.
      if (memory.state == TrackingState::kLost) {
        memory.velocity = {kLostVelocityDecay * memory.velocity.x,
                           kLostVelocityDecay * memory.velocity.y,
                           kLostVelocityDecay * memory.velocity.heading};
      }
      predicted = Coast(memory, vehicle.pose, frame.timestamp_us);
      *coasted = true;
      memory.chain_m = -1.0;
      const double sm = options_.lost_step_sigma_m +
                        0.5 * memory.velocity.translation().norm();
      const double sh = options_.lost_step_sigma_rad +
                        0.5 * std::abs(memory.velocity.heading);
      vehicle.position_variance += sm * sm;
      vehicle.heading_variance += sh * sh;
    }
    GrowGroundScaleVariance(!step.ok()    ? ScaleStep::kNone
                            : step->dense ? ScaleStep::kDense
                                          : ScaleStep::kKeyPoints,
                            &memory);
    break;  // the first camera drives the odometry
  }
  if (frame.timestamp_us > 0) memory.last_timestamp_us = frame.timestamp_us;
  // Offsets at the tracked ground scale: a camera frame without its own
  // altitude was perceived at the camera model's, and the odometry knows
  // better how high the vehicle is.
  const double ratio =
      vehicle.odometry ? vehicle.odometry->altitude_ratio() : 1.0;
  offsets->clear();
  for (const Perception& p : perceptions) {
    const SensorMap* s = sensor(p.sensor);
    const bool rescale = ratio != 1.0 && !p.altitude_m && p.has_keypoints &&
                         s->config.kind == SensorKind::kCamera;
    offsets->push_back(rescale ? localization::OffsetMatrix(p.offsets * ratio)
                               : p.offsets);
  }
  if (frame.pose_prior) {
    predicted = *frame.pose_prior;
    vehicle.position_variance =
        options_.pose_prior_sigma_m * options_.pose_prior_sigma_m;
    *coasted = false;
    memory.state = TrackingState::kTracking;
    memory.coasted = 0;
    memory.rejected_fixes = 0;
    memory.chain_m = 0.0;
  }
  return predicted;
}

void MapState::RescaleGround(VehicleState& vehicle,
                             const std::vector<Perception>& perceptions,
                             double ratio, double fix_sigma,
                             std::vector<localization::OffsetMatrix>* offsets) {
  if (!vehicle.odometry || !std::isfinite(ratio) || !(ratio > 0.0)) return;
  bool measured = true;
  for (size_t i = 0; i < perceptions.size(); ++i) {
    const Perception& p = perceptions[i];
    if (p.sensor == vehicle.odometry_sensor)
      measured = p.altitude_m.has_value();
  }
  if (measured) return;
  // One fix knows the scale only to a percent or two (FilterGroundScale).
  const double factor =
      FilterGroundScale(ratio, fix_sigma, options_.localization_sigma_floor_rad,
                        &vehicle.tracking);
  if (factor == 1.0) return;
  vehicle.odometry->RescaleGround(factor);
  for (size_t i = 0; i < perceptions.size(); ++i) {
    const Perception& p = perceptions[i];
    if (!p.altitude_m && p.has_keypoints &&
        sensor(p.sensor)->config.kind == SensorKind::kCamera) {
      (*offsets)[i] *= factor;
    }
  }
}

std::optional<MapState::ViewMatch> MapState::MatchPlaces(
    const VehicleState& vehicle, const Perception& perception,
    const Pose2d& predicted, double gate, double heading_sigma,
    double footprint) const {
  const SensorMap* s = sensor(vehicle.odometry_sensor);
  auto near = places_.PlacesWithin(predicted.translation(),
                                   kPlaceViewRadiusFootprints * footprint);
  if (s == nullptr || !near.ok()) return std::nullopt;
  const TrackingMemory& memory = vehicle.tracking;
  const double mpp = vehicle.odometry->metres_per_pixel();
  const double max_turn = std::max(kConfirmHeadingRad, 3.0 * heading_sigma);
  int tries = 0;
  std::optional<ViewMatch> beyond;
  for (PlaceId id : *near) {
    if (tries == kPlaceViewTries) break;
    const map::Place* place = places_.place(id);
    auto view = place_views_.find(id);
    // The vehicle's own recent places share its drift: not the map.
    if (view == place_views_.end() ||
        (place->vehicle == vehicle.id &&
         id.value() >= memory.place_trail_start)) {
      continue;
    }
    ++tries;
    auto match =
        MatchPlaceView(*place, view->second, perception.features.texture, mpp,
                       predicted, s->config.camera);
    if (!match.ok()) continue;
    const double guessed = mpp / view->second.metres_per_pixel;
    if (std::abs(WrapAngle(match->pose.heading - predicted.heading)) >
            max_turn ||
        std::abs(match->scale / guessed - 1.0) > kPlaceViewMaxScaleError) {
      continue;
    }
    const double off = Distance(match->pose, predicted);
    if (off <= gate) return ViewMatch{*match, true};
    if (!beyond && off <= kPlaceViewRadiusFootprints * footprint) {
      beyond = ViewMatch{*match, false};
    }
  }
  return beyond;
}

double MapState::FootprintWidth(const VehicleState& vehicle) const {
  if (vehicle.odometry) {
    const SensorMap* s = sensor(vehicle.odometry_sensor);
    if (s != nullptr) {
      return s->config.camera.width * vehicle.odometry->metres_per_pixel();
    }
  }
  for (const auto& s : sensors_) {
    if (s->config.kind == SensorKind::kCamera) {
      return s->config.camera.width * s->config.camera.MetresPerPixel();
    }
  }
  return 1.0;
}

absl::StatusOr<IngestResult> MapState::Apply(
    const FrameInput& given, const std::vector<Perception>& perceptions,
    FrameChanges* changes) {
  VehicleState& vehicle = vehicles_[given.vehicle];
  vehicle.id = given.vehicle;
  TrackingMemory& memory = vehicle.tracking;
  IngestResult result;
  result.run = given.run;
  result.sequence = given.sequence;
  result.timestamp_us = given.timestamp_us;
  result.content_digest = given.content_digest;
  for (const Perception& p : perceptions) {
    result.keypoints += p.features.size();
  }

  // 0. A loop closure solved since an earlier frame moves the map, and
  // every vehicle on it, first.
  if (loops_.DueToApply(frames_)) CloseLoops(&result, changes);
  if (optimized_before_frame_) {
    optimized_before_frame_ = false;
    result.map_optimized = true;
    if (changes != nullptr) changes->map_optimized = true;
  }
  // A prior that the vehicle's track and the map both contradict is not
  // taken: the frame goes on as one without a prior.
  FrameInput without_prior;
  const bool refuse_prior =
      given.pose_prior && PriorContradictsTrack(sensors_, options_, vehicle,
                                                FootprintWidth(vehicle),
                                                *given.pose_prior, perceptions);
  if (refuse_prior) {
    without_prior = given;
    without_prior.pose_prior.reset();
  }
  const FrameInput& frame = refuse_prior ? without_prior : given;

  // 1. Predict, and move the vehicle's trail along.
  std::vector<localization::OffsetMatrix> offsets;
  bool coasted = false;
  const Pose2d previous = vehicle.pose;
  const double variance_before = vehicle.position_variance;
  const double heading_variance_before = vehicle.heading_variance;
  TOPOMAP_ASSIGN_OR_RETURN(
      const Pose2d predicted,
      Predict(vehicle, frame, perceptions, &offsets, &coasted, &result));
  result.odometry_pose = predicted;
  // The step as the next odometry edge measures it; a prior is no odometry.
  if (frame.pose_prior) {
    memory.since_place_broken = true;
  } else {
    RecordSincePlace(
        Between(previous, predicted),
        std::max(0.0, vehicle.position_variance - variance_before),
        std::max(0.0, vehicle.heading_variance - heading_variance_before),
        &memory);
  }
  const double footprint = FootprintWidth(vehicle);
  {
    std::vector<int64_t> next_ids;
    for (const auto& s : sensors_) next_ids.push_back(s->gcs.next_id().value());
    const double step = frame.pose_prior ? 0.0 : Distance(predicted, previous);
    AdvanceTrail(next_ids, places_.next_id(), step,
                 options_.trail_footprints * footprint, &memory);
  }
  // Cells of sensor i laid down before the trail: the map to localise in.
  auto map_before = [&](const SensorMap* s) {
    for (size_t i = 0; i < sensors_.size(); ++i) {
      if (sensors_[i].get() == s) return NodeId(memory.trail_start[i]);
    }
    return gcs::kAnyNode;
  };

  // 2. Localise against each sensor's map (never changes the maps). A
  // tracked vehicle is searched for around its predicted heading, within a
  // gate that widens with the heading's uncertainty; a lost or new one over
  // the whole map, with no prior.
  // A pose prior places a vehicle where another system says it is.
  if (frame.pose_prior) vehicle.placed = true;
  const double sigma_limit = options_.lost_sigma_footprints * footprint;
  const bool searching = !vehicle.placed ||
                         memory.state == TrackingState::kLost ||
                         vehicle.position_variance > sigma_limit * sigma_limit;
  const double gate =
      std::max(options_.correction_gate_footprints * footprint,
               3.0 * std::sqrt(2.0 * vehicle.position_variance));
  const double heading_sigma = std::sqrt(vehicle.heading_variance);
  // Local search (docs/ARCHITECTURE.md): a tracked vehicle's frame is
  // matched, for localisation and for training, only against the cells it
  // can see from where it may be: its footprint (the longest offset) around
  // the pose, widened by 3 sigma of the pose and the correction gate, so
  // every fix the gate would take is still found. A vehicle being searched
  // for (new, lost, or too uncertain) is matched against the whole map.
  const double local_margin =
      gate + 3.0 * std::sqrt(2.0 * vehicle.position_variance);
  // A lost vehicle whose odometry has not broken since its last fix is
  // still near where the odometry puts it: visual odometry drifts by a
  // fraction of the distance it covers (odometry_sigma_fraction a step,
  // taken here as a bias, 3 sigma of it). A find farther away is a
  // look-alike of the seabed, not the vehicle: in the long survey a vehicle
  // lost after refused fixes, about 1.5 m off, was found 21 m and 52
  // degrees away on a repeated photograph, and mapped the next lanes there.
  // Such a vehicle is searched for within that reach; a new one, or one
  // whose odometry broke (it coasted), over the whole map.
  std::optional<double> lost_reach;
  if (searching && vehicle.placed && memory.chain_m >= 0.0 &&
      !frame.pose_prior) {
    lost_reach =
        footprint + 3.0 * (std::sqrt(vehicle.position_variance) +
                           options_.odometry_sigma_fraction * memory.chain_m);
  }
  auto local_box = [&](const Pose2d& at, size_t i,
                       const SensorMap* s) -> std::optional<gcs::WorldBox> {
    if (searching && !lost_reach) return std::nullopt;
    return localization::LocalSearchBox(at.translation(), offsets[i],
                                        searching ? *lost_reach : local_margin,
                                        s->config.localizer);
  };
  struct SensorFix {
    SensorMap* sensor;
    localization::Localization fix;
  };
  std::vector<SensorFix> fixes;
  bool refused = false, large = false;
  // Whether a placement counts: kNo (too weak), kRefused (found, but too
  // far for its support), kNear or kLarge (accepted; kLarge replaces the
  // prediction whole).
  enum class Verdict { kNo, kRefused, kNear, kLarge };
  auto judge = [&](const localization::Localization& fix) {
    if (fix.confidence < options_.min_localization_confidence) {
      return Verdict::kNo;
    }
    const bool strong = fix.supporting_matches >= options_.strong_fix_support &&
                        fix.confidence >= options_.strong_fix_confidence;
    const double correction = Distance(fix.pose, predicted);
    if (options_.max_correction_m > 0 && !searching &&
        correction > options_.max_correction_m) {
      return Verdict::kNo;
    }
    // A new or lost vehicle, and any placement far from the prediction, is
    // taken only where the map says so clearly.
    if (searching) {
      if (lost_reach && correction > *lost_reach) return Verdict::kRefused;
      return strong ? Verdict::kLarge : Verdict::kRefused;
    }
    if (correction > gate) {
      // A tracked vehicle is off by more than its gate only through what
      // its sigma does not model, such as a ground-scale error, which grows
      // slowly. A placement farther than kMaxTrackedJumpFootprints too is a
      // look-alike of the seabed more often than the truth (photographs
      // pasted twice: seen 6 m and 7.5 sigma away on 39 agreeing matches,
      // two frames in a row, while the vehicle was 5 cm from the truth). It
      // is refused; if refusals go on, the vehicle is lost and searched
      // for over the whole map, where a find must be confirmed.
      if (correction > kMaxTrackedJumpFootprints * footprint) {
        return Verdict::kRefused;
      }
      return strong ? Verdict::kLarge : Verdict::kRefused;
    }
    return Verdict::kNear;
  };
  for (size_t i = 0; i < perceptions.size(); ++i) {
    const Perception& p = perceptions[i];
    SensorMap* s = mutable_sensor(p.sensor);
    if (s->gcs.size() == 0) continue;
    const localization::LocalizerOptions& lo = s->config.localizer;
    // A search over the whole map goes through the cells the global index
    // proposed before Apply, when the frame carries them (SearchGlobally);
    // the scan of the whole map otherwise. A lost vehicle searched for
    // within its odometry's reach scans the cells there.
    const std::vector<NodeId>* proposed =
        searching && !lost_reach && frame.global_candidates &&
                i < frame.global_candidates->cells.size() &&
                !frame.global_candidates->cells[i].empty()
            ? &frame.global_candidates->cells[i]
            : nullptr;
    auto matched = proposed != nullptr
                       ? localization::FindCandidatesAmong(
                             s->gcs, p.features.descriptors, offsets[i], lo,
                             *proposed, map_before(s))
                       : localization::FindCandidates(
                             s->gcs, p.features.descriptors, offsets[i], lo,
                             map_before(s), local_box(predicted, i, s));
    if (!matched.ok()) continue;
    // A tracked vehicle is looked for around its predicted heading, within
    // a gate that widens with the heading's uncertainty. It is not looked
    // for elsewhere: where the seabed repeats itself (the textures seabed
    // found one 10 m away and 93 degrees round, on 49 agreeing matches)
    // only the vehicle's own belief can tell the places apart.
    localization::LocalizerOptions near = lo;
    std::optional<double> prior;
    if (!searching) {
      near.max_heading_deviation =
          std::max(near.max_heading_deviation, 3.0 * heading_sigma);
      if (near.max_heading_deviation < std::numbers::pi) {
        prior = predicted.heading;
      }
    }
    std::optional<localization::Localization> taken;
    Verdict verdict = Verdict::kNo;
    if (auto fix = localization::Place(*matched, prior, near); fix.ok()) {
      verdict = judge(*fix);
      if (verdict == Verdict::kNear || verdict == Verdict::kLarge) {
        taken = *std::move(fix);
      }
    }
    result.localization_matches += static_cast<int>(matched->votes.size());
    if (!taken) {
      refused = refused || verdict == Verdict::kRefused;
      continue;
    }
    large = large || verdict == Verdict::kLarge;
    result.localization_support += taken->supporting_matches;
    result.localization_confidence =
        std::max(result.localization_confidence, taken->confidence);
    fixes.push_back({s, *std::move(taken)});
  }

  // 2b. Where no cell matched (sand, silt, murky water), the views of the
  // places near the prediction that are the map to this vehicle.
  std::optional<ViewMatch> place_match;
  const Perception* odometry_view = nullptr;
  for (const Perception& p : perceptions) {
    if (vehicle.odometry && p.sensor == vehicle.odometry_sensor &&
        !p.features.texture.empty()) {
      odometry_view = &p;
    }
  }
  if (fixes.empty() && !searching && vehicle.placed && !frame.pose_prior &&
      odometry_view != nullptr) {
    place_match = MatchPlaces(vehicle, *odometry_view, predicted, gate,
                              heading_sigma, footprint);
  }

  // 3. Fuse (second paper, II.C): centroid, then each sensor's presented
  // points moved by the displacement times (1 - z).
  Pose2d corrected = predicted;
  std::optional<LoopFix> loop_fix;
  // A search's find, or a large correction, replaces the prediction whole:
  // the prediction was wrong, so blending with it would only drag the pose.
  const bool take_whole = searching || large;
  // A placed vehicle's jump is taken only when the next frame's fix agrees
  // with it through the odometry in between: one frame alone can match a
  // look-alike stretch of seabed (seen: 14 m and 53 degrees away, on 75 of
  // 208 matches, confidence 0.36), a second one at the same place rarely.
  const bool had_candidate = memory.has_candidate;
  memory.has_candidate = false;
  if (!fixes.empty() && take_whole && vehicle.placed && !frame.pose_prior) {
    const Pose2d jump = fixes.front().fix.pose;
    const Pose2d expected =
        Compose(memory.candidate, Between(previous, predicted));
    const bool confirmed =
        had_candidate &&
        Distance(expected, jump) <=
            options_.correction_gate_footprints * footprint &&
        std::abs(WrapAngle(expected.heading - jump.heading)) <=
            kConfirmHeadingRad;
    if (!confirmed) {
      memory.has_candidate = true;
      memory.candidate = jump;
      fixes.clear();
      refused = true;
      result.localization_support = 0;
      result.localization_confidence = 0.0;
    }
  }
  if (!fixes.empty()) {
    std::vector<fusion::SensorEstimate> estimates;
    double sin_sum = 0.0, cos_sum = 0.0;
    // Variances of the trust-weighted means (independent sensors).
    double trust_sum = 0.0, heading_trust_sum = 0.0;
    double position_var = 0.0, heading_var = 0.0;
    for (const SensorFix& f : fixes) {
      const double z = f.sensor->config.trust;
      estimates.push_back({f.sensor->config.id, f.fix.pose.translation(), z,
                           f.fix.support_nodes});
      const double sp =
          std::max(f.fix.position_sigma_m, options_.localization_sigma_floor_m);
      trust_sum += z;
      position_var += z * z * sp * sp;
      if (f.fix.heading_observed) {
        sin_sum += z * std::sin(f.fix.pose.heading);
        cos_sum += z * std::cos(f.fix.pose.heading);
        const double sh = std::max(f.fix.heading_sigma_rad,
                                   options_.localization_sigma_floor_rad);
        heading_trust_sum += z;
        heading_var += z * z * sh * sh;
      }
    }
    position_var /= trust_sum * trust_sum;
    TOPOMAP_ASSIGN_OR_RETURN(fusion::Integration fused,
                             fusion::Integrate(estimates));
    loop_fix.emplace();
    loop_fix->pose = {fused.fused.x(), fused.fused.y(), predicted.heading};
    loop_fix->position_variance = position_var;
    if (heading_trust_sum > 0.0) {
      loop_fix->pose.heading = std::atan2(sin_sum, cos_sum);
      loop_fix->heading_variance =
          heading_var / (heading_trust_sum * heading_trust_sum);
    }
    for (const SensorFix& f : fixes) {
      const int index = SensorIndex(f.sensor);
      for (NodeId n : f.fix.support_nodes) {
        loop_fix->support.emplace_back(index, n);
      }
    }
    // A search's find moves no cells: the map is right, the vehicle was
    // wrong.
    for (size_t i = 0; i < fixes.size() && !take_whole; ++i) {
      if (fused.point_moves[i].isZero()) continue;
      for (NodeId node : estimates[i].presented_nodes) {
        TOPOMAP_RETURN_IF_ERROR(
            fixes[i].sensor->gcs.MoveNodePosition(node, fused.point_moves[i]));
      }
    }
    // Blend with the prediction by their variances.
    const double k = take_whole
                         ? 1.0
                         : vehicle.position_variance /
                               (vehicle.position_variance + position_var);
    corrected.x += k * (fused.fused.x() - predicted.x);
    corrected.y += k * (fused.fused.y() - predicted.y);
    vehicle.position_variance =
        take_whole ? position_var : (1.0 - k) * vehicle.position_variance;
    if (heading_trust_sum > 0.0) {
      heading_var /= heading_trust_sum * heading_trust_sum;
      const double kh = take_whole
                            ? 1.0
                            : vehicle.heading_variance /
                                  (vehicle.heading_variance + heading_var);
      corrected.heading = WrapAngle(
          predicted.heading +
          kh * WrapAngle(std::atan2(sin_sum, cos_sum) - predicted.heading));
      vehicle.heading_variance =
          take_whole ? heading_var : (1.0 - kh) * vehicle.heading_variance;
    }
    result.localized = true;
    for (const SensorFix& f : fixes) {
      if (f.sensor->config.id == vehicle.odometry_sensor &&
          f.fix.heading_observed) {
        RescaleGround(vehicle, perceptions, f.fix.scale,
                      f.fix.heading_sigma_rad, &offsets);
      }
    }
  } else if (place_match && !place_match->within_gate) {
    // A view registered beyond the gate: the vehicle, tracked on its own
    // odometry, may be right and the place off (laid before a pass lost
    // track, so no loop corrected it since). The vehicle keeps its pose;
    // the match joins the pose graph as a loop edge from that place, and
    // the optimiser, whose switch rejects one that disagrees with the rest,
    // moves whichever side the graph holds less firmly.
    const double mpp = vehicle.odometry->metres_per_pixel();
    const double sp =
        std::max(options_.localization_sigma_floor_m, kPlaceViewSigmaPx * mpp);
    const double sh =
        std::max(options_.localization_sigma_floor_rad, kPlaceViewSigmaRad);
    loop_fix.emplace();
    loop_fix->pose = place_match->match.pose;
    loop_fix->position_variance = sp * sp;
    loop_fix->heading_variance = sh * sh;
    loop_fix->anchor = place_match->match.place;
  } else if (place_match) {
    // A view's fix is one more measurement of the pose, blended with the
    // prediction by their variances; it moves no cells (none matched).
    const PlaceMatch& view_fix = place_match->match;
    const double mpp = vehicle.odometry->metres_per_pixel();
    const double sp =
        std::max(options_.localization_sigma_floor_m, kPlaceViewSigmaPx * mpp);
    const double sh =
        std::max(options_.localization_sigma_floor_rad, kPlaceViewSigmaRad);
    const double k =
        vehicle.position_variance / (vehicle.position_variance + sp * sp);
    const double kh =
        vehicle.heading_variance / (vehicle.heading_variance + sh * sh);
    corrected.x += k * (view_fix.pose.x - predicted.x);
    corrected.y += k * (view_fix.pose.y - predicted.y);
    corrected.heading =
        WrapAngle(predicted.heading +
                  kh * WrapAngle(view_fix.pose.heading - predicted.heading));
    vehicle.position_variance *= 1.0 - k;
    vehicle.heading_variance *= 1.0 - kh;
    loop_fix.emplace();
    loop_fix->pose = view_fix.pose;
    loop_fix->position_variance = sp * sp;
    loop_fix->heading_variance = sh * sh;
    loop_fix->anchor = view_fix.place;
    result.localized = true;
    result.localization_confidence = view_fix.correlation;
    // The view's ground scale times the registered ratio is this frame's.
    const PlaceView& view = place_views_.at(view_fix.place);
    RescaleGround(vehicle, perceptions,
                  view.metres_per_pixel * view_fix.scale / mpp,
                  kPlaceViewSigmaRad, &offsets);
  }

  // The tracking state.
  if (result.localized) {
    memory.state = vehicle.placed && take_whole ? TrackingState::kRelocalized
                                                : TrackingState::kTracking;
    memory.coasted = 0;
    memory.rejected_fixes = 0;
    memory.chain_m = 0.0;
  } else {
    memory.rejected_fixes = refused ? memory.rejected_fixes + 1 : 0;
    memory.coasted = coasted ? memory.coasted + 1 : 0;
    if (memory.state != TrackingState::kLost) {
      memory.state =
          coasted ? TrackingState::kCoasting : TrackingState::kTracking;
      if (vehicle.placed &&
          (memory.coasted > options_.max_coast_frames ||
           memory.rejected_fixes >= options_.max_rejected_fixes)) {
        memory.state = TrackingState::kLost;
      }
    }
  }

  // A vehicle is placed by its first localisation, or at its prediction when
  // the map has nothing to localise against yet (the first vehicle defines
  // the map's frame).
  if (!vehicle.placed) {
    if (result.localized || node_count() == 0) vehicle.placed = true;
    if (vehicle.placed) memory.chain_m = 0.0;
  }
  result.placed = vehicle.placed;
  result.tracking = memory.state;
  result.corrected_pose = corrected;
  vehicle.pose = corrected;
  if (vehicle.odometry) vehicle.odometry->ResetPose(corrected);

  // 4. Train each sensor's map at the fused pose; cell positions move in
  // proportion to how well that pose is known. A lost vehicle's frames
  // teach the map nothing.
  const bool trains = vehicle.placed && memory.state != TrackingState::kLost;
  const double position_weight =
      result.localized
          ? 1.0
          : std::min(1.0, options_.untrusted_position_sigma_m *
                              options_.untrusted_position_sigma_m /
                              std::max(vehicle.position_variance, 1e-12));
  std::vector<std::pair<SensorId, std::vector<NodeId>>> observed;
  if (trains) {
    for (size_t i = 0; i < perceptions.size(); ++i) {
      const Perception& p = perceptions[i];
      SensorMap* s = mutable_sensor(p.sensor);
      TOPOMAP_ASSIGN_OR_RETURN(
          gcs::TrainSummary summary,
          s->gcs.Train(
              p.features.descriptors, WorldPositions(offsets[i], corrected),
              frame.timestamp_us, gcs::TrainMode::kGrow, position_weight,
              map_before(s), local_box(corrected, i, s)));
      result.nodes_added += summary.inserted.size();
      result.nodes_removed += summary.removed.size();
      if (changes != nullptr) {
        for (NodeId n : summary.inserted) {
          changes->nodes_added.emplace_back(p.sensor, n);
        }
        for (NodeId n : summary.removed) {
          changes->nodes_removed.emplace_back(p.sensor, n);
        }
      }
      for (NodeId n : summary.removed) loops_.Forget(SensorIndex(s), n);
      std::vector<NodeId> winners;
      for (NodeId n : summary.winners) {
        if (s->gcs.node(n) != nullptr) winners.push_back(n);
      }
      observed.emplace_back(p.sensor, Unique(std::move(winners)));
    }
  }
  result.node_count = node_count();

  // 5. The place graph (second paper's localisation space).
  if (trains) {
    std::optional<PlaceView> view;
    if (odometry_view != nullptr) {
      view = PlaceView{odometry_view->features.texture,
                       vehicle.odometry->metres_per_pixel()};
    }
    UpdatePlaces(vehicle, result, frame.timestamp_us, observed, loop_fix, view,
                 &result, changes);
  }

  vehicle.last_run = frame.run;
  vehicle.last_sequence = frame.sequence;
  ++frames_;
  // 6. Close loops: when the graph's new edges disagree with it, optimise it
  // in the background; a later frame applies the result (step 0).
  if (loops_.Due(places_.size())) {
    if (defer_loop_copies_) {
      loops_.StartDeferred(places_, frames_,
                           prepare_moves_ ? sensors_.size() : 0);
    } else {
      loops_.Start(places_, frames_, ExportCellPositions());
    }
  }
  vehicle.frames.push_back(result);
  return result;
}

void MapState::UpdatePlaces(
    VehicleState& vehicle, const IngestResult& now, int64_t timestamp_us,
    const std::vector<std::pair<SensorId, std::vector<NodeId>>>& observed,
    const std::optional<LoopFix>& fix, const std::optional<PlaceView>& view,
    IngestResult* out, FrameChanges* changes) {
  const Pose2d& pose = now.corrected_pose;
  if (vehicle.last_place) {
    const map::Place* last = places_.place(*vehicle.last_place);
    if (last != nullptr &&
        Distance(last->pose, pose) <= options_.place_distance_m &&
        std::abs(WrapAngle(last->pose.heading - pose.heading)) <=
            options_.place_angle_rad) {
      return;
    }
  }
  // A revisit: after a localisation, the nearest earlier place, unless it is
  // one this vehicle has just left.
  std::optional<PlaceId> revisit;
  if (now.localized) {
    auto near = places_.NearestPlaceWithin(pose.translation(),
                                           options_.revisit_radius_m);
    if (near.ok() &&
        std::find(vehicle.recent_places.begin(), vehicle.recent_places.end(),
                  *near) == vehicle.recent_places.end()) {
      revisit = *near;
    }
  }
  const PlaceId id = places_.AddPlace(pose, vehicle.id, timestamp_us);
  if (view) place_views_.emplace(id, *view);
  for (const auto& [sensor, nodes] : observed) {
    // The place was just created, so linking cannot fail.
    places_.LinkNodes(id, sensor, nodes).IgnoreError();
    const int index = SensorIndex(this->sensor(sensor));
    for (NodeId n : nodes) loops_.Anchor(index, n, id);
  }
  // The pose graph's edges into the new place: odometry from the vehicle's
  // last place, and a loop edge from this frame's localisation.
  TrackingMemory& memory = vehicle.tracking;
  if (vehicle.last_place && !memory.since_place_broken &&
      places_.place(*vehicle.last_place) != nullptr) {
    optimization::PoseConstraint odometry;
    odometry.from = *vehicle.last_place;
    odometry.to = id;
    odometry.measurement = memory.since_place;
    const double pv = std::max(memory.since_place_position_variance, 1e-8);
    const double hv = std::max(memory.since_place_heading_variance, 1e-10);
    odometry.information =
        Eigen::Vector3d(1.0 / pv, 1.0 / pv, 1.0 / hv).asDiagonal();
    odometry.kind = optimization::ConstraintKind::kOdometry;
    loops_.Add(odometry, places_);
  }
  bool joined = vehicle.last_place && !memory.since_place_broken &&
                places_.place(*vehicle.last_place) != nullptr;
  ResetSincePlace(&memory);
  if (fix) {
    if (auto loop = LoopEdge(id, *fix)) {
      loops_.Add(*loop, places_);
      joined = true;
    }
  }
  if (!joined) loops_.AddRoot(id);
  loops_.PlaceAdded();
  auto add_edge = [&](PlaceId other, map::EdgeKind kind) {
    if (places_.AddEdge(id, other, kind).ok() && changes != nullptr) {
      const map::Place* a = places_.place(id);
      const map::Place* b = places_.place(other);
      changes->edges_added.push_back(
          {id, other, Distance(a->pose, b->pose), kind});
    }
  };
  if (vehicle.last_place && places_.place(*vehicle.last_place) != nullptr) {
    add_edge(*vehicle.last_place, map::EdgeKind::kOdometry);
  }
  if (revisit) {
    add_edge(*revisit, map::EdgeKind::kRevisit);
    out->revisit = true;
  }
  out->place = id;
  vehicle.last_place = id;
  vehicle.recent_places.push_back(id);
  while (static_cast<int>(vehicle.recent_places.size()) >
         options_.revisit_skip_recent) {
    vehicle.recent_places.pop_front();
  }
}

int MapState::SensorIndex(const SensorMap* s) const {
  for (size_t i = 0; i < sensors_.size(); ++i) {
    if (sensors_[i].get() == s) return static_cast<int>(i);
  }
  return -1;
}

std::optional<optimization::PoseConstraint> MapState::LoopEdge(
    PlaceId id, const LoopFix& fix) const {
  // The localisation is relative to the matched cells, which are rigid in
  // their anchors' frames: the edge goes to the anchor most of them share
  // (ties to the older place).
  // A place view's fix is relative to that place.
  std::map<int64_t, int> votes;
  if (fix.anchor) ++votes[fix.anchor->value()];
  for (const auto& [sensor, node] : fix.support) {
    if (auto anchor = loops_.AnchorOf(sensor, node)) ++votes[anchor->value()];
  }
  int64_t best = 0;
  int most = 0;
  for (const auto& [place, n] : votes) {
    if (n > most && place != id.value()) best = place, most = n;
  }
  const map::Place* anchor = places_.place(PlaceId(best));
  if (most == 0 || anchor == nullptr) return std::nullopt;
  optimization::PoseConstraint loop;
  loop.from = anchor->id;
  loop.to = id;
  loop.measurement = Between(anchor->pose, fix.pose);
  const double pv = std::max(fix.position_variance, 1e-8);
  // An unobserved heading is all but free.
  const double hv =
      fix.heading_variance > 0.0 ? std::max(fix.heading_variance, 1e-10) : 1e6;
  loop.information = Eigen::Vector3d(1.0 / pv, 1.0 / pv, 1.0 / hv).asDiagonal();
  loop.kind = optimization::ConstraintKind::kLoop;
  return loop;
}

std::optional<LoopCloser::Outcome> MapState::CloseLoopsBeforeFrame() {
  if (!loops_.DueToApply(frames_)) return std::nullopt;
  IngestResult moved;
  std::optional<LoopCloser::Outcome> spent = CloseLoops(&moved, nullptr);
  optimized_before_frame_ = optimized_before_frame_ || moved.map_optimized;
  return spent;
}

std::optional<LoopCloser::Outcome> MapState::CloseLoops(IngestResult* result,
                                                        FrameChanges* changes) {
  // A graph that did not solve leaves the map as it is: the next trigger
  // tries again with more edges.
  std::optional<LoopCloser::Outcome> outcome = loops_.Finish(&places_);
  if (!outcome) return std::nullopt;
  optimization::PlaceCorrections& corrections = outcome->corrections;
  // Places laid while it solved move as their vehicle's previous place did
  // (in the order they were laid, so a chain of them follows its head).
  const auto& constraints = loops_.state().constraints;
  for (size_t k = outcome->solve.constraints; k < constraints.size(); ++k) {
    const optimization::PoseConstraint& c = constraints[k];
    if (c.kind == optimization::ConstraintKind::kOdometry &&
        c.to.value() >= outcome->solve.place_bound) {
      corrections.Follow(c.to, c.from).IgnoreError();  // unknown: stays
    }
  }
  // Cells move with their anchors (the place nearest a cell that no place
  // observed), before the places move. The background thread prepared the
  // move of every cell that had an anchor when the solve started; a cell
  // still where it was then takes it as it is (its anchor is the same:
  // anchors are only added to cells without one, and places are never
  // removed), any other is worked out here, so the map ends the same
  // whatever was prepared.
  for (size_t i = 0; i < sensors_.size(); ++i) {
    const absl::Span<const gcs::GrowingCellStructures::PositionMove> prepared =
        i < outcome->cells.size()
            ? absl::MakeConstSpan(outcome->cells[i])
            : absl::Span<const gcs::GrowingCellStructures::PositionMove>();
    gcs::SpatialGrid* const grid =
        i < outcome->grids.size() && outcome->grids[i].has_value()
            ? &*outcome->grids[i]
            : nullptr;
    sensors_[i]->gcs.MovePositions(
        prepared,
        [&](const gcs::Node& n) -> std::optional<Eigen::Vector2d> {
          std::optional<PlaceId> anchor = loops_.AnchorOf(i, n.id);
          if (!anchor || places_.place(*anchor) == nullptr) {
            auto near = places_.NearestPlace(n.position);
            if (!near.ok()) return std::nullopt;
            anchor = *near;
          }
          return LoopCloser::CellDelta(corrections, *anchor, n.position);
        },
        grid);
  }
  std::vector<PlaceId> place_ids;
  std::vector<Pose2d> poses;
  for (int slot = 0; slot < places_.size(); ++slot) {
    const map::Place* p = places_.place(places_.IdAt(slot));
    auto moved = corrections.ApplyToPose(p->id, p->pose);
    if (!moved.ok()) continue;
    place_ids.push_back(p->id);
    poses.push_back(*moved);
  }
  places_.SetPoses(place_ids, poses).IgnoreError();  // all exist, finite
  for (auto& [unused, v] : vehicles_) {
    if (!v.last_place) continue;
    auto moved = corrections.ApplyToPose(*v.last_place, v.pose);
    if (!moved.ok()) continue;
    v.pose = *moved;
    if (v.odometry) v.odometry->ResetPose(v.pose);
  }
  result->map_optimized = true;
  if (changes != nullptr) changes->map_optimized = true;
  return outcome;
}

std::optional<double> MapState::MapSigmaAt(
    int sensor_index, absl::Span<const NodeId> nodes,
    const Eigen::Vector2d& position) const {
  // The anchor most of the cells share (ties to the older place), as for a
  // loop edge (LoopEdge); for cells no place observed, the place nearest
  // the answer, as when cells move with the places (CloseLoops).
  std::map<int64_t, int> votes;
  for (NodeId n : nodes) {
    if (auto anchor = loops_.AnchorOf(sensor_index, n)) {
      ++votes[anchor->value()];
    }
  }
  int64_t best = 0;
  int most = 0;
  for (const auto& [place, count] : votes) {
    if (count > most) best = place, most = count;
  }
  if (most == 0) {
    auto near = places_.NearestPlace(position);
    if (!near.ok()) return std::nullopt;
    return loops_.PositionSigma(*near);
  }
  return loops_.PositionSigma(PlaceId(best));
}

LoopCloser::CellPositions MapState::ExportCellPositions() const {
  LoopCloser::CellPositions cells;
  if (!prepare_moves_) return cells;
  cells.reserve(sensors_.size());
  for (const auto& s : sensors_) cells.push_back(s->gcs.ExportPositions());
  return cells;
}

bool MapState::CopyForLoopClosure(
    int max_cells,
    std::vector<gcs::GrowingCellStructures::PositionMove>* spare) const {
  return loops_.CopyStep(
      places_, max_cells,
      [this](size_t sensor, int first_slot, int cells,
             std::vector<gcs::GrowingCellStructures::PositionMove>* out) {
        return sensor < sensors_.size() ? sensors_[sensor]->gcs.ExportPositions(
                                              first_slot, cells, out)
                                        : -1;
      },
      spare);
}

void MapState::SetAnnMinCellsForTesting(int cells) {
  for (auto& s : sensors_) s->gcs.set_ann_min_cells(cells);
}

bool MapState::GlobalIndexBuild::Run(const std::atomic<bool>* cancel) {
  for (auto& [sensor, build] : sensors) {
    if (!build.Run(cancel)) return false;
  }
  return true;
}

void MapState::GlobalIndexBuild::Prefault() {
  for (auto& [sensor, build] : sensors) build.Prefault();
}

void MapState::GlobalIndexBuild::CatchUp(
    const std::vector<gcs::AnnChanges>& changes) {
  for (size_t i = 0; i < changes.size() && i < sensors.size(); ++i) {
    sensors[i].second.CatchUp(changes[i]);
  }
}

bool MapState::GlobalIndexWanted() const {
  for (const auto& s : sensors_) {
    if (s->gcs.size() >= s->gcs.ann_min_cells() && !s->gcs.ann_index_built()) {
      return true;
    }
  }
  return false;
}

MapState::GlobalIndexBuild MapState::StartGlobalIndexBuild(
    int slice_cells) const {
  GlobalIndexBuild build;
  for (const auto& s : sensors_) {
    if (s->gcs.size() >= s->gcs.ann_min_cells() && !s->gcs.ann_index_built()) {
      // Every record starts now; the cells are copied in the slices below.
      build.sensors.emplace_back(s->config.id, s->gcs.StartAnnBuild(0));
    }
  }
  CopyGlobalIndexCells(build, slice_cells);
  return build;
}

bool MapState::CopyGlobalIndexCells(GlobalIndexBuild& build,
                                    int slice_cells) const {
  int left = slice_cells;
  for (auto& [id, b] : build.sensors) {
    if (b.copied) continue;
    const SensorMap* s = sensor(id);
    if (s == nullptr) {
      b.copied = true;  // gone: the install finds no map for it
      continue;
    }
    const size_t before = b.cells.ids.size();
    s->gcs.CopyAnnCells(b, left);
    left -= static_cast<int>(b.cells.ids.size() - before);
    if (!b.copied) return false;  // this slice is full
  }
  return true;
}

std::vector<gcs::AnnChanges> MapState::TakeGlobalIndexChanges(
    const GlobalIndexBuild& build, int* cells) const {
  std::vector<gcs::AnnChanges> out;
  int total = 0;
  for (const auto& [id, b] : build.sensors) {
    const SensorMap* s = sensor(id);
    out.push_back(s != nullptr ? s->gcs.TakeAnnChanges(b) : gcs::AnnChanges());
    total += static_cast<int>(out.back().live.ids.size() +
                              out.back().removed.size());
  }
  if (cells != nullptr) *cells = total;
  return out;
}

int MapState::FinishGlobalIndexBuild(GlobalIndexBuild build) {
  int installed = 0;
  for (auto& [id, b] : build.sensors) {
    SensorMap* s = mutable_sensor(id);
    if (s != nullptr && s->gcs.InstallAnnIndex(std::move(b))) ++installed;
  }
  return installed;
}

void MapState::AbandonGlobalIndexBuild(const GlobalIndexBuild& build) const {
  for (const auto& [id, b] : build.sensors) {
    if (const SensorMap* s = sensor(id)) s->gcs.AbandonAnnBuild(b);
  }
}

void MapState::BuildGlobalIndexes() {
  GlobalIndexBuild build = StartGlobalIndexBuild();
  build.Run(nullptr);
  FinishGlobalIndexBuild(std::move(build));
}

bool MapState::Tracked(const VehicleId& id) const {
  auto it = vehicles_.find(id);
  if (it == vehicles_.end()) return false;
  const VehicleState& vehicle = it->second;
  // Apply searches when the variance after the prediction is over the
  // limit; the prediction is not known yet, so from a share of it on.
  const double limit = kSearchAheadShare * options_.lost_sigma_footprints *
                       FootprintWidth(vehicle);
  return vehicle.placed && vehicle.tracking.state != TrackingState::kLost &&
         vehicle.position_variance <= limit * limit;
}

std::optional<GlobalCandidates> MapState::SearchGlobally(
    const FrameInput& frame, const std::vector<Perception>& perceptions,
    bool* index_wanted) const {
  // A prior places the vehicle: Apply does not search.
  if (frame.pose_prior || Tracked(frame.vehicle)) return std::nullopt;
  const VehicleState* vehicle = nullptr;
  if (auto it = vehicles_.find(frame.vehicle); it != vehicles_.end()) {
    vehicle = &it->second;
  }
  // A lost vehicle whose odometry held since its last fix is searched for
  // within its odometry's reach (Apply, step 2), not through the index.
  if (vehicle != nullptr && vehicle->placed &&
      vehicle->tracking.state == TrackingState::kLost &&
      vehicle->tracking.chain_m >= 0.0) {
    return std::nullopt;
  }
  GlobalCandidates out;
  bool any = false;
  for (const Perception& p : perceptions) {
    std::vector<NodeId>& cells = out.cells.emplace_back();
    const SensorMap* s = sensor(p.sensor);
    if (s == nullptr || s->gcs.size() < s->gcs.ann_min_cells() ||
        p.features.descriptors.rows() == 0 ||
        p.features.descriptors.cols() != s->gcs.options().dimension) {
      continue;
    }
    // Not built yet (it is built off the lock, and swapped in when ready):
    // Apply scans this map exactly, as it does a small one.
    if (!s->gcs.ann_index_built()) {
      if (index_wanted != nullptr) *index_wanted = true;
      continue;
    }
    // The vehicle's trail only grows past its start (AdvanceTrail), so the
    // cells before today's start are still before Apply's.
    NodeId before = gcs::kAnyNode;
    const int index = SensorIndex(s);
    if (vehicle != nullptr &&
        index < static_cast<int>(vehicle->tracking.trail_start.size())) {
      before = NodeId(vehicle->tracking.trail_start[index]);
    }
    const std::vector<gcs::BmuMatch> matches =
        s->gcs.FindBestMatchesIndexed(p.features.descriptors, before);
    cells.reserve(2 * matches.size());
    for (const gcs::BmuMatch& m : matches) {
      cells.push_back(m.best);
      cells.push_back(m.second);
    }
    any = true;
  }
  if (!any) return std::nullopt;
  return out;
}

absl::StatusOr<LocalizeResult> MapState::Localize(
    const std::vector<Perception>& perceptions,
    std::optional<double> heading_prior, bool* index_wanted) const {
  std::vector<fusion::SensorEstimate> estimates;
  LocalizeResult out;
  double sin_sum = 0.0, cos_sum = 0.0;
  std::string reasons;
  for (const Perception& p : perceptions) {
    const SensorMap* s = sensor(p.sensor);
    // Localize changes nothing, so the index's history-dependent answer
    // cannot reach the map (Apply searches exactly). A large map whose
    // index is not built yet is scanned exactly: the build runs off the
    // lock (GlobalIndexBuild), never here.
    const bool unbuilt =
        s->gcs.size() >= s->gcs.ann_min_cells() && !s->gcs.ann_index_built();
    if (unbuilt && index_wanted != nullptr) *index_wanted = true;
    auto fix = localization::Localize(
        s->gcs, p.features.descriptors, p.offsets, heading_prior,
        s->config.localizer, gcs::kAnyNode,
        unbuilt ? localization::GlobalSearch::kExact
                : localization::GlobalSearch::kIndexed);
    if (!fix.ok()) {
      absl::StrAppend(&reasons, reasons.empty() ? "" : "; ", "sensor '",
                      p.sensor.value(), "': ", fix.status().message());
      continue;
    }
    // The same bound as for a vehicle's own frames: below it, the answer is
    // more often wrong than right (docs/EVALUATION.md, confidence).
    if (fix->confidence < options_.min_localization_confidence) {
      absl::StrAppend(&reasons, reasons.empty() ? "" : "; ", "sensor '",
                      p.sensor.value(), "': confidence ", fix->confidence, " (",
                      fix->supporting_matches, " of ", fix->candidate_matches,
                      " matches agree) is below the map's bound ",
                      options_.min_localization_confidence);
      continue;
    }
    // Where the map itself is uncertain, an exact match is as wrong as the
    // map: the place most supporting cells are anchored at must be placed.
    const std::optional<double> map_sigma =
        MapSigmaAt(SensorIndex(s), fix->support_nodes, fix->pose.translation());
    if (!map_sigma || *map_sigma > options_.localize_max_map_sigma_m) {
      absl::StrAppend(
          &reasons, reasons.empty() ? "" : "; ", "sensor '", p.sensor.value(),
          "': its ", fix->supporting_matches,
          " matches agree, but the map is placed there only to ",
          map_sigma ? absl::StrCat("+-", absl::SixDigits(*map_sigma), " m")
                    : std::string("an unknown extent"),
          " (bound ", options_.localize_max_map_sigma_m,
          " m): that seabed joins the rest of the map only by dead reckoning");
      continue;
    }
    out.map_position_sigma_m = std::max(out.map_position_sigma_m, *map_sigma);
    out.candidate_matches += fix->candidate_matches;
    out.supporting_matches += fix->supporting_matches;
    out.confidence = std::max(out.confidence, fix->confidence);
    for (NodeId n : fix->support_nodes)
      out.support_nodes.emplace_back(p.sensor, n);
    estimates.push_back(
        {p.sensor, fix->pose.translation(), s->config.trust, {}});
    if (fix->heading_observed) {
      sin_sum += s->config.trust * std::sin(fix->pose.heading);
      cos_sum += s->config.trust * std::cos(fix->pose.heading);
    }
  }
  if (estimates.empty()) {
    return absl::NotFoundError(
        absl::StrCat("no match in map '", id_.value(), "': ", reasons));
  }
  TOPOMAP_ASSIGN_OR_RETURN(fusion::Integration fused,
                           fusion::Integrate(estimates));
  out.pose.x = fused.fused.x();
  out.pose.y = fused.fused.y();
  out.pose.heading = (sin_sum != 0.0 || cos_sum != 0.0)
                         ? std::atan2(sin_sum, cos_sum)
                         : heading_prior.value_or(0.0);
  auto near = places_.NearestPlace(fused.fused);
  if (near.ok()) out.nearest_place = *near;
  return out;
}

absl::StatusOr<PlaceId> MapState::ResolveEndpoint(
    const PathEndpoint& endpoint) const {
  switch (endpoint.kind) {
    case PathEndpoint::Kind::kPlace:
      if (places_.place(endpoint.place) == nullptr) {
        return absl::NotFoundError(absl::StrCat(
            "map '", id_.value(), "' has no place ", endpoint.place.value()));
      }
      return endpoint.place;
    case PathEndpoint::Kind::kPosition:
      if (!endpoint.position.allFinite()) {
        return absl::InvalidArgumentError("position must be finite");
      }
      return places_.NearestPlace(endpoint.position);
    case PathEndpoint::Kind::kVehicle: {
      auto it = vehicles_.find(endpoint.vehicle);
      if (it == vehicles_.end()) {
        return absl::NotFoundError(absl::StrCat("map '", id_.value(),
                                                "' has no vehicle '",
                                                endpoint.vehicle.value(), "'"));
      }
      if (!it->second.placed) {
        return absl::FailedPreconditionError(
            absl::StrCat("vehicle '", endpoint.vehicle.value(),
                         "' has not been located on the map yet"));
      }
      return places_.NearestPlace(it->second.pose.translation());
    }
    case PathEndpoint::Kind::kVisual:
      // Images need SIFT, which MapEngine runs outside the map's lock; it
      // turns a visual endpoint into a place before calling Plan.
      return absl::InvalidArgumentError(
          "a visual endpoint must be localised first (MapEngine::Plan)");
  }
  return absl::InvalidArgumentError("unknown endpoint kind");
}

absl::StatusOr<planning::PathResult> MapState::Plan(
    const PlanRequest& request) const {
  if (places_.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat("map '", id_.value(), "' has no places yet"));
  }
  TOPOMAP_ASSIGN_OR_RETURN(PlaceId start, ResolveEndpoint(request.from));
  TOPOMAP_ASSIGN_OR_RETURN(PlaceId goal, ResolveEndpoint(request.to));
  return planning::PlanPath(places_, start, goal, request.options);
}

MapInfo MapState::Describe() const {
  MapInfo info;
  info.id = id_;
  info.options = options_;
  for (const auto& s : sensors_)
    info.sensors.push_back({s->config, s->gcs.size()});
  info.nodes = node_count();
  info.places = places_.size();
  info.place_edges = places_.edge_count();
  for (const auto& [unused, v] : vehicles_) {
    info.vehicles.push_back(v.Info());
  }
  info.frames = frames_;
  info.loop_closure = loops_.state().stats;
  return info;
}

}  // namespace topomap::engine
