#ifndef TOPOMAP_CORE_FEATURES_IMAGE_DATA_CHECK_H_
#define TOPOMAP_CORE_FEATURES_IMAGE_DATA_CHECK_H_

#include <cstddef>
#include <cstdint>

#include "absl/status/status.h"
#include "absl/types/span.h"
#include "core/features/image_gate.h"

namespace topomap::features {

// Checks that the data after the header is all there, more cheaply than a
// full decode (issue 14 item 11: half a JPEG with its end-of-image marker
// put back passed the gate, and OpenCV decoded it with its lower half
// grey, which then trained the map).
//
//  * JPEG: libjpeg reads every scan's entropy-coded data at 1/8 scale
//    (Huffman/arithmetic decoding of every block, almost no inverse DCT);
//    a premature end of data, a marker inside a scan, a bad Huffman or
//    arithmetic code or a broken progression is an error. It costs about
//    0.4 of the DecodeGrayscale that now includes it (bench/features_bench
//    BM_JpegDataCheck, CPU time, 2026-12-21: 91 of 242 us for a 320 x 240
//    frame, 1.2 of 2.8 ms at 1280 x 960, 7.5 of 19.4 ms at 4096 x 3072),
//    against ~27 ms of SIFT for the 320 x 240 frame.
//  * PNG: every chunk is walked (bounds-checked lengths, CRC-32 of each),
//    at least one IDAT, ending with IEND. This catches a file cut in the
//    middle of a chunk with IEND appended, not one cut exactly between two
//    IDAT chunks (that would need inflating, which costs as much as the
//    decode itself).
//
// `info` is InspectImage's answer for the same bytes. Errors are
// InvalidArgument starting with "image data: ". Thread-safe.
absl::Status CheckImageData(absl::Span<const uint8_t> bytes,
                            const ImageInfo& info);

// CRC-32 as PNG defines it (ISO 3309 / ITU-T V.42, reflected 0xEDB88320),
// for the gate's IHDR check and the chunk walk above.
uint32_t PngCrc32(const uint8_t* data, size_t n);

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_IMAGE_DATA_CHECK_H_
