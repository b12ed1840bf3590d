#include "dreamchunk/quant/int8_kernels.hpp"

#include "dreamchunk/quant/fixed_point.hpp"
#include "quant_twins.hpp"

namespace dc {
namespace q {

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
      y[o] = requantize_wide(acc, requant + 3 * o, lo, hi);
    }
  }
}

std::int32_t silu_lut(std::int32_t t, const std::int16_t* lut, std::int32_t frac_bits, std::int32_t out_max) {
  const std::int32_t u = clamp_i32(t, -32768, 32767) + 32768;
  const std::int32_t i = u >> 8, f = u & 255;
  const std::int32_t v = lut[i] * 256 + (lut[i + 1] - lut[i]) * f;
  return clamp_i32(rounding_divide_by_pot(v, 8 + frac_bits), -out_max, out_max);
}

void gru_update_reference(const std::int16_t* gates, int blocks, int block, const std::int16_t* h,
                          const GruTables& t, std::int16_t* h_next) {
  for (int g = 0; g < blocks; ++g)
    for (int j = 0; j < block; ++j) {
      const int i = g * block + j;
      h_next[i] = gru_element(gates + 3 * block * g, block, j, h[i], t);
    }
}

void rms_norm_silu_reference(std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                             const NormParams& p, const std::int16_t* lut) {
  for (int r = 0; r < n; ++r) {
    std::int16_t* x = X + static_cast<long>(r) * ldx;
    std::int64_t ss = 0;
    for (int i = 0; i < dim; ++i) ss += static_cast<std::int32_t>(x[i]) * x[i];
    const QuantizedMultiplier inv = reciprocal_sqrt(ss / dim + p.eps);
    for (int i = 0; i < dim; ++i) {
      const std::int32_t ng = normalised_times_gamma(x[i], inv, gamma[i], p.norm_frac_bits);
      const std::int32_t t = multiply_by_quantized_multiplier(ng, p.gamma_multiplier, p.gamma_shift);
      x[i] = static_cast<std::int16_t>(silu_lut(t, lut, p.lut_frac_bits, p.out_max));
    }
  }
}

void layer_norm_reference(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                          const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy) {
  layer_norm_impl(X, ldx, n, dim, gamma, beta, p, Y, ldy, 127);
}

void layer_norm_reference(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                          const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy) {
  layer_norm_impl(X, ldx, n, dim, gamma, beta, p, Y, ldy, 32767);
}

std::int32_t squared_distance_reference(const std::int8_t* a, const std::int8_t* b, int dim) {
  std::int32_t s = 0;
  for (int i = 0; i < dim; ++i) {
    const std::int32_t d = a[i] - b[i];
    s += d * d;
  }
  return s;
}

std::int32_t dot_reference(const std::int8_t* a, const std::int8_t* b, int dim) {
  std::int32_t s = 0;
  for (int i = 0; i < dim; ++i) s += a[i] * b[i];
  return s;
}

std::int64_t squared_distance_reference(const std::int16_t* a, const std::int16_t* b, int dim) {
  std::int64_t s = 0;
  for (int i = 0; i < dim; ++i) {
    const std::int64_t d = a[i] - b[i];
    s += d * d;
  }
  return s;
}

std::int64_t dot_reference(const std::int16_t* a, const std::int16_t* b, int dim) {
  std::int64_t s = 0;
  for (int i = 0; i < dim; ++i) s += static_cast<std::int32_t>(a[i]) * b[i];
  return s;
}

}  // namespace q
}  // namespace dc

namespace dc {
namespace q {

void add_residual_wide_reference(const std::int16_t* p, const std::int8_t* z, int dim, std::int32_t m,
                                 std::int32_t shift, std::int32_t* r) {
  add_residual_wide_impl(p, z, dim, m, shift, r);
}
void add_residual_wide_reference(const std::int16_t* p, const std::int16_t* z, int dim, std::int32_t m,
                                 std::int32_t shift, std::int32_t* r) {
  add_residual_wide_impl(p, z, dim, m, shift, r);
}
void layer_norm_wide_reference(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                               const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy) {
  layer_norm_impl(X, ldx, n, dim, gamma, beta, p, Y, ldy, 127);
}
void layer_norm_wide_reference(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                               const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy) {
  layer_norm_impl(X, ldx, n, dim, gamma, beta, p, Y, ldy, 32767);
}

void add_requantized_reference(std::int16_t* y, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift) {
  add_requantized_impl(y, z, dim, m, shift);
}
void add_requantized_reference(std::int16_t* y, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift) {
  add_requantized_impl(y, z, dim, m, shift);
}
}  // namespace q
}  // namespace dc

// ---------------------------------------------------------------------------------------
// The norms' optimised twin: x86-64 AVX2, chosen at run time like linear_avx2. Eight
// elements per step, the same integer operations as the reference, vectorised with two
// identities that hold for every input (tests/core/test_quant.cpp compares the twins on
// random and extreme rows):
//  - saturating_rounding_doubling_high_mul(a, M) with M in [2^30, 2^31) (never INT32_MIN)
//    equals floor((a M + 2^30) / 2^31): for a M < 0 the reference's truncation of
//    (a M + 1 - 2^30) / 2^31 is the ceiling, floor((a M + 1 - 2^30 + 2^31 - 1) / 2^31).
//    The result fits int32, so the low half of a logical 64-bit shift holds it.
//  - the SiLU table's two neighbours lut[i], lut[i + 1] are one 32-bit gather at lut + i.
#if defined(__x86_64__) && defined(__SSE2__)
#include <immintrin.h>

#include "quant_x86.hpp"

namespace dc {
namespace q {
namespace {

#define DC_Q_AVX2 __attribute__((target("avx2")))

DC_Q_AVX2 inline __m256i srdhm8(__m256i a, std::int32_t m) {
  const __m256i mv = _mm256_set1_epi32(m);
  const __m256i nudge = _mm256_set1_epi64x(std::int64_t{1} << 30);
  const __m256i even = _mm256_srli_epi64(_mm256_add_epi64(_mm256_mul_epi32(a, mv), nudge), 31);
  const __m256i odd = _mm256_slli_epi64(
      _mm256_add_epi64(_mm256_mul_epi32(_mm256_srli_epi64(a, 32), mv), nudge), 1);  // result in the high half
  return _mm256_blend_epi32(even, odd, 0xAA);
}

// The per-call constants of the lane-wise routines, prepared once per row or call (as
// locals the compiler keeps them in registers; read through the NormParams reference in
// the element loop, every 128-bit store of an output may alias them, so each would be
// loaded and broadcast again every turn).
struct Pot8 {  // rounding_divide_by_pot by a fixed exponent
  __m256i mask, half;
  __m128i count;
};
DC_Q_AVX2 inline Pot8 pot8(int exponent) {
  const std::int32_t mask = static_cast<std::int32_t>((std::uint32_t{1} << exponent) - 1u);
  return {_mm256_set1_epi32(mask), _mm256_set1_epi32(mask >> 1), _mm_cvtsi32_si128(exponent)};
}
DC_Q_AVX2 inline __m256i rounding_divide_by_pot8(__m256i x, const Pot8& c) {
  const __m256i remainder = _mm256_and_si256(x, c.mask);
  // threshold = mask / 2 + (x < 0): cmpgt gives -1 where x < 0.
  const __m256i threshold = _mm256_sub_epi32(c.half, _mm256_cmpgt_epi32(_mm256_setzero_si256(), x));
  return _mm256_sub_epi32(_mm256_sra_epi32(x, c.count), _mm256_cmpgt_epi32(remainder, threshold));
}

// multiply_by_quantized_multiplier on eight lanes, one (M, shift) for all.
struct Mbqm8 {
  std::int32_t m;
  bool left;                 // shift > 0: a saturating left shift first
  __m256i over, under;       // its bounds, INT32_MAX >> shift and its negative - 1
  __m128i count;             // shift
  Pot8 right;                // shift <= 0: the rounding division by 2^-shift
};
DC_Q_AVX2 inline Mbqm8 mbqm8_prepare(std::int32_t m, int shift) {
  const std::int32_t limit = shift > 0 ? INT32_MAX >> shift : 0;
  return {m, shift > 0, _mm256_set1_epi32(limit), _mm256_set1_epi32(-limit - 1),
          _mm_cvtsi32_si128(shift > 0 ? shift : 0), pot8(shift > 0 ? 0 : -shift)};
}
DC_Q_AVX2 inline __m256i mbqm8(__m256i x, const Mbqm8& c) {
  if (c.left) {
    __m256i v = _mm256_sll_epi32(x, c.count);
    v = _mm256_blendv_epi8(v, _mm256_set1_epi32(INT32_MAX), _mm256_cmpgt_epi32(x, c.over));
    v = _mm256_blendv_epi8(v, _mm256_set1_epi32(INT32_MIN), _mm256_cmpgt_epi32(c.under, x));
    return srdhm8(v, c.m);
  }
  return rounding_divide_by_pot8(srdhm8(x, c.m), c.right);
}

DC_Q_AVX2 inline __m256i clamp8(__m256i x, std::int32_t lo, std::int32_t hi) {
  return _mm256_min_epi32(_mm256_max_epi32(x, _mm256_set1_epi32(lo)), _mm256_set1_epi32(hi));
}
DC_Q_AVX2 inline __m256i clamp8(__m256i x, __m256i lo, __m256i hi) {
  return _mm256_min_epi32(_mm256_max_epi32(x, lo), hi);
}

// silu_lut on eight lanes (the SiLU, sigmoid and tanh tables).
struct Lut8 {
  const std::int16_t* lut;
  Pot8 round;  // by 2^(8 + frac_bits)
  __m256i lo, hi;  // -out_max, out_max
  __m256i in_lo, in_hi, offset;  // the input's int16 clamp and the table's origin
};
DC_Q_AVX2 inline Lut8 lut8(const std::int16_t* lut, std::int32_t frac_bits, std::int32_t out_max) {
  return {lut, pot8(8 + frac_bits), _mm256_set1_epi32(-out_max), _mm256_set1_epi32(out_max),
          _mm256_set1_epi32(-32768), _mm256_set1_epi32(32767), _mm256_set1_epi32(32768)};
}
DC_Q_AVX2 inline __m256i silu_lut8(__m256i t, const Lut8& c) {
  const __m256i u = _mm256_add_epi32(clamp8(t, c.in_lo, c.in_hi), c.offset);
  const __m256i i = _mm256_srli_epi32(u, 8);
  const __m256i f = _mm256_and_si256(u, _mm256_set1_epi32(255));
  // i <= 255: the 32-bit read at lut + i stays inside the 257 entries.
  const __m256i pair = _mm256_i32gather_epi32(reinterpret_cast<const int*>(c.lut), i, 2);
  const __m256i lo = _mm256_srai_epi32(_mm256_slli_epi32(pair, 16), 16);
  const __m256i hi = _mm256_srai_epi32(pair, 16);
  const __m256i v = _mm256_add_epi32(_mm256_slli_epi32(lo, 8), _mm256_mullo_epi32(_mm256_sub_epi32(hi, lo), f));
  return clamp8(rounding_divide_by_pot8(v, c.round), c.lo, c.hi);
}

// normalised_times_gamma on eight lanes. Q15: rounding_narrow_i64(n gamma, 4) without
// 64-bit lanes. With n = 16 n_h + n_l (n_h = n >> 4, n_l = n & 15) the product is
// T = 16 n_h gamma + q, q = n_l gamma, so floor(T / 16) = n_h gamma + floor(q / 16) and
// T mod 16 = q mod 16; ties go away from zero by T's sign, which is that of n gamma: the
// sign bit of n ^ gamma (where n or gamma is 0, T = q = 0 and no rounding happens). Every
// term fits int32: |n_h gamma| <= 65535 x 32767 < 2^31, |q| < 2^19.
template <int kFracBits>  // a template parameter: no branch in the element loops
DC_Q_AVX2 inline Mbqm8 normalise8_prepare(const QuantizedMultiplier& r) {
  return mbqm8_prepare(r.multiplier, r.shift + kFracBits);
}
template <int kFracBits>
DC_Q_AVX2 inline __m256i normalised_times_gamma8(__m256i x, const Mbqm8& r, __m256i gamma) {
  if (kFracBits == kNormFracBits)
    return _mm256_mullo_epi32(clamp8(mbqm8(x, r), -65535, 65535), gamma);
  constexpr int kExtra = kNormFracBitsFine - kNormFracBits;
  static_assert(kExtra == 4, "the narrowing below divides by 16");
  const __m256i n = clamp8(mbqm8(x, r), -(65535 << kExtra), 65535 << kExtra);
  const __m256i fifteen = _mm256_set1_epi32(15);
  const __m256i high = _mm256_mullo_epi32(_mm256_srai_epi32(n, 4), gamma);
  const __m256i q = _mm256_mullo_epi32(_mm256_and_si256(n, fifteen), gamma);
  // threshold 7 + (T < 0): the sign mask of n ^ gamma is -1 where T < 0.
  const __m256i threshold = _mm256_sub_epi32(_mm256_set1_epi32(7), _mm256_srai_epi32(_mm256_xor_si256(n, gamma), 31));
  const __m256i up = _mm256_cmpgt_epi32(_mm256_and_si256(q, fifteen), threshold);  // -1 where rounded up
  return _mm256_sub_epi32(_mm256_add_epi32(high, _mm256_srai_epi32(q, 4)), up);
}

DC_Q_AVX2 inline __m256i load8_i16(const std::int16_t* p) {
  return _mm256_cvtepi16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)));
}

DC_Q_AVX2 inline void store8_i16(std::int16_t* p, __m256i v) {  // |v| <= 32767: packs is exact
  const __m128i packed = _mm_packs_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
  _mm_storeu_si128(reinterpret_cast<__m128i*>(p), packed);
}

DC_Q_AVX2 inline void store8(std::int16_t* p, __m256i v) { store8_i16(p, v); }
DC_Q_AVX2 inline void store8(std::int8_t* p, __m256i v) {  // |v| <= 127
  const __m128i w = _mm_packs_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
  _mm_storel_epi64(reinterpret_cast<__m128i*>(p), _mm_packs_epi16(w, w));
}

// Sum of x^2 over a row, exact: PMADDWD pair sums (< 2^31 for |x| <= 32767) split into
// high and low 16 bits, each summed in int32 lanes (no overflow below 2^16 elements).
DC_Q_AVX2 inline std::int64_t sum_squares(const std::int16_t* x, int dim, int* done) {
  const int end = dim / 16 * 16;
  __m256i hi = _mm256_setzero_si256(), lo = hi;
  const __m256i low16 = _mm256_set1_epi32(0xFFFF);
  for (int i = 0; i < end; i += 16) {
    const __m256i v = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(x + i));
    const __m256i p = _mm256_madd_epi16(v, v);
    hi = _mm256_add_epi32(hi, _mm256_srai_epi32(p, 16));
    lo = _mm256_add_epi32(lo, _mm256_and_si256(p, low16));
  }
  *done = end;
  return x86::hsum_wide_avx2(hi, lo);
}

template <int kFracBits>
DC_Q_AVX2 void rms_norm_silu_avx2(std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                                  const NormParams& p, const std::int16_t* lut) {
  const int end = dim / 8 * 8;
  const Mbqm8 to_t = mbqm8_prepare(p.gamma_multiplier, p.gamma_shift);
  const Lut8 silu = lut8(lut, p.lut_frac_bits, p.out_max);
  for (int r = 0; r < n; ++r) {
    std::int16_t* x = X + static_cast<long>(r) * ldx;
    int i0 = 0;
    std::int64_t ss = sum_squares(x, dim, &i0);
    for (int i = i0; i < dim; ++i) ss += static_cast<std::int32_t>(x[i]) * x[i];
    const QuantizedMultiplier inv = reciprocal_sqrt(ss / dim + p.eps);
    const Mbqm8 norm = normalise8_prepare<kFracBits>(inv);
    for (int i = 0; i < end; i += 8) {
      const __m256i ng = normalised_times_gamma8<kFracBits>(load8_i16(x + i), norm, load8_i16(gamma + i));
      store8_i16(x + i, silu_lut8(mbqm8(ng, to_t), silu));
    }
    for (int i = end; i < dim; ++i) {
      const std::int32_t ng = normalised_times_gamma(x[i], inv, gamma[i], p.norm_frac_bits);
      const std::int32_t t = multiply_by_quantized_multiplier(ng, p.gamma_multiplier, p.gamma_shift);
      x[i] = static_cast<std::int16_t>(silu_lut(t, lut, p.lut_frac_bits, p.out_max));
    }
  }
}

DC_Q_AVX2 inline __m256i load8_in(const std::int16_t* p) { return load8_i16(p); }
DC_Q_AVX2 inline __m256i load8_in(const std::int32_t* p) {
  return _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p));
}

// In: int16 rows, or the wide residual's int32 rows (|x| <= 2^18, dim <= 256): in both
// d = dim x - sum stays below 2^27, as the reference's bounds.
template <int kFracBits, class In, class Out>
DC_Q_AVX2 void layer_norm_avx2(const In* X, int ldx, int n, int dim, const std::int16_t* gamma,
                               const std::int32_t* beta, const NormParams& p, Out* Y, int ldy,
                               std::int32_t out_max) {
  const int end = dim / 8 * 8;
  const Mbqm8 to_out = mbqm8_prepare(p.gamma_multiplier, p.gamma_shift);
  const __m256i maxv = _mm256_set1_epi32(out_max), minv = _mm256_set1_epi32(-out_max);
  for (int r = 0; r < n; ++r) {
    const In* x = X + static_cast<long>(r) * ldx;
    Out* y = Y + static_cast<long>(r) * ldy;
    std::int32_t sum = 0;
    for (int i = 0; i < dim; ++i) sum += x[i];
    // d = dim x - sum (|d| < 2^27 for dim <= 1024), d^2 in int64 lanes.
    const __m256i dimv = _mm256_set1_epi32(dim), sumv = _mm256_set1_epi32(sum);
    __m256i acc = _mm256_setzero_si256();
    for (int i = 0; i < end; i += 8) {
      const __m256i d = _mm256_sub_epi32(_mm256_mullo_epi32(load8_in(x + i), dimv), sumv);
      acc = _mm256_add_epi64(acc, _mm256_mul_epi32(d, d));
      const __m256i dh = _mm256_srli_epi64(d, 32);
      acc = _mm256_add_epi64(acc, _mm256_mul_epi32(dh, dh));
    }
    alignas(32) std::int64_t a4[4];
    _mm256_store_si256(reinterpret_cast<__m256i*>(a4), acc);
    std::int64_t ss = a4[0] + a4[1] + a4[2] + a4[3];
    for (int i = end; i < dim; ++i) {
      const std::int64_t d = static_cast<std::int64_t>(x[i]) * dim - sum;
      ss += d * d;
    }
    const QuantizedMultiplier inv = reciprocal_sqrt(ss / dim + p.eps);
    const Mbqm8 norm = normalise8_prepare<kFracBits>(inv);
    for (int i = 0; i < end; i += 8) {
      const __m256i d = _mm256_sub_epi32(_mm256_mullo_epi32(load8_in(x + i), dimv), sumv);
      const __m256i ng = normalised_times_gamma8<kFracBits>(d, norm, load8_i16(gamma + i));
      const __m256i v = mbqm8(ng, to_out);
      const __m256i b = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(beta + i));
      // saturate_i32(v + b) then clamp: where the 32-bit sum wraps (v and b of one sign,
      // the sum of the other) the true sum is beyond int32, so the clamp's bound of v's sign.
      const __m256i s = _mm256_add_epi32(v, b);
      const __m256i wrapped = _mm256_andnot_si256(_mm256_xor_si256(v, b), _mm256_xor_si256(s, v));
      const __m256i bound = _mm256_blendv_epi8(maxv, minv, _mm256_srai_epi32(v, 31));  // sign of v selects
      store8(y + i, _mm256_blendv_epi8(clamp8(s, minv, maxv), bound, _mm256_srai_epi32(wrapped, 31)));
    }
    for (int i = end; i < dim; ++i) {
      const std::int32_t ng = normalised_times_gamma(x[i] * dim - sum, inv, gamma[i], p.norm_frac_bits);
      const std::int32_t v = multiply_by_quantized_multiplier(ng, p.gamma_multiplier, p.gamma_shift);
      y[i] = static_cast<Out>(clamp_i32(saturate_i32(static_cast<std::int64_t>(v) + beta[i]), -out_max, out_max));
    }
  }
}

// The GRU's gated update eight elements of a block at a time: the three tables by
// silu_lut8, r g_c in int32 (|r| <= 32767, |g_c| <= 32767), u (c - h) < 2^31 as the
// reference's bound; the block's tail by the reference's element.
DC_Q_AVX2 void gru_update_avx2(const std::int16_t* gates, int blocks, int block, const std::int16_t* h,
                               const GruTables& t, std::int16_t* h_next) {
  const int end = block / 8 * 8;
  const Lut8 reset = lut8(t.reset, 0, 32767), candidate = lut8(t.candidate, 0, 32767), update = lut8(t.update, 0, 32767);
  const Mbqm8 to_rc = mbqm8_prepare(t.reset_multiplier, t.reset_shift);
  const Pot8 q15 = pot8(15);
  for (int g = 0; g < blocks; ++g) {
    const std::int16_t* gr = gates + 3 * block * g;
    const std::int16_t* hg = h + g * block;
    std::int16_t* out = h_next + g * block;
    for (int j = 0; j < end; j += 8) {
      const __m256i r = silu_lut8(load8_i16(gr + j), reset);
      const __m256i rc = clamp8(mbqm8(_mm256_mullo_epi32(r, load8_i16(gr + block + j)), to_rc), -32767, 32767);
      const __m256i c = silu_lut8(rc, candidate);
      const __m256i u = silu_lut8(load8_i16(gr + 2 * block + j), update);
      const __m256i hv = load8_i16(hg + j);
      store8_i16(out + j, _mm256_add_epi32(hv, rounding_divide_by_pot8(_mm256_mullo_epi32(u, _mm256_sub_epi32(c, hv)), q15)));
    }
    for (int j = end; j < block; ++j) out[j] = gru_element(gr, block, j, hg[j], t);
  }
}

DC_Q_AVX2 inline __m256i load8_i8(const std::int8_t* p) {
  return _mm256_cvtepi8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p)));
}
DC_Q_AVX2 inline __m256i load8(const std::int8_t* p) { return load8_i8(p); }
DC_Q_AVX2 inline __m256i load8(const std::int16_t* p) { return load8_i16(p); }

template <class Z>
DC_Q_AVX2 void add_requantized_avx2(std::int16_t* y, const Z* z, int dim, std::int32_t m, std::int32_t shift) {
  const int end = dim / 8 * 8;
  const Mbqm8 rq = mbqm8_prepare(m, shift);
  for (int i = 0; i < end; i += 8) {
    const __m256i v = _mm256_add_epi32(load8_i16(y + i), clamp8(mbqm8(load8(z + i), rq), -65535, 65535));
    store8_i16(y + i, clamp8(v, -32767, 32767));
  }
  add_requantized_impl(y + end, z + end, dim - end, m, shift);
}

template <class Z>
DC_Q_AVX2 void add_residual_wide_avx2(const std::int16_t* p, const Z* z, int dim, std::int32_t m, std::int32_t shift,
                                      std::int32_t* r) {
  const int end = dim / 8 * 8;
  const Mbqm8 rq = mbqm8_prepare(m, shift);
  for (int i = 0; i < end; i += 8) {
    const __m256i zq = clamp8(mbqm8(load8(z + i), rq), -kWideResidualMax, kWideResidualMax);
    const __m256i v = _mm256_add_epi32(_mm256_slli_epi32(load8_i16(p + i), kWideResidualShift), zq);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(r + i), clamp8(v, -kWideResidualMax, kWideResidualMax));
  }
  add_residual_wide_impl(p + end, z + end, dim - end, m, shift, r + end);
}

// Every LayerNorm entry (int16 or the wide residual's int32 rows, int8 or int16 out): the
// AVX2 twin in the file's Q format, else the reference.
template <class In, class Out>
void layer_norm_dispatch(const In* X, int ldx, int n, int dim, const std::int16_t* gamma, const std::int32_t* beta,
                         const NormParams& p, Out* Y, int ldy, std::int32_t out_max) {
  if (!x86::has_avx2())
    layer_norm_impl(X, ldx, n, dim, gamma, beta, p, Y, ldy, out_max);
  else if (p.norm_frac_bits == kNormFracBits)
    layer_norm_avx2<kNormFracBits>(X, ldx, n, dim, gamma, beta, p, Y, ldy, out_max);
  else
    layer_norm_avx2<kNormFracBitsFine>(X, ldx, n, dim, gamma, beta, p, Y, ldy, out_max);
}

// Lane totals of the distance and dot-product accumulators.
DC_Q_AVX2 inline std::int32_t hsum8_i32(__m256i v) {
  alignas(32) std::int32_t lanes[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(lanes), v);
  std::int32_t s = 0;
  for (std::int32_t x : lanes) s += x;
  return s;
}
DC_Q_AVX2 inline std::int64_t hsum4_i64(__m256i v) {
  alignas(32) std::int64_t lanes[4];
  _mm256_store_si256(reinterpret_cast<__m256i*>(lanes), v);
  return lanes[0] + lanes[1] + lanes[2] + lanes[3];
}

// The int16 latents' exact squared distance (the int16-latent matcher): differences in
// int32 lanes (|d| <= 65534), their squares by VPMULDQ on the even and the odd lanes
// into int64 lanes, eight elements a turn.
DC_Q_AVX2 std::int64_t squared_distance_avx2(const std::int16_t* a, const std::int16_t* b, int dim) {
  __m256i acc = _mm256_setzero_si256();
  int i = 0;
  for (; i + 8 <= dim; i += 8) {
    const __m256i d = _mm256_sub_epi32(load8_i16(a + i), load8_i16(b + i));
    const __m256i odd = _mm256_srli_epi64(d, 32);
    acc = _mm256_add_epi64(acc, _mm256_add_epi64(_mm256_mul_epi32(d, d), _mm256_mul_epi32(odd, odd)));
  }
  return hsum4_i64(acc) + squared_distance_reference(a + i, b + i, dim - i);
}

// The int8 latents' squared distance: differences in int16 lanes (|d| <= 254), VPMADDWD
// pair sums of their squares into int32 lanes (the reference's int32 bound), 16 a turn.
DC_Q_AVX2 std::int32_t squared_distance_avx2(const std::int8_t* a, const std::int8_t* b, int dim) {
  __m256i acc = _mm256_setzero_si256();
  int i = 0;
  for (; i + 16 <= dim; i += 16) {
    const __m256i d = _mm256_sub_epi16(_mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(a + i))),
                                       _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(b + i))));
    acc = _mm256_add_epi32(acc, _mm256_madd_epi16(d, d));
  }
  return hsum8_i32(acc) + squared_distance_reference(a + i, b + i, dim - i);
}

// The dot products (the cosine matcher): int8 widened to int16 lanes, VPMADDWD pair sums
// into int32 lanes (|a b| <= 2^14, the reference's int32 bound); int16 in int32 lanes,
// VPMULDQ of the even and the odd lanes into int64 lanes (exact for -32768 too, where a
// VPMADDWD pair sum would wrap).
DC_Q_AVX2 std::int32_t dot_avx2(const std::int8_t* a, const std::int8_t* b, int dim) {
  __m256i acc = _mm256_setzero_si256();
  int i = 0;
  for (; i + 16 <= dim; i += 16)
    acc = _mm256_add_epi32(acc, _mm256_madd_epi16(
                                    _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(a + i))),
                                    _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(b + i)))));
  return hsum8_i32(acc) + dot_reference(a + i, b + i, dim - i);
}
DC_Q_AVX2 std::int64_t dot_avx2(const std::int16_t* a, const std::int16_t* b, int dim) {
  __m256i acc = _mm256_setzero_si256();
  int i = 0;
  for (; i + 8 <= dim; i += 8) {
    const __m256i x = load8_i16(a + i), y = load8_i16(b + i);
    acc = _mm256_add_epi64(acc, _mm256_add_epi64(_mm256_mul_epi32(x, y),
                                                 _mm256_mul_epi32(_mm256_srli_epi64(x, 32), _mm256_srli_epi64(y, 32))));
  }
  return hsum4_i64(acc) + dot_reference(a + i, b + i, dim - i);
}

}  // namespace

void add_requantized(std::int16_t* y, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift) {
  if (x86::has_avx2())
    add_requantized_avx2(y, z, dim, m, shift);
  else
    add_requantized_reference(y, z, dim, m, shift);
}
void add_requantized(std::int16_t* y, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift) {
  if (x86::has_avx2())
    add_requantized_avx2(y, z, dim, m, shift);
  else
    add_requantized_reference(y, z, dim, m, shift);
}

std::int64_t squared_distance(const std::int16_t* a, const std::int16_t* b, int dim) {
  return x86::has_avx2() ? squared_distance_avx2(a, b, dim) : squared_distance_reference(a, b, dim);
}
std::int32_t squared_distance(const std::int8_t* a, const std::int8_t* b, int dim) {
  return x86::has_avx2() ? squared_distance_avx2(a, b, dim) : squared_distance_reference(a, b, dim);
}
std::int32_t dot(const std::int8_t* a, const std::int8_t* b, int dim) {
  return x86::has_avx2() ? dot_avx2(a, b, dim) : dot_reference(a, b, dim);
}
std::int64_t dot(const std::int16_t* a, const std::int16_t* b, int dim) {
  return x86::has_avx2() ? dot_avx2(a, b, dim) : dot_reference(a, b, dim);
}

void gru_update(const std::int16_t* gates, int blocks, int block, const std::int16_t* h, const GruTables& t,
                std::int16_t* h_next) {
  if (x86::has_avx2())
    gru_update_avx2(gates, blocks, block, h, t, h_next);
  else
    gru_update_reference(gates, blocks, block, h, t, h_next);
}

const char* norm_variant() { return x86::has_avx2() ? "avx2" : "reference"; }

void rms_norm_silu(std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const NormParams& p,
                   const std::int16_t* lut) {
  if (x86::has_avx2())
    p.norm_frac_bits == kNormFracBits ? rms_norm_silu_avx2<kNormFracBits>(X, ldx, n, dim, gamma, p, lut)
                                      : rms_norm_silu_avx2<kNormFracBitsFine>(X, ldx, n, dim, gamma, p, lut);
  else
    rms_norm_silu_reference(X, ldx, n, dim, gamma, p, lut);
}

void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy) {
  layer_norm_dispatch(X, ldx, n, dim, gamma, beta, p, Y, ldy, 127);
}

void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy) {
  layer_norm_dispatch(X, ldx, n, dim, gamma, beta, p, Y, ldy, 32767);
}

void add_residual_wide(const std::int16_t* p, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r) {
  if (x86::has_avx2())
    add_residual_wide_avx2(p, z, dim, m, shift, r);
  else
    add_residual_wide_reference(p, z, dim, m, shift, r);
}
void add_residual_wide(const std::int16_t* p, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r) {
  if (x86::has_avx2())
    add_residual_wide_avx2(p, z, dim, m, shift, r);
  else
    add_residual_wide_reference(p, z, dim, m, shift, r);
}
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy) {
  layer_norm_dispatch(X, ldx, n, dim, gamma, beta, p, Y, ldy, 127);
}
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy) {
  layer_norm_dispatch(X, ldx, n, dim, gamma, beta, p, Y, ldy, 32767);
}

}  // namespace q
}  // namespace dc

#else  // Arm: the twins of quant_kernels_neon.cpp / quant_kernels_m7.cpp; elsewhere the references

#if defined(DC_Q_TWINS_M7) || defined(DC_Q_TWINS_NEON)
#define DC_Q_TWIN(f) twin::f
#define DC_Q_TWIN_NAME twin::kName
#else
#define DC_Q_TWIN(f) f##_reference
#define DC_Q_TWIN_NAME "reference"
#endif

namespace dc {
namespace q {

const char* norm_variant() { return DC_Q_TWIN_NAME; }

std::int32_t squared_distance(const std::int8_t* a, const std::int8_t* b, int dim) {
  return DC_Q_TWIN(squared_distance)(a, b, dim);
}
std::int64_t squared_distance(const std::int16_t* a, const std::int16_t* b, int dim) {
  return DC_Q_TWIN(squared_distance)(a, b, dim);
}
std::int32_t dot(const std::int8_t* a, const std::int8_t* b, int dim) { return DC_Q_TWIN(dot)(a, b, dim); }
std::int64_t dot(const std::int16_t* a, const std::int16_t* b, int dim) { return DC_Q_TWIN(dot)(a, b, dim); }
void add_requantized(std::int16_t* y, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift) {
  DC_Q_TWIN(add_requantized)(y, z, dim, m, shift);
}
void add_requantized(std::int16_t* y, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift) {
  DC_Q_TWIN(add_requantized)(y, z, dim, m, shift);
}
void rms_norm_silu(std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const NormParams& p,
                   const std::int16_t* lut) {
  DC_Q_TWIN(rms_norm_silu)(X, ldx, n, dim, gamma, p, lut);
}
void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy) {
  DC_Q_TWIN(layer_norm)(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}
void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy) {
  DC_Q_TWIN(layer_norm)(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}
void add_residual_wide(const std::int16_t* p, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r) {
  DC_Q_TWIN(add_residual_wide)(p, z, dim, m, shift, r);
}
void add_residual_wide(const std::int16_t* p, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r) {
  DC_Q_TWIN(add_residual_wide)(p, z, dim, m, shift, r);
}
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy) {
  DC_Q_TWIN(layer_norm_wide)(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy) {
  DC_Q_TWIN(layer_norm_wide)(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}
void gru_update(const std::int16_t* gates, int blocks, int block, const std::int16_t* h, const GruTables& t,
                std::int16_t* h_next) {
  DC_Q_TWIN(gru_update)(gates, blocks, block, h, t, h_next);
}

}  // namespace q
}  // namespace dc
#endif
