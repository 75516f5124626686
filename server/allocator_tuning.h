#ifndef TOPOMAP_SERVER_ALLOCATOR_TUNING_H_
#define TOPOMAP_SERVER_ALLOCATOR_TUNING_H_

namespace topomap::server {

// Keeps glibc malloc from returning SIFT's per-frame image pyramids (several
// MiB each) to the kernel after every frame: with the default dynamic mmap
// threshold each frame paid fresh mmaps and page faults. Measured with
// bench/server_bench (320 x 240 JPEG, 2 cores): one vehicle through gRPC
// 23.7 -> 34.0 frames/s, the engine in-process 27.6 -> 40.5 frames/s.
// Call once at the start of main, before any thread starts.
void TuneAllocator();

}  // namespace topomap::server

#endif  // TOPOMAP_SERVER_ALLOCATOR_TUNING_H_
