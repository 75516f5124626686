// `topomap ingest SOURCE`: a folder of images (in name order, or as a
// timestamps file lists them), a video file or a descriptor file
// (client/descriptor_file.h) into one map as one vehicle, over one
// IngestStream (client/ingest_stream.h), with a progress line on stderr.
#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <optional>
#include <thread>

#include "absl/strings/ascii.h"
#include "absl/strings/str_format.h"
#include "client/commands/console.h"
#include "client/descriptor_file.h"
#include "client/timestamps_file.h"

namespace topomap::client {
namespace {

namespace fs = std::filesystem;

struct IngestFlags {
  std::string source;
  std::string map;
  std::string vehicle = "auv1";
  std::string sensor = "cam";
  bool sensor_given = false;  // --sensor was on the command line
  int64_t first_sequence = 0;
  int64_t run = 0;
  double rate_hz = 0;
  std::string timestamps;  // a TUM-style list for a folder of images
  int window = 8;
  bool resume = false;
  bool quiet = false;
};

// Frames to send, in order; frame i is sent with sequence number i.
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // Total frames; <= 0 when unknown (a video that does not say).
  virtual int64_t count() const = 0;
  // Checks the source against the map before anything is sent.
  virtual absl::Status CheckMap(const v1::MapDescription& map) const {
    return absl::OkStatus();
  }
  // Skips the next `n` frames (a resumed run).
  virtual void Skip(int64_t n) = 0;
  // Fills the next frame's observations, timestamp and pose prior (not its
  // vehicle or sequence); false at the end.
  virtual absl::StatusOr<bool> Next(v1::Frame* frame) = 0;
};

// A folder of .jpg/.jpeg/.png (name order, or the order of a timestamps
// file) or a video, for one camera. Capture times: a listed image's from
// the list, another image's its file's modification time, a video frame's
// its position in the video; with --rate, sequence / rate instead for
// images not listed.
class ImageSource : public FrameSource {
 public:
  static absl::StatusOr<std::unique_ptr<FrameSource>> Open(
      const IngestFlags& f) {
    const std::string& path = f.source;
    std::unique_ptr<ImageSource> s(new ImageSource(f.sensor));
    s->rate_hz_ = f.rate_hz;
    s->first_sequence_ = f.first_sequence;
    std::error_code ec;
    if (fs::is_directory(path, ec)) {
      if (!f.timestamps.empty()) {
        auto listed = ReadTimestampsFile(f.timestamps, path);
        if (!listed.ok()) return listed.status();
        for (const TimestampedImage& t : *listed) {
          s->files_.push_back(t.path);
          s->times_.push_back(t.timestamp_us);
        }
        s->count_ = s->files_.size();
        return s;
      }
      for (const auto& e : fs::directory_iterator(path, ec)) {
        std::string ext = absl::AsciiStrToLower(e.path().extension().string());
        if (e.is_regular_file() &&
            (ext == ".jpg" || ext == ".jpeg" || ext == ".png")) {
          s->files_.push_back(e.path().string());
        }
      }
      std::sort(s->files_.begin(), s->files_.end());
      if (s->files_.empty()) {
        return absl::NotFoundError("no .jpg/.jpeg/.png files in " + path);
      }
      s->count_ = s->files_.size();
      return s;
    }
    if (!f.timestamps.empty()) {
      return absl::InvalidArgumentError(
          "--timestamps: lists the images of a folder; " + path +
          " is not a folder");
    }
    if (!fs::exists(path, ec)) return absl::NotFoundError("no such " + path);
    s->video_ = std::make_unique<cv::VideoCapture>(path);
    if (!s->video_->isOpened()) {
      return absl::InvalidArgumentError(
          "cannot open video " + path +
          " (descriptor files must end in .yml, .yaml, .json or .xml, "
          "optionally .gz)");
    }
    s->count_ = static_cast<int64_t>(s->video_->get(cv::CAP_PROP_FRAME_COUNT));
    s->fps_ = s->video_->get(cv::CAP_PROP_FPS);
    return s;
  }

  int64_t count() const override { return count_; }

  void Skip(int64_t n) override {
    if (video_ == nullptr) {
      next_ += n;
      return;
    }
    cv::Mat frame;
    for (int64_t i = 0; i < n && video_->read(frame); ++i) ++next_;
  }

  absl::StatusOr<bool> Next(v1::Frame* frame) override {
    std::string bytes;
    if (video_ == nullptr) {
      if (next_ >= files_.size()) return false;
      const std::string& file = files_[next_];
      absl::StatusOr<std::string> b = ReadFileBytes(file);
      if (!b.ok()) return b.status();
      bytes = *std::move(b);
      if (!times_.empty()) {
        frame->set_timestamp_us(times_[next_]);
      } else if (rate_hz_ > 0) {
        frame->set_timestamp_us(std::llround(
            static_cast<double>(first_sequence_ + next_) * 1e6 / rate_hz_));
      } else {
        absl::StatusOr<int64_t> t = ModificationTimeUs(file);
        if (!t.ok()) return t.status();
        frame->set_timestamp_us(*t);
      }
      ++next_;
    } else {
      cv::Mat image;
      if (!video_->read(image) || image.empty()) return false;
      // The frame's presentation time; a backend that does not know it
      // says 0 or less past the first frame, then the frame rate decides.
      const double ms = video_->get(cv::CAP_PROP_POS_MSEC);
      if (ms > 0 || next_ == 0) {
        frame->set_timestamp_us(std::llround(std::max(0.0, ms) * 1000));
      } else if (fps_ > 0) {
        frame->set_timestamp_us(std::llround(next_ * 1e6 / fps_));
      }
      ++next_;
      std::vector<uint8_t> buf;
      cv::imencode(".jpg", image, buf, {cv::IMWRITE_JPEG_QUALITY, 90});
      bytes.assign(buf.begin(), buf.end());
    }
    v1::Observation* o = frame->add_observations();
    o->set_sensor_id(sensor_);
    o->set_image(std::move(bytes));
    return true;
  }

 private:
  explicit ImageSource(std::string sensor) : sensor_(std::move(sensor)) {}

  // The file's modification time, microseconds since the Unix epoch.
  static absl::StatusOr<int64_t> ModificationTimeUs(const std::string& file) {
    struct stat st;
    if (stat(file.c_str(), &st) != 0) {
      return absl::NotFoundError(
          absl::StrCat("cannot read the modification time of ", file));
    }
    return int64_t{st.st_mtim.tv_sec} * 1000000 + st.st_mtim.tv_nsec / 1000;
  }

  std::string sensor_;
  std::vector<std::string> files_;
  std::vector<int64_t> times_;  // of files_, from a timestamps file
  double rate_hz_ = 0;          // > 0: unlisted images at sequence / rate
  int64_t first_sequence_ = 0;  // of files_[0]
  std::unique_ptr<cv::VideoCapture> video_;
  double fps_ = 0;
  size_t next_ = 0;
  int64_t count_ = 0;
};

// Ready-made descriptors from an OpenCV FileStorage file.
class DescriptorSource : public FrameSource {
 public:
  // `sensor` is the sensor of frames that name none; when the operator
  // gave it explicitly, frames naming another one are an error rather than
  // a silent surprise.
  static absl::StatusOr<std::unique_ptr<FrameSource>> Open(
      const std::string& path, const std::string& sensor, bool sensor_given) {
    absl::StatusOr<DescriptorFile> file = DescriptorFile::Open(path, sensor);
    if (!file.ok()) return file.status();
    if (sensor_given) {
      for (const auto& [named, dim] : file->dimensions()) {
        if (named != sensor) {
          return absl::InvalidArgumentError(absl::StrFormat(
              "%s names sensor '%s', but --sensor %s was given (it applies "
              "only to frames naming no sensor; drop --sensor or fix the "
              "file's `sensor:` keys)",
              path, named, sensor));
        }
      }
    }
    return std::unique_ptr<FrameSource>(new DescriptorSource(*std::move(file)));
  }

  int64_t count() const override { return file_.size(); }

  // Every sensor of the file exists on the map with the file's dimension,
  // so a wrong file fails before its first frame instead of at it.
  absl::Status CheckMap(const v1::MapDescription& map) const override {
    for (const auto& [sensor, dim] : file_.dimensions()) {
      const v1::SensorDescription* found = nullptr;
      for (const auto& s : map.sensors()) {
        if (s.spec().sensor_id() == sensor) found = &s;
      }
      if (found == nullptr) {
        return absl::NotFoundError(absl::StrFormat(
            "map %s has no sensor '%s' (the file's frames name it; add it "
            "with `topomap sensors add` or pick another with --sensor)",
            map.map_id(), sensor));
      }
      if (found->spec().descriptor_dimension() != dim) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "the file has %d-D descriptors for sensor '%s', which takes "
            "%d-D descriptors on map %s",
            dim, sensor, found->spec().descriptor_dimension(), map.map_id()));
      }
    }
    return absl::OkStatus();
  }

  void Skip(int64_t n) override { next_ += n; }

  absl::StatusOr<bool> Next(v1::Frame* frame) override {
    if (next_ >= file_.size()) return false;
    absl::StatusOr<DescriptorFile::Frame> f = file_.Read(next_++);
    if (!f.ok()) return f.status();
    frame->set_timestamp_us(f->timestamp_us);
    if (f->has_pose_prior) *frame->mutable_pose_prior() = f->pose_prior;
    *frame->add_observations() = std::move(f->observation);
    return true;
  }

 private:
  explicit DescriptorSource(DescriptorFile file) : file_(std::move(file)) {}
  DescriptorFile file_;
  int64_t next_ = 0;
};

absl::StatusOr<std::unique_ptr<FrameSource>> OpenSource(const IngestFlags& f) {
  std::error_code ec;
  if (!fs::is_directory(f.source, ec) &&
      DescriptorFile::HasDescriptorFileName(f.source)) {
    if (!f.timestamps.empty()) {
      return absl::InvalidArgumentError(
          "--timestamps: a descriptor file carries its own timestamps; "
          "--timestamps lists the images of a folder");
    }
    return DescriptorSource::Open(f.source, f.sensor, f.sensor_given);
  }
  return ImageSource::Open(f);
}

int RunIngest(Console* console, const IngestFlags& f) {
  auto client = console->Connect();
  if (!client) return console->exit_code;
  auto src = OpenSource(f);
  if (!src.ok()) return console->Fail(src.status());
  // Sequence numbers are first_sequence + frame index, so a rerun of the
  // same source sends the same (sequence, frame) pairs and the server
  // deduplicates.
  int64_t first = f.first_sequence;
  int32_t nodes = 0;  // the map's, until a frame's result says
  {
    auto d = client->DescribeMap(f.map);
    if (!d.ok()) return console->Fail(d.status());
    nodes = d->nodes();
    if (absl::Status s = (*src)->CheckMap(*d); !s.ok()) {
      return console->Fail(s);
    }
    if (f.resume) {
      for (const auto& v : d->vehicles()) {
        if (v.vehicle_id() == f.vehicle && v.last_run() == f.run) {
          first = std::max(first, v.last_sequence() + 1);
        }
      }
    }
  }
  const int64_t total = (*src)->count();
  (*src)->Skip(first - f.first_sequence);
  // Acknowledged frames, OK ones only.
  int64_t sent = 0, duplicates = 0, placed = 0, localized = 0, places = 0;
  int64_t lost = 0, relocalized = 0, last_acked = first - 1;
  std::string state = "tracking";
  std::optional<FrameAck> refused;  // the first frame the server refused
  int64_t acked_after_refused = 0;
  const auto start = std::chrono::steady_clock::now();
  auto on_ack = [&](const FrameAck& a) {
    if (refused.has_value()) {
      acked_after_refused += a.status.ok();
      return;
    }
    if (!a.status.ok()) {
      refused = a;
      return;
    }
    const v1::IngestResult& r = a.result;
    ++sent;
    last_acked = a.sequence;
    duplicates += r.duplicate();
    placed += r.placed();
    localized += r.localized();
    places += r.place_id() != 0;
    lost += r.tracking_state() == v1::TRACKING_STATE_LOST;
    relocalized += r.tracking_state() == v1::TRACKING_STATE_RELOCALIZED;
    state = TrackingStateName(r.tracking_state());
    nodes = r.node_count();
    if (f.quiet) return;
    const int64_t index = a.sequence - f.first_sequence;  // in the source
    const double secs =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
            .count();
    const double fps = secs > 0 ? sent / secs : 0;
    std::string eta = "?";
    if (total > 0 && fps > 0) {
      eta = absl::StrFormat("%.0fs",
                            std::max<double>(0, total - index - 1) / fps);
    }
    std::cerr << absl::StrFormat(
        "\rframe %d/%s  %.1f frames/s  nodes %d  places +%d  %-11s  ETA %s ",
        index, total > 0 ? absl::StrCat(total) : "?", fps, nodes, places, state,
        eta);
  };
  IngestStreamOptions so;
  so.window = f.window;
  // No frame waits longer for its ack than a unary call would.
  so.ack_timeout = console->options.deadline;
  so.initial_backoff = console->options.initial_backoff;
  auto stream = client->OpenIngestStream(f.map, so, on_ack);
  if (!stream.ok()) return console->Fail(stream.status());
  const auto period = f.rate_hz > 0
                          ? std::chrono::duration<double>(1.0 / f.rate_hz)
                          : std::chrono::duration<double>(0);
  absl::Status read_error;  // the source's
  int64_t seq = first;
  for (int64_t written = 0; !refused.has_value(); ++seq, ++written) {
    v1::Frame frame;
    absl::StatusOr<bool> more = (*src)->Next(&frame);
    if (!more.ok()) {
      read_error = more.status();
      break;
    }
    if (!*more) break;
    frame.set_vehicle_id(f.vehicle);
    frame.set_run(f.run);
    frame.set_sequence(seq);
    if (f.rate_hz > 0) {
      std::this_thread::sleep_until(
          start +
          std::chrono::duration_cast<std::chrono::steady_clock::duration>(
              period * written));
    }
    if (!(*stream)->Write(std::move(frame)).ok()) break;  // Finish says why
  }
  IngestStreamSummary summary;
  const absl::Status finished = (*stream)->Finish(&summary);
  const bool failed = refused.has_value() || !finished.ok() || !read_error.ok();
  if (!f.quiet && sent > 0 && failed) std::cerr << "\n";
  if (refused.has_value()) {
    std::cerr << "frame " << refused->sequence << ": ";
    console->Fail(refused->status);
    if (acked_after_refused > 0) {
      std::cerr << absl::StrFormat(
          "(%d later frames already in flight were ingested)\n",
          acked_after_refused);
    }
    return 1;
  }
  if (!finished.ok()) {
    const int64_t at = summary.unacknowledged.empty()
                           ? last_acked + 1
                           : summary.unacknowledged.front().sequence();
    std::cerr << "frame " << at << ": ";
    return console->Fail(finished);
  }
  if (!read_error.ok()) {
    std::cerr << "frame " << seq << ": ";
    return console->Fail(read_error);
  }
  seq = last_acked + 1;
  if (console->json) {
    console->PrintJsonObject({{"map_id", f.map},
                              {"vehicle_id", f.vehicle},
                              {"first_sequence", first},
                              {"last_sequence", seq - 1},
                              {"sent", sent},
                              {"duplicates", duplicates},
                              {"placed", placed},
                              {"localized", localized},
                              {"lost", lost},
                              {"relocalized", relocalized},
                              {"places_added", places},
                              {"node_count", nodes}});
  } else {
    std::string what;
    if (sent > 0) {
      what = absl::StrFormat("sequences %d..%d, %d duplicates", first, seq - 1,
                             duplicates);
    } else if (first > f.first_sequence) {
      what = absl::StrFormat("sequences %d..%d were already acknowledged",
                             f.first_sequence, first - 1);
    } else {
      what = "the source has no frames";
    }
    std::cout << absl::StrFormat(
        "ingested %d frames (%s) into %s as %s: %d nodes, %d new places\n",
        sent, what, f.map, f.vehicle, nodes, places);
  }
  return 0;
}

}  // namespace

void AddIngestCommand(CLI::App& app, Console* console) {
  auto f = std::make_shared<IngestFlags>();
  CLI::App* cmd = app.add_subcommand(
      "ingest",
      "Feed images, a video or a descriptor file into a map as one vehicle");
  cmd->footer(
      "Frame i of SOURCE is sent as sequence number --first-sequence + i\n"
      "and counts once it is acknowledged (committed). Rerunning the same\n"
      "source is harmless: the server answers known sequences as\n"
      "duplicates (the same sequence with another frame is refused). A\n"
      "vehicle's next source continues its numbering with --first-sequence,\n"
      "or starts it afresh with a higher --run. A progress line goes to\n"
      "stderr, the summary (or\n"
      "--json) to stdout.\n"
      "Frames go over one stream with --window frames in flight; when the\n"
      "server restarts the stream reconnects and resends what was not\n"
      "acknowledged. Capture times: an image's file modification time (or\n"
      "sequence / --rate, or its --timestamps line), a video frame's\n"
      "position in the video, a descriptor file's own.\n"
      "A descriptor file holds frames of ready-made descriptors (N x D,\n"
      "uint8 or float) with optional keypoints (N x 2 pixels), timestamp,\n"
      "sensor, altitude and pose prior; every frame is checked, and its\n"
      "sensors against the map, before the first is sent.");
  cmd->add_option("SOURCE", f->source,
                  "A folder of .jpg/.jpeg/.png files, a video file (any "
                  "format OpenCV's VideoCapture opens), or a descriptor "
                  "file: OpenCV FileStorage .yml/.yaml/.json/.xml, "
                  "optionally .gz (format in docs/CONSOLE.md)")
      ->required();
  cmd->add_option("--map", f->map, "Map id (it must exist)")->required();
  cmd->add_option("--vehicle", f->vehicle, "Vehicle id")->capture_default_str();
  auto* sensor =
      cmd->add_option("--sensor", f->sensor,
                      "Sensor id: the camera that took the images; for a "
                      "descriptor file, the sensor of frames that name none")
          ->capture_default_str();
  cmd->add_option("--rate", f->rate_hz,
                  "Frames per second, paced; 0 = as fast as the server "
                  "takes them. Also the images' capture times: sequence / "
                  "rate seconds instead of each file's modification time")
      ->check(CLI::Range(0.0, 1000.0))
      ->capture_default_str();
  cmd->add_option("--timestamps", f->timestamps,
                  "For a folder of images: a TUM-style list, one `TIMESTAMP "
                  "FILENAME` per line (seconds with decimals; # comments); "
                  "exactly the listed images are sent, in that order, with "
                  "those capture times")
      ->check(CLI::ExistingFile);
  cmd->add_option("--window", f->window,
                  "Frames sent ahead of their acknowledgement")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  cmd->add_option("--first-sequence", f->first_sequence,
                  "Sequence number of the source's first frame, to continue "
                  "a vehicle's numbering from an earlier source")
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 53))
      ->capture_default_str();
  cmd->add_option("--run", f->run,
                  "The vehicle's run: a higher one than before restarts its "
                  "sequence numbers (after a reboot), keeping the earlier "
                  "runs")
      ->check(CLI::Range(int64_t{0}, int64_t{1} << 53))
      ->capture_default_str();
  cmd->add_flag("--resume", f->resume,
                "Start after the vehicle's last acknowledged sequence "
                "(continue an interrupted run)");
  cmd->add_flag("--quiet", f->quiet, "No progress line on stderr");
  cmd->callback([console, f, sensor] {
    f->sensor_given = sensor->count() > 0;
    console->exit_code = RunIngest(console, *f);
  });
}

}  // namespace topomap::client
