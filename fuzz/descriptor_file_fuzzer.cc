// The console's descriptor-file reader (client/descriptor_file.h) over any
// file content: Open() and then Read() of every frame give a status, never
// crash, never hang, and never allocate more than the file could describe.
// The first byte picks the file name's extension (the reader goes by
// content, so it should not matter; zlib reads the bytes, compressed or
// not, whatever the name).
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <fstream>
#include <string>

#include "client/descriptor_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const char* kExt[] = {".yml", ".json", ".xml", ".yml.gz"};
  static const std::string base =
      "/tmp/descriptor_file_fuzzer." + std::to_string(getpid());
  const std::string path = base + kExt[data[0] % 4];
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data + 1), size - 1);
  }
  auto file = topomap::client::DescriptorFile::Open(path, "cam");
  if (file.ok()) {
    for (int64_t i = 0; i < file->size(); ++i) (void)file->Read(i);
  }
  unlink(path.c_str());
  return 0;
}
