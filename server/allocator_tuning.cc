#include "server/allocator_tuning.h"

#include <malloc.h>

namespace topomap::server {

void TuneAllocator() {
  // Blocks below 64 MiB come from the heap, and up to 256 MiB of free heap
  // top is kept rather than trimmed. Both bound, not grow, the footprint:
  // a server's working set is the maps, which dwarf these buffers.
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
}

}  // namespace topomap::server
