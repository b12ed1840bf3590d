#include "dreamchunk/quant/int8_kernels.hpp"

#include "dreamchunk/quant/fixed_point.hpp"

namespace dc {
namespace q {
namespace {

inline std::int16_t requantize(std::int32_t acc, const std::int32_t* rq, std::int32_t lo, std::int32_t hi) {
  return static_cast<std::int16_t>(clamp_i32(multiply_by_quantized_multiplier(acc, rq[0], rq[1]), lo, hi));
}

// Normalised value in Q11 from x and 1/sqrt(v), bounded so that x gamma fits int32.
inline std::int32_t normalise(std::int32_t x, const QuantizedMultiplier& r) {
  return clamp_i32(multiply_by_quantized_multiplier(x, r.multiplier, r.shift + kNormFracBits), -65535, 65535);
}

}  // namespace

void linear_reference(const std::int8_t* W, const std::int32_t* bias, const std::int32_t* requant,
                      int out, int in, const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy,
                      std::int32_t lo, std::int32_t hi) {
  for (int r = 0; r < n; ++r) {
    const std::int16_t* x = X + static_cast<long>(r) * ldx;
    std::int16_t* y = Y + static_cast<long>(r) * ldy;
    for (int o = 0; o < out; ++o) {
      const std::int8_t* w = W + static_cast<long>(o) * in;
      std::int32_t acc = bias[o];
      for (int i = 0; i < in; ++i) acc += static_cast<std::int32_t>(w[i]) * x[i];
      y[o] = requantize(acc, requant + 2 * o, lo, hi);
    }
  }
}

void linear_reference(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant,
                      int out, int in, const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy,
                      std::int32_t lo, std::int32_t hi) {
  for (int r = 0; r < n; ++r) {
    const std::int16_t* x = X + static_cast<long>(r) * ldx;
    std::int16_t* y = Y + static_cast<long>(r) * ldy;
    for (int o = 0; o < out; ++o) {
      const std::int16_t* w = W + static_cast<long>(o) * in;
      std::int64_t acc = bias[o];
      for (int i = 0; i < in; ++i) acc += static_cast<std::int32_t>(w[i]) * x[i];
      const std::int32_t* rq = requant + 3 * o;
      y[o] = static_cast<std::int16_t>(
          clamp_i32(multiply_by_quantized_multiplier(rounding_narrow_i64(acc, rq[2]), rq[0], rq[1]), lo, hi));
    }
  }
}

std::int32_t silu_lut(std::int32_t t, const std::int16_t* lut, std::int32_t frac_bits, std::int32_t out_max) {
  const std::int32_t u = clamp_i32(t, -32768, 32767) + 32768;
  const std::int32_t i = u >> 8, f = u & 255;
  const std::int32_t v = lut[i] * 256 + (lut[i + 1] - lut[i]) * f;
  return clamp_i32(rounding_divide_by_pot(v, 8 + frac_bits), -out_max, out_max);
}

void rms_norm_silu(std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                   const NormParams& p, const std::int16_t* lut) {
  for (int r = 0; r < n; ++r) {
    std::int16_t* x = X + static_cast<long>(r) * ldx;
    std::int64_t ss = 0;
    for (int i = 0; i < dim; ++i) ss += static_cast<std::int32_t>(x[i]) * x[i];
    const QuantizedMultiplier inv = reciprocal_sqrt(ss / dim + p.eps);
    for (int i = 0; i < dim; ++i) {
      const std::int32_t nq = normalise(x[i], inv);
      const std::int32_t t = multiply_by_quantized_multiplier(nq * gamma[i], p.gamma_multiplier, p.gamma_shift);
      x[i] = static_cast<std::int16_t>(silu_lut(t, lut, p.lut_frac_bits, p.out_max));
    }
  }
}

template <class Out>
void layer_norm_impl(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, Out* Y, int ldy, std::int32_t out_max) {
  for (int r = 0; r < n; ++r) {
    const std::int16_t* x = X + static_cast<long>(r) * ldx;
    Out* y = Y + static_cast<long>(r) * ldy;
    std::int32_t sum = 0;
    for (int i = 0; i < dim; ++i) sum += x[i];
    // d = dim (x - mean): exact, no division.
    std::int64_t ss = 0;
    for (int i = 0; i < dim; ++i) {
      const std::int64_t d = static_cast<std::int64_t>(x[i]) * dim - sum;
      ss += d * d;
    }
    const QuantizedMultiplier inv = reciprocal_sqrt(ss / dim + p.eps);
    for (int i = 0; i < dim; ++i) {
      const std::int32_t d = x[i] * dim - sum;
      const std::int32_t nq = normalise(d, inv);
      const std::int32_t v = multiply_by_quantized_multiplier(nq * gamma[i], p.gamma_multiplier, p.gamma_shift);
      y[i] = static_cast<Out>(clamp_i32(saturate_i32(static_cast<std::int64_t>(v) + beta[i]), -out_max, out_max));
    }
  }
}

void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy) {
  layer_norm_impl(X, ldx, n, dim, gamma, beta, p, Y, ldy, 127);
}

void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy) {
  layer_norm_impl(X, ldx, n, dim, gamma, beta, p, Y, ldy, 32767);
}

std::int32_t squared_distance(const std::int8_t* a, const std::int8_t* b, int dim) {
  std::int32_t s = 0;
  for (int i = 0; i < dim; ++i) {
    const std::int32_t d = a[i] - b[i];
    s += d * d;
  }
  return s;
}

std::int32_t dot(const std::int8_t* a, const std::int8_t* b, int dim) {
  std::int32_t s = 0;
  for (int i = 0; i < dim; ++i) s += a[i] * b[i];
  return s;
}

std::int64_t squared_distance(const std::int16_t* a, const std::int16_t* b, int dim) {
  std::int64_t s = 0;
  for (int i = 0; i < dim; ++i) {
    const std::int64_t d = a[i] - b[i];
    s += d * d;
  }
  return s;
}

std::int64_t dot(const std::int16_t* a, const std::int16_t* b, int dim) {
  std::int64_t s = 0;
  for (int i = 0; i < dim; ++i) s += static_cast<std::int32_t>(a[i]) * b[i];
  return s;
}

}  // namespace q
}  // namespace dc
