#include "storage/blob_codec.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "absl/strings/str_cat.h"
#include "core/common/status_macros.h"

namespace topomap::storage {
namespace {

static_assert(std::numeric_limits<float>::is_iec559 &&
              std::numeric_limits<double>::is_iec559);

// Writers and readers of little-endian scalars. On a little-endian host
// (every target we build for) the byte swap compiles away.
template <typename T>
T ToLittle(T v) {
  if constexpr (std::endian::native == std::endian::big) {
    auto bytes = std::bit_cast<std::array<uint8_t, sizeof(T)>>(v);
    std::reverse(bytes.begin(), bytes.end());
    return std::bit_cast<T>(bytes);
  }
  return v;
}

class Writer {
 public:
  template <typename T>
  void Put(T v) {
    v = ToLittle(v);
    const size_t at = out.size();
    out.resize(at + sizeof(T));
    std::memcpy(out.data() + at, &v, sizeof(T));
  }
  template <typename T>
  void PutArray(const T* data, size_t n) {
    const size_t at = out.size();
    out.resize(at + n * sizeof(T));
    if constexpr (std::endian::native == std::endian::little) {
      if (n > 0) std::memcpy(out.data() + at, data, n * sizeof(T));
    } else {
      for (size_t i = 0; i < n; ++i) {
        const T v = ToLittle(data[i]);
        std::memcpy(out.data() + at + i * sizeof(T), &v, sizeof(T));
      }
    }
  }
  void PutString(absl::string_view s) {
    Put<uint32_t>(static_cast<uint32_t>(s.size()));
    PutArray(reinterpret_cast<const uint8_t*>(s.data()), s.size());
  }
  Blob out;
};

class Reader {
 public:
  explicit Reader(absl::Span<const uint8_t> in) : in_(in) {}

  template <typename T>
  absl::Status Get(T& v) {
    TOPOMAP_RETURN_IF_ERROR(Need(sizeof(T)));
    std::memcpy(&v, in_.data() + pos_, sizeof(T));
    v = ToLittle(v);
    pos_ += sizeof(T);
    return absl::OkStatus();
  }
  template <typename T>
  absl::Status GetArray(T* data, size_t n) {
    if (n > in_.size() / sizeof(T)) return Truncated();
    TOPOMAP_RETURN_IF_ERROR(Need(n * sizeof(T)));
    if constexpr (std::endian::native == std::endian::little) {
      if (n > 0) std::memcpy(data, in_.data() + pos_, n * sizeof(T));
    } else {
      for (size_t i = 0; i < n; ++i) {
        std::memcpy(&data[i], in_.data() + pos_ + i * sizeof(T), sizeof(T));
        data[i] = ToLittle(data[i]);
      }
    }
    pos_ += n * sizeof(T);
    return absl::OkStatus();
  }
  absl::Status GetString(std::string& s) {
    uint32_t n = 0;
    TOPOMAP_RETURN_IF_ERROR(Get(n));
    TOPOMAP_RETURN_IF_ERROR(Need(n));
    s.assign(reinterpret_cast<const char*>(in_.data() + pos_), n);
    pos_ += n;
    return absl::OkStatus();
  }
  // Bytes not read yet.
  size_t remaining() const { return in_.size() - pos_; }
  // Truncated unless `count` items of at least `bytes_each` bytes can
  // still follow: checked before allocating what a header declares, so a
  // blob never costs more memory than a small multiple of its size.
  absl::Status CanHold(uint64_t count, size_t bytes_each) const {
    return count <= remaining() / bytes_each ? absl::OkStatus() : Truncated();
  }
  absl::Status ExpectEnd() const {
    if (pos_ != in_.size()) {
      return absl::DataLossError(absl::StrCat("blob has ", in_.size() - pos_,
                                              " unexpected trailing bytes"));
    }
    return absl::OkStatus();
  }

 private:
  absl::Status Need(size_t n) const {
    return n <= in_.size() - pos_ ? absl::OkStatus() : Truncated();
  }
  absl::Status Truncated() const {
    return absl::DataLossError(
        absl::StrCat("blob truncated at byte ", pos_, " of ", in_.size()));
  }
  absl::Span<const uint8_t> in_;
  size_t pos_ = 0;
};

constexpr uint8_t kFormatVersion = 1;
// Frame features and frame payloads: version 2 appends each frame's dense
// texture; version 1 blobs (without one) still decode.
constexpr uint8_t kTextureFormatVersion = 2;
constexpr uint8_t kUint8 = 0;
constexpr uint8_t kFloat32 = 1;

// Writes `n` values as bytes into `out` and returns whether each byte gives
// the same float bits back. One branch-free pass the compiler vectorises:
// this runs for every frame committed.
bool NarrowToUint8(const float* v, size_t n, uint8_t* out) {
  bool exact = true;
  for (size_t i = 0; i < n; ++i) {
    // NaN and negatives clamp to 0, then fail the comparison (or the sign
    // test, for -0).
    const float c = v[i] >= 0.0f ? (v[i] <= 255.0f ? v[i] : 255.0f) : 0.0f;
    const uint8_t b = static_cast<uint8_t>(static_cast<int>(c));
    out[i] = b;
    exact &= static_cast<float>(b) == v[i] && !std::signbit(v[i]);
  }
  return exact;
}

void PutDescriptors(Writer& w, const DescriptorMatrix& d) {
  const size_t header = w.out.size();
  w.Put<uint8_t>(kUint8);
  w.Put<uint32_t>(static_cast<uint32_t>(d.rows()));
  w.Put<uint32_t>(static_cast<uint32_t>(d.cols()));
  const size_t at = w.out.size();
  w.out.resize(at + d.size());
  if (!NarrowToUint8(d.data(), d.size(), w.out.data() + at)) {
    w.out.resize(at);
    w.out[header] = kFloat32;
    w.PutArray(d.data(), d.size());
  }
}

absl::Status GetDescriptors(Reader& r, DescriptorMatrix& d) {
  uint8_t format = 0;
  uint32_t rows = 0, cols = 0;
  TOPOMAP_RETURN_IF_ERROR(r.Get(format));
  TOPOMAP_RETURN_IF_ERROR(r.Get(rows));
  TOPOMAP_RETURN_IF_ERROR(r.Get(cols));
  const uint64_t n = static_cast<uint64_t>(rows) * cols;
  // The length before allocating what the header claims (a 23-byte blob
  // declaring 2^28 rows took 2 GB: fuzz/blob_codec_fuzzer).
  if (format == kUint8) {
    TOPOMAP_RETURN_IF_ERROR(r.CanHold(n, 1));
    std::vector<uint8_t> bytes(n);
    TOPOMAP_RETURN_IF_ERROR(r.GetArray(bytes.data(), n));
    d.resize(rows, cols);
    float* dst = d.data();
    for (uint64_t i = 0; i < n; ++i) dst[i] = static_cast<float>(bytes[i]);
    return absl::OkStatus();
  }
  if (format != kFloat32) {
    return absl::DataLossError(
        absl::StrCat("unknown descriptor format ", format));
  }
  TOPOMAP_RETURN_IF_ERROR(r.CanHold(n, sizeof(float)));
  DescriptorMatrix m(rows, cols);
  TOPOMAP_RETURN_IF_ERROR(r.GetArray(m.data(), n));
  d = std::move(m);
  return absl::OkStatus();
}

void PutKeypoints(Writer& w, const KeypointMatrix& k) {
  w.Put<uint32_t>(static_cast<uint32_t>(k.rows()));
  w.PutArray(k.data(), k.size());
}

absl::Status GetKeypoints(Reader& r, KeypointMatrix& k) {
  uint32_t rows = 0;
  TOPOMAP_RETURN_IF_ERROR(r.Get(rows));
  TOPOMAP_RETURN_IF_ERROR(r.CanHold(rows, 2 * sizeof(float)));
  KeypointMatrix m(rows, 2);
  TOPOMAP_RETURN_IF_ERROR(r.GetArray(m.data(), m.size()));
  k = std::move(m);
  return absl::OkStatus();
}

// A texture: factor (u8, 0 = none), width and height (u16), then the int8
// pixels row by row.
void PutTexture(Writer& w, const features::DenseTexture& t) {
  if (t.empty()) {
    w.Put<uint8_t>(0);
    return;
  }
  w.Put<uint8_t>(static_cast<uint8_t>(t.factor));
  w.Put<uint16_t>(static_cast<uint16_t>(t.image.cols));
  w.Put<uint16_t>(static_cast<uint16_t>(t.image.rows));
  for (int y = 0; y < t.image.rows; ++y) {
    w.PutArray(t.image.ptr<int8_t>(y), static_cast<size_t>(t.image.cols));
  }
}

absl::Status GetTexture(Reader& r, features::DenseTexture& t) {
  uint8_t factor = 0;
  TOPOMAP_RETURN_IF_ERROR(r.Get(factor));
  t = features::DenseTexture();
  if (factor == 0) return absl::OkStatus();
  uint16_t width = 0, height = 0;
  TOPOMAP_RETURN_IF_ERROR(r.Get(width));
  TOPOMAP_RETURN_IF_ERROR(r.Get(height));
  if (width == 0 || height == 0) {
    return absl::DataLossError(
        absl::StrCat("texture of ", width, "x", height, " pixels"));
  }
  TOPOMAP_RETURN_IF_ERROR(r.CanHold(uint64_t{width} * height, 1));
  cv::Mat image(height, width, CV_8SC1);
  for (int y = 0; y < height; ++y) {
    TOPOMAP_RETURN_IF_ERROR(r.GetArray(image.ptr<int8_t>(y), width));
  }
  t.factor = factor;
  t.image = std::move(image);
  return absl::OkStatus();
}

// The version of a blob that may be 1 or kTextureFormatVersion.
absl::StatusOr<uint8_t> GetTextureVersion(Reader& r) {
  uint8_t version = 0;
  TOPOMAP_RETURN_IF_ERROR(r.Get(version));
  if (version != kFormatVersion && version != kTextureFormatVersion) {
    return absl::DataLossError(
        absl::StrCat("unknown blob format version ", version));
  }
  return version;
}

absl::Status CheckVersion(Reader& r) {
  uint8_t version = 0;
  TOPOMAP_RETURN_IF_ERROR(r.Get(version));
  if (version != kFormatVersion) {
    return absl::DataLossError(
        absl::StrCat("unknown blob format version ", version));
  }
  return absl::OkStatus();
}

template <typename T>
Blob EncodeArray(absl::Span<const T> values) {
  Writer w;
  w.PutArray(values.data(), values.size());
  return std::move(w.out);
}

template <typename T>
absl::StatusOr<std::vector<T>> DecodeArray(absl::Span<const uint8_t> blob) {
  if (blob.size() % sizeof(T) != 0) {
    return absl::DataLossError(absl::StrCat("array blob of ", blob.size(),
                                            " bytes is not a multiple of ",
                                            sizeof(T)));
  }
  std::vector<T> out(blob.size() / sizeof(T));
  Reader r(blob);
  TOPOMAP_RETURN_IF_ERROR(r.GetArray(out.data(), out.size()));
  return out;
}

}  // namespace

Blob EncodeFloats(absl::Span<const float> values) {
  return EncodeArray(values);
}
absl::StatusOr<std::vector<float>> DecodeFloats(
    absl::Span<const uint8_t> blob) {
  return DecodeArray<float>(blob);
}
absl::Status DecodeFloatsInto(absl::Span<const uint8_t> blob,
                              absl::Span<float> out) {
  if (blob.size() != out.size() * sizeof(float)) {
    return absl::DataLossError(absl::StrCat("float blob of ", blob.size(),
                                            " bytes, expected ",
                                            out.size() * sizeof(float)));
  }
  Reader r(blob);
  return r.GetArray(out.data(), out.size());
}
Blob EncodeInt64s(absl::Span<const int64_t> values) {
  return EncodeArray(values);
}
absl::StatusOr<std::vector<int64_t>> DecodeInt64s(
    absl::Span<const uint8_t> blob) {
  return DecodeArray<int64_t>(blob);
}
Blob EncodeInt32s(absl::Span<const int> values) {
  static_assert(sizeof(int) == 4);
  return EncodeArray(values);
}
absl::StatusOr<std::vector<int>> DecodeInt32s(absl::Span<const uint8_t> blob) {
  return DecodeArray<int>(blob);
}
Blob EncodeDoubles(absl::Span<const double> values) {
  return EncodeArray(values);
}
absl::StatusOr<std::vector<double>> DecodeDoubles(
    absl::Span<const uint8_t> blob) {
  return DecodeArray<double>(blob);
}

bool FitsUint8(const DescriptorMatrix& descriptors) {
  std::vector<uint8_t> scratch(descriptors.size());
  return NarrowToUint8(descriptors.data(), descriptors.size(), scratch.data());
}

Blob EncodeFrameFeatures(const features::FrameFeatures& f) {
  Writer w;
  w.Put(kTextureFormatVersion);
  w.Put<int32_t>(f.image_width);
  w.Put<int32_t>(f.image_height);
  PutKeypoints(w, f.keypoints);
  PutDescriptors(w, f.descriptors);
  w.Put<uint32_t>(static_cast<uint32_t>(f.scales.size()));
  w.PutArray(f.scales.data(), f.scales.size());
  PutTexture(w, f.texture);
  return std::move(w.out);
}

absl::StatusOr<features::FrameFeatures> DecodeFrameFeatures(
    absl::Span<const uint8_t> blob) {
  Reader r(blob);
  features::FrameFeatures f;
  TOPOMAP_ASSIGN_OR_RETURN(const uint8_t version, GetTextureVersion(r));
  int32_t width = 0, height = 0;
  TOPOMAP_RETURN_IF_ERROR(r.Get(width));
  TOPOMAP_RETURN_IF_ERROR(r.Get(height));
  f.image_width = width;
  f.image_height = height;
  TOPOMAP_RETURN_IF_ERROR(GetKeypoints(r, f.keypoints));
  TOPOMAP_RETURN_IF_ERROR(GetDescriptors(r, f.descriptors));
  uint32_t scales = 0;
  TOPOMAP_RETURN_IF_ERROR(r.Get(scales));
  TOPOMAP_RETURN_IF_ERROR(r.CanHold(scales, sizeof(float)));
  f.scales.resize(scales);
  TOPOMAP_RETURN_IF_ERROR(r.GetArray(f.scales.data(), scales));
  if (version == kTextureFormatVersion) {
    TOPOMAP_RETURN_IF_ERROR(GetTexture(r, f.texture));
  }
  TOPOMAP_RETURN_IF_ERROR(r.ExpectEnd());
  return f;
}

Blob EncodeTexture(const features::DenseTexture& texture) {
  Writer w;
  w.Put(kTextureFormatVersion);
  PutTexture(w, texture);
  return std::move(w.out);
}

absl::StatusOr<features::DenseTexture> DecodeTexture(
    absl::Span<const uint8_t> blob) {
  Reader r(blob);
  uint8_t version = 0;
  TOPOMAP_RETURN_IF_ERROR(r.Get(version));
  if (version != kTextureFormatVersion) {
    return absl::DataLossError(
        absl::StrCat("unknown texture blob format version ", version));
  }
  features::DenseTexture t;
  TOPOMAP_RETURN_IF_ERROR(GetTexture(r, t));
  TOPOMAP_RETURN_IF_ERROR(r.ExpectEnd());
  return t;
}

absl::StatusOr<Blob> EncodeFramePayload(
    absl::Span<const engine::SensorObservation> observations,
    absl::Span<const engine::Perception> perceptions) {
  if (observations.size() != perceptions.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("frame has ", observations.size(), " observations but ",
                     perceptions.size(), " perceptions"));
  }
  Writer w;
  w.Put(kTextureFormatVersion);
  w.Put<uint32_t>(static_cast<uint32_t>(perceptions.size()));
  for (size_t i = 0; i < perceptions.size(); ++i) {
    const engine::Perception& p = perceptions[i];
    w.PutString(p.sensor.value());
    const std::optional<double>& altitude = observations[i].altitude_m;
    w.Put<uint8_t>(altitude.has_value() ? 1 : 0);
    w.Put<double>(altitude.value_or(0.0));
    PutDescriptors(w, p.features.descriptors);
    if (p.has_keypoints) {
      PutKeypoints(w, p.features.keypoints);
    } else {
      PutKeypoints(w, KeypointMatrix());
    }
    PutTexture(w, p.features.texture);
  }
  return std::move(w.out);
}

absl::StatusOr<std::vector<engine::SensorObservation>> DecodeFramePayload(
    absl::Span<const uint8_t> blob) {
  Reader r(blob);
  TOPOMAP_ASSIGN_OR_RETURN(const uint8_t version, GetTextureVersion(r));
  uint32_t count = 0;
  TOPOMAP_RETURN_IF_ERROR(r.Get(count));
  // An observation takes at least its fixed fields: sensor length (4),
  // altitude (1 + 8), descriptor header (9), keypoint rows (4).
  TOPOMAP_RETURN_IF_ERROR(r.CanHold(count, 26));
  std::vector<engine::SensorObservation> out(count);
  for (engine::SensorObservation& obs : out) {
    std::string sensor;
    TOPOMAP_RETURN_IF_ERROR(r.GetString(sensor));
    obs.sensor = SensorId(std::move(sensor));
    uint8_t has_altitude = 0;
    double altitude = 0.0;
    TOPOMAP_RETURN_IF_ERROR(r.Get(has_altitude));
    TOPOMAP_RETURN_IF_ERROR(r.Get(altitude));
    if (has_altitude != 0) obs.altitude_m = altitude;
    TOPOMAP_RETURN_IF_ERROR(GetDescriptors(r, obs.descriptors));
    TOPOMAP_RETURN_IF_ERROR(GetKeypoints(r, obs.keypoints));
    if (version == kTextureFormatVersion) {
      TOPOMAP_RETURN_IF_ERROR(GetTexture(r, obs.texture));
    }
  }
  TOPOMAP_RETURN_IF_ERROR(r.ExpectEnd());
  return out;
}

Blob EncodeGlobalCandidates(const engine::GlobalCandidates& candidates) {
  std::vector<int64_t> flat;
  flat.push_back(static_cast<int64_t>(candidates.cells.size()));
  for (const std::vector<NodeId>& cells : candidates.cells) {
    flat.push_back(static_cast<int64_t>(cells.size()));
    for (NodeId n : cells) flat.push_back(n.value());
  }
  return EncodeInt64s(flat);
}

absl::StatusOr<engine::GlobalCandidates> DecodeGlobalCandidates(
    absl::Span<const uint8_t> blob) {
  TOPOMAP_ASSIGN_OR_RETURN(const std::vector<int64_t> flat, DecodeInt64s(blob));
  auto bad = [] {
    return absl::DataLossError("global candidates do not parse");
  };
  size_t at = 0;
  if (flat.empty() || flat[0] < 0) return bad();
  const int64_t observations = flat[at++];
  engine::GlobalCandidates out;
  for (int64_t i = 0; i < observations; ++i) {
    if (at >= flat.size()) return bad();
    const int64_t count = flat[at++];
    if (count < 0 || static_cast<uint64_t>(count) > flat.size() - at) {
      return bad();
    }
    std::vector<NodeId>& cells = out.cells.emplace_back();
    cells.reserve(static_cast<size_t>(count));
    for (int64_t j = 0; j < count; ++j) cells.emplace_back(flat[at++]);
  }
  if (at != flat.size()) return bad();
  return out;
}

bool PositionChunk::empty() const {
  return std::find(present.begin(), present.end(), 1) == present.end();
}

Blob EncodePositionChunk(const PositionChunk& chunk) {
  Writer w;
  w.Put(kFormatVersion);
  w.Put<uint32_t>(kPositionChunkCells);
  std::array<uint8_t, kPositionChunkCells / 8> bitmap{};
  size_t count = 0;
  for (int i = 0; i < kPositionChunkCells; ++i) {
    if (chunk.present[i] == 0) continue;
    bitmap[i / 8] |= static_cast<uint8_t>(1u << (i % 8));
    ++count;
  }
  w.PutArray(bitmap.data(), bitmap.size());
  w.out.reserve(w.out.size() + count * 2 * sizeof(double));
  for (int i = 0; i < kPositionChunkCells; ++i) {
    if (chunk.present[i] != 0) w.PutArray(&chunk.xy[2 * i], 2);
  }
  return std::move(w.out);
}

absl::StatusOr<PositionChunk> DecodePositionChunk(
    absl::Span<const uint8_t> blob) {
  Reader r(blob);
  TOPOMAP_RETURN_IF_ERROR(CheckVersion(r));
  uint32_t slots = 0;
  TOPOMAP_RETURN_IF_ERROR(r.Get(slots));
  if (slots != kPositionChunkCells) {
    return absl::DataLossError(absl::StrCat(
        "position chunk of ", slots, " cells, expected ", kPositionChunkCells));
  }
  std::array<uint8_t, kPositionChunkCells / 8> bitmap{};
  TOPOMAP_RETURN_IF_ERROR(r.GetArray(bitmap.data(), bitmap.size()));
  PositionChunk chunk;
  for (int i = 0; i < kPositionChunkCells; ++i) {
    if ((bitmap[i / 8] >> (i % 8) & 1) == 0) continue;
    chunk.present[i] = 1;
    TOPOMAP_RETURN_IF_ERROR(r.GetArray(&chunk.xy[2 * i], 2));
  }
  TOPOMAP_RETURN_IF_ERROR(r.ExpectEnd());
  return chunk;
}

}  // namespace topomap::storage
