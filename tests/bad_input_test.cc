// The bad-input list: each gets its status, changes nothing, and
// the server keeps answering health.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>

#include <algorithm>
#include <atomic>
#include <cstring>
#include <limits>
#include <opencv2/core.hpp>
#include <thread>

#include "core/testing/image_encoding.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/map_readback.h"
#include "tests/server_process.h"
#include "tests/test_scene.h"

namespace topomap::tests {
namespace {

class BadInputTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = ServerProcess::Start(
        "", {"--max-message-bytes", "1048576", "--max-image-width", "2048",
             "--max-image-height", "2048", "--max-keypoints-per-frame", "500"});
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    maps_ = v1::MapService::NewStub(server_->channel());
    mapping_ = v1::MappingService::NewStub(server_->channel());
    nav_ = v1::NavigationService::NewStub(server_->channel());
    v1::CreateMapResponse created;
    ASSERT_TRUE(
        maps_->CreateMap(Ctx().get(), TestScene::NewMap("reef"), &created)
            .ok());
    // One good frame so that "nothing changed" is measurable.
    std::mt19937 rng(1);
    v1::IngestFrameResponse r;
    first_ = TestScene::SonarFrame("reef", "auv", 0, Pose2d{1, 1, 0}, rng);
    ASSERT_TRUE(mapping_->IngestFrame(Ctx().get(), first_, &r).ok());
    before_ = Describe();
  }
  void TearDown() override {
    if (!server_) return;
    // Still up, still healthy, nothing changed.
    absl::StatusOr<int> h = CheckHealth(server_->channel());
    ASSERT_TRUE(h.ok()) << h.status();
    EXPECT_EQ(*h, grpc::health::v1::HealthCheckResponse::SERVING);
    EXPECT_EQ(server_->Stop(), 0) << server_->Log();
  }
  v1::MapDescription Describe() {
    v1::DescribeMapRequest d;
    d.set_map_id("reef");
    v1::MapDescription desc;
    EXPECT_TRUE(maps_->DescribeMap(Ctx().get(), d, &desc).ok());
    return desc;
  }
  void ExpectUnchanged() {
    const v1::MapDescription now = Describe();
    EXPECT_EQ(now.frames(), before_.frames());
    EXPECT_EQ(now.nodes(), before_.nodes());
    EXPECT_EQ(now.places(), before_.places());
  }
  grpc::Status Ingest(const v1::IngestFrameRequest& r) {
    v1::IngestFrameResponse resp;
    return mapping_->IngestFrame(Ctx().get(), r, &resp);
  }
  // A camera frame carrying `bytes` as its image.
  static v1::IngestFrameRequest ImageBytes(const std::string& bytes,
                                           int64_t seq = 1) {
    v1::IngestFrameRequest r;
    r.set_map_id("reef");
    r.mutable_frame()->set_vehicle_id("cam-auv");
    r.mutable_frame()->set_sequence(seq);
    auto* o = r.mutable_frame()->add_observations();
    o->set_sensor_id("cam");
    o->set_image(bytes);
    return r;
  }
  static std::string Str(const std::vector<uint8_t>& v) {
    return std::string(v.begin(), v.end());
  }
  static v1::IngestFrameRequest Floats(const std::vector<float>& values,
                                       int dim) {
    v1::IngestFrameRequest r;
    r.set_map_id("reef");
    r.mutable_frame()->set_vehicle_id("auv");
    r.mutable_frame()->set_sequence(1);
    auto* o = r.mutable_frame()->add_observations();
    o->set_sensor_id("sonar");
    auto* d = o->mutable_descriptors();
    d->set_encoding(v1::PackedDescriptors::ENCODING_FLOAT32);
    d->set_dimension(dim);
    d->set_data(values.data(), values.size() * sizeof(float));
    return r;
  }

  std::unique_ptr<ServerProcess> server_;
  std::unique_ptr<v1::MapService::Stub> maps_;
  std::unique_ptr<v1::MappingService::Stub> mapping_;
  std::unique_ptr<v1::NavigationService::Stub> nav_;
  v1::MapDescription before_;
  v1::IngestFrameRequest first_;  // the one good frame
};

constexpr auto kInvalid = grpc::StatusCode::INVALID_ARGUMENT;

TEST_F(BadInputTest, BrokenAndHostileImages) {
  const TestScene& scene = TestScene::Get();
  const std::string jpeg = Str(scene.Jpeg(Pose2d{1.5, 1.5, 0}));
  // Truncated JPEG, empty image, 1 x 1 image.
  EXPECT_EQ(Ingest(ImageBytes(jpeg.substr(0, jpeg.size() / 2))).error_code(),
            kInvalid);
  EXPECT_EQ(Ingest(ImageBytes("")).error_code(), kInvalid);
  EXPECT_EQ(Ingest(ImageBytes(Str(testing::EncodePng(
                       cv::Mat(1, 1, CV_8UC1, cv::Scalar(9))))))
                .error_code(),
            kInvalid);
  // A 30000 x 30000 JPEG header in a few hundred bytes: patch the SOF0
  // size of a real small JPEG.
  std::string huge =
      Str(testing::EncodeJpeg(cv::Mat(64, 64, CV_8UC1, cv::Scalar(100)), 90));
  const size_t sof = huge.find("\xFF\xC0");
  ASSERT_NE(sof, std::string::npos);
  huge[sof + 5] = static_cast<char>(30000 >> 8);
  huge[sof + 6] = static_cast<char>(30000 & 0xFF);
  huge[sof + 7] = static_cast<char>(30000 >> 8);
  huge[sof + 8] = static_cast<char>(30000 & 0xFF);
  ASSERT_LT(huge.size(), 1000u);
  grpc::Status s = Ingest(ImageBytes(huge));
  EXPECT_EQ(s.error_code(), kInvalid);
  EXPECT_NE(s.error_message().find("image gate"), std::string::npos);
  // A PNG bomb: 4000 x 4000 zeros compress to a few KB.
  const std::string bomb =
      Str(testing::EncodePng(cv::Mat(4000, 4000, CV_8UC1, cv::Scalar(0))));
  ASSERT_LT(bomb.size(), 100000u);
  EXPECT_EQ(Ingest(ImageBytes(bomb)).error_code(), kInvalid);
  // TIFF, DICOM, WebP and random bytes.
  EXPECT_EQ(Ingest(ImageBytes(std::string("II*\0", 4) + std::string(200, 'x')))
                .error_code(),
            kInvalid);
  EXPECT_EQ(Ingest(ImageBytes(std::string(128, '\0') + "DICM" +
                              std::string(200, 'x')))
                .error_code(),
            kInvalid);
  EXPECT_EQ(Ingest(ImageBytes("RIFF\x10\0\0\0WEBPVP8 " + std::string(200, 'x')))
                .error_code(),
            kInvalid);
  std::mt19937 rng(3);
  std::string random(5000, '\0');
  for (char& c : random) c = static_cast<char>(rng());
  EXPECT_EQ(Ingest(ImageBytes(random)).error_code(), kInvalid);
  ExpectUnchanged();
}

TEST_F(BadInputTest, BadDescriptors) {
  const int dim = TestScene::kSonarDim;
  std::vector<float> ok(dim * 3, 1.0f);
  std::vector<float> ragged(dim * 3 - 1, 1.0f);
  EXPECT_EQ(Ingest(Floats(ragged, dim)).error_code(), kInvalid);
  EXPECT_EQ(Ingest(Floats(ok, dim / 2)).error_code(), kInvalid);  // wrong dim
  std::vector<float> nan = ok, inf = ok;
  nan[5] = std::numeric_limits<float>::quiet_NaN();
  inf[7] = -std::numeric_limits<float>::infinity();
  EXPECT_EQ(Ingest(Floats(nan, dim)).error_code(), kInvalid);
  EXPECT_EQ(Ingest(Floats(inf, dim)).error_code(), kInvalid);
  std::vector<float> many(dim * 501, 1.0f);  // limit is 500
  EXPECT_EQ(Ingest(Floats(many, dim)).error_code(), kInvalid);
  ExpectUnchanged();
}

TEST_F(BadInputTest, BadFramesAndIds) {
  std::mt19937 rng(5);
  v1::IngestFrameRequest empty =
      TestScene::SonarFrame("reef", "auv", 1, Pose2d{1, 1, 0}, rng);
  empty.mutable_frame()->clear_observations();
  EXPECT_EQ(Ingest(empty).error_code(), kInvalid);
  EXPECT_EQ(Ingest(TestScene::SonarFrame("reef", "", 1, Pose2d{1, 1, 0}, rng))
                .error_code(),
            kInvalid);
  EXPECT_EQ(
      Ingest(TestScene::SonarFrame("nowhere", "auv", 1, Pose2d{1, 1, 0}, rng))
          .error_code(),
      grpc::StatusCode::NOT_FOUND);
  v1::IngestFrameRequest unknown_sensor =
      TestScene::SonarFrame("reef", "auv", 1, Pose2d{1, 1, 0}, rng);
  unknown_sensor.mutable_frame()->mutable_observations(0)->set_sensor_id("x");
  EXPECT_EQ(Ingest(unknown_sensor).error_code(), grpc::StatusCode::NOT_FOUND);
  ExpectUnchanged();

  // A resent frame is idempotent: the stored result, nothing new.
  v1::IngestFrameResponse dup;
  ASSERT_TRUE(mapping_->IngestFrame(Ctx().get(), first_, &dup).ok());
  EXPECT_TRUE(dup.result().duplicate());
  EXPECT_NEAR(dup.result().corrected_pose().x(), 1.0, 1e-9);
  ExpectUnchanged();
  // The same sequence with other content is not a resend (issue 14 item
  // 9): it used to be answered as a duplicate and its data dropped.
  grpc::Status reused =
      Ingest(TestScene::SonarFrame("reef", "auv", 0, Pose2d{3, 3, 0}, rng));
  EXPECT_EQ(reused.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(reused.error_message().find("already used for a different frame"),
            std::string::npos)
      << reused.error_message();
  v1::IngestFrameRequest negative_run = first_;
  negative_run.mutable_frame()->set_run(-1);
  EXPECT_EQ(Ingest(negative_run).error_code(), kInvalid);
  ExpectUnchanged();
}

TEST_F(BadInputTest, BadPaths) {
  v1::PlanPathRequest plan;
  plan.set_map_id("reef");
  plan.mutable_from()->set_place_id(1);
  plan.mutable_to()->set_place_id(999);  // no such place
  v1::PlanPathResponse path;
  EXPECT_EQ(nav_->PlanPath(Ctx().get(), plan, &path).error_code(),
            grpc::StatusCode::NOT_FOUND);
  // Start equal to goal: a one-place path of cost 0.
  plan.mutable_to()->set_place_id(1);
  ASSERT_TRUE(nav_->PlanPath(Ctx().get(), plan, &path).ok());
  EXPECT_EQ(path.place_ids_size(), 1);
  EXPECT_EQ(path.cost(), 0.0);
  plan.set_map_id("nowhere");
  EXPECT_EQ(nav_->PlanPath(Ctx().get(), plan, &path).error_code(),
            grpc::StatusCode::NOT_FOUND);
  // A path on a deleted map (its places went with it).
  v1::CreateMapResponse created;
  ASSERT_TRUE(
      maps_->CreateMap(Ctx().get(), TestScene::NewMap("gone"), &created).ok());
  v1::DeleteMapRequest del;
  del.set_map_id("gone");
  v1::DeleteMapResponse deleted;
  ASSERT_TRUE(maps_->DeleteMap(Ctx().get(), del, &deleted).ok());
  plan.set_map_id("gone");
  EXPECT_EQ(nav_->PlanPath(Ctx().get(), plan, &path).error_code(),
            grpc::StatusCode::NOT_FOUND);
  plan.set_map_id("reef");
  plan.clear_to();
  EXPECT_EQ(nav_->PlanPath(Ctx().get(), plan, &path).error_code(), kInvalid);
}

TEST_F(BadInputTest, OversizeMessageAndDeadlines) {
  // Over --max-message-bytes (1 MiB).
  v1::IngestFrameRequest big = ImageBytes(std::string(2 << 20, 'x'));
  EXPECT_EQ(Ingest(big).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  // An expired deadline commits nothing.
  std::mt19937 rng(9);
  grpc::ClientContext expired;
  expired.set_deadline(std::chrono::system_clock::now() -
                       std::chrono::seconds(1));
  v1::IngestFrameResponse r;
  EXPECT_EQ(mapping_
                ->IngestFrame(&expired,
                              TestScene::SonarFrame("reef", "auv", 1,
                                                    Pose2d{1.5, 1, 0}, rng),
                              &r)
                .error_code(),
            grpc::StatusCode::DEADLINE_EXCEEDED);
  ExpectUnchanged();
  // No deadline at all is accepted (the server imposes none).
  grpc::ClientContext none;
  EXPECT_TRUE(mapping_
                  ->IngestFrame(&none,
                                TestScene::SonarFrame("reef", "auv", 1,
                                                      Pose2d{1.5, 1, 0}, rng),
                                &r)
                  .ok());
  EXPECT_EQ(Describe().frames(), before_.frames() + 1);
}

// A stream cut short (cancelled by the client, or past its deadline) while
// the server works through its frames: what the server had committed
// before the cut is stored, nothing after it is, and sending the frames
// again on a new stream stores each exactly once (the committed ones come
// back as duplicates). Sonar frames, each its own fsync'ed commit: the
// server stored ~1200 in 500 ms here, so it cannot get through kMaxFrames
// before a 200 ms deadline; the client writes from its own thread (flow
// control lets it run ahead) while the main thread reads acks.
class CutStreamTest : public BadInputTest {
 protected:
  static constexpr int kMaxFrames = 10000;
  struct Run {
    int written = 0;  // frames handed to the stream
    int acked = 0;    // acks received, all OK
    int duplicates = 0;
    grpc::Status status;
  };
  static v1::IngestFrameRequest Frame(const std::string& vehicle, int seq) {
    std::mt19937 rng(seq);  // the same frame when it is sent again
    return TestScene::SonarFrame("reef", vehicle, seq,
                                 Pose2d{0.5 + 0.001 * seq, 2.0, 0.0}, rng);
  }
  // Streams frames 0.. of `vehicle` (at most `count`) until a write fails,
  // the client writing from its own thread while this one reads the acks.
  Run Stream(grpc::ClientContext* ctx, const std::string& vehicle, int count) {
    Run run;
    auto stream = mapping_->IngestStream(ctx);
    std::atomic<int> written{0};
    std::thread writer([&] {
      for (int i = 0; i < count; ++i) {
        if (!stream->Write(Frame(vehicle, i))) break;
        ++written;
      }
      stream->WritesDone();
    });
    v1::IngestAck ack;
    while (stream->Read(&ack)) {
      EXPECT_EQ(ack.code(), 0) << ack.message();
      EXPECT_EQ(ack.sequence(), run.acked);
      ++run.acked;
      if (ack.result().duplicate()) ++run.duplicates;
    }
    writer.join();
    run.written = written;
    run.status = stream->Finish();
    return run;
  }
  // Frames written behind the first one, with the cancel after them. Few
  // enough to fit HTTP/2's initial 64 KiB flow-control window (~430 bytes
  // each), so their writes complete while the server reads nothing.
  static constexpr int kBehindCancel = 50;
  // Frame 0 is applied (its ack read); then the server is frozen (SIGSTOP,
  // waited for with waitpid), frames 1..kBehindCancel are written into the
  // connection, the call is cancelled and finished on the client, and only
  // then does the server run again. Each step waits for its event, not for
  // a time: whatever the load, the server cannot have applied any of those
  // frames before the cancel was on its way, and it finds the RST_STREAM
  // right behind them in its socket. (Cancelling while the server ran let a
  // loaded machine's server catch up with a starved writer first, so
  // nothing was left to stop: issue 14 item 11.)
  Run CancelBehindFrames(grpc::ClientContext* ctx, const std::string& vehicle) {
    Run run;
    auto stream = mapping_->IngestStream(ctx);
    v1::IngestAck ack;
    if (!stream->Write(Frame(vehicle, 0)) || !stream->Read(&ack)) {
      ADD_FAILURE() << "frame 0 was not acknowledged";
      run.status = stream->Finish();
      return run;
    }
    EXPECT_EQ(ack.code(), 0) << ack.message();
    run.written = run.acked = 1;
    const pid_t pid = server_->pid();
    int status = 0;
    EXPECT_EQ(kill(pid, SIGSTOP), 0);
    EXPECT_EQ(waitpid(pid, &status, WUNTRACED), pid);
    EXPECT_TRUE(WIFSTOPPED(status));
    for (int i = 1; i <= kBehindCancel && stream->Write(Frame(vehicle, i));
         ++i) {
      ++run.written;
    }
    ctx->TryCancel();
    while (stream->Read(&ack)) ++run.acked;  // the server is stopped: none
    run.status = stream->Finish();
    EXPECT_EQ(kill(pid, SIGCONT), 0);
    EXPECT_EQ(waitpid(pid, &status, WCONTINUED), pid);
    EXPECT_TRUE(WIFCONTINUED(status));
    return run;
  }
  int64_t StoredOf(const std::string& vehicle) {
    absl::StatusOr<StoredFrames> stored =
        ReadStoredFrames(server_->channel(), "reef");
    EXPECT_TRUE(stored.ok()) << stored.status();
    if (!stored.ok()) return -1;
    const std::vector<int64_t>& seqs = stored->sequences[vehicle];
    for (size_t i = 0; i < seqs.size(); ++i) {
      EXPECT_EQ(seqs[i], static_cast<int64_t>(i)) << vehicle;
    }
    return static_cast<int64_t>(seqs.size());
  }
  // The cut run's frames again from the first, on a fresh stream: the
  // stored ones and the next 100 unstored ones (all of them when fewer).
  void ExpectRetryStoresEachOnce(const std::string& vehicle, const Run& cut,
                                 int64_t stored_after_cut) {
    const int count =
        std::min<int>(cut.written, static_cast<int>(stored_after_cut) + 100);
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() +
                     std::chrono::seconds(120));
    const Run retry = Stream(&ctx, vehicle, count);
    ASSERT_TRUE(retry.status.ok()) << retry.status.error_message();
    EXPECT_EQ(retry.written, count);
    EXPECT_EQ(retry.acked, count);
    EXPECT_EQ(retry.duplicates, stored_after_cut);
    EXPECT_EQ(StoredOf(vehicle), count);
  }
};

TEST_F(CutStreamTest, CancelledStreamCommitsNothingAfterTheCancel) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  const Run cut = CancelBehindFrames(&ctx, "cancelled");
  EXPECT_EQ(cut.written, 1 + kBehindCancel);
  EXPECT_EQ(cut.acked, 1);
  EXPECT_EQ(cut.status.error_code(), grpc::StatusCode::CANCELLED)
      << cut.status.error_message();
  const int64_t stored = StoredOf("cancelled");
  RecordProperty("written", cut.written);
  RecordProperty("stored", static_cast<int>(stored));
  EXPECT_GE(stored, cut.acked);  // everything acknowledged is there
  EXPECT_LT(stored, cut.written) << "the cancel stopped nothing";
  ExpectRetryStoresEachOnce("cancelled", cut, stored);
}

TEST_F(CutStreamTest, StreamPastItsDeadlineCommitsNothingAfterIt) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() +
                   std::chrono::milliseconds(200));
  const Run cut = Stream(&ctx, "late", kMaxFrames);
  EXPECT_EQ(cut.status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED)
      << cut.status.error_message();
  const int64_t stored = StoredOf("late");
  RecordProperty("written", cut.written);
  RecordProperty("stored", static_cast<int>(stored));
  EXPECT_GE(stored, cut.acked);
  EXPECT_LT(stored, cut.written) << "the deadline stopped nothing";
  ExpectRetryStoresEachOnce("late", cut, stored);
}

}  // namespace
}  // namespace topomap::tests
