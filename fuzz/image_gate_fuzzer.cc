// The image gate in front of every decode: any bytes give a status, and a
// file the gate passes decodes to the size its header declares or is
// refused, never crashes. Sizes are capped low so a run stays fast (the
// gate's size check is what keeps real frames small too).
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "core/features/image_gate.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using topomap::features::ImageGateOptions;
  ImageGateOptions gate;
  gate.min_width = gate.min_height = 1;
  gate.max_width = gate.max_height = 256;
  const absl::Span<const uint8_t> bytes(data, size);
  auto info = topomap::features::InspectImage(bytes, gate);
  if (!info.ok()) return 0;
  if (info->width < 1 || info->height < 1 || info->width > 256 ||
      info->height > 256) {
    std::abort();  // the gate let through what it must refuse
  }
  auto grey = topomap::features::DecodeGrayscale(bytes, gate);
  if (grey.ok() && (grey->cols != info->width || grey->rows != info->height ||
                    grey->type() != CV_8UC1)) {
    std::abort();  // DecodeGrayscale promises the header's size, 8-bit grey
  }
  return 0;
}
