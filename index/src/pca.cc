#include "deltamap/index/pca.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <random>

#include "deltamap/base/bytes.h"
#include "gemm.h"

namespace deltamap::index {
namespace {

using MatD = Eigen::MatrixXd;
using MatF = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
constexpr size_t kBlockRows = 4096;
constexpr char kMagic[8] = {'D', 'M', 'P', 'C', 'A', 0, 0, 1};
// Version 1: no centring flag (every projection centred). Version 2 adds a
// byte after the total variance: 1 = centre projections, 0 = do not.
// Version 3 adds the whitening shrinkage (a double, 0 = none) after it.
constexpr uint32_t kFormatVersion = 3;

// Copies rows [begin, begin+count) of x minus mean into a row-major block.
void CentredBlock(MatrixView x, const std::vector<float>& mean, size_t begin, size_t count, MatF* out) {
  out->resize(static_cast<long>(count), static_cast<long>(x.dim()));
  for (size_t r = 0; r < count; ++r) {
    const float* src = x.row(begin + r);
    float* dst = out->data() + r * x.dim();
    for (size_t c = 0; c < x.dim(); ++c) dst[c] = src[c] - mean[c];
  }
}

MatrixView ViewOf(const MatF& m) {
  return MatrixView(m.data(), static_cast<size_t>(m.rows()), static_cast<size_t>(m.cols()));
}

// Orthonormal basis of the columns of y (n x p, n >> p). CholeskyQR2: two
// rounds of Q = Y R^-1 with R = chol(Y^T Y); the Gram products run on the
// SIMD GEMM and cost 2np^2 instead of Householder's serial reflections.
// Falls back to Householder QR when the Gram matrix is not positive definite.
MatF Orthonormalize(const MatF& y) {
  MatF q = y;
  const long p = y.cols();
  for (int round = 0; round < 2; ++round) {
    MatF gram(p, p);
    Sgemm(true, false, 0.0f, ViewOf(q), ViewOf(q), gram.data(), static_cast<size_t>(p));
    Eigen::LLT<Eigen::MatrixXd> llt(gram.cast<double>());
    if (llt.info() != Eigen::Success) {
      Eigen::MatrixXf dense = y;  // column-major for the QR
      Eigen::HouseholderQR<Eigen::MatrixXf> qr(dense);
      return qr.householderQ() * Eigen::MatrixXf::Identity(dense.rows(), dense.cols());
    }
    // Q <- Q R^-1, with R = L^T: solve row-wise, R^-1 is small (p x p).
    const Eigen::MatrixXd rinv = llt.matrixU().solve(Eigen::MatrixXd::Identity(p, p));
    const MatF rinv_f = rinv.cast<float>();
    MatF next(q.rows(), p);
    Sgemm(false, false, 0.0f, ViewOf(q), ViewOf(rinv_f), next.data(), static_cast<size_t>(p));
    q = std::move(next);
  }
  return q;
}

}  // namespace

void Pca::FinishInit() {
  if (whiten_ > 0) {
    whitened_ = Matrix::FromView(basis_.view());
    const double floor = whiten_ * total_variance_ / static_cast<double>(std::max<size_t>(dim_, 1));
    for (size_t i = 0; i < k_; ++i) {
      const float f = static_cast<float>(1.0 / std::sqrt(std::max(explained_variance_[i], 0.0) + floor + 1e-30));
      float* w = whitened_.row(i);
      for (size_t c = 0; c < dim_; ++c) w[c] *= f;
    }
  } else {
    whitened_ = Matrix();
  }
  projected_mean_.assign(k_, 0.0f);
  if (!centre_) return;
  for (size_t i = 0; i < k_; ++i) {
    double s = 0.0;
    const float* w = projection().row(i);
    for (size_t c = 0; c < dim_; ++c) s += static_cast<double>(w[c]) * mean_[c];
    projected_mean_[i] = static_cast<float>(s);
  }
}

double Pca::explained_variance_ratio() const {
  if (total_variance_ <= 0.0) return 0.0;
  double s = 0.0;
  for (double v : explained_variance_) s += v;
  return std::min(1.0, s / total_variance_);
}

namespace {

// Column means (double) and the total variance of x.
double MeanAndTotalVariance(MatrixView x, std::vector<double>* mean) {
  const size_t n = x.rows(), d = x.dim();
  mean->assign(d, 0.0);
  for (size_t r = 0; r < n; ++r) {
    const float* p = x.row(r);
    for (size_t c = 0; c < d; ++c) (*mean)[c] += p[c];
  }
  for (double& m : *mean) m /= static_cast<double>(n);
  double ss = 0.0;
  for (size_t r = 0; r < n; ++r) {
    const float* p = x.row(r);
    for (size_t c = 0; c < d; ++c) {
      const double v = p[c] - (*mean)[c];
      ss += v * v;
    }
  }
  return ss / static_cast<double>(n - 1);
}

// The top k eigenvectors of the exact covariance (rows of *components).
Status ExactComponents(MatrixView x, const std::vector<float>& mean, size_t k, MatD* components,
                       std::vector<double>* variances) {
  const size_t n = x.rows(), d = x.dim();
  MatF block;
  MatD cov = MatD::Zero(static_cast<long>(d), static_cast<long>(d));
  for (size_t b = 0; b < n; b += kBlockRows) {
    const size_t cnt = std::min(kBlockRows, n - b);
    CentredBlock(x, mean, b, cnt, &block);
    MatF part = block.transpose() * block;
    cov += part.cast<double>();
  }
  cov /= static_cast<double>(n - 1);
  Eigen::SelfAdjointEigenSolver<MatD> es(cov);
  if (es.info() != Eigen::Success) return Status::Internal("PCA eigen-decomposition failed");
  for (size_t i = 0; i < k; ++i) {
    const long col = static_cast<long>(d - 1 - i);  // eigenvalues ascend
    components->row(static_cast<long>(i)) = es.eigenvectors().col(col).transpose();
    (*variances)[i] = std::max(0.0, es.eigenvalues()(col));
  }
  return Status::Ok();
}

// Randomised subspace iteration (k + oversample columns, power iterations);
// the two big products go through the run-time dispatched SIMD GEMM.
Status RandomisedComponents(MatrixView x, const std::vector<float>& mean, size_t k, const PcaOptions& opts,
                            MatD* components, std::vector<double>* variances) {
  const size_t n = x.rows(), d = x.dim();
  const size_t p = std::min(d, k + static_cast<size_t>(std::max(0, opts.oversample)));
  std::mt19937_64 rng(opts.seed);
  std::normal_distribution<float> gauss(0.0f, 1.0f);
  MatF omega(static_cast<long>(d), static_cast<long>(p));
  for (long i = 0; i < omega.size(); ++i) omega.data()[i] = gauss(rng);
  MatF y(static_cast<long>(n), static_cast<long>(p));
  MatF block;
  auto view = [](const MatF& m) { return ViewOf(m); };
  auto range_pass = [&](const MatF& basis_dp) {  // y = Xc * basis
    for (size_t b = 0; b < n; b += kBlockRows) {
      const size_t cnt = std::min(kBlockRows, n - b);
      CentredBlock(x, mean, b, cnt, &block);
      Sgemm(false, false, 0.0f, view(block), view(basis_dp), y.data() + b * p, p);
    }
  };
  auto corange_pass = [&](const MatF& q_np) {  // z = Xc^T * q, d x p
    MatF z = MatF::Zero(static_cast<long>(d), static_cast<long>(p));
    for (size_t b = 0; b < n; b += kBlockRows) {
      const size_t cnt = std::min(kBlockRows, n - b);
      CentredBlock(x, mean, b, cnt, &block);
      Sgemm(true, false, 1.0f, view(block), view(q_np).Slice(b, cnt), z.data(), p);
    }
    return z;
  };
  range_pass(omega);
  MatF q = Orthonormalize(y);
  for (int it = 0; it < opts.power_iterations; ++it) {
    MatF z = Orthonormalize(corange_pass(q));
    range_pass(z);
    q = Orthonormalize(y);
  }
  // B^T = Xc^T Q (d x p); B B^T = (B^T)^T B^T is p x p.
  MatD bt = corange_pass(q).cast<double>();
  MatD small = bt.transpose() * bt;
  Eigen::SelfAdjointEigenSolver<MatD> es(small);
  if (es.info() != Eigen::Success) return Status::Internal("PCA eigen-decomposition failed");
  for (size_t i = 0; i < k; ++i) {
    const long col = static_cast<long>(p - 1 - i);
    const double sigma2 = std::max(0.0, es.eigenvalues()(col));
    Eigen::VectorXd v = bt * es.eigenvectors().col(col);  // = V_i * sigma_i
    const double nv = v.norm();
    if (nv > 0) v /= nv;
    components->row(static_cast<long>(i)) = v.transpose();
    (*variances)[i] = sigma2 / static_cast<double>(n - 1);
  }
  return Status::Ok();
}

// Deterministic signs: each component's largest-magnitude entry is positive.
void SignedBasis(const MatD& components, Matrix* basis) {
  const size_t k = static_cast<size_t>(components.rows()), d = static_cast<size_t>(components.cols());
  basis->Resize(k, d);
  for (size_t i = 0; i < k; ++i) {
    Eigen::VectorXd row = components.row(static_cast<long>(i)).transpose();
    Eigen::Index arg = 0;
    row.cwiseAbs().maxCoeff(&arg);
    if (row(arg) < 0) row = -row;
    for (size_t c = 0; c < d; ++c) basis->at(i, c) = static_cast<float>(row(static_cast<long>(c)));
  }
}

}  // namespace

Result<Pca> Pca::Fit(MatrixView x, const PcaOptions& opts) {
  const size_t n = x.rows(), d = x.dim();
  if (n < 2 || d == 0) return Status::InvalidArgument("PCA needs at least 2 rows of non-zero dimension");
  if (opts.components < 1 || static_cast<size_t>(opts.components) > std::min(n, d)) {
    return Status::InvalidArgument("PCA components must be in [1, min(rows, dim)] = [1, " +
                                   std::to_string(std::min(n, d)) + "], got " + std::to_string(opts.components));
  }
  if (FirstNonFiniteRow(x) >= 0) return Status::Unprocessable("PCA input contains NaN or Inf");
  if (!(opts.whiten >= 0.0 && opts.whiten <= 1e6))
    return Status::InvalidArgument("whitening shrinkage must be in [0, 1e6]");
  const size_t k = static_cast<size_t>(opts.components);
  Pca pca;
  pca.dim_ = d;
  pca.k_ = k;
  pca.fitted_rows_ = n;
  pca.centre_ = opts.centre;
  pca.whiten_ = opts.whiten;
  std::vector<double> mean;
  pca.total_variance_ = MeanAndTotalVariance(x, &mean);
  pca.mean_.assign(mean.begin(), mean.end());
  const bool exact = opts.method == PcaOptions::Method::kExact ||
                     (opts.method == PcaOptions::Method::kAuto && (d <= 1024 || 4 * k >= d));
  MatD components(static_cast<long>(k), static_cast<long>(d));  // rows = components
  std::vector<double> variances(k);
  try {
    DELTAMAP_RETURN_IF_ERROR(exact ? ExactComponents(x, pca.mean_, k, &components, &variances)
                                   : RandomisedComponents(x, pca.mean_, k, opts, &components, &variances));
  } catch (const std::exception& e) {
    return Status::Internal(std::string("PCA fit failed: ") + e.what());
  }
  SignedBasis(components, &pca.basis_);
  pca.explained_variance_ = variances;
  pca.FinishInit();
  return pca;
}

namespace {
using ProductFn = void (*)(MatrixView, MatrixView, float*, size_t);
}  // namespace

static Status ProjectBy(ProductFn product, MatrixView basis, size_t dim, size_t k, MatrixView x, Matrix* out) {
  if (x.dim() != dim) {
    return Status::InvalidArgument("PCA expects dimension " + std::to_string(dim) + ", got " + std::to_string(x.dim()));
  }
  out->Resize(x.rows(), k);
  product(x, basis, out->data(), k);
  return Status::Ok();
}

Status Pca::ProjectNoCentre(MatrixView x, Matrix* out) const {
  return ProjectBy(&SgemmNT, projection().view(), dim_, k_, x, out);
}

Status Pca::ProjectNoCentreRowStable(MatrixView x, Matrix* out) const {
  return ProjectBy(&SgemmNTRowStable, projection().view(), dim_, k_, x, out);
}

Status Pca::Project(MatrixView x, Matrix* out) const {
  DELTAMAP_RETURN_IF_ERROR(ProjectNoCentre(x, out));
  if (!centre_) return Status::Ok();
  for (size_t r = 0; r < out->rows(); ++r) {
    float* o = out->row(r);
    for (size_t i = 0; i < k_; ++i) o[i] -= projected_mean_[i];
  }
  return Status::Ok();
}

std::string Pca::Serialize() const {
  ByteWriter w;
  w.Raw(kMagic, sizeof(kMagic));
  w.Put<uint32_t>(kFormatVersion);
  w.Put<uint64_t>(dim_);
  w.Put<uint64_t>(k_);
  w.Put<uint64_t>(fitted_rows_);
  w.Put<double>(total_variance_);
  w.Put<uint8_t>(centre_ ? 1 : 0);
  w.Put<double>(whiten_);
  for (double v : explained_variance_) w.Put<double>(v);
  w.Raw(mean_.data(), mean_.size() * sizeof(float));
  w.Raw(basis_.data(), basis_.storage().size() * sizeof(float));
  const uint32_t crc = Crc32(w.str().data(), w.str().size());
  w.Put<uint32_t>(crc);
  return w.Take();
}

Result<Pca> Pca::Deserialize(std::string_view bytes) {
  if (bytes.size() < sizeof(kMagic) + 4 + 4) return Status::Corruption("PCA blob too short");
  const uint32_t want = Crc32(bytes.data(), bytes.size() - 4);
  uint32_t got;
  std::memcpy(&got, bytes.data() + bytes.size() - 4, 4);
  if (want != got) return Status::Corruption("PCA blob checksum mismatch");
  ByteReader r(bytes.substr(0, bytes.size() - 4));
  char magic[8];
  uint32_t version;
  uint64_t d, k, rows;
  Pca p;
  if (!r.Raw(magic, 8) || std::memcmp(magic, kMagic, 8) != 0) return Status::Corruption("PCA blob: bad magic");
  if (!r.Get(&version) || version < 1 || version > kFormatVersion) {
    return Status::Corruption("PCA blob: unsupported version");
  }
  if (!r.Get(&d) || !r.Get(&k) || !r.Get(&rows) || !r.Get(&p.total_variance_)) {
    return Status::Corruption("PCA blob: truncated header");
  }
  uint8_t centre = 1;  // version 1 always centred
  if (version >= 2 && (!r.Get(&centre) || centre > 1)) return Status::Corruption("PCA blob: bad centring flag");
  p.centre_ = centre == 1;
  if (version >= 3 && (!r.Get(&p.whiten_) || !(p.whiten_ >= 0.0 && p.whiten_ <= 1e6))) {
    return Status::Corruption("PCA blob: bad whitening shrinkage");
  }
  if (d == 0 || k == 0 || k > d || d > (1u << 20)) return Status::Corruption("PCA blob: bad shape");
  const size_t need = k * sizeof(double) + d * sizeof(float) + k * d * sizeof(float);
  if (r.remaining() != need) return Status::Corruption("PCA blob: wrong payload size");
  p.dim_ = d;
  p.k_ = k;
  p.fitted_rows_ = rows;
  p.explained_variance_.resize(k);
  p.mean_.resize(d);
  p.basis_.Resize(k, d);
  r.Raw(p.explained_variance_.data(), k * sizeof(double));
  r.Raw(p.mean_.data(), d * sizeof(float));
  r.Raw(p.basis_.data(), k * d * sizeof(float));
  p.FinishInit();
  return p;
}

}  // namespace deltamap::index
