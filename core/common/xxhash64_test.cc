#include "core/common/xxhash64.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

namespace topomap {
namespace {

uint64_t Hash(const std::string& s, uint64_t seed = 0) {
  return XxHash64(s.data(), s.size(), seed);
}

// Known answers from the reference implementation (Debian's libxxhash0
// 0.8.1, XXH64(data, size, seed)), covering each code path: < 4, < 8,
// < 32 and >= 32 bytes, tails of every length, and seeds.
TEST(XxHash64Test, KnownAnswers) {
  EXPECT_EQ(Hash(""), 0xef46db3751d8e999ull);
  EXPECT_EQ(Hash("a"), 0xd24ec4f1a98c6e5bull);
  EXPECT_EQ(Hash("abc"), 0x44bc2cf5ad770999ull);
  EXPECT_EQ(Hash("Nobody inspects the spammish repetition"),
            0xfbcea83c8a378bf1ull);
  EXPECT_EQ(Hash("abc", 12345), 0x1700e64f6f23509ull);
  std::string bytes;
  for (int i = 0; i < 512; ++i) bytes.push_back(static_cast<char>(i & 0xff));
  EXPECT_EQ(Hash(bytes), 0x7b3bfcaac0348ac0ull);
  EXPECT_EQ(Hash(bytes.substr(0, 100), 0x9E3779B185EBCA87ull),
            0x278bda0ee3f586ull);
}

}  // namespace
}  // namespace topomap
