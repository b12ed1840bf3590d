// Internal to dc_core: the element operations of the reference kernels (quant_kernels.cpp),
// which every twin reuses for its tails, and the Arm twins of the norms and the
// elementwise int8 kernels. quant_kernels_neon.cpp (aarch64, NEON) and quant_kernels_m7.cpp (Cortex-M7, the DSP
// extension's dual 16-bit MACs) each define namespace twin for their target, and the
// public entries in quant_kernels.cpp call it there. Every function has the contract of
// its *_reference in dreamchunk/quant/int8_kernels.hpp and must equal it bit for bit
// (tests/core/test_quant.cpp and test_quant_rssm.cpp compare them on every preset).
#pragma once

#include <cstdint>

#include "dreamchunk/quant/fixed_point.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"

namespace dc {
namespace q {

// A 32-bit word at any address (one LDR on the Cortex-M7, which handles unaligned word
// loads), and a word rotated right by 8 (SXTB16's ROR #8 operand): the Cortex-M7 twins'
// word access (quant_linear.cpp, quant_kernels_m7.cpp).
inline std::uint32_t load_u32(const void* p) {
  std::uint32_t v;
  __builtin_memcpy(&v, p, 4);
  return v;
}
inline std::uint32_t ror8(std::uint32_t v) { return (v >> 8) | (v << 24); }

// Normalised value in Q11 from x and 1/sqrt(v), bounded so that x gamma fits int32.
inline std::int32_t normalise(std::int32_t x, const QuantizedMultiplier& r) {
  return clamp_i32(multiply_by_quantized_multiplier(x, r.multiplier, r.shift + kNormFracBits), -65535, 65535);
}

// n x gamma in Q11 x gamma steps. Q11: the normalised value rounded to Q11, then the
// product (int32). Q15 (kFlagNormQ15): rounded to Q15 (same bound, 2^4 finer), the product
// in int64, then rounded to Q11 x gamma (ties away from zero): one rounding after the
// multiplication instead of one before it.
inline std::int32_t normalised_times_gamma(std::int32_t x, const QuantizedMultiplier& r, std::int32_t gamma,
                                           std::int32_t frac_bits) {
  if (frac_bits == kNormFracBits) return normalise(x, r) * gamma;
  constexpr int kExtra = kNormFracBitsFine - kNormFracBits;
  const std::int32_t n = clamp_i32(multiply_by_quantized_multiplier(x, r.multiplier, r.shift + kNormFracBitsFine),
                                   -(65535 << kExtra), 65535 << kExtra);
  return rounding_narrow_i64(static_cast<std::int64_t>(n) * gamma, kExtra);
}

// One element of the gated update: gr = block g's gate row, j the element in the block.
inline std::int16_t gru_element(const std::int16_t* gr, int block, int j, std::int32_t h, const GruTables& t) {
  const std::int32_t r = sigmoid_lut(gr[j], t.reset);
  const std::int32_t rc =
      clamp_i32(multiply_by_quantized_multiplier(r * gr[block + j], t.reset_multiplier, t.reset_shift), -32767, 32767);
  const std::int32_t c = tanh_lut(rc, t.candidate);
  const std::int32_t u = sigmoid_lut(gr[2 * block + j], t.update);
  return static_cast<std::int16_t>(h + rounding_divide_by_pot(u * (c - h), 15));
}

// In: int16 rows, or int32 rows of the wide residual (|x| <= 2^18, dim <= 256: the sum
// and d = dim x - sum stay within int32, d^2 summed over dim within int64).
template <class In, class Out>
void layer_norm_impl(const In* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, Out* Y, int ldy, std::int32_t out_max) {
  for (int r = 0; r < n; ++r) {
    const In* x = X + static_cast<long>(r) * ldx;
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
      const std::int32_t ng = normalised_times_gamma(d, inv, gamma[i], p.norm_frac_bits);
      const std::int32_t v = multiply_by_quantized_multiplier(ng, p.gamma_multiplier, p.gamma_shift);
      y[i] = static_cast<Out>(clamp_i32(saturate_i32(static_cast<std::int64_t>(v) + beta[i]), -out_max, out_max));
    }
  }
}

// The requantized z is first clamped to +-65535: beyond it y + z saturates either way
// (|y| <= 32767), and the int32 sum cannot overflow.
template <class Z>
void add_requantized_impl(std::int16_t* y, const Z* z, int dim, std::int32_t m, std::int32_t shift) {
  for (int i = 0; i < dim; ++i) {
    const std::int32_t r = clamp_i32(multiply_by_quantized_multiplier(z[i], m, shift), -65535, 65535);
    y[i] = static_cast<std::int16_t>(clamp_i32(y[i] + r, -32767, 32767));
  }
}
// |p 2^2| <= 2^17 and the clamped z term <= 2^18: the int32 sum cannot overflow.
template <class Z>
void add_residual_wide_impl(const std::int16_t* p, const Z* z, int dim, std::int32_t m, std::int32_t shift,
                            std::int32_t* r) {
  for (int i = 0; i < dim; ++i) {
    const std::int32_t zq =
        clamp_i32(multiply_by_quantized_multiplier(z[i], m, shift), -kWideResidualMax, kWideResidualMax);
    r[i] = clamp_i32(p[i] * (1 << kWideResidualShift) + zq, -kWideResidualMax, kWideResidualMax);
  }
}

}  // namespace q
}  // namespace dc

#if defined(__ARM_FEATURE_SIMD32) && !defined(__aarch64__)
#define DC_Q_TWINS_M7 1
#elif defined(__aarch64__) && defined(__ARM_NEON)
#define DC_Q_TWINS_NEON 1
#endif

#if defined(DC_Q_TWINS_M7) || defined(DC_Q_TWINS_NEON)
namespace dc {
namespace q {
namespace twin {

// The name norm_variant() reports ("neon", "m7-dsp").
extern const char* const kName;

void rms_norm_silu(std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const NormParams& p,
                   const std::int16_t* lut);
void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const std::int32_t* beta,
                const NormParams& p, std::int8_t* Y, int ldy);
void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const std::int32_t* beta,
                const NormParams& p, std::int16_t* Y, int ldy);
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy);
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy);
void add_requantized(std::int16_t* y, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift);
void add_requantized(std::int16_t* y, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift);
void add_residual_wide(const std::int16_t* p, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r);
void add_residual_wide(const std::int16_t* p, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r);
std::int32_t squared_distance(const std::int8_t* a, const std::int8_t* b, int dim);
std::int64_t squared_distance(const std::int16_t* a, const std::int16_t* b, int dim);
std::int32_t dot(const std::int8_t* a, const std::int8_t* b, int dim);
std::int64_t dot(const std::int16_t* a, const std::int16_t* b, int dim);
void gru_update(const std::int16_t* gates, int blocks, int block, const std::int16_t* h, const GruTables& t,
                std::int16_t* h_next);

}  // namespace twin
}  // namespace q
}  // namespace dc
#endif
