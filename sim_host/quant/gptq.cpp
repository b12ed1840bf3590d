#include "quant/gptq.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <numeric>

namespace dc {
namespace quant {
namespace detail {

void LayerInputs::see(const std::vector<double>& x) {
  if (dim == 0) {
    dim = static_cast<int>(x.size());
    sum.assign(x.size(), 0.0);
    sxx.assign(x.size() * x.size(), 0.0);
  }
  const auto d = static_cast<std::size_t>(dim);
  for (std::size_t i = 0; i < d; ++i) {
    sum[i] += x[i];
    double* row = sxx.data() + i * d;
    const double xi = x[i];
    for (std::size_t j = i; j < d; ++j) row[j] += xi * x[j];
  }
  ++n;
}

double LayerInputs::covariance(int i, int j) const {
  if (n == 0) return 0.0;
  if (i > j) std::swap(i, j);
  const double nn = static_cast<double>(n);
  return sxx[static_cast<std::size_t>(i) * static_cast<std::size_t>(dim) + static_cast<std::size_t>(j)] / nn -
         mean(i) * mean(j);
}

bool gptq_round(const std::vector<double>& w, int out, int in, const std::vector<double>& step, int qmax,
                const std::vector<double>& cov, double damp, std::vector<long>* q) {
  using Eigen::MatrixXd;
  q->assign(static_cast<std::size_t>(out) * static_cast<std::size_t>(in), 0);
  // Columns by decreasing input variance ("act order"): the large ones are rounded while
  // the most columns remain to take up their error.
  std::vector<int> order(static_cast<std::size_t>(in));
  std::iota(order.begin(), order.end(), 0);
  auto c = [&](int i, int j) { return cov[static_cast<std::size_t>(i) * static_cast<std::size_t>(in) + j]; };
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return c(a, a) > c(b, b); });
  MatrixXd h(in, in);
  double mean_diag = 0;
  for (int i = 0; i < in; ++i) mean_diag += c(i, i);
  mean_diag = std::max(mean_diag / in, 1e-30);
  for (int a = 0; a < in; ++a)
    for (int b = 0; b < in; ++b) h(a, b) = c(order[static_cast<std::size_t>(a)], order[static_cast<std::size_t>(b)]);
  h.diagonal().array() += damp * mean_diag;
  // Nearest rounding first: what q holds where the dampened covariance is not positive
  // definite (it cannot be for the covariance of finite inputs; a guard, not a path).
  for (int o = 0; o < out; ++o)
    for (int i = 0; i < in; ++i) {
      const auto j = static_cast<std::size_t>(o) * static_cast<std::size_t>(in) + static_cast<std::size_t>(i);
      (*q)[j] = std::clamp<long>(std::lround(w[j] / step[static_cast<std::size_t>(o)]), -qmax, qmax);
    }
  // U upper triangular with H^-1 = U^T U: row k of U, divided by U(k, k), is how the
  // error of column k moves onto the columns after it.
  const Eigen::LLT<MatrixXd> h_llt(h);
  if (h_llt.info() != Eigen::Success) return false;
  const MatrixXd h_inv = h_llt.solve(MatrixXd::Identity(in, in));
  const Eigen::LLT<MatrixXd> inv_llt(h_inv);
  if (inv_llt.info() != Eigen::Success) return false;
  const MatrixXd u = inv_llt.matrixU();
  for (int a = 0; a < in; ++a)
    if (!(u(a, a) > 0.0) || !std::isfinite(u(a, a))) return false;
  MatrixXd wp(out, in);
  for (int o = 0; o < out; ++o)
    for (int a = 0; a < in; ++a)
      wp(o, a) = w[static_cast<std::size_t>(o) * static_cast<std::size_t>(in) + order[static_cast<std::size_t>(a)]];
  for (int a = 0; a < in; ++a) {
    for (int o = 0; o < out; ++o) {
      const double s = step[static_cast<std::size_t>(o)];
      const long qi = std::clamp<long>(std::lround(wp(o, a) / s), -qmax, qmax);
      (*q)[static_cast<std::size_t>(o) * static_cast<std::size_t>(in) + order[static_cast<std::size_t>(a)]] = qi;
      const double err = (wp(o, a) - static_cast<double>(qi) * s) / u(a, a);
      for (int b = a + 1; b < in; ++b) wp(o, b) -= err * u(a, b);
    }
  }
  return true;
}

}  // namespace detail
}  // namespace quant
}  // namespace dc
