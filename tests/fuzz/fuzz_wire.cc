// libFuzzer target: the JSON decoders of request bodies clients control (map
// config, session options). Whatever decodes re-encodes to a body that
// decodes to the same value.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "deltamap/api/wire.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace deltamap::api;
  const std::string_view body(reinterpret_cast<const char*>(data), size);
  if (auto c = wire::DecodeMapConfig(body); c.ok()) {
    const std::string again = wire::EncodeMapConfig(*c);
    auto back = wire::DecodeMapConfig(again);
    if (!back.ok() || wire::EncodeMapConfig(*back) != again) std::abort();
  }
  if (auto o = wire::DecodeSessionOptions(body); o.ok()) {
    const std::string again = wire::EncodeSessionOptions(*o);
    auto back = wire::DecodeSessionOptions(again);
    if (!back.ok() || wire::EncodeSessionOptions(*back) != again) std::abort();
  }
  (void)wire::DecodeDescriptorsJson(body, "descriptors", 0, nullptr);
  return 0;
}
