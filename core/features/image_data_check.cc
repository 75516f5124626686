#include "core/features/image_data_check.h"

// libjpeg's header needs size_t and FILE declared before it.
#include <csetjmp>
#include <cstddef>
#include <cstdio>
// clang-format off
#include <jpeglib.h>
#include <jerror.h>
// clang-format on

#include <array>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"

namespace topomap::features {
namespace {

uint32_t Be32(const uint8_t* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) |
         (uint32_t{p[2]} << 8) | p[3];
}

absl::Status DataError(absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat("image data: ", what));
}

// libjpeg reports errors through callbacks: error_exit must not return, so
// it longjmps back to ScanJpeg; warnings (emit_message level -1) are where
// it says that data is missing or corrupt, so the first one that does is
// kept and ends the scan.
struct JpegErrors {
  jpeg_error_mgr mgr;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
  bool corrupt;
};

bool IsDataWarning(int code) {
  switch (code) {
    case JWRN_ARITH_BAD_CODE:
    case JWRN_BOGUS_PROGRESSION:
    case JWRN_HIT_MARKER:
    case JWRN_HUFF_BAD_CODE:
    case JWRN_JPEG_EOF:
    case JWRN_MUST_RESYNC:
    case JWRN_NOT_SEQUENTIAL:
      return true;
    default:  // JFIF revision, Adobe transform, ICC profile, extra bytes
      return false;
  }
}

void JpegErrorExit(j_common_ptr cinfo) {
  JpegErrors* e = reinterpret_cast<JpegErrors*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, e->message);
  std::longjmp(e->jump, 1);
}

void JpegEmitMessage(j_common_ptr cinfo, int level) {
  if (level >= 0) return;  // trace messages
  JpegErrors* e = reinterpret_cast<JpegErrors*>(cinfo->err);
  if (!IsDataWarning(cinfo->err->msg_code)) return;
  (*cinfo->err->format_message)(cinfo, e->message);
  e->corrupt = true;
  std::longjmp(e->jump, 1);
}

void JpegOutputMessage(j_common_ptr) {}  // never print to stderr

// Reads every scan of `bytes` at 1/8 scale. Plain C data only between the
// setjmp and the longjmps (no destructors are skipped). Returns false with
// `errors->message` set when libjpeg failed or warned of corrupt data.
bool ScanJpeg(absl::Span<const uint8_t> bytes, JpegErrors* errors) {
  jpeg_decompress_struct cinfo;
  cinfo.err = jpeg_std_error(&errors->mgr);
  errors->mgr.error_exit = JpegErrorExit;
  errors->mgr.emit_message = JpegEmitMessage;
  errors->mgr.output_message = JpegOutputMessage;
  errors->corrupt = false;
  errors->message[0] = '\0';
  jpeg_create_decompress(&cinfo);
  if (setjmp(errors->jump) != 0) {
    jpeg_destroy_decompress(&cinfo);
    return false;
  }
  jpeg_mem_src(&cinfo, bytes.data(), static_cast<unsigned long>(bytes.size()));
  jpeg_read_header(&cinfo, TRUE);
  cinfo.scale_num = 1;
  cinfo.scale_denom = 8;
  // Grey needs no colour conversion; CMYK and YCCK files keep theirs
  // (libjpeg cannot turn them grey, OpenCV can).
  if (cinfo.jpeg_color_space == JCS_GRAYSCALE ||
      cinfo.jpeg_color_space == JCS_YCbCr) {
    cinfo.out_color_space = JCS_GRAYSCALE;
  }
  cinfo.dct_method = JDCT_IFAST;
  cinfo.do_fancy_upsampling = FALSE;
  // A row of the 1/8 image: at most 65535 / 8 + 1 pixels of <= 4 samples.
  JSAMPLE row[(65535 / 8 + 2) * 4];
  JSAMPROW rows[1] = {row};
  jpeg_start_decompress(&cinfo);
  if (cinfo.output_width * cinfo.output_components > sizeof(row)) {
    std::snprintf(errors->message, sizeof(errors->message),
                  "JPEG of %u components", cinfo.output_components);
    jpeg_destroy_decompress(&cinfo);
    return false;
  }
  while (cinfo.output_scanline < cinfo.output_height) {
    jpeg_read_scanlines(&cinfo, rows, 1);
  }
  jpeg_finish_decompress(&cinfo);
  jpeg_destroy_decompress(&cinfo);
  return true;
}

absl::Status CheckPngChunks(absl::Span<const uint8_t> b) {
  size_t pos = 8;  // after the signature
  bool idat = false;
  while (true) {
    if (pos + 12 > b.size()) {
      return DataError(absl::StrCat("PNG truncated: ", b.size() - pos,
                                    " bytes at offset ", pos,
                                    " are not a whole chunk, and no IEND"));
    }
    const uint32_t length = Be32(&b[pos]);
    if (length > b.size() - pos - 12) {
      return DataError(absl::StrCat("PNG truncated: the chunk at offset ", pos,
                                    " declares ", length, " bytes, ",
                                    b.size() - pos - 12, " are left"));
    }
    const uint8_t* type = &b[pos + 4];
    if (PngCrc32(type, 4 + length) != Be32(type + 4 + length)) {
      return DataError(absl::StrCat(
          "PNG corrupt: CRC mismatch in the ",
          absl::string_view(reinterpret_cast<const char*>(type), 4),
          " chunk at offset ", pos));
    }
    const absl::string_view name(reinterpret_cast<const char*>(type), 4);
    pos += 12 + length;
    if (name == "IDAT") idat = true;
    if (name == "IEND") break;
  }
  if (!idat) return DataError("PNG has no image data (IDAT chunk)");
  return absl::OkStatus();
}

}  // namespace

absl::Status CheckImageData(absl::Span<const uint8_t> bytes,
                            const ImageInfo& info) {
  if (info.format == ImageFormat::kPng) return CheckPngChunks(bytes);
  JpegErrors errors;
  if (!ScanJpeg(bytes, &errors)) {
    return DataError(absl::StrCat(
        errors.corrupt ? "JPEG incomplete or corrupt: " : "JPEG unreadable: ",
        errors.message));
  }
  return absl::OkStatus();
}

uint32_t PngCrc32(const uint8_t* data, size_t n) {
  static constexpr auto kTable = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 0; i < n; ++i) c = kTable[(c ^ data[i]) & 0xFF] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

}  // namespace topomap::features
