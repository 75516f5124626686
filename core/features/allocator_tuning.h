#ifndef TOPOMAP_CORE_FEATURES_ALLOCATOR_TUNING_H_
#define TOPOMAP_CORE_FEATURES_ALLOCATOR_TUNING_H_

namespace topomap::features {

// The malloc settings the front end is measured and run with, for every
// process that runs it: topomapd (server/main.cc) and the
// benchmarks that time it, so that both see the same allocator.
//
// Blocks below 64 MiB come from the heap, and up to 256 MiB of free heap top
// is kept rather than trimmed. SIFT allocates several MiB of image pyramid
// per frame, and the GEMMs of matching and of the GCS search MiB-sized
// tiles; with glibc's default dynamic thresholds some of these were fresh
// mmap'd pages every frame, and the page faults cost tens of percent of a
// SIFT call (bench/features_bench.cc, bench/server_bench.cc: +40% frames/s).
// Both settings bound, not grow, the footprint: a server's working set is
// its maps, which dwarf these buffers.
//
// Call once at the start of main (or from a static initialiser), before
// any thread starts. Returns false where the C library is not glibc or
// rejects a setting (nothing else changes then).
bool TuneAllocatorForFrames();

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_ALLOCATOR_TUNING_H_
