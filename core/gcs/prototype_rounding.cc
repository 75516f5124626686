#include "core/gcs/prototype_rounding.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace topomap::gcs {
namespace {

// SplitMix64's finaliser: a well-mixed 64-bit function of its input.
uint64_t Mix(uint64_t z) {
  z += 0x9e3779b97f4a7c15ull;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

// A deterministic number in [0, 1) from the cell, component and value.
float Dither(uint64_t key, int j, float v) {
  uint32_t bits;
  std::memcpy(&bits, &v, sizeof(bits));
  const uint64_t h =
      Mix(Mix(key) ^
          (static_cast<uint64_t>(static_cast<uint32_t>(j)) << 32 | bits));
  return static_cast<float>(h >> 40) * (1.0f / 16777216.0f);  // 24 bits
}

// floor(v / step + u) * step, u = 0.5 (nearest) or the dither. The step is
// a power of two, so the division and the product are exact.
float RoundToStep(float v, float step, PrototypeRounding rounding, uint64_t key,
                  int j) {
  const float q = v / step;
  const float fl = std::floor(q);
  if (q == fl) return v;  // on the grid already
  const float u =
      rounding == PrototypeRounding::kNearest ? 0.5f : Dither(key, j, v);
  return (q - fl >= 1.0f - u ? fl + 1.0f : fl) * step;
}

constexpr float kHalfMax = 65504.0f;
constexpr float kHalfMinNormal = 6.103515625e-05f;  // 2^-14

}  // namespace

float RoundValue(PrototypePrecision precision, PrototypeRounding rounding,
                 uint64_t key, int j, float v) {
  if (std::isnan(v)) return v;
  switch (precision) {
    case PrototypePrecision::kFloat32:
      return v;
    case PrototypePrecision::kUint8:
      return RoundToStep(std::clamp(v, 0.0f, 255.0f), 1.0f, rounding, key, j);
    case PrototypePrecision::kFloat16: {
      const float a = std::fabs(v);
      if (a >= kHalfMax) return std::copysign(kHalfMax, v);
      // Spacing of binary16 around a: 2^(e - 11) for a in [2^(e-1), 2^e),
      // 2^-24 below the normal range.
      int e = 0;
      std::frexp(a, &e);
      const float step =
          a < kHalfMinNormal ? std::ldexp(1.0f, -24) : std::ldexp(1.0f, e - 11);
      const float r = RoundToStep(a, step, rounding, key, j);
      return std::copysign(std::min(r, kHalfMax), v);
    }
  }
  return v;
}

void RoundPrototype(PrototypePrecision precision, PrototypeRounding rounding,
                    uint64_t key, float* w, int n) {
  if (precision == PrototypePrecision::kFloat32) return;
  for (int j = 0; j < n; ++j)
    w[j] = RoundValue(precision, rounding, key, j, w[j]);
}

int BytesPerComponent(PrototypePrecision precision) {
  switch (precision) {
    case PrototypePrecision::kFloat16:
      return 2;
    case PrototypePrecision::kUint8:
      return 1;
    case PrototypePrecision::kFloat32:
      break;
  }
  return 4;
}

}  // namespace topomap::gcs
