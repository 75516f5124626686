// storage/'s decoders of what a checkpoint and the frame log hold, over any
// bytes (what a damaged or hostile database file hands back): the
// blob_codec arrays, frame features, place-view textures, frame payloads
// and cell-position chunks, and options_codec's map options and sensor
// configs. Each gives a status or a value, never crashes or allocates past
// what the blob could hold; what decodes encodes back to the same bytes
// where the format is canonical, and decodes again otherwise.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "absl/strings/string_view.h"
#include "absl/types/span.h"
#include "storage/blob_codec.h"
#include "storage/options_codec.h"

namespace {

template <typename T, typename Encode>
void ExpectRoundTrip(const absl::StatusOr<std::vector<T>>& decoded,
                     absl::Span<const uint8_t> blob, Encode encode) {
  if (!decoded.ok()) return;
  const topomap::storage::Blob again = encode(*decoded);
  if (again.size() != blob.size() ||
      !std::equal(again.begin(), again.end(), blob.begin())) {
    std::abort();  // fixed-width arrays are canonical
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  namespace storage = topomap::storage;
  if (size < 1) return 0;
  const absl::Span<const uint8_t> blob(data + 1, size - 1);
  // 0-249 pick the first ten decoders as they always did (the corpus
  // keeps its meaning); 250-255 the position chunks.
  switch (data[0] < 250 ? data[0] % 10 : 10) {
    case 0:
      ExpectRoundTrip(storage::DecodeFloats(blob), blob,
                      [](const auto& v) { return storage::EncodeFloats(v); });
      break;
    case 1:
      ExpectRoundTrip(storage::DecodeInt64s(blob), blob,
                      [](const auto& v) { return storage::EncodeInt64s(v); });
      break;
    case 2:
      ExpectRoundTrip(storage::DecodeInt32s(blob), blob,
                      [](const auto& v) { return storage::EncodeInt32s(v); });
      break;
    case 3:
      ExpectRoundTrip(storage::DecodeDoubles(blob), blob,
                      [](const auto& v) { return storage::EncodeDoubles(v); });
      break;
    case 4: {
      auto f = storage::DecodeFrameFeatures(blob);
      if (f.ok()) {
        auto again =
            storage::DecodeFrameFeatures(storage::EncodeFrameFeatures(*f));
        if (!again.ok()) std::abort();  // what decoded must re-encode
      }
      break;
    }
    case 5: {
      auto obs = storage::DecodeFramePayload(blob);
      if (obs.ok()) (void)obs->size();
      break;
    }
    case 6: {  // place_views.texture
      auto t = storage::DecodeTexture(blob);
      if (t.ok() && !storage::DecodeTexture(storage::EncodeTexture(*t)).ok()) {
        std::abort();
      }
      break;
    }
    case 7: {  // a prototype decoded in place (gcs_nodes)
      std::vector<float> out(blob.size() / sizeof(float));
      (void)storage::DecodeFloatsInto(blob, absl::MakeSpan(out));
      break;
    }
    case 8: {  // maps.options
      const absl::string_view text(reinterpret_cast<const char*>(blob.data()),
                                   blob.size());
      auto o = storage::DecodeMapOptions(text);
      if (o.ok()) {
        const std::string again = storage::EncodeMapOptions(*o);
        auto back = storage::DecodeMapOptions(again);
        if (!back.ok() || storage::EncodeMapOptions(*back) != again) {
          std::abort();  // the encoded form is canonical
        }
      }
      break;
    }
    case 10: {  // gcs_positions.data: canonical, every bit copied
      auto chunk = storage::DecodePositionChunk(blob);
      if (chunk.ok()) {
        const storage::Blob again = storage::EncodePositionChunk(*chunk);
        if (again.size() != blob.size() ||
            !std::equal(again.begin(), again.end(), blob.begin())) {
          std::abort();
        }
      }
      break;
    }
    case 9: {  // sensors.config
      const absl::string_view text(reinterpret_cast<const char*>(blob.data()),
                                   blob.size());
      auto c = storage::DecodeSensorConfig(text);
      if (c.ok()) {
        const std::string again = storage::EncodeSensorConfig(*c);
        auto back = storage::DecodeSensorConfig(again);
        if (!back.ok() || storage::EncodeSensorConfig(*back) != again) {
          std::abort();
        }
      }
      break;
    }
  }
  return 0;
}
