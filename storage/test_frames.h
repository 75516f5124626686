#ifndef TOPOMAP_STORAGE_TEST_FRAMES_H_
#define TOPOMAP_STORAGE_TEST_FRAMES_H_

// Frames and perceptions for storage tests, benchmarks and the crash child.
// Deterministic: the same arguments give the same values.

#include <cstdint>
#include <vector>

#include "core/engine/engine_types.h"
#include "core/engine/map_snapshot.h"
#include "core/engine/perception.h"

namespace topomap::storage::testing {

struct TestFrame {
  engine::FrameInput frame;
  std::vector<engine::Perception> perceptions;
  engine::IngestResult result;
};

// One frame of `vehicle` with one camera perception of `rows` descriptors
// of `dim` values: whole numbers in [0, 255] when `uint8_able`, otherwise
// fractional floats. Keypoints are set; the result's fields derive from
// `sequence`.
inline TestFrame MakeFrame(const MapId& map, const VehicleId& vehicle,
                           int64_t sequence, int rows = 50, int dim = 128,
                           bool uint8_able = true,
                           const SensorId& sensor = SensorId("cam")) {
  TestFrame t;
  t.frame.map = map;
  t.frame.vehicle = vehicle;
  t.frame.sequence = sequence;
  t.frame.timestamp_us = 1000 * sequence + 7;
  if (sequence % 3 == 0) {
    t.frame.pose_prior = Pose2d{0.5 * sequence, -0.25 * sequence, 0.1};
  }
  engine::SensorObservation obs;
  obs.sensor = sensor;
  if (sequence % 2 == 0) obs.altitude_m = 1.5 + 0.01 * sequence;
  t.frame.observations.push_back(obs);

  engine::Perception p;
  p.sensor = sensor;
  p.has_keypoints = true;
  p.features.descriptors.resize(rows, dim);
  p.features.keypoints.resize(rows, 2);
  uint32_t x = static_cast<uint32_t>(sequence * 2654435761u + 12345u);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < dim; ++c) {
      x = x * 1664525u + 1013904223u;
      p.features.descriptors(r, c) =
          uint8_able ? static_cast<float>(x >> 24)
                     : static_cast<float>(x >> 8) / 65536.0f - 64.0f;
    }
    p.features.keypoints(r, 0) = 0.37f * r + sequence;
    p.features.keypoints(r, 1) = 240.0f - 0.11f * r;
  }
  t.perceptions.push_back(std::move(p));

  engine::IngestResult& res = t.result;
  res.sequence = sequence;
  res.placed = sequence > 0;
  res.odometry_pose = {0.1 * sequence, 0.2 * sequence, -0.0};
  res.corrected_pose = {0.1 * sequence + 0.001, 0.2 * sequence, 0.05};
  res.odometry_ok = sequence % 5 != 0;
  res.keypoints = rows;
  res.odometry_matches = rows / 2;
  res.odometry_inliers = rows / 3;
  res.localized = sequence % 4 == 0;
  res.localization_matches = 11;
  res.localization_support = 7;
  res.localization_confidence = 0.625;
  res.nodes_added = 3;
  res.nodes_removed = 1;
  res.node_count = static_cast<int>(100 + sequence);
  if (sequence % 7 == 0) res.place = PlaceId(sequence + 1);
  res.revisit = sequence % 14 == 0;
  return t;
}

// The crash child's k-th checkpoint (k >= 1), a function of k alone so that
// the crash test can check what survived: cells [k, k + 50) of sensor
// "cam" (dimension 128, the child's sensor's) in a chain, cell i's prototype
// all i + 1000 * L with L the last j <= k with j = i (mod 4); frames = k.
inline constexpr int kCrashDimension = 128;
inline gcs::Node CrashCell(int64_t i, int64_t k) {
  gcs::Node n;
  n.id = NodeId(i);
  const int64_t last = k - (((k - i) % 4) + 4) % 4;
  n.prototype = Eigen::VectorXf::Constant(kCrashDimension,
                                          static_cast<float>(i + 1000 * last));
  n.position = {0.5 * static_cast<double>(i), -0.25};
  n.win_count = i;
  n.signal_counter = 1.0 / static_cast<double>(i + 1);
  n.last_update = last;
  if (i > k) n.neighbours.push_back(NodeId(i - 1));
  if (i < k + 49) n.neighbours.push_back(NodeId(i + 1));
  return n;
}

inline engine::MapSnapshot CrashCheckpoint(const MapId& map, int64_t k) {
  engine::MapSnapshot snap;
  snap.id = map;
  engine::SensorSnapshot sensor;
  sensor.config.id = SensorId("cam");
  sensor.gcs.dimension = kCrashDimension;
  for (int64_t i = k; i < k + 50; ++i) {
    sensor.gcs.nodes.push_back(CrashCell(i, k));
  }
  sensor.gcs.next_id = k + 50;
  snap.sensors.push_back(std::move(sensor));
  snap.frames = k;
  return snap;
}

// CrashCheckpoint(k - 1) -> CrashCheckpoint(k) (k >= 2): cell k - 1
// removed; cell k (lost its edge to it), k + 48 (gained one), k + 49 (new)
// and the cells i = k (mod 4) changed.
inline engine::MapDelta CrashCheckpointDelta(const MapId& map, int64_t k) {
  engine::MapDelta delta;
  delta.id = map;
  engine::SensorDelta sensor;
  sensor.config.id = SensorId("cam");
  sensor.gcs.dimension = kCrashDimension;
  sensor.gcs.next_id = k + 50;
  for (int64_t i = k; i < k + 50; ++i) {
    if (i % 4 == k % 4 || i == k || i >= k + 48) {
      sensor.gcs.changed.push_back(CrashCell(i, k));
    }
  }
  sensor.gcs.removed.push_back(NodeId(k - 1));
  delta.sensors.push_back(std::move(sensor));
  delta.frames = k;
  return delta;
}

}  // namespace topomap::storage::testing

#endif  // TOPOMAP_STORAGE_TEST_FRAMES_H_
