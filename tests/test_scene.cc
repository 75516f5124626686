#include "tests/test_scene.h"

#include <cstdlib>
#include <iostream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "core/testing/image_encoding.h"

namespace topomap::tests {

const TestScene& TestScene::Get() {
  static const TestScene* scene = [] {
    testing::SeabedOptions o;
    o.width_px = 1024;
    o.height_px = 1024;
    o.metres_per_pixel = kMpp;
    o.data_dir = TOPOMAP_OPENCV_DATA_DIR;
    auto seabed = testing::SyntheticSeabed::Create(o);
    if (!seabed.ok()) {
      std::cerr << "seabed: " << seabed.status() << "\n";
      std::abort();
    }
    return new TestScene(*std::move(seabed));
  }();
  return *scene;
}

v1::CreateMapRequest TestScene::NewMap(const std::string& id) {
  v1::CreateMapRequest r;
  r.set_map_id(id);
  v1::SensorSpec* cam = r.add_sensors();
  cam->set_sensor_id("cam");
  cam->set_kind(v1::SENSOR_KIND_CAMERA);
  const CameraModel c = Camera();
  v1::CameraModel* m = cam->mutable_camera();
  m->set_width(c.width);
  m->set_height(c.height);
  m->set_fx(c.fx);
  m->set_fy(c.fy);
  m->set_cx(c.cx);
  m->set_cy(c.cy);
  m->set_metres_per_pixel(c.metres_per_pixel);
  v1::SensorSpec* sonar = r.add_sensors();
  sonar->set_sensor_id("sonar");
  sonar->set_kind(v1::SENSOR_KIND_DESCRIPTORS);
  sonar->set_descriptor_dimension(kSonarDim);
  sonar->set_trust(0.5);
  return r;
}

std::vector<uint8_t> TestScene::Jpeg(const Pose2d& pose) const {
  return testing::EncodeJpeg(seabed_.Render(pose, Camera()), 90);
}

v1::Observation TestScene::CameraObservation(const Pose2d& pose) const {
  v1::Observation o;
  o.set_sensor_id("cam");
  const std::vector<uint8_t> jpeg = Jpeg(pose);
  o.set_image(jpeg.data(), jpeg.size());
  return o;
}

v1::Observation TestScene::SonarObservation(std::mt19937& rng, int rows) {
  v1::Observation o;
  o.set_sensor_id("sonar");
  auto* d = o.mutable_descriptors();
  d->set_encoding(v1::PackedDescriptors::ENCODING_UINT8);
  d->set_dimension(kSonarDim);
  std::string data(rows * kSonarDim, '\0');
  std::uniform_int_distribution<int> byte(0, 255);
  for (char& c : data) c = static_cast<char>(byte(rng));
  d->set_data(data);
  return o;
}

v1::IngestFrameRequest TestScene::ImageFrame(const std::string& map,
                                             const std::string& vehicle,
                                             int64_t seq,
                                             const Pose2d& pose) const {
  v1::IngestFrameRequest r;
  r.set_map_id(map);
  v1::Frame* f = r.mutable_frame();
  f->set_vehicle_id(vehicle);
  f->set_sequence(seq);
  f->set_timestamp_us(seq * 33'366);
  *f->add_observations() = CameraObservation(pose);
  return r;
}

v1::IngestFrameRequest TestScene::SonarFrame(const std::string& map,
                                             const std::string& vehicle,
                                             int64_t seq, const Pose2d& pose,
                                             std::mt19937& rng) {
  v1::IngestFrameRequest r;
  r.set_map_id(map);
  v1::Frame* f = r.mutable_frame();
  f->set_vehicle_id(vehicle);
  f->set_sequence(seq);
  f->set_timestamp_us(seq * 100'000);
  f->mutable_pose_prior()->set_x(pose.x);
  f->mutable_pose_prior()->set_y(pose.y);
  f->mutable_pose_prior()->set_heading(pose.heading);
  *f->add_observations() = SonarObservation(rng);
  return r;
}

std::unique_ptr<grpc::ClientContext> Ctx(const std::string& token) {
  auto c = std::make_unique<grpc::ClientContext>();
  c->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  if (!token.empty()) c->AddMetadata("authorization", "Bearer " + token);
  return c;
}

absl::Status StreamSonarFrames(v1::MappingService::Stub& mapping,
                               const std::string& map,
                               const std::string& vehicle, int from, int to,
                               std::mt19937& rng) {
  auto ctx = Ctx();
  auto stream = mapping.IngestStream(ctx.get());
  std::thread writer([&] {
    for (int i = from; i < to; ++i) {
      if (!stream->Write(TestScene::SonarFrame(
              map, vehicle, i, Pose2d{1.0 + 0.01 * i, 1.0, 0.0}, rng))) {
        break;
      }
    }
    stream->WritesDone();
  });
  absl::Status first = absl::OkStatus();
  v1::IngestAck ack;
  int acks = 0;
  while (stream->Read(&ack)) {
    if (ack.code() != 0 && first.ok()) {
      first = absl::UnknownError(
          absl::StrCat("frame ", ack.sequence(), ": ", ack.message()));
    }
    ++acks;
  }
  writer.join();
  const grpc::Status s = stream->Finish();
  if (!first.ok()) return first;
  if (!s.ok()) {
    return absl::UnknownError(
        absl::StrCat("the stream ended with ", s.error_message()));
  }
  if (acks != to - from) {
    return absl::UnknownError(
        absl::StrCat(acks, " acks for ", to - from, " frames"));
  }
  return absl::OkStatus();
}

}  // namespace topomap::tests
