// Descriptor matrices: row-major float32, rows x dim.
//
// Matrix owns its buffer (one contiguous std::vector<float>). MatrixView is a
// non-owning, read-only window onto rows x dim floats with a row stride, the
// shape of faiss's batch-first search APIs. A view is valid only while the
// buffer it points into is alive and not resized. Both are thread-compatible;
// concurrent reads of one object are safe.
#pragma once

#include <cassert>
#include <cstddef>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace deltamap::index {

namespace internal {
void* AllocateLarge(size_t bytes);
void FreeLarge(void* p, size_t bytes);
}  // namespace internal

// Allocator for descriptor buffers: blocks of 4 MiB and more are 2 MiB
// aligned and marked for transparent huge pages, which cuts page faults on
// multi-hundred-MB matrices by ~500x.
template <typename T>
struct LargeAllocator {
  using value_type = T;
  LargeAllocator() = default;
  template <typename U>
  LargeAllocator(const LargeAllocator<U>&) {}  // NOLINT
  T* allocate(size_t n) { return static_cast<T*>(internal::AllocateLarge(n * sizeof(T))); }
  void deallocate(T* p, size_t n) { internal::FreeLarge(p, n * sizeof(T)); }
  template <typename U>
  bool operator==(const LargeAllocator<U>&) const {
    return true;
  }
};
using FloatBuffer = std::vector<float, LargeAllocator<float>>;

class MatrixView {
 public:
  MatrixView() = default;
  // REQUIRES: data points to at least (rows-1)*stride + dim floats.
  MatrixView(const float* data, size_t rows, size_t dim, size_t stride)
      : data_(data), rows_(rows), dim_(dim), stride_(stride) {}
  MatrixView(const float* data, size_t rows, size_t dim) : MatrixView(data, rows, dim, dim) {}

  size_t rows() const { return rows_; }
  size_t dim() const { return dim_; }
  size_t stride() const { return stride_; }
  bool empty() const { return rows_ == 0; }
  const float* data() const { return data_; }
  const float* row(size_t r) const {
    assert(r < rows_);
    return data_ + r * stride_;
  }
  std::span<const float> row_span(size_t r) const { return {row(r), dim_}; }
  float at(size_t r, size_t c) const {
    assert(c < dim_);
    return row(r)[c];
  }
  // Rows [begin, begin + count).
  MatrixView Slice(size_t begin, size_t count) const {
    assert(begin + count <= rows_);
    return MatrixView(data_ + begin * stride_, count, dim_, stride_);
  }
  bool contiguous() const { return stride_ == dim_; }

 private:
  const float* data_ = nullptr;
  size_t rows_ = 0;
  size_t dim_ = 0;
  size_t stride_ = 0;
};

class Matrix {
 public:
  Matrix() = default;
  Matrix(size_t rows, size_t dim, float fill = 0.0f) : rows_(rows), dim_(dim), data_(CheckedSize(rows, dim), fill) {}
  Matrix(size_t rows, size_t dim, FloatBuffer data) : rows_(rows), dim_(dim), data_(std::move(data)) {
    assert(data_.size() == rows * dim);
  }
  Matrix(const Matrix&) = default;
  Matrix& operator=(const Matrix&) = default;
  // A moved-from matrix is empty (0 x 0), never a shape without data.
  Matrix(Matrix&& o) noexcept : rows_(o.rows_), dim_(o.dim_), data_(std::move(o.data_)) {
    o.rows_ = o.dim_ = 0;
    o.data_.clear();
  }
  Matrix& operator=(Matrix&& o) noexcept {
    rows_ = o.rows_;
    dim_ = o.dim_;
    data_ = std::move(o.data_);
    o.rows_ = o.dim_ = 0;
    o.data_.clear();
    return *this;
  }
  // Deep copy of a view.
  static Matrix FromView(MatrixView v);

  size_t rows() const { return rows_; }
  size_t dim() const { return dim_; }
  bool empty() const { return rows_ == 0; }
  float* data() { return data_.data(); }
  const float* data() const { return data_.data(); }
  float* row(size_t r) {
    assert(r < rows_);
    return data_.data() + r * dim_;
  }
  const float* row(size_t r) const {
    assert(r < rows_);
    return data_.data() + r * dim_;
  }
  float& at(size_t r, size_t c) { return data_[r * dim_ + c]; }
  float at(size_t r, size_t c) const { return data_[r * dim_ + c]; }
  MatrixView view() const { return MatrixView(data_.data(), rows_, dim_); }
  operator MatrixView() const { return view(); }  // NOLINT: views are cheap
  FloatBuffer& storage() { return data_; }
  const FloatBuffer& storage() const { return data_; }
  // Zero-filled rows x dim. Reuses the buffer when the element count is
  // unchanged (no page faults for repeated same-size chunks), else releases
  // it first.
  // rows x dim, or std::length_error when it overflows (callers validate
  // sizes from input first; this is the last line of defence).
  static size_t CheckedSize(size_t rows, size_t dim) {
    size_t n = 0;
    if (__builtin_mul_overflow(rows, dim, &n)) {
      throw std::length_error("matrix of " + std::to_string(rows) + " x " + std::to_string(dim) + " floats");
    }
    return n;
  }
  void Resize(size_t rows, size_t dim) {
    const size_t n = CheckedSize(rows, dim);
    if (n != data_.size()) FloatBuffer().swap(data_);
    rows_ = rows;
    dim_ = dim;
    data_.assign(n, 0.0f);
  }
  // Frees the buffer (rows() becomes 0).
  void Clear() { Resize(0, 0); }

 private:
  size_t rows_ = 0;
  size_t dim_ = 0;
  FloatBuffer data_;
};

// Returns the index of the first row containing NaN or Inf, or -1 if all finite.
int64_t FirstNonFiniteRow(MatrixView m);

// L2-normalises every row in place. Rows with norm <= eps are left as they
// are (all-zero rows stay zero, so their cosine to anything is 0, never NaN).
void NormalizeRows(Matrix* m, float eps = 1e-12f);
// The same for one row of dim floats.
void NormalizeRow(float* v, size_t dim, float eps = 1e-12f);
Matrix NormalizedCopy(MatrixView m, float eps = 1e-12f);

}  // namespace deltamap::index

namespace deltamap::index {
// Threads used by the dense kernels (GEMM in exact search, PCA, multi-delta).
// Process-wide; call once at startup. threads <= 0 keeps the default (all cores).
void SetGemmThreads(int threads);
}  // namespace deltamap::index
