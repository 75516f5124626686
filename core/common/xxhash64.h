#ifndef TOPOMAP_CORE_COMMON_XXHASH64_H_
#define TOPOMAP_CORE_COMMON_XXHASH64_H_

#include <cstddef>
#include <cstdint>
#include <cstring>

namespace topomap {

// XXH64 (Yann Collet's xxHash, 64-bit variant, as specified in
// xxhash/doc/xxhash_spec.md): a fast non-cryptographic hash, here to tell a
// resent frame from a different frame under the same sequence number. Not
// for anything an attacker must not be able to collide on purpose: a client
// that wants to overwrite its own frame gains nothing by it.
//
// Gives the same values as the reference implementation (libxxhash's
// XXH64(data, size, seed)) on little- and big-endian machines:
// xxhash64_test checks known answers. Thread-safe (a pure function).
inline uint64_t XxHash64(const void* data, size_t size, uint64_t seed = 0) {
  constexpr uint64_t kP1 = 0x9E3779B185EBCA87ull;
  constexpr uint64_t kP2 = 0xC2B2AE3D27D4EB4Full;
  constexpr uint64_t kP3 = 0x165667B19E3779F9ull;
  constexpr uint64_t kP4 = 0x85EBCA77C2B2AE63ull;
  constexpr uint64_t kP5 = 0x27D4EB2F165667C5ull;
  auto rotl = [](uint64_t x, int r) { return (x << r) | (x >> (64 - r)); };
  auto read64 = [](const uint8_t* p) {
    uint64_t v = 0;
    for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];  // little-endian
    return v;
  };
  auto read32 = [](const uint8_t* p) {
    return uint64_t{p[0]} | uint64_t{p[1]} << 8 | uint64_t{p[2]} << 16 |
           uint64_t{p[3]} << 24;
  };
  auto round = [&](uint64_t acc, uint64_t input) {
    acc += input * kP2;
    return rotl(acc, 31) * kP1;
  };
  auto merge = [&](uint64_t acc, uint64_t v) {
    acc ^= round(0, v);
    return acc * kP1 + kP4;
  };
  const uint8_t* p = static_cast<const uint8_t*>(data);
  const uint8_t* const end = p + size;
  uint64_t h;
  if (size >= 32) {
    uint64_t v1 = seed + kP1 + kP2, v2 = seed + kP2, v3 = seed, v4 = seed - kP1;
    for (; end - p >= 32; p += 32) {
      v1 = round(v1, read64(p));
      v2 = round(v2, read64(p + 8));
      v3 = round(v3, read64(p + 16));
      v4 = round(v4, read64(p + 24));
    }
    h = rotl(v1, 1) + rotl(v2, 7) + rotl(v3, 12) + rotl(v4, 18);
    h = merge(merge(merge(merge(h, v1), v2), v3), v4);
  } else {
    h = seed + kP5;
  }
  h += static_cast<uint64_t>(size);
  for (; end - p >= 8; p += 8) {
    h ^= round(0, read64(p));
    h = rotl(h, 27) * kP1 + kP4;
  }
  if (end - p >= 4) {
    h ^= read32(p) * kP1;
    h = rotl(h, 23) * kP2 + kP3;
    p += 4;
  }
  for (; p < end; ++p) {
    h ^= *p * kP5;
    h = rotl(h, 11) * kP1;
  }
  h ^= h >> 33;
  h *= kP2;
  h ^= h >> 29;
  h *= kP3;
  h ^= h >> 32;
  return h;
}

}  // namespace topomap

#endif  // TOPOMAP_CORE_COMMON_XXHASH64_H_
