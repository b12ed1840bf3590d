// Weight rounding that sees the layer's calibration inputs (GPTQ: Frantar, Ashkboos,
// Hoefler, Alistarh, "OPTQ: accurate quantization for generative pre-trained
// transformers", ICLR 2023), for the post-training quantizers. Host only, double.
//
// Rounding each weight to its nearest step (`--weight-rounding nearest`) minimises every weight's own
// error; GPTQ minimises the layer's output error on the calibration inputs instead: the
// columns are rounded one at a time, largest input variance first, and each rounding
// error is spread over the columns not yet rounded along the inverse input covariance
// (the optimal brain surgeon update), so that errors of correlated inputs cancel. The
// mean of what is left goes into the bias (bias correction: Nagel et al., "Data-free
// quantization through weight equalization and bias correction", ICCV 2019). The steps
// stay per output channel, the file format and the kernels do not change: only which
// integer each weight becomes.
#pragma once

#include <cstdint>
#include <vector>

namespace dc {
namespace quant {
namespace detail {

// First and second moments of one Linear's inputs over the calibration samples, in the
// float file's basis.
struct LayerInputs {
  int dim = 0;
  std::uint64_t n = 0;
  std::vector<double> sum, sxx;  // sum x, and the upper triangle of sum x x^T (row-major dim x dim)
  void see(const std::vector<double>& x);
  double mean(int i) const { return n > 0 ? sum[static_cast<std::size_t>(i)] / static_cast<double>(n) : 0.0; }
  double covariance(int i, int j) const;  // centred, 1 / n
};

// The integers q[o * in + i] in [-qmax, qmax] for the weights w (out x in, row-major) at
// the per-row steps step[o], given the inputs' centred covariance cov (in x in,
// row-major); damp x the covariance's mean diagonal is added to its diagonal (GPTQ's
// dampening, which keeps the inverse well conditioned). False (q then holds nearest
// rounding) where the dampened covariance is not positive definite.
bool gptq_round(const std::vector<double>& w, int out, int in, const std::vector<double>& step, int qmax,
                const std::vector<double>& cov, double damp, std::vector<long>* q);

}  // namespace detail
}  // namespace quant
}  // namespace dc
