// storage/blob_codec's decoders over any bytes (what a damaged or hostile
// database file hands back): each gives DataLoss or a value, never crashes
// or allocates past what the blob could hold; and what decodes encodes
// back to the same bytes where the format is canonical.
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "storage/blob_codec.h"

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
  switch (data[0] % 6) {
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
  }
  return 0;
}
