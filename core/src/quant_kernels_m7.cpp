// The Cortex-M7 DSP (SMLAD / SMLALD dual 16-bit MACs) twins of the norms and the elementwise int8 kernels
// (quant_twins.hpp). Bit for bit the *_reference functions of quant_kernels.cpp.
//
// The requantizations stay scalar (one element at a time); what changes is how each is
// computed. Every identity below holds for every input named (tests/core/test_quant.cpp
// and test_quant_rssm.cpp compare the twins with the references on random and extreme
// rows); where a bound is needed, the row or the call checks it and otherwise runs the
// reference's element operations.
//
// (I) saturating_rounding_doubling_high_mul(a, M), M in [2^30, 2^31): for every int32 a
//     it equals floor((a M + 2^30) / 2^31) (for a M < 0 the reference's truncation of
//     (a M + 1 - 2^30) / 2^31 is that floor; the overflow case needs M = INT32_MIN).
//     With M2 = 2M - 2^32 (an int32, M >= 2^30): 2 a M = a M2 + a 2^32, so
//     floor((a 2M + 2^31) / 2^32) = a + floor((a M2 + 2^31) / 2^32) = SMMLAR(a, M2, a)
//     (SMMLAR: the high word of acc 2^32 + a b + 2^31). One instruction; the value lies
//     between 0 and a, so it fits.
// (R) rounding_divide_by_pot(t, e), e >= 1, is floor((t + 2^(e-1) - [t < 0]) / 2^e)
//     (ties away from zero). After (I), t = floor(y) with y = (a M + 2^30) / 2^31, and
//     floor((floor(y) + c) / 2^e) = floor((y + c) / 2^e) for an integer c. [t < 0] may be
//     replaced by [a < 0]: M > 0, so they differ only at t = 0, where both round to 0.
//     So MBQM(a, M, -e) = floor((a M + 2^30 + (2^(e-1) - [a < 0]) 2^31) / 2^(31 + e))
//       = SMMLAR(a, M2, a + 2^(e-1) - [a < 0]) >> e
//     (the two adds fold the rounding constant and the sign into SMMLAR's accumulator);
//     the accumulator and the result stay in int32 while a + 2^(e-1) < 2^31.
// (L) A positive shift that cannot saturate (the caller's bound on a) is a plain shift
//     before (I).

#include "quant_twins.hpp"

#if defined(DC_Q_TWINS_M7)
#include <arm_acle.h>

#include "dreamchunk/quant/fixed_point.hpp"

namespace dc {
namespace q {
namespace twin {

const char* const kName = "m7-dsp";

namespace {

// rounding_divide_by_pot(v, kE), kE >= 1, in (R)'s form (ties away from zero):
// floor((v + 2^(kE-1) - [v < 0]) / 2^kE), for v + 2^(kE-1) < 2^31.
template <int kE>
inline std::int32_t round_pot(std::int32_t v) {
  return (v + (1 << (kE - 1)) + (v >> 31)) >> kE;
}

inline std::int32_t smmlar(std::int32_t a, std::int32_t b, std::int32_t acc) {
  std::int32_t r;
  __asm__("smmlar %0, %1, %2, %3" : "=r"(r) : "r"(a), "r"(b), "r"(acc));
  return r;
}

inline std::int32_t shl(std::int32_t a, int s) {
  return static_cast<std::int32_t>(static_cast<std::uint32_t>(a) << s);
}

// clamp(v, -(2^(N-1) - 1), 2^(N-1) - 1): SSAT gives [-2^(N-1), 2^(N-1) - 1]; negated it
// is [-(2^(N-1) - 1), 2^(N-1)], and a second SSAT bounds the top as well.
template <int N>
inline std::int32_t clamp_sym(std::int32_t v) {
  return -__ssat(-__ssat(v, N), N);
}

// The per-call (or per-row) constants of one multiply_by_quantized_multiplier(., m, shift).
struct Requant {
  std::int32_t m2;    // 2M - 2^32 for (I)
  int left;           // shift > 0: the left shift
  int right;          // shift < 0: the rounding right shift e
  std::int32_t half;  // 2^(e - 1)
};

inline Requant make_requant(std::int32_t m, int shift) {
  Requant q{};
  q.m2 = static_cast<std::int32_t>(static_cast<std::uint32_t>(m) << 1);
  q.left = shift > 0 ? shift : 0;
  q.right = shift < 0 ? -shift : 0;
  q.half = q.right > 0 ? static_cast<std::int32_t>(1u << (q.right - 1)) : 0;
  return q;
}

// The twins rely on (I), so M in [2^30, 2^31) (the contract; reciprocal_sqrt's always is).
inline bool requant_ok(std::int32_t m, std::int32_t shift) { return valid_multiplier(m, shift); }

// MBQM of a bounded a: kLeft (shift >= 0) needs a << left within int32 (L then I), the
// right shift a + 2^(e-1) < 2^31 (R, SMMLAR form). Two or four instructions.
template <bool kLeft>
inline std::int32_t mbqm_bounded(std::int32_t a, const Requant& q) {
  if (kLeft) {
    const std::int32_t b = shl(a, q.left);
    return smmlar(b, q.m2, b);
  }
  return smmlar(a, q.m2, a + q.half + (a >> 31)) >> q.right;
}

// rounding_narrow_i64(c g, 4) for the Q15 product (|c g| <= 1048560 x 32768, so the
// result fits and never saturates): floor((c g + 8 - [c g < 0]) / 16), the sign from the
// high word of SMULL.
inline std::int32_t round_by_16(std::int32_t c, std::int32_t g) {
  std::uint32_t lo, hi, t;
  __asm__(
      "smull %[lo], %[hi], %[c], %[g]\n\t"
      "add %[t], %[eight], %[hi], asr #31\n\t"
      "adds %[lo], %[lo], %[t]\n\t"
      "adc %[hi], %[hi], #0\n\t"
      "lsr %[lo], %[lo], #4\n\t"
      "orr %[lo], %[lo], %[hi], lsl #28"
      : [lo] "=&r"(lo), [hi] "=&r"(hi), [t] "=&r"(t)
      : [c] "r"(c), [g] "r"(g), [eight] "r"(8)
      : "cc");
  return static_cast<std::int32_t>(lo);
}

// normalised_times_gamma(a, inv, g, frac) with q = (inv.multiplier, inv.shift + frac), for
// a row where row_fits() proved that the clamp to +-65535 (Q11) / +-(65535 << 4) (Q15)
// cannot bite: the clamp is left out. Q11: the product in int32; Q15: round_by_16.
template <bool kQ15, bool kLeft>
inline std::int32_t norm_gamma(std::int32_t a, std::int32_t g, const Requant& q) {
  const std::int32_t n = mbqm_bounded<kLeft>(a, q);
  return kQ15 ? round_by_16(n, g) : n * g;
}

// The second requantization of n x gamma by a right shift, SMMLAR form of (R): row_fits()
// proved |n gamma| + 2^(e-1) < 2^31.
inline std::int32_t mbqm_right(std::int32_t a, const Requant& q) { return mbqm_bounded<false>(a, q); }

// A row's bound: MBQM is monotonic in a (each of its steps is), so for a in [-xn, xp]
// n = MBQM(a, q1) lies in [MBQM(-xn), MBQM(xp)]. The row takes the fast loop when that
// range is inside the clamp and |n gamma| (|gamma| <= 32768; Q15: rounded by 16, exact at
// the bound) + 2^(e2-1) < 2^31. xp, xn must satisfy mbqm_bounded's bound themselves.
template <bool kLeft>
bool row_fits(std::int32_t xp, std::int32_t xn, const Requant& q1, bool q15, const Requant& q2) {
  const std::int64_t hi = mbqm_bounded<kLeft>(xp, q1), lo = mbqm_bounded<kLeft>(-xn, q1);
  const std::int64_t nmax = hi > -lo ? hi : -lo;
  if (nmax > (q15 ? (65535 << 4) : 65535)) return false;
  return nmax * (q15 ? 2048 : 32768) + q2.half <= INT32_MAX;
}

// ceil-ish sqrt: a value >= sqrt(v). v >> 2t < 2^32, isqrt by Newton from above (udiv),
// then (isqrt(w) + 1) 2^t >= sqrt(w + 1) 2^t > sqrt(v).
inline std::uint64_t sqrt_bound(std::uint64_t v) {
  if (v == 0) return 0;
  const int b = 64 - __builtin_clzll(v);
  const int t = b > 32 ? (b - 31) / 2 : 0;
  const auto w = static_cast<std::uint32_t>(v >> (2 * t));
  std::uint32_t y = 1u << ((33 - __builtin_clz(w)) / 2);  // >= sqrt(w)
  for (;;) {
    const std::uint32_t z = (y + w / y) / 2;
    if (z >= y) break;
    y = z;
  }
  return static_cast<std::uint64_t>(y + 1) << t;
}

// ---------------------------------------------------------------------------------------
// SiLU table: u = clamp(t, int16) + 32768, i = u >> 8, f = u & 255. SSAT #16 is that clamp;
// i - 128 = t >> 8 and f = t & 255 (32768 is a multiple of 256), so the table is addressed
// from its middle. lut[i] 256 + (lut[i+1] - lut[i]) f = lut[i] (256 - f) + lut[i+1] f: the
// two neighbours are one 32-bit load, (256 - f, f) one word, SMUAD the sum (|v| <= 2^23).
// kOutBits 8: int8 activations (frac_bits 7, clamp 127); 16: int16 (frac_bits 0, clamp
// 32767), the two kinds of NormParams the models write. The rounding by (R) on v. Without
// kClamp (silu_clamp_needed() said so) the final clamp is left out.
template <int kOutBits, bool kClamp>
inline std::int32_t silu(std::int32_t t, const std::int16_t* mid) {
  constexpr int kE = kOutBits == 8 ? 15 : 8;
  const std::int32_t u = __ssat(t, 16);
  const std::int32_t f = u & 255;
  const std::uint32_t w = load_u32(mid + (u >> 8));
  const std::int32_t k = f * 0xFFFF + 256;  // (f << 16) | (256 - f)
  const std::int32_t v = __smuad(static_cast<std::int32_t>(w), k);
  const std::int32_t r = round_pot<kE>(v);
  return kClamp ? clamp_sym<kOutBits>(r) : r;
}

// Lane-wise signed max / min of two int16 pairs (SSUB16 sets GE per lane, SEL picks).
inline std::uint32_t max2(std::uint32_t a, std::uint32_t b) {
  std::uint32_t t, r;
  __asm__("ssub16 %0, %2, %3\n\tsel %1, %2, %3" : "=&r"(t), "=r"(r) : "r"(a), "r"(b) : "cc");
  return r;
}
inline std::uint32_t min2(std::uint32_t a, std::uint32_t b) {
  std::uint32_t t, r;
  __asm__("ssub16 %0, %2, %3\n\tsel %1, %3, %2" : "=&r"(t), "=r"(r) : "r"(a), "r"(b) : "cc");
  return r;
}

// The interpolated value v lies between lut[i] 256 and lut[i+1] 256, and the rounding is
// monotonic: the clamp can bite only if it bites at the table's least or largest entry.
template <int kOutBits>
bool silu_clamp_needed(const std::int16_t* lut) {
  constexpr int kE = kOutBits == 8 ? 15 : 8;
  constexpr std::int32_t kMax = (1 << (kOutBits - 1)) - 1;
  std::uint32_t mx = load_u32(lut), mn = mx;
  for (int j = 2; j + 2 <= kSiluLutSize; j += 2) {
    const std::uint32_t w = load_u32(lut + j);
    mx = max2(w, mx);
    mn = min2(w, mn);
  }
  const auto lane_lo = [](std::uint32_t w) { return static_cast<std::int32_t>(static_cast<std::int16_t>(w & 0xFFFFu)); };
  const auto lane_hi = [](std::uint32_t w) { return static_cast<std::int32_t>(static_cast<std::int16_t>(w >> 16)); };
  const std::int32_t last = lut[kSiluLutSize - 1];
  std::int32_t hi = lane_lo(mx) > lane_hi(mx) ? lane_lo(mx) : lane_hi(mx);
  std::int32_t lo = lane_lo(mn) < lane_hi(mn) ? lane_lo(mn) : lane_hi(mn);
  hi = last > hi ? last : hi;
  lo = last < lo ? last : lo;
  return round_pot<kE>(hi * 256) > kMax || round_pot<kE>(lo * 256) < -kMax;
}

// sum_i x[i]^2 of an int16 row: SMLALD on packed pairs (the exact int64 sum).
inline std::int64_t sum_squares(const std::int16_t* x, int dim) {
  std::int64_t ss = 0;
  int i = 0;
  for (; i + 4 <= dim; i += 4) {
    const auto w0 = static_cast<std::int32_t>(load_u32(x + i));
    const auto w1 = static_cast<std::int32_t>(load_u32(x + i + 2));
    ss = __smlald(w0, w0, ss);
    ss = __smlald(w1, w1, ss);
  }
  for (; i < dim; ++i) ss += static_cast<std::int32_t>(x[i]) * x[i];
  return ss;
}

// v / dim of a non-negative int64: for dim < 2^16 in 16-bit digits by UDIV (each partial
// dividend below dim 2^16), else the library's division.
inline std::int64_t div_by_dim(std::int64_t v, int dim) {
  if (dim >= 65536) return v / dim;
  const auto u = static_cast<std::uint64_t>(v);
  const auto d = static_cast<std::uint32_t>(dim);
  const auto hi = static_cast<std::uint32_t>(u >> 32), lo = static_cast<std::uint32_t>(u);
  const std::uint32_t qh = hi / d;
  std::uint32_t r = hi - qh * d;
  const std::uint32_t c1 = (r << 16) | (lo >> 16);
  const std::uint32_t q1 = c1 / d;
  r = c1 - q1 * d;
  const std::uint32_t c0 = (r << 16) | (lo & 0xFFFFu);
  const std::uint32_t q0 = c0 / d;
  return static_cast<std::int64_t>((static_cast<std::uint64_t>(qh) << 32) | (q1 << 16) | q0);
}

// ---------------------------------------------------------------------------------------
// RMSNorm + SiLU, one row (row_fits() holds).
template <bool kQ15, bool kLeft1, int kOutBits, bool kClamp>
void rms_row(std::int16_t* x, int dim, const std::int16_t* gamma, const Requant& q1, const Requant& q2,
             const std::int16_t* mid) {
  for (int i = 0; i < dim; ++i) {
    const std::int32_t ng = norm_gamma<kQ15, kLeft1>(x[i], gamma[i], q1);
    x[i] = static_cast<std::int16_t>(silu<kOutBits, kClamp>(mbqm_right(ng, q2), mid));
  }
}

using RmsRow = void (*)(std::int16_t*, int, const std::int16_t*, const Requant&, const Requant&, const std::int16_t*);
template <bool kQ15, int kOutBits, bool kClamp>
RmsRow rms_row_for(bool left1) {
  return left1 ? rms_row<kQ15, true, kOutBits, kClamp> : rms_row<kQ15, false, kOutBits, kClamp>;
}
template <bool kQ15>
RmsRow rms_row_for(bool left1, bool out8, bool clamp) {
  if (out8) return clamp ? rms_row_for<kQ15, 8, true>(left1) : rms_row_for<kQ15, 8, false>(left1);
  return clamp ? rms_row_for<kQ15, 16, true>(left1) : rms_row_for<kQ15, 16, false>(left1);
}

// ---------------------------------------------------------------------------------------
// LayerNorm, one row (row_fits() holds): d = dim x - sum (exact in 32 bits: the row's
// bound), then as the reference; QADD is saturate_i32(v + beta).
template <class In, class Out, bool kQ15>
void ln_row(const In* x, int dim, std::int32_t sum, const std::int16_t* gamma, const std::int32_t* beta,
            const Requant& q1, const Requant& q2, Out* y) {
  const auto udim = static_cast<std::uint32_t>(dim), usum = static_cast<std::uint32_t>(sum);
  for (int i = 0; i < dim; ++i) {
    const auto d = static_cast<std::int32_t>(static_cast<std::uint32_t>(x[i]) * udim - usum);
    const std::int32_t v = mbqm_right(norm_gamma<kQ15, false>(d, gamma[i], q1), q2);
    y[i] = static_cast<Out>(clamp_sym<sizeof(Out) * 8>(__qadd(v, beta[i])));
  }
}

// The reference's element loop for a row whose bound the fast path cannot prove.
template <class In, class Out>
void ln_row_reference(const In* x, int dim, std::int32_t sum, const std::int16_t* gamma, const std::int32_t* beta,
                      const NormParams& p, const QuantizedMultiplier& inv, Out* y, std::int32_t out_max) {
  for (int i = 0; i < dim; ++i) {
    const std::int32_t d = x[i] * dim - sum;
    const std::int32_t ng = normalised_times_gamma(d, inv, gamma[i], p.norm_frac_bits);
    const std::int32_t v = multiply_by_quantized_multiplier(ng, p.gamma_multiplier, p.gamma_shift);
    y[i] = static_cast<Out>(clamp_i32(saturate_i32(static_cast<std::int64_t>(v) + beta[i]), -out_max, out_max));
  }
}

template <class In, class Out>
using LnRow = void (*)(const In*, int, std::int32_t, const std::int16_t*, const std::int32_t*, const Requant&,
                       const Requant&, Out*);

// Row sums: sum x (int32, as the reference) and sum x^2 (int64).
inline void row_sums(const std::int16_t* x, int dim, std::int32_t* sum, std::int64_t* sq) {
  std::int32_t s = 0;
  std::int64_t q = 0;
  int i = 0;
  for (; i + 2 <= dim; i += 2) {
    const auto w = static_cast<std::int32_t>(load_u32(x + i));
    s = __smlad(w, 0x00010001, s);  // x0 + x1
    q = __smlald(w, w, q);          // x0^2 + x1^2
  }
  for (; i < dim; ++i) {
    s += x[i];
    q += static_cast<std::int32_t>(x[i]) * x[i];
  }
  *sum = s;
  *sq = q;
}
inline void row_sums(const std::int32_t* x, int dim, std::int32_t* sum, std::int64_t* sq) {
  std::uint32_t s = 0;
  std::int64_t q = 0;
  for (int i = 0; i < dim; ++i) {
    s += static_cast<std::uint32_t>(x[i]);
    q += static_cast<std::int64_t>(x[i]) * x[i];  // SMLAL
  }
  *sum = static_cast<std::int32_t>(s);
  *sq = q;
}

// The reference's ss / dim without the d^2 pass and the 64-bit division:
// ss = sum (dim x - S)^2 = dim^2 Q - 2 dim S S + dim S^2 = dim (dim Q - S^2), so
// ss / dim = dim Q - S^2 exactly (computed modulo 2^64: the true value is below 2^63).
template <class In, class Out>
void layer_norm_m7(const In* X, int ldx, int n, int dim, const std::int16_t* gamma, const std::int32_t* beta,
                   const NormParams& p, Out* Y, int ldy, std::int32_t out_max) {
  // A left shift of n x gamma (gamma_shift >= 0) is left to the reference.
  if (dim <= 0 || !requant_ok(p.gamma_multiplier, p.gamma_shift) || p.gamma_shift >= 0) {
    layer_norm_impl(X, ldx, n, dim, gamma, beta, p, Y, ldy, out_max);
    return;
  }
  const bool q15 = p.norm_frac_bits != kNormFracBits;
  const int frac = q15 ? kNormFracBitsFine : kNormFracBits;
  const Requant q2 = make_requant(p.gamma_multiplier, p.gamma_shift);
  const LnRow<In, Out> row = q15 ? ln_row<In, Out, true> : ln_row<In, Out, false>;
  for (int r = 0; r < n; ++r) {
    const In* x = X + static_cast<long>(r) * ldx;
    Out* y = Y + static_cast<long>(r) * ldy;
    std::int32_t sum;
    std::int64_t sq;
    row_sums(x, dim, &sum, &sq);
    const auto var = static_cast<std::int64_t>(static_cast<std::uint64_t>(dim) * static_cast<std::uint64_t>(sq) -
                                               static_cast<std::uint64_t>(static_cast<std::int64_t>(sum) * sum));
    const QuantizedMultiplier inv = reciprocal_sqrt(var + p.eps);
    const int shift1 = inv.shift + frac;
    // |d| <= sqrt(sum d^2) = sqrt(dim var) <= xb. A left shift (a variance below about
    // 2^32 / 4^(frac - 11)), or a bound beyond the SMMLAR form's, takes the reference's loop.
    const Requant q1 = make_requant(inv.multiplier, shift1);
    const std::uint64_t xb = var < (std::int64_t{1} << 52) ? sqrt_bound(static_cast<std::uint64_t>(var) * dim)
                                                          : std::uint64_t{1} << 62;
    if (shift1 >= 0 || xb + static_cast<std::uint64_t>(q1.half) > INT32_MAX ||
        !row_fits<false>(static_cast<std::int32_t>(xb), static_cast<std::int32_t>(xb), q1, q15, q2)) {
      ln_row_reference(x, dim, sum, gamma, beta, p, inv, y, out_max);
      continue;
    }
    row(x, dim, sum, gamma, beta, q1, q2, y);
  }
}

// ---------------------------------------------------------------------------------------
// The residuals: z is int8 / int16, so |z| <= 32768 bounds mbqm_bounded's right shift;
// the left shift must not saturate (z << shift within int32), else the reference.
template <class Z>
constexpr int kMaxExactLeft = sizeof(Z) == 1 ? 24 : 16;

// clamp(y + clamp(r, +-65535), +-32767) = clamp(QADD(y, r), +-32767) for |y| <= 32768:
// where the inner clamp bites, y + 65535 >= 32767 (or y - 65535 <= -32767) already.
template <class Z, bool kLeft>
void add_requantized_m7(std::int16_t* y, const Z* z, int dim, const Requant& q) {
  for (int i = 0; i < dim; ++i)
    y[i] = static_cast<std::int16_t>(clamp_sym<16>(__qadd(y[i], mbqm_bounded<kLeft>(z[i], q))));
}

template <class Z>
void add_requantized_twin(std::int16_t* y, const Z* z, int dim, std::int32_t m, std::int32_t shift) {
  if (!requant_ok(m, shift) || shift > kMaxExactLeft<Z>) {
    add_requantized_impl(y, z, dim, m, shift);
    return;
  }
  const Requant q = make_requant(m, shift);
  if (shift >= 0)
    add_requantized_m7<Z, true>(y, z, dim, q);
  else
    add_requantized_m7<Z, false>(y, z, dim, q);
}

template <class Z, bool kLeft>
void add_residual_wide_m7(const std::int16_t* p, const Z* z, int dim, const Requant& q, std::int32_t* r) {
  for (int i = 0; i < dim; ++i) {
    const std::int32_t zq = clamp_i32(mbqm_bounded<kLeft>(z[i], q), -kWideResidualMax, kWideResidualMax);
    r[i] = clamp_i32(p[i] * (1 << kWideResidualShift) + zq, -kWideResidualMax, kWideResidualMax);
  }
}

template <class Z>
void add_residual_wide_twin(const std::int16_t* p, const Z* z, int dim, std::int32_t m, std::int32_t shift,
                            std::int32_t* r) {
  if (!requant_ok(m, shift) || shift > kMaxExactLeft<Z>) {
    add_residual_wide_impl(p, z, dim, m, shift, r);
    return;
  }
  const Requant q = make_requant(m, shift);
  if (shift >= 0)
    add_residual_wide_m7<Z, true>(p, z, dim, q, r);
  else
    add_residual_wide_m7<Z, false>(p, z, dim, q, r);
}

}  // namespace

// RMSNorm + SiLU: the sum of squares by SMLALD, ss / dim by div_by_dim, the first
// requantization by mbqm_bounded (|x| <= 32768; a left shift inv.shift + frac <= 1 + 15
// keeps x << it within int32), the second by mbqm_right, the table by silu(). NormParams
// other than the models' two activation kinds, and a left shift of n x gamma, take the
// reference.
void rms_norm_silu(std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const NormParams& p,
                   const std::int16_t* lut) {
  const bool out8 = p.lut_frac_bits == 7 && p.out_max == 127;
  const bool out16 = p.lut_frac_bits == 0 && p.out_max == 32767;
  if (dim <= 0 || !requant_ok(p.gamma_multiplier, p.gamma_shift) || p.gamma_shift >= 0 || !(out8 || out16)) {
    rms_norm_silu_reference(X, ldx, n, dim, gamma, p, lut);
    return;
  }
  const bool q15 = p.norm_frac_bits != kNormFracBits;
  const int frac = q15 ? kNormFracBitsFine : kNormFracBits;
  const Requant q2 = make_requant(p.gamma_multiplier, p.gamma_shift);
  // The table's range decides the final clamp once per call (worth its ~900 instructions
  // only for a few hundred elements).
  const bool clamp = n * dim < 1024 || (out8 ? silu_clamp_needed<8>(lut) : silu_clamp_needed<16>(lut));
  for (int r = 0; r < n; ++r) {
    std::int16_t* x = X + static_cast<long>(r) * ldx;
    const std::int64_t ss = sum_squares(x, dim);
    const QuantizedMultiplier inv = reciprocal_sqrt(div_by_dim(ss, dim) + p.eps);
    const int shift1 = inv.shift + frac;
    const bool left1 = shift1 >= 0;
    // |x| <= sqrt(ss) and |x| <= 32768 (int16).
    const std::uint64_t xb = sqrt_bound(static_cast<std::uint64_t>(ss));
    const auto xp = static_cast<std::int32_t>(xb < 32767 ? xb : 32767);
    const auto xn = static_cast<std::int32_t>(xb < 32768 ? xb : 32768);
    const Requant q1 = make_requant(inv.multiplier, shift1);
    if (shift1 > 16 ||  // not reached (inv.shift <= 1), kept for the bound
        !(left1 ? row_fits<true>(xp, xn, q1, q15, q2) : row_fits<false>(xp, xn, q1, q15, q2))) {
      rms_norm_silu_reference(x, ldx, 1, dim, gamma, p, lut);
      continue;
    }
    const RmsRow row = q15 ? rms_row_for<true>(left1, out8, clamp) : rms_row_for<false>(left1, out8, clamp);
    row(x, dim, gamma, q1, q2, lut + 128);
  }
}

void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const std::int32_t* beta,
                const NormParams& p, std::int8_t* Y, int ldy) {
  layer_norm_m7(X, ldx, n, dim, gamma, beta, p, Y, ldy, 127);
}
void layer_norm(const std::int16_t* X, int ldx, int n, int dim, const std::int16_t* gamma, const std::int32_t* beta,
                const NormParams& p, std::int16_t* Y, int ldy) {
  layer_norm_m7(X, ldx, n, dim, gamma, beta, p, Y, ldy, 32767);
}
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int8_t* Y, int ldy) {
  layer_norm_m7(X, ldx, n, dim, gamma, beta, p, Y, ldy, 127);
}
void layer_norm_wide(const std::int32_t* X, int ldx, int n, int dim, const std::int16_t* gamma,
                     const std::int32_t* beta, const NormParams& p, std::int16_t* Y, int ldy) {
  layer_norm_m7(X, ldx, n, dim, gamma, beta, p, Y, ldy, 32767);
}
void add_requantized(std::int16_t* y, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift) {
  add_requantized_twin(y, z, dim, m, shift);
}
void add_requantized(std::int16_t* y, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift) {
  add_requantized_twin(y, z, dim, m, shift);
}
void add_residual_wide(const std::int16_t* p, const std::int8_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r) {
  add_residual_wide_twin(p, z, dim, m, shift, r);
}
void add_residual_wide(const std::int16_t* p, const std::int16_t* z, int dim, std::int32_t m, std::int32_t shift,
                       std::int32_t* r) {
  add_residual_wide_twin(p, z, dim, m, shift, r);
}

// int8: SXTB16 of a word and of the word rotated by 8 gives (a0, a2), (a1, a3); SSUB16
// the differences (|d| <= 255 fits int16), SMLAD their squares: four elements in two.
// The int32 sum wraps exactly as the reference's (dim <= 32768 keeps it in range).
std::int32_t squared_distance(const std::int8_t* a, const std::int8_t* b, int dim) {
  std::int32_t s = 0;
  int i = 0;
  for (; i + 4 <= dim; i += 4) {
    const std::uint32_t wa = load_u32(a + i), wb = load_u32(b + i);
    const std::int32_t d02 = __ssub16(__sxtb16(wa), __sxtb16(wb));
    const std::int32_t d13 = __ssub16(__sxtb16(ror8(wa)), __sxtb16(ror8(wb)));
    s = __smlad(d02, d02, s);
    s = __smlad(d13, d13, s);
  }
  return s + squared_distance_reference(a + i, b + i, dim - i);
}

// int16: the differences reach 65534 (no SSUB16), so sum (a - b)^2 = sum a^2 + sum b^2
// - 2 sum a b, each by SMLALD on packed pairs: three MACs per two elements. Modulo 2^64
// the same as the reference's exact int64 sum.
std::int64_t squared_distance(const std::int16_t* a, const std::int16_t* b, int dim) {
  std::int64_t sq = 0, ab = 0;
  int i = 0;
  for (; i + 4 <= dim; i += 4) {
    const auto a0 = static_cast<std::int32_t>(load_u32(a + i)), a1 = static_cast<std::int32_t>(load_u32(a + i + 2));
    const auto b0 = static_cast<std::int32_t>(load_u32(b + i)), b1 = static_cast<std::int32_t>(load_u32(b + i + 2));
    sq = __smlald(a0, a0, sq);
    sq = __smlald(b0, b0, sq);
    ab = __smlald(a0, b0, ab);
    sq = __smlald(a1, a1, sq);
    sq = __smlald(b1, b1, sq);
    ab = __smlald(a1, b1, ab);
  }
  const auto s = static_cast<std::int64_t>(static_cast<std::uint64_t>(sq) - 2 * static_cast<std::uint64_t>(ab));
  return s + squared_distance_reference(a + i, b + i, dim - i);
}

// The dot products by the dual MACs: int8 as the distance above (SXTB16 of a word and of
// it rotated by 8, two SMLAD per four elements, the int32 sum as the reference's); int16
// by SMLALD on packed pairs into the exact int64 sum.
std::int32_t dot(const std::int8_t* a, const std::int8_t* b, int dim) {
  std::int32_t s = 0;
  int i = 0;
  for (; i + 4 <= dim; i += 4) {
    const std::uint32_t wa = load_u32(a + i), wb = load_u32(b + i);
    s = __smlad(__sxtb16(wa), __sxtb16(wb), s);
    s = __smlad(__sxtb16(ror8(wa)), __sxtb16(ror8(wb)), s);
  }
  return s + dot_reference(a + i, b + i, dim - i);
}
std::int64_t dot(const std::int16_t* a, const std::int16_t* b, int dim) {
  std::int64_t s = 0;
  int i = 0;
  for (; i + 2 <= dim; i += 2)
    s = __smlald(static_cast<std::int32_t>(load_u32(a + i)), static_cast<std::int32_t>(load_u32(b + i)), s);
  return s + dot_reference(a + i, b + i, dim - i);
}

// The GRU's gated update: per element the three tables by silu<16, true> (one word load
// of the two neighbours, SMUAD; frac_bits 0 and the clamp to +-32767 are exactly the
// sigmoid's and tanh's), r g_c's requantization by mbqm_bounded (|r g_c| < 2^30, so the
// SMMLAR form's bound holds for any right shift; shift 0 is (I) alone), the clamp by SSAT, and the rounding of
// u (c - h) / 2^15 as (R). A left shift, or a multiplier outside the contract, takes the
// reference.
void gru_update(const std::int16_t* gates, int blocks, int block, const std::int16_t* h, const GruTables& t,
                std::int16_t* h_next) {
  if (!requant_ok(t.reset_multiplier, t.reset_shift) || t.reset_shift > 0) {
    gru_update_reference(gates, blocks, block, h, t, h_next);
    return;
  }
  const Requant rq = make_requant(t.reset_multiplier, t.reset_shift);
  const bool right = t.reset_shift < 0;  // (R) needs e >= 1; shift 0 is (I) alone
  const std::int16_t* reset = t.reset + 128;
  const std::int16_t* candidate = t.candidate + 128;
  const std::int16_t* update = t.update + 128;
  for (int g = 0; g < blocks; ++g) {
    const std::int16_t* gr = gates + 3 * block * g;
    const std::int16_t* hg = h + g * block;
    std::int16_t* out = h_next + g * block;
    for (int j = 0; j < block; ++j) {
      const std::int32_t r = silu<16, true>(gr[j], reset);
      const std::int32_t a = r * gr[block + j];
      const std::int32_t rc = clamp_sym<16>(right ? mbqm_bounded<false>(a, rq) : mbqm_bounded<true>(a, rq));
      const std::int32_t c = silu<16, true>(rc, candidate);
      const std::int32_t u = silu<16, true>(gr[2 * block + j], update);
      const std::int32_t v = u * (c - hg[j]);  // |v| < 2^31 (the reference's bound)
      out[j] = static_cast<std::int16_t>(hg[j] + round_pot<15>(v));
    }
  }
}

}  // namespace twin
}  // namespace q
}  // namespace dc
#endif
