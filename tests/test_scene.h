#ifndef TOPOMAP_TESTS_TEST_SCENE_H_
#define TOPOMAP_TESTS_TEST_SCENE_H_

#include <grpcpp/grpcpp.h>

#include <memory>
#include <random>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "core/common/camera_model.h"
#include "core/common/pose2d.h"
#include "core/testing/synthetic_seabed.h"
#include "topomap/v1/topomap.grpc.pb.h"

namespace topomap::tests {

namespace v1 = ::topomap::v1;

// Requests the integration tests send: frames rendered from a synthetic
// seabed (core/testing) for a 320 x 240 camera at 5 mm per pixel, and
// random descriptor frames with pose priors for a cheap "sonar" sensor.
// Thread-compatible; the seabed is immutable, so const calls may run at
// once.
class TestScene {
 public:
  static constexpr double kMpp = 0.005;
  static constexpr int kSonarDim = 16;

  // A 1024 x 1024 px (5.12 m) seabed; aborts the test binary on failure.
  static const TestScene& Get();

  static CameraModel Camera() {
    return CameraModel::FromMetresPerPixel(320, 240, kMpp);
  }
  // CreateMap with a camera "cam" and a descriptor sensor "sonar".
  static v1::CreateMapRequest NewMap(const std::string& id);

  std::vector<uint8_t> Jpeg(const Pose2d& pose) const;
  v1::Observation CameraObservation(const Pose2d& pose) const;
  // `rows` random uint8-packed descriptors of the sonar sensor.
  static v1::Observation SonarObservation(std::mt19937& rng, int rows = 24);

  v1::IngestFrameRequest ImageFrame(const std::string& map,
                                    const std::string& vehicle, int64_t seq,
                                    const Pose2d& pose) const;
  // A sonar frame with `pose` as its prior.
  static v1::IngestFrameRequest SonarFrame(const std::string& map,
                                           const std::string& vehicle,
                                           int64_t seq, const Pose2d& pose,
                                           std::mt19937& rng);

 private:
  explicit TestScene(testing::SyntheticSeabed seabed)
      : seabed_(std::move(seabed)) {}
  testing::SyntheticSeabed seabed_;
};

// A context with a 60 s deadline and, if non-empty, a bearer token.
std::unique_ptr<grpc::ClientContext> Ctx(const std::string& token = "");

// Ingests sonar frames [from, to) of `vehicle` on one IngestStream, the
// prior moving 1 cm a frame along x from (1, 1). OK when every frame was
// acknowledged OK and the stream finished OK; otherwise the first problem.
absl::Status StreamSonarFrames(v1::MappingService::Stub& mapping,
                               const std::string& map,
                               const std::string& vehicle, int from, int to,
                               std::mt19937& rng);

}  // namespace topomap::tests

#endif  // TOPOMAP_TESTS_TEST_SCENE_H_
