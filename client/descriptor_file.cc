#include "client/descriptor_file.h"

#include <zlib.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <opencv2/core.hpp>
#include <set>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"

namespace topomap::client {
namespace {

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

// OpenCV's short name of an element depth, as written after `dt:`.
std::string DepthName(int depth) {
  switch (depth) {
    case CV_8U:
      return "uint8 (dt u)";
    case CV_8S:
      return "int8 (dt c)";
    case CV_16U:
      return "uint16 (dt w)";
    case CV_16S:
      return "int16 (dt s)";
    case CV_32S:
      return "int32 (dt i)";
    case CV_32F:
      return "float32 (dt f)";
    case CV_64F:
      return "float64 (dt d)";
    default:
      return absl::StrCat("depth ", depth);
  }
}

// Rejects keys outside `allowed`, naming the first unknown one.
absl::Status CheckKeys(const cv::FileNode& node,
                       const std::set<std::string>& allowed,
                       const std::string& where) {
  for (const std::string& key : node.keys()) {
    if (allowed.count(key) == 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "unknown key '", key,
                       "' (allowed: ", absl::StrJoin(allowed, ", "), ")"));
    }
  }
  return absl::OkStatus();
}

bool IsNumber(const cv::FileNode& n) { return n.isInt() || n.isReal(); }

// What went wrong, from a cv::Exception of cv::FileStorage. Its parse
// errors carry the useful part, "PATH(LINE): reason", in `func`.
std::string OpenCvReason(const cv::Exception& e, const std::string& path) {
  if (e.code != cv::Error::StsParseError) return e.err;
  absl::string_view f = e.func;
  if (absl::ConsumePrefix(&f, path) && absl::ConsumePrefix(&f, "(")) {
    const size_t close = f.find("): ");
    if (close != absl::string_view::npos) {
      return absl::StrCat("line ", f.substr(0, close), ": ",
                          f.substr(close + 3));
    }
  }
  return e.func;
}

// `node` (an opencv-matrix) as a cv::Mat, or why it is not one.
absl::StatusOr<cv::Mat> ReadMatrix(const cv::FileNode& node,
                                   const std::string& where) {
  // An opencv-matrix is a map with rows, cols, dt and data; checking them
  // first gives a clearer message than OpenCV's assertion.
  if (!node.isMap() || node["rows"].empty() || node["cols"].empty() ||
      node["dt"].empty() || node["data"].empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(where,
                     "is not an opencv-matrix (a map with rows, cols, "
                     "dt and data)"));
  }
  // OpenCV allocates rows x cols x channels before it reads `data`: a
  // small file declaring 10^9 rows took gigabytes (found by
  // fuzz/descriptor_file_fuzzer). So the declared size must match the
  // values the file holds, which bounds the matrix by the file's size.
  const cv::FileNode rows = node["rows"], cols = node["cols"], dt = node["dt"],
                     data = node["data"];
  if (!rows.isInt() || !cols.isInt() || !dt.isString() || !data.isSeq()) {
    return absl::InvalidArgumentError(absl::StrCat(
        where,
        "is not a valid opencv-matrix (rows and cols must be integers, dt a "
        "string, data a sequence)"));
  }
  const std::string type = dt.string();
  int channels = 1;
  if (!type.empty() && type[0] >= '1' && type[0] <= '4') {
    channels = type[0] - '0';
  }
  const int64_t declared =
      int64_t{static_cast<int>(rows)} * static_cast<int>(cols) * channels;
  if (static_cast<int>(rows) < 0 || static_cast<int>(cols) < 0 ||
      declared != static_cast<int64_t>(data.size())) {
    return absl::InvalidArgumentError(absl::StrCat(
        where, "is not a valid opencv-matrix (", static_cast<int>(rows),
        " rows x ", static_cast<int>(cols), " cols x ", channels,
        " channel(s) declared, data has ", data.size(),
        " values; is data rows x cols x channels values long?)"));
  }
  cv::Mat m;
  try {
    node >> m;
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, "is not a valid opencv-matrix (", e.err,
                     "; is data rows x cols x channels values long?)"));
  }
  if (m.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(where, "has no rows"));
  }
  if (m.dims != 2) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, "must be 2-dimensional, has ", m.dims));
  }
  return m;
}

absl::Status CheckFinite(const cv::Mat& m, const std::string& where) {
  if (!cv::checkRange(m, /*quiet=*/true)) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, "contains NaN or Inf"));
  }
  return absl::OkStatus();
}

// Fills `out` (descriptors, encoded as stored) from the `descriptors` node.
absl::Status ReadDescriptors(const cv::FileNode& node, const std::string& where,
                             v1::PackedDescriptors* out) {
  if (node.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, "has no descriptors (an N x D opencv-matrix)"));
  }
  const std::string what = absl::StrCat(where, "descriptors ");
  absl::StatusOr<cv::Mat> m = ReadMatrix(node, what);
  if (!m.ok()) return m.status();
  if (m->channels() != 1) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, "must have 1 channel (one descriptor per row), has ",
                     m->channels()));
  }
  if (m->cols > kMaxDimension) {
    return absl::InvalidArgumentError(absl::StrCat(
        what, "have ", m->cols, " columns, at most ", kMaxDimension));
  }
  cv::Mat values;
  switch (m->depth()) {
    case CV_8U:
      out->set_encoding(v1::PackedDescriptors::ENCODING_UINT8);
      values = *m;
      break;
    case CV_32F:
      out->set_encoding(v1::PackedDescriptors::ENCODING_FLOAT32);
      values = *m;
      break;
    case CV_64F:
      // What numpy writes by default; float32 is the wire's float type.
      out->set_encoding(v1::PackedDescriptors::ENCODING_FLOAT32);
      m->convertTo(values, CV_32F);
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat(what, "are ", DepthName(m->depth()),
                       "; want uint8 (dt u), float32 (dt f) or float64 "
                       "(dt d)"));
  }
  if (values.depth() == CV_32F) {
    if (absl::Status s = CheckFinite(values, what); !s.ok()) return s;
  }
  if (!values.isContinuous()) values = values.clone();
  out->set_dimension(values.cols);
  out->set_data(reinterpret_cast<const char*>(values.data),
                values.total() * values.elemSize());
  return absl::OkStatus();
}

// Fills out->keypoints from the optional `keypoints` node.
absl::Status ReadKeypoints(const cv::FileNode& node, const std::string& where,
                           int rows, v1::PackedDescriptors* out) {
  if (node.empty()) return absl::OkStatus();
  const std::string what = absl::StrCat(where, "keypoints ");
  absl::StatusOr<cv::Mat> m = ReadMatrix(node, what);
  if (!m.ok()) return m.status();
  cv::Mat xy = *m;
  // cv::Mat(std::vector<cv::Point2f>) is N x 1 with 2 channels.
  if (xy.channels() == 2 && xy.cols == 1) xy = xy.reshape(1);
  if (xy.channels() != 1 || xy.cols != 2) {
    return absl::InvalidArgumentError(
        absl::StrCat(what, "must be N x 2 (x, y pixels), are ", m->rows, " x ",
                     m->cols, " with ", m->channels(), " channel(s)"));
  }
  if (xy.rows != rows) {
    return absl::InvalidArgumentError(absl::StrCat(
        what, "have ", xy.rows, " rows for ", rows, " descriptors"));
  }
  cv::Mat f;
  xy.convertTo(f, CV_32F);
  if (absl::Status s = CheckFinite(f, what); !s.ok()) return s;
  if (!f.isContinuous()) f = f.clone();
  out->set_keypoints(reinterpret_cast<const char*>(f.data),
                     f.total() * f.elemSize());
  return absl::OkStatus();
}

// Frame `index` of `node`; `file_sensor` is the file's or the caller's
// default sensor.
absl::StatusOr<DescriptorFile::Frame> ReadFrame(
    const cv::FileNode& node, int64_t index, const std::string& file_sensor) {
  const std::string where = absl::StrCat("frame ", index, ": ");
  if (!node.isMap()) {
    return absl::InvalidArgumentError(
        absl::StrCat(where,
                     "is not a map of sensor, timestamp, keypoints, "
                     "descriptors, ..."));
  }
  if (absl::Status s = CheckKeys(node, FrameKeys(), where); !s.ok()) return s;
  DescriptorFile::Frame frame;
  frame.sensor_id = file_sensor;
  if (const cv::FileNode n = node["sensor"]; !n.empty()) {
    if (!n.isString() || n.string().empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "sensor must be a non-empty string"));
    }
    frame.sensor_id = n.string();
  }
  if (const cv::FileNode n = node["timestamp"]; !n.empty()) {
    const double t = IsNumber(n) ? static_cast<double>(n) : -1;
    // 9.2e12 s keeps the microseconds inside an int64.
    if (!IsNumber(n) || !std::isfinite(t) || t < 0 || t > 9.2e12) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "timestamp must be a number of seconds >= 0"));
    }
    frame.timestamp_us = std::llround(t * 1e6);
  }
  v1::Observation& obs = frame.observation;
  obs.set_sensor_id(frame.sensor_id);
  v1::PackedDescriptors* d = obs.mutable_descriptors();
  if (absl::Status s = ReadDescriptors(node["descriptors"], where, d);
      !s.ok()) {
    return s;
  }
  const int rows = static_cast<int>(
      d->data().size() / d->dimension() /
      (d->encoding() == v1::PackedDescriptors::ENCODING_UINT8 ? 1 : 4));
  if (absl::Status s = ReadKeypoints(node["keypoints"], where, rows, d);
      !s.ok()) {
    return s;
  }
  if (const cv::FileNode n = node["altitude"]; !n.empty()) {
    const double a = IsNumber(n) ? static_cast<double>(n) : -1;
    if (!IsNumber(n) || !std::isfinite(a) || a <= 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "altitude must be a number of metres > 0"));
    }
    obs.set_altitude_m(a);
  }
  if (const cv::FileNode n = node["pose_prior"]; !n.empty()) {
    double v[3] = {0, 0, 0};
    bool ok = false;
    if (n.isSeq()) {
      ok = n.size() == 3;
      for (int i = 0; ok && i < 3; ++i) {
        ok = IsNumber(n[i]) && std::isfinite(v[i] = static_cast<double>(n[i]));
      }
    } else if (n.isMap()) {
      // Python's cv2.FileStorage writes lists only as matrices
      // (fs.write("pose_prior", np.array([x, y, heading]))).
      absl::StatusOr<cv::Mat> m =
          ReadMatrix(n, absl::StrCat(where, "pose_prior "));
      if (!m.ok()) return m.status();
      cv::Mat d;
      m->convertTo(d, CV_64F);
      ok = d.channels() == 1 && d.total() == 3 && cv::checkRange(d, true);
      for (int i = 0; ok && i < 3; ++i) v[i] = d.at<double>(i);
    }
    if (!ok) {
      return absl::InvalidArgumentError(
          absl::StrCat(where,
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

// What makes OpenCV 4.6's parsers dereference a null pointer, found by
// fuzz/descriptor_file_fuzzer, or "" when the file's text (gunzipped when
// compressed: zlib reads plain files as they are) has none of it:
//  * a NUL byte anywhere (no YAML, JSON or XML text holds one);
//  * in XML (whatever the file's name), an attribute's `=` followed by
//    the end of the line or of the file (`<a b=` then a newline), which the
//    XML parser reads past;
// and what makes its YAML parser loop for ever:
//  * a line that starts with `---` and holds more than blanks (`---- x`
//    twice, or `--- ] s:e` and a later `10---`, were enough); OpenCV
//    writes the document marker `---` on a line of its own;
//  * a line without a `:` whose last non-blank character is a `-` right
//    after another non-blank one (` s: 2` then `abc-`); no key line, number
//    or sequence item OpenCV writes is one.
absl::StatusOr<std::string> ParserHazard(const std::string& path) {
  gzFile in = gzopen(path.c_str(), "rb");
  if (in == nullptr) {
    return absl::NotFoundError(absl::StrCat("cannot read ", path));
  }
  std::vector<char> buffer(1 << 16);
  int64_t offset = 0;
  // cv::FileStorage reads by content, whatever the name: XML is text
  // whose first non-blank character is '<'.
  bool xml = false, yaml = false, started = false;
  bool in_tag = false, after_equals = false;
  int64_t line = 1, column = 0;  // of `c`, 0-based column
  std::string line_start;        // the first 3 bytes of the line
  // Of the line so far: whether it has a ':', whether its last non-blank
  // byte is a '-' right after another non-blank one.
  bool line_colon = false, word_dash_last = false;
  char previous = '\n';
  int64_t equals_at = 0;
  std::string hazard;
  while (hazard.empty()) {
    const int n = gzread(in, buffer.data(), buffer.size());
    if (n <= 0) break;  // the end, or a corrupt stream OpenCV will report
    for (int i = 0; i < n && hazard.empty(); ++i) {
      const char c = buffer[i];
      if (!started && c != ' ' && c != '\t' && c != '\n' && c != '\r') {
        started = true;
        xml = c == '<';
        yaml = c != '<' && c != '{';
      }
      const bool blank = c == ' ' || c == '\t' || c == '\r';
      if (c == '\n') {
        if (yaml && word_dash_last && !line_colon && line_start != "---") {
          hazard = absl::StrCat("line ", line,
                                " has no `:` and ends in a word with a `-`");
          break;
        }
        line_colon = word_dash_last = false;
      } else if (c == ':') {
        line_colon = true;
      }
      if (!blank && c != '\n') {
        word_dash_last = c == '-' && previous != ' ' && previous != '\t' &&
                         previous != '\r' && previous != '\n';
      }
      previous = c;
      if (c == '\n') {
        ++line;
        column = 0;
        line_start.clear();
      } else if (column++ < 3) {
        line_start.push_back(c);
      } else if (yaml && line_start == "---" && c != ' ' && c != '\t' &&
                 c != '\r') {
        hazard = absl::StrCat("line ", line,
                              " starts with `---` and goes on (the YAML "
                              "document marker `---` stands alone)");
      }
      if (!hazard.empty()) {
        break;
      } else if (c == '\0') {
        hazard = absl::StrCat("a NUL byte at offset ", offset + i);
      } else if (!xml) {
        continue;
      } else if (after_equals) {
        if (c == '\n' || c == '\r') {
          hazard = absl::StrCat("an XML attribute without a value at offset ",
                                equals_at);
        } else if (c != ' ' && c != '\t') {
          after_equals = false;
        }
      } else if (c == '<') {
        in_tag = true;
      } else if (c == '>') {
        in_tag = false;
      } else if (c == '=' && in_tag) {
        after_equals = true;
        equals_at = offset + i;
      }
    }
    offset += n;
  }
  gzclose(in);
  if (hazard.empty() && after_equals) {
    hazard =
        absl::StrCat("an XML attribute without a value at offset ", equals_at);
  }
  return hazard;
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
    const std::string& path, const std::string& default_sensor) {
  // cv::FileStorage says only "false" for a missing file; tell the two
  // cases apart first.
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot read ", path));
  const std::string where = absl::StrCat(path, ": ");
  // OpenCV's own message for an empty file is an assertion ("buf").
  if (in.peek() == std::ifstream::traits_type::eof()) {
    return absl::InvalidArgumentError(absl::StrCat(where, "the file is empty"));
  }
  in.close();
  absl::StatusOr<std::string> hazard = ParserHazard(path);
  if (!hazard.ok()) return hazard.status();
  if (!hazard->empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, "not a valid OpenCV FileStorage file: ", *hazard));
  }
  DescriptorFile file;
  file.path_ = path;
  file.storage_ = std::make_unique<cv::FileStorage>();
  try {
    if (!file.storage_->open(path, cv::FileStorage::READ)) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "not an OpenCV FileStorage file"));
    }
    const cv::FileNode root = file.storage_->root();
    if (!root.isMap()) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, "the top level must be a map with `frames`"));
    }
    if (absl::Status s = CheckKeys(root, FileKeys(), where); !s.ok()) {
      return s;
    }
    file.default_sensor_ = default_sensor;
    if (const cv::FileNode n = root["sensor"]; !n.empty()) {
      if (!n.isString() || n.string().empty()) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, "sensor must be a non-empty string"));
      }
      file.default_sensor_ = n.string();
    }
    const cv::FileNode frames = root["frames"];
    if (!frames.isSeq() || frames.size() == 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          where, "needs `frames`, a non-empty sequence of frames"));
    }
    // FileNode::operator[](int) walks the sequence from its start; keep one
    // node per frame so Read(i) is O(1).
    file.frames_.reserve(frames.size());
    for (const cv::FileNode& f : frames) file.frames_.push_back(f);
    for (int64_t i = 0; i < file.size(); ++i) {
      absl::StatusOr<Frame> frame =
          ReadFrame(file.frames_[i], i, file.default_sensor_);
      if (!frame.ok()) {
        return absl::Status(frame.status().code(),
                            absl::StrCat(where, frame.status().message()));
      }
      if (frame->sensor_id.empty()) {
        return absl::InvalidArgumentError(
            absl::StrCat(where, "frame ", i, ": names no sensor"));
      }
      const int dim = frame->observation.descriptors().dimension();
      auto [it, added] = file.dimensions_.emplace(frame->sensor_id, dim);
      if (!added && it->second != dim) {
        return absl::InvalidArgumentError(absl::StrCat(
            where, "frame ", i, ": sensor '", frame->sensor_id, "' has ", dim,
            "-D descriptors, earlier frames ", it->second, "-D"));
      }
    }
  } catch (const cv::Exception& e) {
    // Syntax errors surface here (cv::FileStorage throws while parsing).
    return absl::InvalidArgumentError(absl::StrCat(
        where, "not a valid OpenCV FileStorage file: ", OpenCvReason(e, path)));
  } catch (const std::exception& e) {
    // OpenCV's parsers also let standard exceptions out (std::length_error,
    // std::bad_alloc) for some malformed files.
    return absl::InvalidArgumentError(
        absl::StrCat(where, "not a valid OpenCV FileStorage file: ", e.what()));
  }
  return file;
}

absl::StatusOr<DescriptorFile::Frame> DescriptorFile::Read(
    int64_t index) const {
  if (index < 0 || index >= size()) {
    return absl::OutOfRangeError(
        absl::StrCat("frame ", index, " of ", size(), " in ", path_));
  }
  try {
    return ReadFrame(frames_[index], index, default_sensor_);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(path_, ": frame ", index, ": ", OpenCvReason(e, path_)));
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat(path_, ": frame ", index, ": ", e.what()));
  }
}

}  // namespace topomap::client
