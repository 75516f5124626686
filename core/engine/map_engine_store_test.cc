// How MapEngine orders its store writes: a frame's write runs after the
// map's lock is released (the next frame applies meanwhile), and a frame is
// acknowledged, answered as a retry or shown to a reader only once durable.
// The store here keeps everything in memory and can hold a write back and
// then fail it, which a real disk does not do on cue.
#include <gtest/gtest.h>

#include <condition_variable>
#include <future>
#include <mutex>
#include <random>
#include <set>
#include <thread>

#include "core/engine/map_engine.h"

namespace topomap::engine {
namespace {

constexpr int kDim = 16;

// A MapStore in memory whose next CommitFrame can be held until the test
// releases it with the status it should return.
class GatedStore : public MapStore {
 public:
  // The next CommitFrame blocks (after Hold) until Release.
  void Hold() {
    std::lock_guard lock(mu_);
    hold_ = true;
  }
  // Waits until a held write has started.
  void WaitUntilHeld() {
    std::unique_lock lock(mu_);
    cv_.wait(lock, [&] { return held_; });
  }
  void Release(absl::Status status) {
    std::lock_guard lock(mu_);
    release_ = std::move(status);
    cv_.notify_all();
  }
  // From now on every n-th CommitFrame fails (UNAVAILABLE), and each takes
  // `write_time`, as a disk's sync does.
  void FailEvery(int n, std::chrono::microseconds write_time) {
    std::lock_guard lock(mu_);
    fail_every_ = n;
    write_time_ = write_time;
  }
  int commits() const {
    std::lock_guard lock(mu_);
    return commits_;
  }

  absl::Status CreateMap(const MapId& id, const MapOptions& options) override {
    std::lock_guard lock(mu_);
    maps_[id].id = id;
    maps_[id].options = options;
    return absl::OkStatus();
  }
  absl::Status AddSensor(const MapId& id, const SensorConfig& c) override {
    std::lock_guard lock(mu_);
    maps_[id].sensors.push_back(c);
    return absl::OkStatus();
  }
  absl::Status CreateMapWithSensors(
      const MapId& id, const MapOptions& options,
      const std::vector<SensorConfig>& sensors) override {
    std::lock_guard lock(mu_);
    maps_[id].id = id;
    maps_[id].options = options;
    maps_[id].sensors = sensors;
    return absl::OkStatus();
  }
  absl::Status DeleteMap(const MapId& id) override {
    std::lock_guard lock(mu_);
    maps_.erase(id);
    return absl::OkStatus();
  }
  absl::StatusOr<int64_t> CommitFrame(const MapId& id, const FrameInput& frame,
                                      const std::vector<Perception>&,
                                      const IngestResult& result) override {
    std::unique_lock lock(mu_);
    ++commits_;
    if (hold_) {
      hold_ = false;
      held_ = true;
      cv_.notify_all();
      cv_.wait(lock, [&] { return release_.has_value(); });
      absl::Status status = *release_;
      release_.reset();
      held_ = false;
      if (!status.ok()) return status;
    }
    std::this_thread::sleep_for(write_time_);
    if (fail_every_ > 0 && commits_ % fail_every_ == 0) {
      return absl::UnavailableError("injected write failure");
    }
    LoggedFrame logged;
    logged.log_id = ++last_log_id_;
    logged.frame = frame;
    logged.result = result;
    maps_[id].replay.push_back(std::move(logged));
    return last_log_id_;
  }
  absl::Status WriteCheckpoint(const MapSnapshot&, int64_t) override {
    return absl::UnimplementedError("not needed here");
  }
  absl::Status WriteCheckpointDelta(const MapDelta&, int64_t) override {
    return absl::UnimplementedError("not needed here");
  }
  absl::StatusOr<std::vector<MapId>> ListMaps() override {
    std::lock_guard lock(mu_);
    std::vector<MapId> ids;
    for (const auto& [id, m] : maps_) ids.push_back(id);
    return ids;
  }
  absl::StatusOr<StoredMap> LoadMap(const MapId& id) override {
    std::lock_guard lock(mu_);
    auto it = maps_.find(id);
    if (it == maps_.end()) return absl::NotFoundError("no map");
    return it->second;
  }

 private:
  mutable std::mutex mu_;
  std::condition_variable cv_;
  bool hold_ = false;
  bool held_ = false;
  std::optional<absl::Status> release_;
  int fail_every_ = 0;
  std::chrono::microseconds write_time_{0};
  int commits_ = 0;
  int64_t last_log_id_ = 0;
  std::map<MapId, StoredMap> maps_;
};

class MapEngineStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(engine_.CreateMap(map_, MapOptions()).ok());
    ASSERT_TRUE(engine_
                    .AddSensor(map_, SensorConfig::Descriptors(
                                         SensorId("sonar"), kDim, 1.0))
                    .ok());
  }

  // Ready-made descriptors (whole numbers, as the store logs them) at a
  // given pose prior.
  FrameInput Frame(const std::string& vehicle, int64_t seq) {
    FrameInput f;
    f.map = map_;
    f.vehicle = VehicleId(vehicle);
    f.sequence = seq;
    f.timestamp_us = seq * 100'000;
    f.pose_prior = Pose2d{0.5 + 0.05 * seq, vehicle == "a" ? 1.0 : 1.5, 0.0};
    SensorObservation obs;
    obs.sensor = SensorId("sonar");
    obs.descriptors.resize(64, kDim);
    std::uniform_int_distribution<int> byte(0, 255);
    for (int i = 0; i < obs.descriptors.size(); ++i) {
      obs.descriptors.data()[i] = static_cast<float>(byte(rng_));
    }
    f.observations.push_back(std::move(obs));
    return f;
  }

  int64_t Frames() {
    absl::StatusOr<MapInfo> info = engine_.Describe(map_);
    EXPECT_TRUE(info.ok()) << info.status();
    return info.ok() ? info->frames : -1;
  }

  // Commits `frame` on a thread of its own; the future holds the result.
  std::future<absl::StatusOr<IngestResult>> CommitAsync(
      FrameInput frame, std::function<absl::Status()> still_wanted = {}) {
    return std::async(
        std::launch::async, [this, frame = std::move(frame), still_wanted] {
          absl::StatusOr<MapEngine::PreparedFrame> p = engine_.Prepare(frame);
          if (!p.ok()) return absl::StatusOr<IngestResult>(p.status());
          return engine_.Commit(*std::move(p), nullptr, still_wanted);
        });
  }

  // Commits `first` with its write held back, then `second`, and waits
  // (a few seconds at most) until `second` is being applied: still_wanted
  // runs under the map's lock just before Apply, so that happens during
  // `first`'s write or not at all. The caller releases the write, whatever
  // `overlapped` says, so that a failing test does not hang.
  struct Overlap {
    std::future<absl::StatusOr<IngestResult>> first, second;
    bool overlapped = false;
  };
  Overlap CommitDuringWriteOf(FrameInput first, FrameInput second) {
    Overlap o;
    store_.Hold();
    o.first = CommitAsync(std::move(first));
    store_.WaitUntilHeld();
    auto applying = std::make_shared<std::promise<void>>();
    o.second = CommitAsync(std::move(second), [applying] {
      applying->set_value();
      return absl::OkStatus();
    });
    o.overlapped = applying->get_future().wait_for(std::chrono::seconds(5)) ==
                   std::future_status::ready;
    return o;
  }

  std::mt19937 rng_{7};
  GatedStore store_;
  MapEngine engine_{&store_};
  const MapId map_{"reef"};
};

// While frame a0 is being written, b0 takes the map's lock and is applied:
// still_wanted runs under that lock just before Apply. Both are then
// acknowledged, a0 first.
TEST_F(MapEngineStoreTest, TheNextFrameAppliesWhileOneIsWritten) {
  Overlap o = CommitDuringWriteOf(Frame("a", 0), Frame("b", 0));
  EXPECT_EQ(store_.commits(), 1);  // b waits to write after a
  store_.Release(absl::OkStatus());
  EXPECT_TRUE(o.overlapped);
  ASSERT_TRUE(o.first.get().ok());
  ASSERT_TRUE(o.second.get().ok());
  EXPECT_EQ(store_.commits(), 2);
  EXPECT_EQ(Frames(), 2);
  absl::StatusOr<StoredMap> stored = store_.LoadMap(map_);
  ASSERT_TRUE(stored.ok());
  ASSERT_EQ(stored->replay.size(), 2u);
  EXPECT_EQ(stored->replay[0].frame.vehicle, VehicleId("a"));
  EXPECT_EQ(stored->replay[1].frame.vehicle, VehicleId("b"));
}

// a0's write fails after b0 was applied on top of it: b0 is not written
// either, both callers get an error, and the map is back to what the store
// holds. Resending both applies them.
TEST_F(MapEngineStoreTest, AFailedWriteFailsTheFramesAppliedAfterIt) {
  ASSERT_TRUE(engine_.Ingest(Frame("a", 0)).ok());
  Overlap o = CommitDuringWriteOf(Frame("a", 1), Frame("b", 0));
  store_.Release(absl::ResourceExhaustedError("disk full"));
  ASSERT_TRUE(o.overlapped);

  absl::StatusOr<IngestResult> ra = o.first.get();
  absl::StatusOr<IngestResult> rb = o.second.get();
  EXPECT_EQ(ra.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(rb.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_NE(rb.status().message().find("earlier frame"), std::string::npos)
      << rb.status();
  EXPECT_EQ(store_.commits(), 2);  // a0, a1; b0 never reached the store
  EXPECT_EQ(Frames(), 1);
  absl::StatusOr<MapInfo> info = engine_.Describe(map_);
  ASSERT_TRUE(info.ok());
  ASSERT_EQ(info->vehicles.size(), 1u);  // b was rolled back entirely

  ASSERT_TRUE(engine_.Ingest(Frame("a", 1)).ok());
  absl::StatusOr<IngestResult> again = engine_.Ingest(Frame("b", 0));
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_FALSE(again->duplicate);
  EXPECT_EQ(Frames(), 3);
}

// A reader that comes while a frame is written waits for that write: had
// it read at once, it would have seen a frame that then failed.
TEST_F(MapEngineStoreTest, ReadersNeverSeeAFrameThatIsNotDurable) {
  store_.Hold();
  auto a = CommitAsync(Frame("a", 0));
  store_.WaitUntilHeld();
  auto read = std::async(std::launch::async, [&] { return Frames(); });
  // Long enough for the reader to reach the map; a reader that did not
  // wait would have returned 1 by now.
  EXPECT_EQ(read.wait_for(std::chrono::milliseconds(200)),
            std::future_status::timeout);
  store_.Release(absl::UnavailableError("database is locked"));
  EXPECT_EQ(a.get().status().code(), absl::StatusCode::kUnavailable);
  EXPECT_EQ(read.get(), 0);
}

// A retry of a frame whose write is in flight is not answered from memory:
// when that write fails, the retry applies the frame afresh and is the one
// that stores it.
TEST_F(MapEngineStoreTest, ARetryIsAnsweredOnlyOnceItsFrameIsDurable) {
  const FrameInput frame = Frame("a", 0);
  store_.Hold();
  auto first = CommitAsync(frame);
  store_.WaitUntilHeld();
  auto retry = CommitAsync(frame);
  EXPECT_EQ(retry.wait_for(std::chrono::milliseconds(200)),
            std::future_status::timeout);
  store_.Release(absl::InternalError("I/O error"));
  EXPECT_EQ(first.get().status().code(), absl::StatusCode::kInternal);
  absl::StatusOr<IngestResult> r = retry.get();
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->duplicate);
  EXPECT_EQ(Frames(), 1);
  absl::StatusOr<StoredMap> stored = store_.LoadMap(map_);
  ASSERT_TRUE(stored.ok());
  EXPECT_EQ(stored->replay.size(), 1u);

  // Now durable: the next retry is the stored result.
  absl::StatusOr<IngestResult> dup = engine_.Ingest(frame);
  ASSERT_TRUE(dup.ok());
  EXPECT_TRUE(dup->duplicate);
}

// Three vehicles ingest at once, resending whatever fails, while every 7th
// write fails and a reader watches. The reader never sees the frame count
// go down (a rollback of something it had seen would), and in the end the
// map and the store hold every frame exactly once.
TEST_F(MapEngineStoreTest,
       FailingWritesUnderConcurrencyLoseAndDuplicateNothing) {
  constexpr int kFrames = 60;
  std::vector<std::vector<FrameInput>> frames(3);
  for (int v = 0; v < 3; ++v) {
    for (int i = 0; i < kFrames; ++i) {
      frames[v].push_back(Frame(std::string(1, char('a' + v)), i));
    }
  }
  store_.FailEvery(7, std::chrono::microseconds(300));
  std::atomic<bool> done{false};
  std::atomic<int> went_down{0}, failures{0};
  std::thread reader([&] {
    int64_t last = 0;
    while (!done) {
      absl::StatusOr<MapInfo> info = engine_.Describe(map_);
      if (!info.ok() || info->frames < last) ++went_down;
      if (info.ok()) last = info->frames;
    }
  });
  std::vector<std::thread> vehicles;
  for (int v = 0; v < 3; ++v) {
    vehicles.emplace_back([&, v] {
      for (const FrameInput& f : frames[v]) {
        int tries = 0;
        while (!engine_.Ingest(f).ok()) {
          if (++tries == 50) {
            ++failures;
            break;
          }
        }
      }
    });
  }
  for (auto& t : vehicles) t.join();
  done = true;
  reader.join();
  EXPECT_EQ(failures.load(), 0);
  EXPECT_EQ(went_down.load(), 0);
  EXPECT_GT(store_.commits(), 3 * kFrames);  // some writes did fail
  EXPECT_EQ(Frames(), 3 * kFrames);
  absl::StatusOr<StoredMap> stored = store_.LoadMap(map_);
  ASSERT_TRUE(stored.ok());
  std::set<std::pair<std::string, int64_t>> logged;
  for (const LoggedFrame& l : stored->replay) {
    EXPECT_TRUE(
        logged.emplace(l.frame.vehicle.value(), l.frame.sequence).second)
        << l.frame.vehicle.value() << " " << l.frame.sequence << " twice";
  }
  EXPECT_EQ(logged.size(), 3u * kFrames);
}

}  // namespace
// A replica's engine (server/map_ownership.h): a map unloaded is gone from
// memory but not from the store; loading it again replays what the store
// holds, and a second engine on the same store loads it too.
TEST_F(MapEngineStoreTest, UnloadForgetsTheMapAndLoadBringsItBack) {
  std::vector<FrameInput> frames;
  for (int seq = 0; seq < 3; ++seq) {
    frames.push_back(Frame("a", seq));
    ASSERT_TRUE(engine_.Ingest(frames.back()).ok());
  }
  EXPECT_TRUE(absl::IsAlreadyExists(engine_.LoadMap(map_)));
  ASSERT_TRUE(engine_.UnloadMap(map_).ok());
  EXPECT_TRUE(absl::IsNotFound(engine_.Describe(map_).status()));
  EXPECT_TRUE(absl::IsNotFound(engine_.UnloadMap(map_)));
  EXPECT_TRUE(engine_.ListMaps().empty());
  ASSERT_TRUE(store_.LoadMap(map_).ok());  // the store still holds it

  MapEngine other(&store_);
  EXPECT_TRUE(absl::IsNotFound(other.LoadMap(MapId("nowhere"))));
  ASSERT_TRUE(other.LoadMap(map_).ok());
  absl::StatusOr<MapInfo> info = other.Describe(map_);
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->frames, 3);
  // A retry of an acknowledged frame is answered from the store's result.
  absl::StatusOr<IngestResult> again = other.Ingest(frames[2]);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_TRUE(again->duplicate);
  ASSERT_TRUE(other.Ingest(Frame("a", 3)).ok());
  ASSERT_TRUE(engine_.LoadMap(map_).ok());
  EXPECT_EQ(Frames(), 4);
}

}  // namespace topomap::engine
