// libFuzzer target: descriptor bodies as a request carries them (raw with
// X-Shape/X-Dtype, .npy, JSON). Input: the X-Shape value, a newline, the
// X-Dtype value, a newline, a content type, a newline, then the body. A body
// that parses must be accounted for by what it claims: never more than four
// floats per body byte.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "handler_util.h"

namespace {

std::string_view NextLine(std::string_view* in) {
  const size_t nl = in->find('\n');
  std::string_view line = in->substr(0, nl);
  in->remove_prefix(nl == std::string_view::npos ? in->size() : nl + 1);
  return line;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace deltamap::api;
  std::string_view in(reinterpret_cast<const char*>(data), size);
  HttpRequest req;
  req.method = "POST";
  const std::string_view shape = NextLine(&in), dtype = NextLine(&in), type = NextLine(&in);
  if (!shape.empty()) req.headers["x-shape"] = std::string(shape);
  if (!dtype.empty()) req.headers["x-dtype"] = std::string(dtype);
  if (!type.empty()) req.headers["content-type"] = std::string(type);
  req.body = std::string(in);
  for (uint32_t dim : {0u, 4u}) {
    std::optional<uint64_t> seq;
    auto m = ParseDescriptors(req, dim, "descriptors", &seq);
    if (!m.ok()) continue;
    if (dim && m->dim() != dim) std::abort();
    if (m->rows() * m->dim() > 4 * req.body.size()) std::abort();
  }
  return 0;
}
