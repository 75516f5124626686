#include "core/engine/frame_digest.h"

#include <bit>
#include <cstring>

#include "core/common/xxhash64.h"

namespace topomap::engine {
namespace {

// Chains `bytes` into `h`, its length first, so that moving bytes from one
// field into the next changes the digest.
uint64_t Mix(uint64_t h, const void* bytes, size_t size) {
  const uint64_t n = size;
  uint8_t length[8];
  for (int i = 0; i < 8; ++i) length[i] = static_cast<uint8_t>(n >> (8 * i));
  h = XxHash64(length, sizeof(length), h);
  return XxHash64(bytes, size, h);
}

uint64_t MixInt(uint64_t h, int64_t v) {
  uint8_t b[8];
  for (int i = 0; i < 8; ++i) {
    b[i] = static_cast<uint8_t>(static_cast<uint64_t>(v) >> (8 * i));
  }
  return XxHash64(b, sizeof(b), h);
}

// Floats by their bits, little-endian, whatever the machine's order.
template <typename Matrix>
uint64_t MixFloats(uint64_t h, const Matrix& m) {
  h = MixInt(MixInt(h, m.rows()), m.cols());
  if constexpr (std::endian::native == std::endian::little) {
    return Mix(h, m.data(), static_cast<size_t>(m.size()) * 4);
  }
  std::vector<uint8_t> bytes(static_cast<size_t>(m.size()) * 4);
  const float* data = m.data();  // row-major, contiguous
  for (Eigen::Index i = 0; i < m.size(); ++i) {
    uint32_t bits;
    std::memcpy(&bits, &data[i], 4);
    for (int k = 0; k < 4; ++k) bytes[4 * i + k] = bits >> (8 * k);
  }
  return Mix(h, bytes.data(), bytes.size());
}

}  // namespace

uint64_t FrameDigest(const std::vector<SensorObservation>& observations) {
  uint64_t h = MixInt(0, static_cast<int64_t>(observations.size()));
  for (const SensorObservation& o : observations) {
    h = Mix(h, o.sensor.value().data(), o.sensor.value().size());
    h = Mix(h, o.image.data(), o.image.size());
    h = MixFloats(h, o.descriptors);
    h = MixFloats(h, o.keypoints);
    if (o.altitude_m.has_value()) {
      uint64_t bits;
      std::memcpy(&bits, &*o.altitude_m, 8);
      h = MixInt(MixInt(h, 1), static_cast<int64_t>(bits));
    } else {
      h = MixInt(h, 0);
    }
  }
  return h;
}

}  // namespace topomap::engine
