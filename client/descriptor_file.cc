#include "client/descriptor_file.h"

#include <zlib.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <set>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"

namespace topomap::client {
namespace {

using Node = FileStorageNode;
using Type = FileStorageNode::Type;

// The wire format is little-endian; packing by memcpy is only right on a
// little-endian host (as on the server side).
static_assert(std::endian::native == std::endian::little,
              "float32 packing assumes a little-endian host");

// The server's bound on a descriptor's length (proto PackedDescriptors).
constexpr int kMaxDimension = 4096;

const std::set<std::string>& FileKeys() {
  static const auto* keys = new std::set<std::string>{"sensor", "frames"};
  return *keys;
}
const std::set<std::string>& FrameKeys() {
  static const auto* keys =
      new std::set<std::string>{"sensor",      "timestamp", "keypoints",
                                "descriptors", "altitude",  "pose_prior"};
  return *keys;
}

// OpenCV's element type letters, as written after `dt:`.
std::string DepthName(char depth) {
  switch (depth) {
    case 'u':
      return "uint8 (dt u)";
    case 'c':
      return "int8 (dt c)";
    case 'w':
      return "uint16 (dt w)";
    case 's':
      return "int16 (dt s)";
    case 'i':
      return "int32 (dt i)";
    case 'f':
      return "float32 (dt f)";
    case 'd':
      return "float64 (dt d)";
    default:
      return absl::StrCat("dt ", std::string(1, depth));
  }
}

std::string At(const Node& node) {
  return absl::StrCat("line ", node.line, ": ");
}

// Rejects keys outside `allowed`, naming the first unknown one.
absl::Status CheckKeys(const Node& node, const std::set<std::string>& allowed,
                       const std::string& where) {
  for (const auto& [key, value] : node.members) {
    if (allowed.count(key) == 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", value.line, ": ", where, "unknown key '", key,
                       "' (allowed: ", absl::StrJoin(allowed, ", "), ")"));
    }
  }
  return absl::OkStatus();
}

// An opencv-matrix: its shape, element type and values (row-major,
// channels interleaved).
struct Matrix {
  int64_t rows = 0;
  int64_t cols = 0;
  int channels = 1;
  char depth = 'u';
  std::vector<double> values;
};

// `node` as a Matrix, or why it is not one.
absl::StatusOr<Matrix> ReadMatrix(const Node& node, const std::string& where) {
  const Node* rows = node.Find("rows");
  const Node* cols = node.Find("cols");
  const Node* dt = node.Find("dt");
  const Node* data = node.Find("data");
  if (node.type != Type::kMap || rows == nullptr || cols == nullptr ||
      dt == nullptr || data == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat(At(node), where,
                     "is not an opencv-matrix (a map with rows, cols, "
                     "dt and data)"));
  }
  // XML writes one value of data as a scalar.
  const bool one_number = data->IsNumber();
  if (rows->type != Type::kInt || cols->type != Type::kInt ||
      dt->type != Type::kString || !(data->type == Type::kSeq || one_number) ||
      !data->items.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        At(node), where,
        "is not a valid opencv-matrix (rows and cols must be integers, dt a "
        "string, data a sequence of numbers)"));
  }
  Matrix m;
  absl::string_view type = dt->string;
  if (type.size() == 2 && type[0] >= '1' && type[0] <= '4') {
    m.channels = type[0] - '0';
    type.remove_prefix(1);
  }
  if (type.size() != 1 || !absl::StrContains("ucwsifd", type[0])) {
    return absl::InvalidArgumentError(absl::StrCat(
        At(*dt), where, "dt '", dt->string,
        "' is not an element type (u, c, w, s, i, f or d, after an optional "
        "channel count 1-4)"));
  }
  m.depth = type[0];
  m.rows = rows->integer;
  m.cols = cols->integer;
  const int64_t values = one_number ? 1 : data->size();
  constexpr int64_t kMaxSide = int64_t{1} << 31;
  // The declared size must match the values the file holds, which bounds
  // the matrix by the file's size (OpenCV allocated rows x cols first: a
  // small file declaring 10^9 rows took gigabytes).
  if (m.rows < 0 || m.cols < 0 || m.rows >= kMaxSide || m.cols >= kMaxSide ||
      m.rows * m.cols != values / m.channels || values % m.channels != 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        At(node), where, "is not a valid opencv-matrix (", m.rows, " rows x ",
        m.cols, " cols x ", m.channels, " channel(s) declared, data has ",
        values, " values; is data rows x cols x channels values long?)"));
  }
  if (values == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(At(node), where, "has no rows"));
  }
  m.values = one_number ? std::vector<double>{data->real} : data->numbers;
  return m;
}

bool AllFinite(const std::vector<float>& v) {
  for (float x : v) {
    if (!std::isfinite(x)) return false;
  }
  return true;
}

std::vector<float> ToFloat(const std::vector<double>& v) {
  std::vector<float> f(v.size());
  for (size_t i = 0; i < v.size(); ++i) f[i] = static_cast<float>(v[i]);
  return f;
}

// Fills `out` (descriptors, encoded as stored) from the `descriptors` node.
absl::Status ReadDescriptors(const Node* node, const Node& frame,
                             const std::string& where,
                             v1::PackedDescriptors* out) {
  if (node == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(
        At(frame), where, "has no descriptors (an N x D opencv-matrix)"));
  }
  const std::string what = absl::StrCat(where, "descriptors ");
  absl::StatusOr<Matrix> m = ReadMatrix(*node, what);
  if (!m.ok()) return m.status();
  if (m->channels != 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        At(*node), what, "must have 1 channel (one descriptor per row), has ",
        m->channels));
  }
  if (m->cols > kMaxDimension) {
    return absl::InvalidArgumentError(
        absl::StrCat(At(*node), what, "have ", m->cols, " columns, at most ",
                     kMaxDimension));
  }
  switch (m->depth) {
    case 'u': {
      std::string bytes(m->values.size(), '\0');
      for (size_t i = 0; i < m->values.size(); ++i) {
        const double v = m->values[i];
        if (!(v >= 0 && v <= 255 && v == std::trunc(v))) {
          return absl::InvalidArgumentError(
              absl::StrCat(At(*node), what, "value ", i, " is ", v,
                           ", not a uint8 (an integer 0..255)"));
        }
        bytes[i] = static_cast<char>(static_cast<uint8_t>(v));
      }
      out->set_encoding(v1::PackedDescriptors::ENCODING_UINT8);
      out->set_data(std::move(bytes));
      break;
    }
    case 'f':
    case 'd': {
      // float64 is what numpy writes by default; float32 is the wire's
      // float type.
      const std::vector<float> f = ToFloat(m->values);
      if (!AllFinite(f)) {
        return absl::InvalidArgumentError(
            absl::StrCat(At(*node), what, "contains NaN or Inf"));
      }
      out->set_encoding(v1::PackedDescriptors::ENCODING_FLOAT32);
      out->set_data(reinterpret_cast<const char*>(f.data()),
                    f.size() * sizeof(float));
      break;
    }
    default:
      return absl::InvalidArgumentError(
          absl::StrCat(At(*node), what, "are ", DepthName(m->depth),
                       "; want uint8 (dt u), float32 (dt f) or float64 "
                       "(dt d)"));
  }
  out->set_dimension(static_cast<int>(m->cols));
  return absl::OkStatus();
}

// Fills out->keypoints from the optional `keypoints` node.
absl::Status ReadKeypoints(const Node* node, const std::string& where,
                           int64_t rows, v1::PackedDescriptors* out) {
  if (node == nullptr) return absl::OkStatus();
  const std::string what = absl::StrCat(where, "keypoints ");
  absl::StatusOr<Matrix> m = ReadMatrix(*node, what);
  if (!m.ok()) return m.status();
  // cv::Mat(std::vector<cv::Point2f>) is N x 1 with 2 channels.
  const bool pairs =
      (m->channels == 2 && m->cols == 1) || (m->channels == 1 && m->cols == 2);
  if (!pairs) {
    return absl::InvalidArgumentError(absl::StrCat(
        At(*node), what, "must be N x 2 (x, y pixels), are ", m->rows, " x ",
        m->cols, " with ", m->channels, " channel(s)"));
  }
  if (m->rows != rows) {
    return absl::InvalidArgumentError(absl::StrCat(
        At(*node), what, "have ", m->rows, " rows for ", rows, " descriptors"));
  }
  const std::vector<float> f = ToFloat(m->values);
  if (!AllFinite(f)) {
    return absl::InvalidArgumentError(
        absl::StrCat(At(*node), what, "contains NaN or Inf"));
  }
  out->set_keypoints(reinterpret_cast<const char*>(f.data()),
                     f.size() * sizeof(float));
  return absl::OkStatus();
}

// Frame `index` of `node`; `file_sensor` is the file's or the caller's
// default sensor.
absl::StatusOr<DescriptorFile::Frame> ReadFrame(
    const Node& node, int64_t index, const std::string& file_sensor) {
  const std::string where = absl::StrCat("frame ", index, ": ");
  if (node.type != Type::kMap) {
    return absl::InvalidArgumentError(
        absl::StrCat(At(node), where,
                     "is not a map of sensor, timestamp, keypoints, "
                     "descriptors, ..."));
  }
  if (absl::Status s = CheckKeys(node, FrameKeys(), where); !s.ok()) return s;
  DescriptorFile::Frame frame;
  frame.sensor_id = file_sensor;
  if (const Node* n = node.Find("sensor"); n != nullptr) {
    if (n->type != Type::kString || n->string.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(At(*n), where, "sensor must be a non-empty string"));
    }
    frame.sensor_id = n->string;
  }
  if (const Node* n = node.Find("timestamp"); n != nullptr) {
    const double t = n->IsNumber() ? n->real : -1;
    // 9.2e12 s keeps the microseconds inside an int64.
    if (!std::isfinite(t) || t < 0 || t > 9.2e12) {
      return absl::InvalidArgumentError(absl::StrCat(
          At(*n), where, "timestamp must be a number of seconds >= 0"));
    }
    frame.timestamp_us = std::llround(t * 1e6);
  }
  v1::Observation& obs = frame.observation;
  obs.set_sensor_id(frame.sensor_id);
  v1::PackedDescriptors* d = obs.mutable_descriptors();
  if (absl::Status s =
          ReadDescriptors(node.Find("descriptors"), node, where, d);
      !s.ok()) {
    return s;
  }
  const int64_t rows = static_cast<int64_t>(
      d->data().size() / d->dimension() /
      (d->encoding() == v1::PackedDescriptors::ENCODING_UINT8 ? 1 : 4));
  if (absl::Status s = ReadKeypoints(node.Find("keypoints"), where, rows, d);
      !s.ok()) {
    return s;
  }
  if (const Node* n = node.Find("altitude"); n != nullptr) {
    const double a = n->IsNumber() ? n->real : -1;
    if (!std::isfinite(a) || a <= 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          At(*n), where, "altitude must be a number of metres > 0"));
    }
    obs.set_altitude_m(a);
  }
  if (const Node* n = node.Find("pose_prior"); n != nullptr) {
    std::vector<double> v;
    if (n->type == Type::kSeq && n->items.empty()) {
      v = n->numbers;
    } else if (n->type == Type::kMap) {
      // Python's cv2.FileStorage writes lists only as matrices
      // (fs.write("pose_prior", np.array([x, y, heading]))).
      absl::StatusOr<Matrix> m =
          ReadMatrix(*n, absl::StrCat(where, "pose_prior "));
      if (!m.ok()) return m.status();
      if (m->channels == 1) v = m->values;
    }
    bool ok = v.size() == 3;
    for (size_t i = 0; ok && i < 3; ++i) ok = std::isfinite(v[i]);
    if (!ok) {
      return absl::InvalidArgumentError(
          absl::StrCat(At(*n), where,
                       "pose_prior must be [x, y, heading] (metres, metres, "
                       "radians)"));
    }
    frame.has_pose_prior = true;
    frame.pose_prior.set_x(v[0]);
    frame.pose_prior.set_y(v[1]);
    frame.pose_prior.set_heading(v[2]);
  }
  return frame;
}

// The file's text, gunzipped when it is compressed (zlib reads plain files
// as they are), refused beyond `max_bytes` before more is read.
absl::StatusOr<std::string> ReadText(const std::string& path,
                                     int64_t max_bytes) {
  gzFile in = gzopen(path.c_str(), "rb");
  if (in == nullptr) {
    return absl::NotFoundError(absl::StrCat("cannot read ", path));
  }
  std::string text;
  std::vector<char> buffer(1 << 16);
  absl::Status status;
  for (;;) {
    const int n = gzread(in, buffer.data(), buffer.size());
    if (n < 0) {
      int code = 0;
      status = absl::InvalidArgumentError(
          absl::StrCat("not a valid gzip file: ", gzerror(in, &code)));
      break;
    }
    if (n == 0) break;
    if (static_cast<int64_t>(text.size()) + n > max_bytes) {
      status = absl::InvalidArgumentError(absl::StrCat(
          "the text is longer than ", max_bytes,
          " bytes (after gunzip; DescriptorFile::Limits::max_bytes): split "
          "the frames over several files"));
      break;
    }
    text.append(buffer.data(), n);
  }
  gzclose(in);
  if (!status.ok()) return status;
  return text;
}

}  // namespace

bool DescriptorFile::HasDescriptorFileName(const std::string& path) {
  absl::string_view name = path;
  std::string lower = absl::AsciiStrToLower(name);
  absl::string_view l = lower;
  absl::ConsumeSuffix(&l, ".gz");
  for (const char* ext : {".yml", ".yaml", ".json", ".xml"}) {
    if (absl::EndsWith(l, ext)) return true;
  }
  return false;
}

absl::StatusOr<DescriptorFile> DescriptorFile::Open(
    const std::string& path, const std::string& default_sensor,
    const Limits& limits) {
  {
    std::ifstream in(path, std::ios::binary);
    if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path));
  }
  const std::string where = absl::StrCat(path, ": ");
  absl::StatusOr<std::string> text = ReadText(path, limits.max_bytes);
  if (!text.ok()) {
    if (absl::IsNotFound(text.status())) return text.status();
    return absl::InvalidArgumentError(
        absl::StrCat(where, text.status().message()));
  }
  if (text->empty()) {
    return absl::InvalidArgumentError(absl::StrCat(where, "the file is empty"));
  }
  absl::StatusOr<Node> root = FileStorageParser::Parse(*text, limits);
  if (!root.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(
        where,
        "not a valid OpenCV FileStorage file: ", root.status().message()));
  }
  text->clear();
  text->shrink_to_fit();
  auto fail = [&where](const absl::Status& s) {
    return absl::Status(s.code(), absl::StrCat(where, s.message()));
  };
  if (root->type != Type::kMap) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, "not a valid OpenCV FileStorage file: ", At(*root),
                     "the top level must be a map with `frames`"));
  }
  if (absl::Status s = CheckKeys(*root, FileKeys(), ""); !s.ok()) {
    return fail(s);
  }
  DescriptorFile file;
  file.path_ = path;
  std::string file_sensor = default_sensor;
  if (const Node* n = root->Find("sensor"); n != nullptr) {
    if (n->type != Type::kString || n->string.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, At(*n), "sensor must be a non-empty string"));
    }
    file_sensor = n->string;
  }
  const Node* frames = root->Find("frames");
  if (frames == nullptr || frames->type != Type::kSeq || frames->size() == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, "needs `frames`, a non-empty sequence of frames"));
  }
  if (!frames->numbers.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, At(*frames),
                     "frame 0: is not a map of sensor, timestamp, "
                     "keypoints, descriptors, ..."));
  }
  file.frames_.reserve(frames->items.size());
  for (int64_t i = 0; i < static_cast<int64_t>(frames->items.size()); ++i) {
    const Node& node = frames->items[i];
    absl::StatusOr<Frame> frame = ReadFrame(node, i, file_sensor);
    if (!frame.ok()) return fail(frame.status());
    if (frame->sensor_id.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, At(node), "frame ", i, ": names no sensor"));
    }
    const int dim = frame->observation.descriptors().dimension();
    auto [it, added] = file.dimensions_.emplace(frame->sensor_id, dim);
    if (!added && it->second != dim) {
      return absl::InvalidArgumentError(absl::StrCat(
          where, At(node), "frame ", i, ": sensor '", frame->sensor_id,
          "' has ", dim, "-D descriptors, earlier frames ", it->second, "-D"));
    }
    file.frames_.push_back(*std::move(frame));
  }
  return file;
}

absl::StatusOr<DescriptorFile::Frame> DescriptorFile::Read(
    int64_t index) const {
  if (index < 0 || index >= size()) {
    return absl::OutOfRangeError(
        absl::StrCat("frame ", index, " of ", size(), " in ", path_));
  }
  return frames_[index];
}

}  // namespace topomap::client
