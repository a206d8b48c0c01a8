// libFuzzer target: the .npy codec. Any bytes either parse into a matrix
// whose shape accounts for the data, or fail with a Status; a parsed matrix
// re-encodes to an array that parses back to the same values.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string_view>

#include "deltamap/index/npy.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace deltamap::index;
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  const NpyLimits limits;
  auto header = ParseNpyHeader(bytes, limits);
  auto m = ParseNpyMatrix(bytes, limits);
  if (!m.ok()) return 0;
  if (!header.ok()) std::abort();  // a matrix cannot parse past a bad header
  const std::string again = EncodeNpy(m->view());
  auto back = ParseNpyMatrix(again, limits);
  if (!back.ok() || back->rows() != m->rows() || back->dim() != m->dim()) std::abort();
  if (m->rows() * m->dim() && std::memcmp(back->data(), m->data(), m->rows() * m->dim() * sizeof(float)) != 0)
    std::abort();
  uint64_t rows = 0;
  (void)ParseNpyDoubles(bytes, 2, &rows);
  return 0;
}
