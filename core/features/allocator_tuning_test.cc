#include "core/features/allocator_tuning.h"

#include <gtest/gtest.h>

#include <cstdlib>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace topomap::features {
namespace {

#if defined(__GLIBC__)
// glibc's dynamic mmap threshold never rises above 32 MiB, so by default a
// 48 MiB block is always mmap'd (and unmapped on free); tuned, it comes from
// the heap.
TEST(AllocatorTuningTest, LargeBlocksComeFromTheHeap) {
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "the sanitizer's allocator replaces glibc's malloc";
#endif
  ASSERT_TRUE(TuneAllocatorForFrames());
  const size_t mmapped_before = mallinfo2().hblks;
  // volatile: the compiler may not elide the allocation.
  char* volatile block = static_cast<char*>(std::malloc(48 << 20));
  ASSERT_NE(block, nullptr);
  block[0] = 1;
  EXPECT_EQ(mallinfo2().hblks, mmapped_before);
  std::free(block);
}
#endif

}  // namespace
}  // namespace topomap::features
