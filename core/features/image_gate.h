#ifndef TOPOMAP_CORE_FEATURES_IMAGE_GATE_H_
#define TOPOMAP_CORE_FEATURES_IMAGE_GATE_H_

#include <cstdint>
#include <opencv2/core.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"

namespace topomap::features {

// Limits applied to an encoded image BEFORE anything decodes it, so that a
// hostile or broken upload (a decompression bomb, a truncated file, a format
// we do not support) costs a few hundred bytes of header parsing, never a
// decode. Defaults suit camera frames of up to 4K.
struct ImageGateOptions {
  int min_width = 32;            // pixels, >= 1
  int min_height = 32;           // pixels, >= 1
  int max_width = 4096;          // pixels, >= min_width, <= 65535
  int max_height = 4096;         // pixels, >= min_height, <= 65535
  int64_t max_bytes = 16 << 20;  // encoded size limit, > 0 (16 MiB)

  // OK, or InvalidArgument naming the first bad field.
  absl::Status Validate() const;
};

enum class ImageFormat { kJpeg, kPng };

struct ImageInfo {
  ImageFormat format;
  int width;   // pixels, from the file's own header
  int height;  // pixels
};

// Identifies and sizes an encoded image from its header alone. Never decodes
// pixel data and never allocates in proportion to the declared size.
//
//  * PNG: the 8-byte signature, then the IHDR chunk, which must be first,
//    13 bytes long, carry a valid bit depth / colour type combination and a
//    correct CRC-32.
//  * JPEG: SOI (FFD8), then the marker segments are walked (fill bytes,
//    standalone markers RSTn/TEM, bounds-checked segment lengths) up to the
//    first SOFn frame header (baseline, progressive, lossless, arithmetic),
//    which gives the size; the file must end with EOI (FFD9). Trailing zero
//    bytes after EOI are tolerated (some encoders pad to a block size).
//
// Errors, all InvalidArgument and all starting with "image gate: ":
// options invalid; empty input; more than max_bytes; an unsupported format
// (named when recognised: TIFF, DICOM, WebP, GIF, BMP; otherwise the first
// bytes in hex); a malformed or truncated header; a JPEG without EOI; a width
// or height outside [min, max].
// Thread-safe (a pure function).
absl::StatusOr<ImageInfo> InspectImage(absl::Span<const uint8_t> bytes,
                                       const ImageGateOptions& options);

// InspectImage, then CheckImageData (image_data_check.h), then decodes to
// 8-bit grey (cv::IMREAD_GRAYSCALE). Only a file that passed both reaches
// the decoder.
// Decoder failures (an OpenCV exception, an empty result, a decoded size
// different from the header's) are InvalidArgument starting with
// "image decode: ". The returned Mat owns its pixels (CV_8UC1).
// Thread-safe.
absl::StatusOr<cv::Mat> DecodeGrayscale(absl::Span<const uint8_t> bytes,
                                        const ImageGateOptions& options);

}  // namespace topomap::features

#endif  // TOPOMAP_CORE_FEATURES_IMAGE_GATE_H_
