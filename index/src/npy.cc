#include "deltamap/index/npy.h"

#include <bit>
#include <cctype>
#include <cmath>
#include <cstring>

namespace deltamap::index {
namespace {

constexpr char kMagic[] = "\x93NUMPY";
constexpr size_t kMagicLen = 6;

Status Bad(const std::string& m) { return Status::InvalidArgument("invalid .npy: " + m); }

// Finds the value text after 'key': in a Python dict literal.
bool FindValue(std::string_view h, std::string_view key, size_t* pos) {
  for (char q : {'\'', '"'}) {
    std::string k = std::string(1, q) + std::string(key) + std::string(1, q);
    size_t p = h.find(k);
    if (p == std::string_view::npos) continue;
    p += k.size();
    while (p < h.size() && std::isspace(static_cast<unsigned char>(h[p]))) ++p;
    if (p >= h.size() || h[p] != ':') return false;
    ++p;
    while (p < h.size() && std::isspace(static_cast<unsigned char>(h[p]))) ++p;
    *pos = p;
    return true;
  }
  return false;
}

float HalfToFloat(uint16_t h) {
  const uint32_t sign = (h >> 15) & 1, exp = (h >> 10) & 0x1F, mant = h & 0x3FF;
  float v;
  if (exp == 0)
    v = std::ldexp(static_cast<float>(mant), -24);
  else if (exp == 31)
    v = mant ? std::numeric_limits<float>::quiet_NaN() : std::numeric_limits<float>::infinity();
  else
    v = std::ldexp(static_cast<float>(mant | 0x400), static_cast<int>(exp) - 25);
  return sign ? -v : v;
}

template <typename T>
T LoadSwapped(const char* p, bool swap) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  if (swap) {
    char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    for (size_t i = 0; i < sizeof(T) / 2; ++i) std::swap(b[i], b[sizeof(T) - 1 - i]);
    std::memcpy(&v, b, sizeof(T));
  }
  return v;
}

// Converts item i of the data to double.
double ItemAt(const char* data, const std::string& descr, size_t i) {
  if (descr == "<f4") return LoadSwapped<float>(data + 4 * i, false);
  if (descr == ">f4") return LoadSwapped<float>(data + 4 * i, true);
  if (descr == "<f8") return LoadSwapped<double>(data + 8 * i, false);
  if (descr == ">f8") return LoadSwapped<double>(data + 8 * i, true);
  if (descr == "<f2") return HalfToFloat(LoadSwapped<uint16_t>(data + 2 * i, false));
  return static_cast<unsigned char>(data[i]);  // |u1
}

}  // namespace

bool LooksLikeNpy(std::string_view b) { return b.size() >= kMagicLen && std::memcmp(b.data(), kMagic, kMagicLen) == 0; }

Result<size_t> NpyItemSize(const std::string& descr) {
  if (descr == "|O" || descr == "<O" || descr == "O") {
    return Status::Unsupported("object dtype (pickled data) is not accepted");
  }
  if (descr == "<f4" || descr == ">f4") return size_t{4};
  if (descr == "<f8" || descr == ">f8") return size_t{8};
  if (descr == "<f2") return size_t{2};
  if (descr == "|u1") return size_t{1};
  return Status::Unsupported("dtype '" + descr + "' is not supported (use <f4, <f8, <f2 or |u1)");
}

Result<NpyHeader> RawArrayHeader(const std::string& descr, uint64_t rows, uint64_t cols) {
  const NpyLimits limits;
  if (rows == 0 || cols == 0) {
    return Status::InvalidArgument("shape " + std::to_string(rows) + " x " + std::to_string(cols) + " is empty");
  }
  if (rows > limits.max_rows) return Status::ResourceExhausted(std::to_string(rows) + " rows is over the limit");
  if (cols > limits.max_dim) return Status::InvalidArgument("dimension " + std::to_string(cols) + " out of range");
  NpyHeader h;
  h.descr = descr;
  h.shape = {rows, cols};
  DELTAMAP_ASSIGN_OR_RETURN(h.item_size, NpyItemSize(descr));
  return h;
}

Result<NpyHeader> ParseNpyHeader(std::string_view b, const NpyLimits& limits) {
  if (b.empty()) return Bad("empty body");
  if (!LooksLikeNpy(b)) return Bad("bad magic (expected \\x93NUMPY; .npz and other formats are not accepted)");
  if (b.size() < 10) return Bad("truncated header");
  const int major = static_cast<unsigned char>(b[6]);
  size_t header_len, prefix;
  if (major == 1) {
    header_len = static_cast<unsigned char>(b[8]) | (static_cast<size_t>(static_cast<unsigned char>(b[9])) << 8);
    prefix = 10;
  } else if (major == 2 || major == 3) {
    if (b.size() < 12) return Bad("truncated header");
    header_len = 0;
    for (int i = 0; i < 4; ++i) header_len |= static_cast<size_t>(static_cast<unsigned char>(b[8 + i])) << (8 * i);
    prefix = 12;
  } else {
    return Bad("unsupported format version " + std::to_string(major));
  }
  if (header_len > limits.max_header_bytes) {
    return Bad("header of " + std::to_string(header_len) + " bytes exceeds the limit of " +
               std::to_string(limits.max_header_bytes));
  }
  if (b.size() < prefix + header_len) return Bad("truncated header");
  const std::string_view h = b.substr(prefix, header_len);
  NpyHeader out;
  out.data_offset = prefix + header_len;
  size_t p;
  // descr
  if (!FindValue(h, "descr", &p)) return Bad("header has no 'descr'");
  if (p < h.size() && (h[p] == '\'' || h[p] == '"')) {
    const char q = h[p];
    const size_t e = h.find(q, p + 1);
    if (e == std::string_view::npos) return Bad("unterminated 'descr'");
    out.descr = std::string(h.substr(p + 1, e - p - 1));
  } else {
    return Status::Unsupported("invalid .npy: structured dtypes are not supported");
  }
  if (auto size = NpyItemSize(out.descr); size.ok()) {
    out.item_size = *size;
  } else {
    return Status(size.status().code(), "invalid .npy: " + size.status().message());
  }
  // fortran_order
  if (!FindValue(h, "fortran_order", &p)) return Bad("header has no 'fortran_order'");
  if (h.substr(p, 4) == "True") {
    return Status::Unsupported("invalid .npy: fortran_order arrays are not supported (save a C-ordered array)");
  }
  if (h.substr(p, 5) != "False") return Bad("bad 'fortran_order' value");
  // shape
  if (!FindValue(h, "shape", &p) || p >= h.size() || h[p] != '(') return Bad("header has no 'shape' tuple");
  const size_t e = h.find(')', p);
  if (e == std::string_view::npos) return Bad("unterminated 'shape'");
  std::string_view t = h.substr(p + 1, e - p - 1);
  size_t i = 0;
  while (i < t.size()) {
    while (i < t.size() && (std::isspace(static_cast<unsigned char>(t[i])) || t[i] == ',')) ++i;
    if (i >= t.size()) break;
    if (!std::isdigit(static_cast<unsigned char>(t[i]))) return Bad("bad 'shape' entry");
    uint64_t v = 0;
    while (i < t.size() && std::isdigit(static_cast<unsigned char>(t[i]))) {
      if (v > (uint64_t{1} << 50)) return Bad("shape entry too large");
      v = v * 10 + static_cast<uint64_t>(t[i] - '0');
      ++i;
    }
    out.shape.push_back(v);
  }
  return out;
}

namespace {
Result<NpyHeader> CheckMatrix(std::string_view b, const NpyLimits& limits) {
  DELTAMAP_ASSIGN_OR_RETURN(NpyHeader h, ParseNpyHeader(b, limits));
  if (h.shape.size() != 2) {
    return Bad("wrong rank: expected a 2-D array (frames, dim), got " + std::to_string(h.shape.size()) + "-D");
  }
  const uint64_t rows = h.shape[0], cols = h.shape[1];
  if (rows > limits.max_rows)
    return Status::ResourceExhausted("array has " + std::to_string(rows) + " rows, over the limit");
  if (cols == 0 || cols > limits.max_dim) return Bad("dimension " + std::to_string(cols) + " out of range");
  if (limits.expect_dim && cols != limits.expect_dim) {
    return Status::InvalidArgument("dimension mismatch: expected " + std::to_string(limits.expect_dim) +
                                   " columns, got " + std::to_string(cols));
  }
  const uint64_t need = rows * cols * h.item_size;
  const uint64_t have = b.size() - h.data_offset;
  if (have < need) {
    return Bad("truncated data: shape needs " + std::to_string(need) + " bytes, body has " + std::to_string(have));
  }
  if (have > need) return Bad("trailing data: " + std::to_string(have - need) + " bytes after the array");
  return h;
}
}  // namespace

Result<Matrix> ParseNpyMatrix(std::string_view b, const NpyLimits& limits) {
  Matrix m;
  DELTAMAP_RETURN_IF_ERROR(ParseNpyMatrixInto(b, limits, &m));
  return m;
}

Status ParseNpyMatrixInto(std::string_view b, const NpyLimits& limits, Matrix* out) {
  DELTAMAP_ASSIGN_OR_RETURN(NpyHeader h, CheckMatrix(b, limits));
  ConvertNpyRows(h, b.data() + h.data_offset, h.shape[0], out);
  return Status::Ok();
}

void ConvertNpyRows(const NpyHeader& h, const char* data, size_t rows, Matrix* out) {
  const size_t cols = h.shape.size() == 2 ? h.shape[1] : 0;
  out->Resize(rows, cols);
  const size_t n = rows * cols;
  if (h.descr == "<f4") {
    if (n) std::memcpy(out->data(), data, n * 4);  // aligned copy, never a cast of the body pointer
  } else if (h.descr == "|u1") {
    for (size_t i = 0; i < n; ++i) out->data()[i] = static_cast<unsigned char>(data[i]);
  } else {
    for (size_t i = 0; i < n; ++i) out->data()[i] = static_cast<float>(ItemAt(data, h.descr, i));
  }
}

Result<std::vector<double>> ParseNpyDoubles(std::string_view b, uint64_t expect_cols, uint64_t* rows) {
  NpyLimits limits;
  limits.expect_dim = expect_cols;
  DELTAMAP_ASSIGN_OR_RETURN(NpyHeader h, CheckMatrix(b, limits));
  const size_t n = h.shape[0] * h.shape[1];
  std::vector<double> out(n);
  const char* data = b.data() + h.data_offset;
  for (size_t i = 0; i < n; ++i) out[i] = ItemAt(data, h.descr, i);
  if (rows) *rows = h.shape[0];
  return out;
}

namespace {
std::string Header(const char* descr, uint64_t rows, uint64_t cols) {
  std::string dict = std::string("{'descr': '") + descr + "', 'fortran_order': False, 'shape': (" +
                     std::to_string(rows) + ", " + std::to_string(cols) + "), }";
  size_t total = kMagicLen + 2 + 2 + dict.size() + 1;
  const size_t pad = (64 - total % 64) % 64;
  dict.append(pad, ' ');
  dict.push_back('\n');
  std::string out(kMagic, kMagicLen);
  out.push_back('\x01');
  out.push_back('\x00');
  out.push_back(static_cast<char>(dict.size() & 0xFF));
  out.push_back(static_cast<char>((dict.size() >> 8) & 0xFF));
  return out + dict;
}
}  // namespace

std::string EncodeNpyHeader(const std::string& descr, uint64_t rows, uint64_t cols) {
  return Header(descr.c_str(), rows, cols);
}

std::string EncodeNpy(MatrixView m) {
  std::string out = Header("<f4", m.rows(), m.dim());
  out.reserve(out.size() + m.rows() * m.dim() * 4);
  for (size_t r = 0; r < m.rows(); ++r) out.append(reinterpret_cast<const char*>(m.row(r)), m.dim() * 4);
  return out;
}

std::string EncodeNpyDoubles(const std::vector<double>& v, uint64_t rows, uint64_t cols) {
  std::string out = Header("<f8", rows, cols);
  out.append(reinterpret_cast<const char*>(v.data()), v.size() * 8);
  return out;
}

}  // namespace deltamap::index
