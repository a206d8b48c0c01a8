// .npy codec on in-memory bytes (no file I/O): NumPy format 1.0/2.0/3.0.
//
// Accepted dtypes: '<f4', '<f8', '<f2', '|u1' (and '>f4', '>f8'), all
// converted to float32 (positions may be read as double). C order only.
// Every malformed input gives kInvalidArgument (kUnsupported for a dtype or
// layout we do not take) with a message naming the problem: bad magic,
// oversized header, object dtype, fortran order, wrong rank, truncated or
// trailing data.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "deltamap/base/status.h"
#include "deltamap/index/matrix.h"

namespace deltamap::index {

struct NpyHeader {
  std::string descr;
  bool fortran_order = false;
  std::vector<uint64_t> shape;
  size_t data_offset = 0;  // bytes before the array data
  size_t item_size = 0;
};

struct NpyLimits {
  size_t max_header_bytes = 16384;
  uint64_t max_rows = uint64_t{1} << 40;
  uint64_t max_dim = 1u << 20;
  // 0 = any rank-2 shape; else the required number of columns.
  uint64_t expect_dim = 0;
};

// Bytes per item of a dtype we accept; kUnsupported (object dtype, anything
// else) otherwise.
Result<size_t> NpyItemSize(const std::string& descr);
// The header of raw C-ordered array data of a given dtype and shape (no .npy
// framing: data_offset 0), for bodies that carry the shape and dtype out of
// band. Errors as NpyItemSize.
// Bounded as a .npy header is (NpyLimits): 1..max_rows rows, 1..max_dim columns.
Result<NpyHeader> RawArrayHeader(const std::string& descr, uint64_t rows, uint64_t cols);
// Parses and validates the header only (what a server needs before reading a body).
Result<NpyHeader> ParseNpyHeader(std::string_view bytes, const NpyLimits& limits = {});
// Parses a whole rank-2 array. A rank-1 array is rejected (wrong rank).
Result<Matrix> ParseNpyMatrix(std::string_view bytes, const NpyLimits& limits = {});
// The same into *out, whose buffer is reused when it has the array's size
// (a stream of same-shaped batches allocates once).
Status ParseNpyMatrixInto(std::string_view bytes, const NpyLimits& limits, Matrix* out);
// Same, keeping double precision (for positions).
Result<std::vector<double>> ParseNpyDoubles(std::string_view bytes, uint64_t expect_cols, uint64_t* rows);
// Converts `rows` rows of raw array data (as laid out after the header) to
// float32. REQUIRES: h validated by ParseNpyHeader, 2-D, data holds
// rows * shape[1] * item_size bytes.
void ConvertNpyRows(const NpyHeader& h, const char* data, size_t rows, Matrix* out);

// True if bytes start with the .npy magic.
bool LooksLikeNpy(std::string_view bytes);

// Encodes rows x dim float32 ('<f4', C order, format 1.0, 64-byte aligned).
std::string EncodeNpy(MatrixView m);
// The format 1.0 header (64-byte aligned) of a C-order rows x cols array of
// dtype `descr`, to be followed by its raw data.
std::string EncodeNpyHeader(const std::string& descr, uint64_t rows, uint64_t cols);
std::string EncodeNpyDoubles(const std::vector<double>& v, uint64_t rows, uint64_t cols);

}  // namespace deltamap::index
