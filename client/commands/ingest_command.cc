// `topomap ingest SOURCE`: a folder of images (in name order) or a video
// file into one map as one vehicle, with a progress line on stderr.
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iostream>
#include <memory>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <thread>

#include "absl/strings/ascii.h"
#include "absl/strings/str_format.h"
#include "client/commands/console.h"

namespace topomap::client {
namespace {

namespace fs = std::filesystem;

struct IngestFlags {
  std::string source;
  std::string map;
  std::string vehicle = "auv1";
  std::string sensor = "cam";
  double rate_hz = 0;
  bool resume = false;
  bool quiet = false;
};

// Frames of a folder or a video, each an encoded image, by index.
class FrameSource {
 public:
  static absl::StatusOr<std::unique_ptr<FrameSource>> Open(
      const std::string& path) {
    std::unique_ptr<FrameSource> s(new FrameSource());
    std::error_code ec;
    if (fs::is_directory(path, ec)) {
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
    if (!fs::exists(path, ec)) return absl::NotFoundError("no such " + path);
    s->video_ = std::make_unique<cv::VideoCapture>(path);
    if (!s->video_->isOpened()) {
      return absl::InvalidArgumentError("cannot open video " + path);
    }
    s->count_ = static_cast<int64_t>(s->video_->get(cv::CAP_PROP_FRAME_COUNT));
    return s;
  }

  // Total frames; <= 0 when the video does not say.
  int64_t count() const { return count_; }

  // The next frame's encoded bytes; false at the end.
  bool Next(std::string* bytes) {
    if (video_ == nullptr) {
      if (next_ >= files_.size()) return false;
      absl::StatusOr<std::string> b = ReadFileBytes(files_[next_++]);
      if (!b.ok()) return false;
      *bytes = *std::move(b);
      return true;
    }
    cv::Mat frame;
    if (!video_->read(frame) || frame.empty()) return false;
    std::vector<uint8_t> buf;
    cv::imencode(".jpg", frame, buf, {cv::IMWRITE_JPEG_QUALITY, 90});
    bytes->assign(buf.begin(), buf.end());
    ++next_;
    return true;
  }

 private:
  FrameSource() = default;
  std::vector<std::string> files_;
  std::unique_ptr<cv::VideoCapture> video_;
  size_t next_ = 0;
  int64_t count_ = 0;
};

int RunIngest(Console* console, const IngestFlags& f) {
  auto client = console->Connect();
  if (!client) return console->exit_code;
  auto src = FrameSource::Open(f.source);
  if (!src.ok()) return console->Fail(src.status());
  // Sequence numbers are frame indices, so a rerun of the same source
  // sends the same (sequence, frame) pairs and the server deduplicates.
  int64_t first = 0;
  if (f.resume) {
    auto d = client->DescribeMap(f.map);
    if (!d.ok()) return console->Fail(d.status());
    for (const auto& v : d->vehicles()) {
      if (v.vehicle_id() == f.vehicle) first = v.last_sequence() + 1;
    }
  }
  const int64_t total = (*src)->count();
  std::string bytes;
  int64_t seq = 0;
  for (; seq < first && (*src)->Next(&bytes); ++seq) {
  }
  int64_t sent = 0, duplicates = 0, placed = 0, localized = 0, places = 0;
  int32_t nodes = 0;
  const auto start = std::chrono::steady_clock::now();
  const auto period = f.rate_hz > 0
                          ? std::chrono::duration<double>(1.0 / f.rate_hz)
                          : std::chrono::duration<double>(0);
  for (; (*src)->Next(&bytes); ++seq) {
    if (f.rate_hz > 0) {
      std::this_thread::sleep_until(
          start +
          std::chrono::duration_cast<std::chrono::steady_clock::duration>(
              period * sent));
    }
    auto r =
        client->IngestImage(f.map, f.vehicle, seq, f.sensor, std::move(bytes));
    if (!r.ok()) {
      if (!f.quiet) std::cerr << "\n";
      std::cerr << "frame " << seq << ": ";
      return console->Fail(r.status());
    }
    ++sent;
    duplicates += r->duplicate();
    placed += r->placed();
    localized += r->localized();
    places += r->place_id() != 0;
    nodes = r->node_count();
    if (!f.quiet) {
      const double secs = std::chrono::duration<double>(
                              std::chrono::steady_clock::now() - start)
                              .count();
      const double fps = secs > 0 ? sent / secs : 0;
      std::string eta = "?";
      if (total > 0 && fps > 0) {
        eta = absl::StrFormat("%.0fs",
                              std::max<double>(0, total - seq - 1) / fps);
      }
      std::cerr << absl::StrFormat(
          "\rframe %d/%s  %.1f frames/s  nodes %d  places +%d  ETA %s   ", seq,
          total > 0 ? absl::StrCat(total) : "?", fps, nodes, places, eta);
    }
  }
  if (!f.quiet) std::cerr << "\n";
  if (console->json) {
    std::cout << absl::StrFormat(
        "{\"map_id\":\"%s\",\"vehicle_id\":\"%s\",\"first_sequence\":%d,"
        "\"last_sequence\":%d,\"sent\":%d,\"duplicates\":%d,\"placed\":%d,"
        "\"localized\":%d,\"places_added\":%d,\"node_count\":%d}\n",
        f.map, f.vehicle, first, seq - 1, sent, duplicates, placed, localized,
        places, nodes);
  } else {
    std::cout << absl::StrFormat(
        "ingested %d frames (sequences %d..%d, %d duplicates) into %s as %s: "
        "%d nodes, %d new places\n",
        sent, first, seq - 1, duplicates, f.map, f.vehicle, nodes, places);
  }
  return 0;
}

}  // namespace

void AddIngestCommand(CLI::App& app, Console* console) {
  auto f = std::make_shared<IngestFlags>();
  CLI::App* cmd = app.add_subcommand(
      "ingest",
      "Feed a folder of images (name order) or a video as one vehicle");
  cmd->add_option("SOURCE", f->source, "Folder of .jpg/.png or a video file")
      ->required();
  cmd->add_option("--map", f->map, "Map id")->required();
  cmd->add_option("--vehicle", f->vehicle, "Vehicle id")->capture_default_str();
  cmd->add_option("--sensor", f->sensor, "Camera sensor id")
      ->capture_default_str();
  cmd->add_option("--rate", f->rate_hz,
                  "Frames per second; 0 = as fast as the server takes them")
      ->capture_default_str();
  cmd->add_flag("--resume", f->resume,
                "Continue after the vehicle's last acknowledged sequence");
  cmd->add_flag("--quiet", f->quiet, "No progress line");
  cmd->callback([console, f] { console->exit_code = RunIngest(console, *f); });
}

}  // namespace topomap::client
