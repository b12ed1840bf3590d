// The aarch64 NEON twins of the norms and the elementwise int8 kernels
// (quant_twins.hpp). Bit for bit the *_reference functions of quant_kernels.cpp: the
// same integer operations, four or eight lanes at a time, with these identities (each
// holds for every input the contracts allow; tests/core/test_quant.cpp and
// test_quant_rssm.cpp compare the twins on random and extreme rows):
//  - SQRDMULH (vqrdmulhq) is saturate((2 a b + 2^31) >> 32) = floor((a b + 2^30) / 2^31),
//    saturating only at a = b = INT32_MIN. That is saturating_rounding_doubling_high_mul
//    for every input: for a b < 0 the reference's truncation of (a b + 1 - 2^30) / 2^31
//    is the ceiling, floor((a b + 1 - 2^30 + 2^31 - 1) / 2^31) = floor((a b + 2^30) / 2^31);
//    and at INT32_MIN x INT32_MIN both give INT32_MAX.
//  - SQSHL (vqshlq) by shift > 0 saturates exactly where the reference does: x << shift
//    fits int32 iff -2^(31-shift) <= x <= 2^(31-shift) - 1 = INT32_MAX >> shift.
//  - rounding_divide_by_pot(x, e), e >= 1, is floor((x + 2^(e-1) - [x < 0]) / 2^e): the
//    reference adds 1 to floor(x / 2^e) where the remainder x mod 2^e exceeds
//    2^(e-1) - 1 + [x < 0]. SRSHL / SRSHR by -e (vrshlq, vrshrq_n) is floor((x + 2^(e-1)) / 2^e)
//    without intermediate overflow, so it is applied to x - [x < 0] (one SSRA of x >> 31).
//    x - 1 cannot wrap in any use here: the high-mul's result is >= -M > INT32_MIN
//    (M < 2^31), and the other operands are far inside int32. e = 0 is the identity:
//    the -1 is masked off.
//  - rounding_narrow_i64(v, 4) for |v| < 2^36 (the Q15 products) is the same identity in
//    int64 lanes; the result fits int32 (|n| <= 65535 x 16, |gamma| <= 32768), so the
//    narrowing SRSHRN holds it and saturate_i32 never acts.
//  - saturate_i32(int64 v + beta) is SQADD (vqaddq_s32).
//  - The SiLU / sigmoid / tanh tables have no gather: the neighbours lut[i], lut[i + 1]
//    are one scalar 32-bit read per element into a vector lane; the index, the fraction
//    and the interpolation stay vector. clamp(t, -32768, 32767) is SQXTN (vqmovn) to
//    int16, t + 32768 is t XOR 0x8000 as uint16, and lut[i] 256 + (lut[i+1] - lut[i]) f
//    is lut[i] (256 - f) + lut[i+1] f (int16 x int16 products summed in int32).
//  - Narrowing (XTN, vmovn) truncates like static_cast, and every stored value is inside
//    the destination type; the GRU's h + s (s may exceed int16, the sum does not) is
//    added modulo 2^16 in uint16 lanes, where the wrap is defined.
//  - Signed vector adds never wrap (GCC's vaddq_s16 / vaddq_s32 are plain C additions of
//    vector types, an overflow UB like a scalar's): every signed lane sum is bounded by
//    the contracts, the int32 rows' sum is taken in uint32 lanes (modulo 2^32 it is the
//    reference's int32 sum), the GRU's h + s in uint16 lanes.
#include "quant_twins.hpp"

#if defined(DC_Q_TWINS_NEON)
#include <arm_neon.h>

#include <cstring>

#include "dreamchunk/quant/fixed_point.hpp"

namespace dc {
namespace q {
namespace twin {

const char* const kName = "neon";

namespace {

// rounding_divide_by_pot by a run-time exponent e in [0, 31], one e for all lanes.
struct RoundShift {
  int32x4_t neg;  // -e, for SRSHL
  int32x4_t en;   // all ones where e > 0: the "- [x < 0]" of the identity above
};
inline RoundShift round_shift(int e) {
  return RoundShift{vdupq_n_s32(-e), vdupq_n_s32(e > 0 ? -1 : 0)};
}
// x != INT32_MIN (see above).
inline int32x4_t rdivpot4(int32x4_t x, const RoundShift& s) {
  return vrshlq_s32(vsraq_n_s32(x, vandq_s32(x, s.en), 31), s.neg);
}
// The same by 15 (the GRU's Q15 gate), x != INT32_MIN.
inline int32x4_t rdivpot15(int32x4_t x) { return vrshrq_n_s32(vsraq_n_s32(x, x, 31), 15); }

// multiply_by_quantized_multiplier with one (M, shift), M in [2^30, 2^31), shift in
// [-31, 30]: x saturated << max(shift, 0), the high-mul, rounded >> max(-shift, 0). A
// shift of 0 either side is the identity, so both branches of the reference are one path.
struct Mbqm {
  int32x4_t left;
  std::int32_t m;
  RoundShift right;
};
inline Mbqm mbqm_setup(std::int32_t m, int shift) {
  return Mbqm{vdupq_n_s32(shift > 0 ? shift : 0), m, round_shift(shift > 0 ? 0 : -shift)};
}
inline int32x4_t mbqm4(int32x4_t x, const Mbqm& q) {
  return rdivpot4(vqrdmulhq_n_s32(vqshlq_s32(x, q.left), q.m), q.right);
}

inline int32x4_t clamp4(int32x4_t x, std::int32_t lo, std::int32_t hi) {
  return vminq_s32(vmaxq_s32(x, vdupq_n_s32(lo)), vdupq_n_s32(hi));
}

// lut[i], lut[i + 1] as one int32, read at byte offset 2 i: lut[i] in the low half (on a
// big-endian target the 32-bit read has it in the high half, so the halves are swapped).
inline std::int32_t lut_pair(const unsigned char* lut, unsigned offset) {
  std::uint32_t w;
  std::memcpy(&w, lut + offset, sizeof w);
#if defined(__AARCH64EB__)
  w = (w << 16) | (w >> 16);
#endif
  return static_cast<std::int32_t>(w);
}

// The table constants of silu_lut(., lut, frac_bits, out_max), frac_bits >= 0.
struct Lut {
  const unsigned char* table;
  RoundShift shift;   // 8 + frac_bits
  int16x8_t out_max;  // min(out_max, 32767)
};
inline Lut lut_setup(const std::int16_t* table, std::int32_t frac_bits, std::int32_t out_max) {
  return Lut{reinterpret_cast<const unsigned char*>(table), round_shift(8 + frac_bits),
             vdupq_n_s16(static_cast<std::int16_t>(out_max < 32767 ? out_max : 32767))};
}

// silu_lut on eight int16 inputs (already clamp(t, -32768, 32767)). The interpolated v
// lies between 256 lut[i] and 256 lut[i + 1], so the rounded v / 2^(8 + frac_bits) lies in
// [-32768, 32767]: XTN to int16 is exact, and the clamp to +-out_max there equals the
// reference's (an out_max beyond 32767 clamps nothing either way).
inline int16x8_t lut8(int16x8_t t, const Lut& l) {
  const uint16x8_t u = veorq_u16(vreinterpretq_u16_s16(t), vdupq_n_u16(0x8000));  // t + 32768
  const uint16x8_t offset = vandq_u16(vshrq_n_u16(u, 7), vdupq_n_u16(0x1FE));     // 2 i, i <= 255
  const int16x8_t f = vreinterpretq_s16_u16(vandq_u16(u, vdupq_n_u16(255)));
  const int16x8_t g = vsubq_s16(vdupq_n_s16(256), f);
  int32x4_t w0 = vdupq_n_s32(0), w1 = vdupq_n_s32(0);
  w0 = vsetq_lane_s32(lut_pair(l.table, vgetq_lane_u16(offset, 0)), w0, 0);
  w0 = vsetq_lane_s32(lut_pair(l.table, vgetq_lane_u16(offset, 1)), w0, 1);
  w0 = vsetq_lane_s32(lut_pair(l.table, vgetq_lane_u16(offset, 2)), w0, 2);
  w0 = vsetq_lane_s32(lut_pair(l.table, vgetq_lane_u16(offset, 3)), w0, 3);
  w1 = vsetq_lane_s32(lut_pair(l.table, vgetq_lane_u16(offset, 4)), w1, 0);
  w1 = vsetq_lane_s32(lut_pair(l.table, vgetq_lane_u16(offset, 5)), w1, 1);
  w1 = vsetq_lane_s32(lut_pair(l.table, vgetq_lane_u16(offset, 6)), w1, 2);
  w1 = vsetq_lane_s32(lut_pair(l.table, vgetq_lane_u16(offset, 7)), w1, 3);
  const int16x8_t lo = vmovn_high_s32(vmovn_s32(w0), w1);              // lut[i]
  const int16x8_t hi = vshrn_high_n_s32(vshrn_n_s32(w0, 16), w1, 16);  // lut[i + 1]
  const int32x4_t v0 = vmlal_s16(vmull_s16(vget_low_s16(lo), vget_low_s16(g)), vget_low_s16(hi), vget_low_s16(f));
  const int32x4_t v1 = vmlal_high_s16(vmull_high_s16(lo, g), hi, f);
  const int16x8_t r = vmovn_high_s32(vmovn_s32(rdivpot4(v0, l.shift)), rdivpot4(v1, l.shift));
  return vmaxq_s16(vminq_s16(r, l.out_max), vnegq_s16(l.out_max));
}
// silu_lut on eight int32 inputs: SQXTN is the clamp to [-32768, 32767].
inline int16x8_t lut8(int32x4_t t0, int32x4_t t1, const Lut& l) {
  return lut8(vqmovn_high_s32(vqmovn_s32(t0), t1), l);
}

inline int32x4_t lo32(int16x8_t v) { return vmovl_s16(vget_low_s16(v)); }
inline int32x4_t hi32(int16x8_t v) { return vmovl_high_s16(v); }

// normalised_times_gamma on four lanes (a template parameter: no branch in the element
// loops). q = (1/sqrt, its shift + kFracBits).
template <int kFracBits>
inline int32x4_t normalised_times_gamma4(int32x4_t x, const Mbqm& q, int32x4_t gamma) {
  if (kFracBits == kNormFracBits) return vmulq_s32(clamp4(mbqm4(x, q), -65535, 65535), gamma);
  constexpr int kExtra = kNormFracBitsFine - kNormFracBits;
  static_assert(kExtra == 4, "the narrowing shift below");
  const int32x4_t n = clamp4(mbqm4(x, q), -(65535 << kExtra), 65535 << kExtra);
  int64x2_t a = vmull_s32(vget_low_s32(n), vget_low_s32(gamma));
  int64x2_t b = vmull_high_s32(n, gamma);
  a = vsraq_n_s64(a, a, 63);  // - [v < 0]
  b = vsraq_n_s64(b, b, 63);
  return vrshrn_high_n_s64(vrshrn_n_s64(a, 4), b, 4);
}

template <int kFracBits>
void rms_norm_silu_neon(std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const NormParams& p,
                        const std::int16_t* table) {
  const int end = dim / 8 * 8;
  const Mbqm gq = mbqm_setup(p.gamma_multiplier, p.gamma_shift);
  const Lut lut = lut_setup(table, p.lut_frac_bits, p.out_max);
  for (int r = 0; r < n; ++r) {
    std::int16_t* x = X + static_cast<long>(r) * ldx;
    // x^2 <= 2^30 in int32 lanes (SMULL), pairs summed into int64 lanes (SADALP).
    int64x2_t acc0 = vdupq_n_s64(0), acc1 = acc0;
    for (int i = 0; i < end; i += 8) {
      const int16x8_t v = vld1q_s16(x + i);
      acc0 = vpadalq_s32(acc0, vmull_s16(vget_low_s16(v), vget_low_s16(v)));
      acc1 = vpadalq_s32(acc1, vmull_high_s16(v, v));
    }
    std::int64_t ss = vaddvq_s64(vaddq_s64(acc0, acc1));
    for (int i = end; i < dim; ++i) ss += static_cast<std::int32_t>(x[i]) * x[i];
    const QuantizedMultiplier inv = reciprocal_sqrt(ss / dim + p.eps);
    const Mbqm nq = mbqm_setup(inv.multiplier, inv.shift + kFracBits);
    for (int i = 0; i < end; i += 8) {
      const int16x8_t v = vld1q_s16(x + i), g = vld1q_s16(gamma + i);
      const int32x4_t t0 = mbqm4(normalised_times_gamma4<kFracBits>(lo32(v), nq, lo32(g)), gq);
      const int32x4_t t1 = mbqm4(normalised_times_gamma4<kFracBits>(hi32(v), nq, hi32(g)), gq);
      vst1q_s16(x + i, lut8(t0, t1, lut));
    }
    for (int i = end; i < dim; ++i) {
      const std::int32_t ng = normalised_times_gamma(x[i], inv, gamma[i], p.norm_frac_bits);
      const std::int32_t t = multiply_by_quantized_multiplier(ng, p.gamma_multiplier, p.gamma_shift);
      x[i] = static_cast<std::int16_t>(silu_lut(t, table, p.lut_frac_bits, p.out_max));
    }
  }
}

// Eight inputs of a LayerNorm row as two int32 quads.
inline void load8_in(const std::int16_t* x, int32x4_t* a, int32x4_t* b) {
  const int16x8_t v = vld1q_s16(x);
  *a = lo32(v);
  *b = hi32(v);
}
inline void load8_in(const std::int32_t* x, int32x4_t* a, int32x4_t* b) {
  *a = vld1q_s32(x);
  *b = vld1q_s32(x + 4);
}
// The row's sum over the first `end` elements, returned modulo 2^32 (the caller adds the
// tail there; the reference's int32 sum does not overflow, so this is it). int16 rows:
// SADALP pair sums, a lane's |sum| <= 32768 dim / 4; int32 rows in uint32 lanes.
inline std::uint32_t sum8(const std::int16_t* x, int end) {
  int32x4_t acc = vdupq_n_s32(0);
  for (int i = 0; i < end; i += 8) acc = vpadalq_s16(acc, vld1q_s16(x + i));
  return static_cast<std::uint32_t>(vaddvq_s32(acc));
}
inline std::uint32_t sum8(const std::int32_t* x, int end) {
  uint32x4_t acc = vdupq_n_u32(0);
  for (int i = 0; i < end; i += 4) acc = vaddq_u32(acc, vreinterpretq_u32_s32(vld1q_s32(x + i)));
  return vaddvq_u32(acc);
}

// clamp(v, -127, 127) / clamp(v, -32767, 32767) of two int32 quads, stored: SQXTN
// saturates to the narrower type's range, which contains the clamp's, so the clamp after
// it (one int16 / int8 max, the saturated top already the bound) is the same.
inline void store8_clamped(std::int16_t* y, int32x4_t a, int32x4_t b) {
  vst1q_s16(y, vmaxq_s16(vqmovn_high_s32(vqmovn_s32(a), b), vdupq_n_s16(-32767)));
}
inline void store8_clamped(std::int8_t* y, int32x4_t a, int32x4_t b) {
  vst1_s8(y, vmax_s8(vqmovn_s16(vqmovn_high_s32(vqmovn_s32(a), b)), vdup_n_s8(-127)));
}
template <class Out>
constexpr std::int32_t kOutMax = sizeof(Out) == 1 ? 127 : 32767;

// In: int16 rows, or the wide residual's int32 rows (|x| <= 2^18, dim <= 256): in both
// d = dim x - sum fits int32 (the reference computes it so), d^2 in int64 lanes (SMLAL).
template <int kFracBits, class In, class Out>
void layer_norm_neon(const In* X, int ldx, int n, int dim, const std::int16_t* gamma, const std::int32_t* beta,
                     const NormParams& p, Out* Y, int ldy) {
  constexpr std::int32_t out_max = kOutMax<Out>;
  const int end = dim / 8 * 8;
  const Mbqm gq = mbqm_setup(p.gamma_multiplier, p.gamma_shift);
  for (int r = 0; r < n; ++r) {
    const In* x = X + static_cast<long>(r) * ldx;
    Out* y = Y + static_cast<long>(r) * ldy;
    std::uint32_t usum = sum8(x, end);
    for (int i = end; i < dim; ++i) usum += static_cast<std::uint32_t>(x[i]);
    const auto sum = static_cast<std::int32_t>(usum);
    const int32x4_t sumv = vdupq_n_s32(sum);
    int64x2_t acc0 = vdupq_n_s64(0), acc1 = acc0;
    for (int i = 0; i < end; i += 8) {
      int32x4_t a, b;
      load8_in(x + i, &a, &b);
      const int32x4_t da = vsubq_s32(vmulq_n_s32(a, dim), sumv), db = vsubq_s32(vmulq_n_s32(b, dim), sumv);
      acc0 = vmlal_s32(acc0, vget_low_s32(da), vget_low_s32(da));
      acc1 = vmlal_high_s32(acc1, da, da);
      acc0 = vmlal_s32(acc0, vget_low_s32(db), vget_low_s32(db));
      acc1 = vmlal_high_s32(acc1, db, db);
    }
    std::int64_t ss = vaddvq_s64(vaddq_s64(acc0, acc1));
    for (int i = end; i < dim; ++i) {
      const std::int64_t d = static_cast<std::int64_t>(x[i]) * dim - sum;
      ss += d * d;
    }
    const QuantizedMultiplier inv = reciprocal_sqrt(ss / dim + p.eps);
    const Mbqm nq = mbqm_setup(inv.multiplier, inv.shift + kFracBits);
    for (int i = 0; i < end; i += 8) {
      int32x4_t a, b;
      load8_in(x + i, &a, &b);
      const int16x8_t g = vld1q_s16(gamma + i);
      const int32x4_t da = vsubq_s32(vmulq_n_s32(a, dim), sumv), db = vsubq_s32(vmulq_n_s32(b, dim), sumv);
      const int32x4_t va = mbqm4(normalised_times_gamma4<kFracBits>(da, nq, lo32(g)), gq);
      const int32x4_t vb = mbqm4(normalised_times_gamma4<kFracBits>(db, nq, hi32(g)), gq);
      const int32x4_t sa = vqaddq_s32(va, vld1q_s32(beta + i)), sb = vqaddq_s32(vb, vld1q_s32(beta + i + 4));
      store8_clamped(y + i, sa, sb);
    }
    for (int i = end; i < dim; ++i) {
      const std::int32_t ng = normalised_times_gamma(x[i] * dim - sum, inv, gamma[i], p.norm_frac_bits);
      const std::int32_t v = multiply_by_quantized_multiplier(ng, p.gamma_multiplier, p.gamma_shift);
      y[i] = static_cast<Out>(clamp_i32(saturate_i32(static_cast<std::int64_t>(v) + beta[i]), -out_max, out_max));
    }
  }
}

// Out fixes the clamp: int8 +-127, int16 +-32767, as the references' entries.
template <class In, class Out>
void layer_norm_dispatch(const In* X, int ldx, int n, int dim, const std::int16_t* gamma, const std::int32_t* beta,
                         const NormParams& p, Out* Y, int ldy) {
  if (p.norm_frac_bits == kNormFracBits)
    layer_norm_neon<kNormFracBits>(X, ldx, n, dim, gamma, beta, p, Y, ldy);
  else
    layer_norm_neon<kNormFracBitsFine>(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}

// Eight z values as two int32 quads.
inline void load8_z(const std::int8_t* z, int32x4_t* a, int32x4_t* b) {
  const int16x8_t v = vmovl_s8(vld1_s8(z));
  *a = lo32(v);
  *b = hi32(v);
}
inline void load8_z(const std::int16_t* z, int32x4_t* a, int32x4_t* b) {
  const int16x8_t v = vld1q_s16(z);
  *a = lo32(v);
  *b = hi32(v);
}

// clamp(y + clamp(r, +-65535), +-32767) = clamp(saturate_i32(y + r), +-32767) for
// |y| <= 32767 (beyond +-65535 both reach the bound of r's sign): SQADD, then SQXTN to
// int16 and one max for the -32767.
template <class Z>
void add_requantized_neon(std::int16_t* y, const Z* z, int dim, std::int32_t m, std::int32_t shift) {
  const int end = dim / 8 * 8;
  const Mbqm q = mbqm_setup(m, shift);
  for (int i = 0; i < end; i += 8) {
    int32x4_t za, zb;
    load8_z(z + i, &za, &zb);
    const int16x8_t yv = vld1q_s16(y + i);
    store8_clamped(y + i, vqaddq_s32(lo32(yv), mbqm4(za, q)), vqaddq_s32(hi32(yv), mbqm4(zb, q)));
  }
  add_requantized_impl(y + end, z + end, dim - end, m, shift);
}

// p 2^2 by SSHLL, |p 2^2| <= 2^17 + the clamped term <= 2^18: exact in int32.
template <class Z>
void add_residual_wide_neon(const std::int16_t* p, const Z* z, int dim, std::int32_t m, std::int32_t shift,
                            std::int32_t* r) {
  const int end = dim / 8 * 8;
  const Mbqm q = mbqm_setup(m, shift);
  for (int i = 0; i < end; i += 8) {
    int32x4_t za, zb;
    load8_z(z + i, &za, &zb);
    const int16x8_t pv = vld1q_s16(p + i);
    const int32x4_t a = vaddq_s32(vshll_n_s16(vget_low_s16(pv), kWideResidualShift),
                                  clamp4(mbqm4(za, q), -kWideResidualMax, kWideResidualMax));
    const int32x4_t b = vaddq_s32(vshll_high_n_s16(pv, kWideResidualShift),
                                  clamp4(mbqm4(zb, q), -kWideResidualMax, kWideResidualMax));
    vst1q_s32(r + i, clamp4(a, -kWideResidualMax, kWideResidualMax));
    vst1q_s32(r + i + 4, clamp4(b, -kWideResidualMax, kWideResidualMax));
  }
  add_residual_wide_impl(p + end, z + end, dim - end, m, shift, r + end);
}

}  // namespace

void rms_norm_silu(std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const NormParams& p,
                   const std::int16_t* lut) {
  if (p.norm_frac_bits == kNormFracBits)
    rms_norm_silu_neon<kNormFracBits>(X, ldx, n, dim, gamma, p, lut);
  else
    rms_norm_silu_neon<kNormFracBitsFine>(X, ldx, n, dim, gamma, p, lut);
}
void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const std::int32_t* beta,
                const NormParams& p, std::int8_t* Y, int ldy) {
  layer_norm_dispatch(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}
void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const std::int32_t* beta,
                const NormParams& p, std::int16_t* Y, int ldy) {
  layer_norm_dispatch(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy) {
  layer_norm_dispatch(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy) {
  layer_norm_dispatch(X, ldx, n, dim, gamma, beta, p, Y, ldy);
}
void add_requantized(std::int16_t* y, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift) {
  add_requantized_neon(y, z, dim, m, shift);
}
void add_requantized(std::int16_t* y, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift) {
  add_requantized_neon(y, z, dim, m, shift);
}
void add_residual_wide(const std::int16_t* p, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r) {
  add_residual_wide_neon(p, z, dim, m, shift, r);
}
void add_residual_wide(const std::int16_t* p, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r) {
  add_residual_wide_neon(p, z, dim, m, shift, r);
}

// int8: |a - b| <= 255 is exact as the uint8 SABD, its square <= 65025 as the uint16
// UMULL, pairs summed into uint32 lanes (UADALP); the total is the reference's int32 sum
// (< 2^31 for dim <= 32768), 16 elements a turn.
std::int32_t squared_distance(const std::int8_t* a, const std::int8_t* b, int dim) {
  uint32x4_t acc0 = vdupq_n_u32(0), acc1 = acc0;
  int i = 0;
  for (; i + 16 <= dim; i += 16) {
    const uint8x16_t d = vreinterpretq_u8_s8(vabdq_s8(vld1q_s8(a + i), vld1q_s8(b + i)));
    acc0 = vpadalq_u16(acc0, vmull_u8(vget_low_u8(d), vget_low_u8(d)));
    acc1 = vpadalq_u16(acc1, vmull_high_u8(d, d));
  }
  const auto s = static_cast<std::int32_t>(vaddvq_u32(vaddq_u32(acc0, acc1)));
  return s + squared_distance_reference(a + i, b + i, dim - i);
}
// int16: |a - b| <= 65535 is exact as the uint16 SABD, its square < 2^32 as the uint32
// UMULL, pairs summed into uint64 lanes (UADALP), 8 elements a turn.
std::int64_t squared_distance(const std::int16_t* a, const std::int16_t* b, int dim) {
  uint64x2_t acc0 = vdupq_n_u64(0), acc1 = acc0;
  int i = 0;
  for (; i + 8 <= dim; i += 8) {
    const uint16x8_t d = vreinterpretq_u16_s16(vabdq_s16(vld1q_s16(a + i), vld1q_s16(b + i)));
    acc0 = vpadalq_u32(acc0, vmull_u16(vget_low_u16(d), vget_low_u16(d)));
    acc1 = vpadalq_u32(acc1, vmull_high_u16(d, d));
  }
  const auto s = static_cast<std::int64_t>(vaddvq_u64(vaddq_u64(acc0, acc1)));
  return s + squared_distance_reference(a + i, b + i, dim - i);
}

// The dot products: int8 products (|a b| <= 2^14) by SMULL into int16 lanes, pairs summed
// into int32 lanes (SADALP), 16 a turn; int16 products by SMULL into int32 lanes (exact:
// |a b| <= 2^30), pairs into int64 lanes, 8 a turn.
std::int32_t dot(const std::int8_t* a, const std::int8_t* b, int dim) {
  int32x4_t acc0 = vdupq_n_s32(0), acc1 = acc0;
  int i = 0;
  for (; i + 16 <= dim; i += 16) {
    const int8x16_t x = vld1q_s8(a + i), y = vld1q_s8(b + i);
    acc0 = vpadalq_s16(acc0, vmull_s8(vget_low_s8(x), vget_low_s8(y)));
    acc1 = vpadalq_s16(acc1, vmull_high_s8(x, y));
  }
  return vaddvq_s32(vaddq_s32(acc0, acc1)) + dot_reference(a + i, b + i, dim - i);
}
std::int64_t dot(const std::int16_t* a, const std::int16_t* b, int dim) {
  int64x2_t acc0 = vdupq_n_s64(0), acc1 = acc0;
  int i = 0;
  for (; i + 8 <= dim; i += 8) {
    const int16x8_t x = vld1q_s16(a + i), y = vld1q_s16(b + i);
    acc0 = vpadalq_s32(acc0, vmull_s16(vget_low_s16(x), vget_low_s16(y)));
    acc1 = vpadalq_s32(acc1, vmull_high_s16(x, y));
  }
  return vaddvq_s64(vaddq_s64(acc0, acc1)) + dot_reference(a + i, b + i, dim - i);
}

// The GRU's gated update eight elements of a block at a time: the three tables by lut8
// (frac_bits 0, out_max 32767), r g_c by SMULL (|r| <= 32767), the requantized product
// clamped to +-32767 so int16, u (c - h) in int32 (< 2^31, as the reference's bound, so
// never INT32_MIN) and h + it truncated to int16 like the reference; the block's tail
// by the reference's element.
void gru_update(const std::int16_t* gates, int blocks, int block, const std::int16_t* h, const GruTables& t,
                std::int16_t* h_next) {
  const int end = block / 8 * 8;
  const Lut reset = lut_setup(t.reset, 0, 32767), candidate = lut_setup(t.candidate, 0, 32767),
            update = lut_setup(t.update, 0, 32767);
  const Mbqm rq = mbqm_setup(t.reset_multiplier, t.reset_shift);
  for (int g = 0; g < blocks; ++g) {
    const std::int16_t* gr = gates + 3 * block * g;
    const std::int16_t* hg = h + g * block;
    std::int16_t* out = h_next + g * block;
    for (int j = 0; j < end; j += 8) {
      const int16x8_t r = lut8(vld1q_s16(gr + j), reset);
      const int16x8_t gc = vld1q_s16(gr + block + j);
      const int32x4_t rc0 = clamp4(mbqm4(vmull_s16(vget_low_s16(r), vget_low_s16(gc)), rq), -32767, 32767);
      const int32x4_t rc1 = clamp4(mbqm4(vmull_high_s16(r, gc), rq), -32767, 32767);
      const int16x8_t c = lut8(vmovn_high_s32(vmovn_s32(rc0), rc1), candidate);
      const int16x8_t u = lut8(vld1q_s16(gr + 2 * block + j), update);
      const int16x8_t hv = vld1q_s16(hg + j);
      const int32x4_t s0 = rdivpot15(vmulq_s32(lo32(u), vsubl_s16(vget_low_s16(c), vget_low_s16(hv))));
      const int32x4_t s1 = rdivpot15(vmulq_s32(hi32(u), vsubl_high_s16(c, hv)));
      // h + s in int16 lanes modulo 2^16 (|s| may exceed int16, h + s does not): unsigned
      // lanes, where the wrap is defined.
      const uint16x8_t sv = vreinterpretq_u16_s16(vmovn_high_s32(vmovn_s32(s0), s1));
      vst1q_s16(out + j, vreinterpretq_s16_u16(vaddq_u16(vreinterpretq_u16_s16(hv), sv)));
    }
    for (int j = end; j < block; ++j) out[j] = gru_element(gr, block, j, hg[j], t);
  }
}

}  // namespace twin
}  // namespace q
}  // namespace dc
#endif
