#include "core/features/image_gate.h"

#include <array>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/string_view.h"
#include "core/features/image_data_check.h"

namespace topomap::features {
namespace {

constexpr uint8_t kPngSignature[8] = {0x89, 'P',  'N',  'G',
                                      '\r', '\n', 0x1A, '\n'};

absl::Status GateError(absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat("image gate: ", what));
}

uint32_t Be16(const uint8_t* p) { return (uint32_t{p[0]} << 8) | p[1]; }
uint32_t Be32(const uint8_t* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) |
         (uint32_t{p[2]} << 8) | p[3];
}

bool StartsWith(absl::Span<const uint8_t> b, absl::string_view magic,
                size_t offset = 0) {
  if (b.size() < offset + magic.size()) return false;
  for (size_t i = 0; i < magic.size(); ++i) {
    if (b[offset + i] != static_cast<uint8_t>(magic[i])) return false;
  }
  return true;
}

// Names formats we refuse, so the caller's error says what it sent.
std::string DescribeUnsupported(absl::Span<const uint8_t> b) {
  if (StartsWith(b, "II*\0") || StartsWith(b, absl::string_view("MM\0*", 4))) {
    return "TIFF";
  }
  if (StartsWith(b, "DICM", 128)) return "DICOM";
  if (StartsWith(b, "RIFF") && StartsWith(b, "WEBP", 8)) return "WebP";
  if (StartsWith(b, "GIF87a") || StartsWith(b, "GIF89a")) return "GIF";
  if (StartsWith(b, "BM")) return "BMP";
  std::string hex;
  for (size_t i = 0; i < b.size() && i < 8; ++i) {
    absl::StrAppendFormat(&hex, "%02x", b[i]);
  }
  return absl::StrCat("unrecognised data (first bytes 0x", hex, ")");
}

absl::StatusOr<ImageInfo> InspectPng(absl::Span<const uint8_t> b) {
  // signature(8) + length(4) + "IHDR"(4) + data(13) + crc(4)
  if (b.size() < 33) {
    return GateError(absl::StrCat("PNG truncated: ", b.size(),
                                  " bytes, the header needs 33"));
  }
  const uint8_t* chunk = b.data() + 8;
  const uint32_t length = Be32(chunk);
  if (length != 13 || !StartsWith(b, "IHDR", 12)) {
    return GateError(absl::StrCat(
        "PNG corrupt: first chunk must be a 13-byte IHDR, got length ",
        length));
  }
  const uint8_t* ihdr = chunk + 8;
  const uint32_t crc = Be32(ihdr + 13);
  if (PngCrc32(chunk + 4, 17) != crc)
    return GateError("PNG corrupt: IHDR CRC mismatch");
  const uint32_t width = Be32(ihdr), height = Be32(ihdr + 4);
  const int depth = ihdr[8], colour = ihdr[9];
  // PNG spec table 11.1: allowed bit depths per colour type.
  bool valid = false;
  switch (colour) {
    case 0:
      valid =
          depth == 1 || depth == 2 || depth == 4 || depth == 8 || depth == 16;
      break;
    case 3:
      valid = depth == 1 || depth == 2 || depth == 4 || depth == 8;
      break;
    case 2:
    case 4:
    case 6:
      valid = depth == 8 || depth == 16;
      break;
    default:
      valid = false;
  }
  if (!valid || ihdr[10] != 0 || ihdr[11] != 0 || ihdr[12] > 1) {
    return GateError(absl::StrCat("PNG corrupt IHDR: bit depth ", depth,
                                  ", colour type ", colour, ", compression ",
                                  ihdr[10], ", filter ", ihdr[11],
                                  ", interlace ", ihdr[12]));
  }
  if (width == 0 || height == 0 || width > 0x7FFFFFFFu ||
      height > 0x7FFFFFFFu) {
    return GateError(
        absl::StrCat("PNG corrupt IHDR: size ", width, " x ", height));
  }
  return ImageInfo{ImageFormat::kPng, static_cast<int>(width),
                   static_cast<int>(height)};
}

bool IsSof(uint8_t m) {
  // SOF0..SOF15 except DHT (C4), JPG (C8) and DAC (CC).
  return m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC;
}

absl::StatusOr<ImageInfo> InspectJpeg(absl::Span<const uint8_t> b) {
  // EOI first: it is cheap and catches truncated uploads even when the
  // header is intact. Zero padding after EOI is tolerated.
  size_t end = b.size();
  while (end > 2 && b[end - 1] == 0x00) --end;
  if (end < 4 || b[end - 2] != 0xFF || b[end - 1] != 0xD9) {
    return GateError(
        "JPEG truncated: no end-of-image marker (FFD9) at the end");
  }
  size_t pos = 2;  // after SOI
  while (true) {
    if (pos >= end) return GateError("JPEG corrupt: no frame header (SOFn)");
    if (b[pos] != 0xFF) {
      return GateError(absl::StrFormat(
          "JPEG corrupt: expected a marker at offset %d, got 0x%02x", pos,
          b[pos]));
    }
    while (pos < end && b[pos] == 0xFF) ++pos;  // fill bytes
    if (pos >= end) return GateError("JPEG corrupt: ends inside a marker");
    const uint8_t marker = b[pos++];
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;
    if (marker == 0x00 || marker == 0xD8 || marker == 0xD9 || marker == 0xDA) {
      return GateError(absl::StrFormat(
          "JPEG corrupt: marker 0xff%02x before the frame header", marker));
    }
    if (pos + 2 > end)
      return GateError("JPEG corrupt: truncated segment length");
    const size_t length = Be16(&b[pos]);
    if (length < 2 || pos + length > end) {
      return GateError(absl::StrFormat(
          "JPEG corrupt: segment 0xff%02x at offset %d has length %d, "
          "%d bytes left",
          marker, pos - 2, length, end - pos));
    }
    if (IsSof(marker)) {
      // length(2) precision(1) height(2) width(2) components(1)
      if (length < 8) return GateError("JPEG corrupt: short frame header");
      const int height = static_cast<int>(Be16(&b[pos + 3]));
      const int width = static_cast<int>(Be16(&b[pos + 5]));
      if (width == 0 || height == 0) {
        // Height 0 defers it to a DNL marker after the scan; nobody sends
        // those and we would have to parse entropy-coded data to find it.
        return GateError(
            absl::StrCat("JPEG frame header declares ", width, " x ", height));
      }
      return ImageInfo{ImageFormat::kJpeg, width, height};
    }
    pos += length;
  }
}

}  // namespace

absl::Status ImageGateOptions::Validate() const {
  if (min_width < 1 || min_height < 1) {
    return absl::InvalidArgumentError(
        "image gate min_width/min_height must be >= 1");
  }
  if (max_width < min_width || max_height < min_height || max_width > 65535 ||
      max_height > 65535) {
    return absl::InvalidArgumentError(
        "image gate max_width/max_height must be in [min, 65535]");
  }
  if (max_bytes <= 0) {
    return absl::InvalidArgumentError("image gate max_bytes must be > 0");
  }
  return absl::OkStatus();
}

absl::StatusOr<ImageInfo> InspectImage(absl::Span<const uint8_t> bytes,
                                       const ImageGateOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) {
    return GateError(s.message());
  }
  if (bytes.empty()) return GateError("empty image");
  if (static_cast<int64_t>(bytes.size()) > options.max_bytes) {
    return GateError(absl::StrCat("image of ", bytes.size(),
                                  " bytes exceeds the limit of ",
                                  options.max_bytes));
  }
  absl::StatusOr<ImageInfo> info;
  if (bytes.size() >= 8 && std::equal(std::begin(kPngSignature),
                                      std::end(kPngSignature), bytes.begin())) {
    info = InspectPng(bytes);
  } else if (bytes.size() >= 3 && bytes[0] == 0xFF && bytes[1] == 0xD8 &&
             bytes[2] == 0xFF) {
    info = InspectJpeg(bytes);
  } else {
    return GateError(
        absl::StrCat("unsupported format: ", DescribeUnsupported(bytes),
                     "; only JPEG and PNG are accepted"));
  }
  if (!info.ok()) return info.status();
  if (info->width < options.min_width || info->height < options.min_height ||
      info->width > options.max_width || info->height > options.max_height) {
    return GateError(absl::StrCat(
        info->format == ImageFormat::kPng ? "PNG" : "JPEG", " of ", info->width,
        " x ", info->height, " is outside the allowed [", options.min_width,
        "..", options.max_width, "] x [", options.min_height, "..",
        options.max_height, "]"));
  }
  return info;
}

absl::StatusOr<cv::Mat> DecodeGrayscale(absl::Span<const uint8_t> bytes,
                                        const ImageGateOptions& options) {
  absl::StatusOr<ImageInfo> info = InspectImage(bytes, options);
  if (!info.ok()) return info.status();
  if (absl::Status s = CheckImageData(bytes, *info); !s.ok()) return s;
  // A header over the caller's bytes; imdecode only reads it.
  const cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8UC1,
                       const_cast<uint8_t*>(bytes.data()));
  cv::Mat grey;
  try {
    grey = cv::imdecode(buffer, cv::IMREAD_GRAYSCALE);
  } catch (const cv::Exception& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("image decode: OpenCV failed: ", e.what()));
  }
  if (grey.empty()) {
    return absl::InvalidArgumentError(
        "image decode: the decoder could not read the image data");
  }
  if (grey.cols != info->width || grey.rows != info->height) {
    return absl::InvalidArgumentError(absl::StrCat(
        "image decode: decoded ", grey.cols, " x ", grey.rows,
        " but the header declares ", info->width, " x ", info->height));
  }
  return grey;
}

}  // namespace topomap::features
