// The optimised twins of q::linear_reference(), chosen at compile time by what the
// target always has: Cortex-M7 DSP (SMLAD, two 16-bit MACs per instruction), aarch64
// NEON (widening 16-bit multiply-accumulate), x86-64 SSE2 (PMADDWD) and, where the CPU
// reports it at run time, AVX2 (VPMADDWD on 16 lanes). Each gives the
// reference's bits: integer sums are exact and associative, and the requantization is
// the same routine (tests/core/test_quant.cpp compares them on every preset).
// NEON's int8 dot product (SDOT) does not apply: the activations are int16.
#include "dreamchunk/quant/fixed_point.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"
#include "quant_twins.hpp"

#if defined(__ARM_FEATURE_SIMD32) && !defined(__aarch64__)
#include <arm_acle.h>
#define DC_Q_LINEAR_M7 1
#elif defined(__aarch64__) && defined(__ARM_NEON)
#include <arm_neon.h>
#define DC_Q_LINEAR_NEON 1
#elif defined(__SSE2__)
#include <immintrin.h>

#include "quant_x86.hpp"
#define DC_Q_LINEAR_SSE2 1
#endif

namespace dc {
namespace q {
namespace {

// The scalar part the int16-weight twins share: sum_{from <= i < to} w[i] x[i] in int64.
inline std::int64_t dot_wide(const std::int16_t* w, const std::int16_t* x, int from, int to) {
  std::int64_t a = 0;
  for (int i = from; i < to; ++i) a += static_cast<std::int32_t>(w[i]) * x[i];
  return a;
}

// Outputs [from, out) of one input row, scalar (the twins' leftover odd output).
inline void linear_wide_rows(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant, int from,
                             int out, int in, const std::int16_t* x, std::int16_t* y, std::int32_t lo, std::int32_t hi) {
  for (int o = from; o < out; ++o) {
    y[o] = requantize_wide(bias[o] + dot_wide(W + static_cast<long>(o) * in, x, 0, in), requant + 3 * o, lo, hi);
  }
}

#if DC_Q_LINEAR_M7
// One input row, re-ordered per group of four as (x0, x2, x1, x3): SXTB16 of a weight
// word gives (w0, w2), of the word rotated by 8 (w1, w3), so each pairs with one word
// of the row. The row is packed once and used by every output.
constexpr int kMaxIn = 1024;
alignas(8) std::int16_t g_row[kMaxIn];  // LDRD needs a word-aligned address

void linear_m7(const std::int8_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
               const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo, std::int32_t hi) {
  const int groups = in / 4, tail = groups * 4;
  for (int r = 0; r < n; ++r) {
    const std::int16_t* x = X + static_cast<long>(r) * ldx;
    std::int16_t* y = Y + static_cast<long>(r) * ldy;
    for (int g = 0; g < groups; ++g) {
      g_row[4 * g] = x[4 * g];
      g_row[4 * g + 1] = x[4 * g + 2];
      g_row[4 * g + 2] = x[4 * g + 1];
      g_row[4 * g + 3] = x[4 * g + 3];
    }
    const auto* xr = reinterpret_cast<const std::uint32_t*>(g_row);
    int o = 0;
    for (; o + 1 < out; o += 2) {  // two outputs share each activation load
      const std::int8_t* w0 = W + static_cast<long>(o) * in;
      const std::int8_t* w1 = w0 + in;
      std::int32_t a0 = bias[o], a1 = bias[o + 1];
      const std::uint32_t* xp = xr;
      const std::int8_t* p0 = w0;
      const std::int8_t* p1 = w1;
      if (groups >= 2) {
        // Per eight inputs: two LDRD of the packed row, two weight words per output, each
        // unpacked by SXTB16 (rotated first, then in place) into four SMLAD per output:
        // 16 MACs in 24 instructions with the loop (13 per 8 with four inputs a turn).
        // GCC does not fold the rotate by itself.
        std::uint32_t x02, x13, x46, x57, u, t;
        int count = groups / 2;
        __asm__ volatile(
            "1:\n"
            "ldrd %[x02], %[x13], [%[xp]], #8\n"
            "ldrd %[x46], %[x57], [%[xp]], #8\n"
            "ldr %[u], [%[p0]], #4\n"
            "sxtb16 %[t], %[u], ror #8\n"
            "sxtb16 %[u], %[u]\n"
            "smlad %[a0], %[u], %[x02], %[a0]\n"
            "smlad %[a0], %[t], %[x13], %[a0]\n"
            "ldr %[u], [%[p0]], #4\n"
            "sxtb16 %[t], %[u], ror #8\n"
            "sxtb16 %[u], %[u]\n"
            "smlad %[a0], %[u], %[x46], %[a0]\n"
            "smlad %[a0], %[t], %[x57], %[a0]\n"
            "ldr %[u], [%[p1]], #4\n"
            "sxtb16 %[t], %[u], ror #8\n"
            "sxtb16 %[u], %[u]\n"
            "smlad %[a1], %[u], %[x02], %[a1]\n"
            "smlad %[a1], %[t], %[x13], %[a1]\n"
            "ldr %[u], [%[p1]], #4\n"
            "sxtb16 %[t], %[u], ror #8\n"
            "sxtb16 %[u], %[u]\n"
            "smlad %[a1], %[u], %[x46], %[a1]\n"
            "smlad %[a1], %[t], %[x57], %[a1]\n"
            "subs %[count], %[count], #1\n"
            "bne 1b\n"
            : [a0] "+r"(a0), [a1] "+r"(a1), [xp] "+r"(xp), [p0] "+r"(p0), [p1] "+r"(p1), [count] "+r"(count),
              [x02] "=&r"(x02), [x13] "=&r"(x13), [x46] "=&r"(x46), [x57] "=&r"(x57), [u] "=&r"(u), [t] "=&r"(t)
            :
            : "cc", "memory");
      }
      if (groups % 2 != 0) {  // the odd group of four
        const std::uint32_t u0 = load_u32(p0), u1 = load_u32(p1);
        a0 = __smlad(__sxtb16(u0), xp[0], a0);
        a0 = __smlad(__sxtb16(ror8(u0)), xp[1], a0);
        a1 = __smlad(__sxtb16(u1), xp[0], a1);
        a1 = __smlad(__sxtb16(ror8(u1)), xp[1], a1);
      }
      for (int i = tail; i < in; ++i) {
        a0 += w0[i] * x[i];
        a1 += w1[i] * x[i];
      }
      y[o] = requantize(a0, requant + 2 * o, lo, hi);
      y[o + 1] = requantize(a1, requant + 2 * o + 2, lo, hi);
    }
    for (; o < out; ++o) {
      const std::int8_t* w0 = W + static_cast<long>(o) * in;
      std::int32_t a0 = bias[o];
      for (int g = 0; g < groups; ++g) {
        const std::uint32_t u0 = load_u32(w0 + 4 * g);
        a0 = __smlad(__sxtb16(u0), xr[2 * g], a0);
        a0 = __smlad(__sxtb16(ror8(u0)), xr[2 * g + 1], a0);
      }
      for (int i = tail; i < in; ++i) a0 += w0[i] * x[i];
      y[o] = requantize(a0, requant + 2 * o, lo, hi);
    }
  }
}

// int16 weights: SMLALD, two 16 x 16 MACs into a 64-bit accumulator, straight from the
// weight and activation words (no unpacking); two outputs share each activation load.
void linear_w16_m7(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
                   const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo,
                   std::int32_t hi) {
  const int pairs = in / 2, tail = pairs * 2, quads = in / 4;
  // LDRD needs word-aligned rows: an even `in`, aligned W and X rows (else the C loop).
  const bool w_aligned = in % 2 == 0 && (reinterpret_cast<std::uintptr_t>(W) & 3u) == 0;
  for (int r = 0; r < n; ++r) {
    const std::int16_t* x = X + static_cast<long>(r) * ldx;
    std::int16_t* y = Y + static_cast<long>(r) * ldy;
    const bool aligned = w_aligned && (reinterpret_cast<std::uintptr_t>(x) & 3u) == 0;
    int o = 0;
    for (; o + 1 < out; o += 2) {
      const std::int16_t* w0 = W + static_cast<long>(o) * in;
      const std::int16_t* w1 = w0 + in;
      std::int64_t a0 = bias[o], a1 = bias[o + 1];
      int g = 0;
      if (aligned && quads > 0) {
        // Per group of four inputs: LDRD of the row, LDRD of each weight row, four
        // SMLALD into two 64-bit accumulators: 8 MACs in 9 instructions with the loop.
        auto l0 = static_cast<std::uint32_t>(a0), h0 = static_cast<std::uint32_t>(a0 >> 32);
        auto l1 = static_cast<std::uint32_t>(a1), h1 = static_cast<std::uint32_t>(a1 >> 32);
        const std::int16_t* xp = x;
        const std::int16_t* p0 = w0;
        const std::int16_t* p1 = w1;
        std::uint32_t x01, x23, u0, u1;
        int count = quads;
        __asm__ volatile(
            "1:\n"
            "ldrd %[x01], %[x23], [%[xp]], #8\n"
            "ldrd %[u0], %[u1], [%[p0]], #8\n"
            "smlald %[l0], %[h0], %[u0], %[x01]\n"
            "smlald %[l0], %[h0], %[u1], %[x23]\n"
            "ldrd %[u0], %[u1], [%[p1]], #8\n"
            "smlald %[l1], %[h1], %[u0], %[x01]\n"
            "smlald %[l1], %[h1], %[u1], %[x23]\n"
            "subs %[count], %[count], #1\n"
            "bne 1b\n"
            : [l0] "+r"(l0), [h0] "+r"(h0), [l1] "+r"(l1), [h1] "+r"(h1), [xp] "+r"(xp), [p0] "+r"(p0),
              [p1] "+r"(p1), [count] "+r"(count), [x01] "=&r"(x01), [x23] "=&r"(x23), [u0] "=&r"(u0),
              [u1] "=&r"(u1)
            :
            : "cc", "memory");
        a0 = static_cast<std::int64_t>((static_cast<std::uint64_t>(h0) << 32) | l0);
        a1 = static_cast<std::int64_t>((static_cast<std::uint64_t>(h1) << 32) | l1);
        g = 2 * quads;
      }
      for (; g < pairs; ++g) {
        const auto xv = static_cast<std::int32_t>(load_u32(x + 2 * g));
        a0 = __smlald(static_cast<std::int32_t>(load_u32(w0 + 2 * g)), xv, a0);
        a1 = __smlald(static_cast<std::int32_t>(load_u32(w1 + 2 * g)), xv, a1);
      }
      a0 += dot_wide(w0, x, tail, in);
      a1 += dot_wide(w1, x, tail, in);
      y[o] = requantize_wide(a0, requant + 3 * o, lo, hi);
      y[o + 1] = requantize_wide(a1, requant + 3 * o + 3, lo, hi);
    }
    for (; o < out; ++o) {
      const std::int16_t* w0 = W + static_cast<long>(o) * in;
      std::int64_t a0 = bias[o];
      for (int g = 0; g < pairs; ++g)
        a0 = __smlald(static_cast<std::int32_t>(load_u32(w0 + 2 * g)), static_cast<std::int32_t>(load_u32(x + 2 * g)), a0);
      for (int i = tail; i < in; ++i) a0 += static_cast<std::int32_t>(w0[i]) * x[i];
      y[o] = requantize_wide(a0, requant + 3 * o, lo, hi);
    }
  }
}
#endif

#if DC_Q_LINEAR_NEON
void linear_neon(const std::int8_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
                 const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo, std::int32_t hi) {
  const int tail = in / 8 * 8;
  for (int r = 0; r < n; ++r) {
    const std::int16_t* x = X + static_cast<long>(r) * ldx;
    std::int16_t* y = Y + static_cast<long>(r) * ldy;
    for (int o = 0; o < out; ++o) {
      const std::int8_t* w = W + static_cast<long>(o) * in;
      int32x4_t acc = vdupq_n_s32(0);
      for (int i = 0; i < tail; i += 8) {
        const int16x8_t wv = vmovl_s8(vld1_s8(w + i));
        const int16x8_t xv = vld1q_s16(x + i);
        acc = vmlal_s16(acc, vget_low_s16(wv), vget_low_s16(xv));
        acc = vmlal_high_s16(acc, wv, xv);
      }
      std::int32_t a = bias[o] + vaddvq_s32(acc);
      for (int i = tail; i < in; ++i) a += w[i] * x[i];
      y[o] = requantize(a, requant + 2 * o, lo, hi);
    }
  }
}
#endif

#if DC_Q_LINEAR_NEON
// int16 weights: VMULL (16 x 16 -> 32) then VPADAL into int64 lanes: exact.
void linear_w16_neon(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
                     const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo,
                     std::int32_t hi) {
  const int tail = in / 8 * 8;
  for (int r = 0; r < n; ++r) {
    const std::int16_t* x = X + static_cast<long>(r) * ldx;
    std::int16_t* y = Y + static_cast<long>(r) * ldy;
    for (int o = 0; o < out; ++o) {
      const std::int16_t* w = W + static_cast<long>(o) * in;
      int64x2_t acc = vdupq_n_s64(0);
      for (int i = 0; i < tail; i += 8) {
        const int16x8_t wv = vld1q_s16(w + i);
        const int16x8_t xv = vld1q_s16(x + i);
        acc = vpadalq_s32(acc, vmull_s16(vget_low_s16(wv), vget_low_s16(xv)));
        acc = vpadalq_s32(acc, vmull_high_s16(wv, xv));
      }
      std::int64_t a = bias[o] + vaddvq_s64(acc);
      a += dot_wide(w, x, tail, in);
      y[o] = requantize_wide(a, requant + 3 * o, lo, hi);
    }
  }
}
#endif

#if DC_Q_LINEAR_SSE2
// int16 weights: PMADDWD gives int32 pair sums (|sum| <= 2 x 32767^2 < 2^31, the
// activations never hold -32768); each is split into its high and low 16 bits, summed
// in int32 lanes that cannot overflow for in <= 2^16, and recombined in int64.
inline std::int64_t wide_total(std::int64_t hi, std::int64_t lo) { return hi * 65536 + lo; }

inline std::int64_t hsum_wide_sse2(__m128i hi, __m128i lo) {
  alignas(16) std::int32_t h[4], l[4];
  _mm_store_si128(reinterpret_cast<__m128i*>(h), hi);
  _mm_store_si128(reinterpret_cast<__m128i*>(l), lo);
  return wide_total(static_cast<std::int64_t>(h[0]) + h[1] + h[2] + h[3],
                    static_cast<std::int64_t>(l[0]) + l[1] + l[2] + l[3]);
}
}  // namespace

void linear_sse2(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
                 const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo, std::int32_t hi) {
  const int tail = in / 8 * 8;
  const __m128i low16 = _mm_set1_epi32(0xFFFF);
  for (int r = 0; r < n; ++r) {
    const std::int16_t* x = X + static_cast<long>(r) * ldx;
    std::int16_t* y = Y + static_cast<long>(r) * ldy;
    int o = 0;
    for (; o + 1 < out; o += 2) {  // two outputs share each activation load
      const std::int16_t* w0 = W + static_cast<long>(o) * in;
      const std::int16_t* w1 = w0 + in;
      __m128i h0 = _mm_setzero_si128(), l0 = h0, h1 = h0, l1 = h0;
      for (int i = 0; i < tail; i += 8) {
        const __m128i xv = _mm_loadu_si128(reinterpret_cast<const __m128i*>(x + i));
        const __m128i p0 = _mm_madd_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(w0 + i)), xv);
        const __m128i p1 = _mm_madd_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(w1 + i)), xv);
        h0 = _mm_add_epi32(h0, _mm_srai_epi32(p0, 16));
        l0 = _mm_add_epi32(l0, _mm_and_si128(p0, low16));
        h1 = _mm_add_epi32(h1, _mm_srai_epi32(p1, 16));
        l1 = _mm_add_epi32(l1, _mm_and_si128(p1, low16));
      }
      std::int64_t a0 = bias[o] + hsum_wide_sse2(h0, l0), a1 = bias[o + 1] + hsum_wide_sse2(h1, l1);
      a0 += dot_wide(w0, x, tail, in);
      a1 += dot_wide(w1, x, tail, in);
      y[o] = requantize_wide(a0, requant + 3 * o, lo, hi);
      y[o + 1] = requantize_wide(a1, requant + 3 * o + 3, lo, hi);
    }
    linear_wide_rows(W, bias, requant, o, out, in, x, y, lo, hi);
  }
}

namespace {
using x86::hsum_wide_avx2;

// requantize() of eight int32 lanes, per-lane multiplier m and shift sh, clamped to
// [lo, hi]: a saturating left shift by max(shift, 0), the rounding doubling high
// multiply as floor((x M + 2^30) / 2^31) (equal to the reference's for M >= 2^30), then
// the rounding right shift by max(-shift, 0).
__attribute__((target("avx2"))) inline __m256i requantize8_avx2(__m256i x, __m256i m, __m256i sh, __m256i lov,
                                                               __m256i hiv) {
  const __m256i zero = _mm256_setzero_si256(), one = _mm256_set1_epi32(1);
  const __m256i nudge = _mm256_set1_epi64x(std::int64_t{1} << 30);
  const __m256i left = _mm256_max_epi32(sh, zero);
  const __m256i right = _mm256_max_epi32(_mm256_sub_epi32(zero, sh), zero);
  const __m256i limit = _mm256_srlv_epi32(_mm256_set1_epi32(INT32_MAX), left);
  const __m256i over = _mm256_cmpgt_epi32(x, limit);
  const __m256i under = _mm256_cmpgt_epi32(_mm256_sub_epi32(_mm256_sub_epi32(zero, limit), one), x);
  __m256i v = _mm256_sllv_epi32(x, left);
  v = _mm256_blendv_epi8(v, _mm256_set1_epi32(INT32_MAX), over);
  v = _mm256_blendv_epi8(v, _mm256_set1_epi32(INT32_MIN), under);
  const __m256i even = _mm256_srli_epi64(_mm256_add_epi64(_mm256_mul_epi32(v, m), nudge), 31);
  const __m256i odd = _mm256_slli_epi64(
      _mm256_add_epi64(_mm256_mul_epi32(_mm256_srli_epi64(v, 32), _mm256_srli_epi64(m, 32)), nudge), 1);
  const __m256i h = _mm256_blend_epi32(even, odd, 0xAA);
  const __m256i mask = _mm256_sub_epi32(_mm256_sllv_epi32(one, right), one);
  const __m256i remainder = _mm256_and_si256(h, mask);
  const __m256i threshold = _mm256_sub_epi32(_mm256_srli_epi32(mask, 1), _mm256_cmpgt_epi32(zero, h));
  const __m256i r = _mm256_sub_epi32(_mm256_srav_epi32(h, right), _mm256_cmpgt_epi32(remainder, threshold));
  return _mm256_min_epi32(_mm256_max_epi32(r, lov), hiv);
}

// rounding_narrow_i64() of four int64 lanes by per-lane exponents e (0 .. kMaxPreShift, int64
// lanes): (t >> e) rounded half away from zero, saturated to int32, in the low 32 bits of
// each lane. AVX2 has no arithmetic 64-bit shift: the sign is filled in by hand.
__attribute__((target("avx2"))) inline __m256i narrow4_avx2(__m256i t, __m256i e) {
  const __m256i zero = _mm256_setzero_si256(), ones = _mm256_set1_epi64x(-1);
  const __m256i negative = _mm256_cmpgt_epi64(zero, t);
  const __m256i mask = _mm256_sub_epi64(_mm256_sllv_epi64(_mm256_set1_epi64x(1), e), _mm256_set1_epi64x(1));
  const __m256i remainder = _mm256_and_si256(t, mask);
  const __m256i threshold = _mm256_sub_epi64(_mm256_srli_epi64(mask, 1), negative);
  const __m256i fill = _mm256_and_si256(negative, _mm256_sllv_epi64(ones, _mm256_sub_epi64(_mm256_set1_epi64x(64), e)));
  __m256i q = _mm256_or_si256(_mm256_srlv_epi64(t, e), fill);
  q = _mm256_sub_epi64(q, _mm256_cmpgt_epi64(remainder, threshold));
  const __m256i max32 = _mm256_set1_epi64x(INT32_MAX), min32 = _mm256_set1_epi64x(INT32_MIN);
  q = _mm256_blendv_epi8(q, max32, _mm256_cmpgt_epi64(q, max32));
  return _mm256_blendv_epi8(q, min32, _mm256_cmpgt_epi64(min32, q));
}

// Lanes 4 half .. 4 half + 3 of v, sign-extended to int64.
__attribute__((target("avx2"))) inline __m256i widen_half(__m256i v, int half) {
  return _mm256_cvtepi32_epi64(half == 0 ? _mm256_castsi256_si128(v) : _mm256_extracti128_si256(v, 1));
}

// int16 weights with in <= 16 (the input layers of kFlagInt16InputLayers: 13 observation
// or 6 action columns): one VPMADDWD per output covers its whole row (masked loads of
// the in / 2 whole words; an odd last column by a gather), eight outputs' pair sums are
// reduced together (high and low 16 bits as in linear_w16_avx2, one HADD tree), and their
// int64 narrowing and requantization run in lanes. The row-at-a-time loop of
// linear_w16_avx2 would spend its time in per-output horizontal sums.
constexpr int kNarrowIn = 16;
__attribute__((target("avx2"))) inline __m256i narrow_row(const std::int16_t* w, __m256i mask, __m256i xv) {
  return _mm256_madd_epi16(_mm256_maskload_epi32(reinterpret_cast<const int*>(w), mask), xv);
}
// Lane k: the sum over the eight lanes of v[k].
__attribute__((target("avx2"))) inline __m256i reduce8(const __m256i* v) {
  const __m256i u0 = _mm256_hadd_epi32(_mm256_hadd_epi32(v[0], v[1]), _mm256_hadd_epi32(v[2], v[3]));
  const __m256i u1 = _mm256_hadd_epi32(_mm256_hadd_epi32(v[4], v[5]), _mm256_hadd_epi32(v[6], v[7]));
  return _mm256_add_epi32(_mm256_permute2x128_si256(u0, u1, 0x20), _mm256_permute2x128_si256(u0, u1, 0x31));
}
__attribute__((target("avx2"))) void linear_w16_narrow_avx2(const std::int16_t* W, const std::int32_t* bias,
                                                            const std::int32_t* requant, int out, int in,
                                                            const std::int16_t* X, int ldx, int n, std::int16_t* Y,
                                                            int ldy, std::int32_t lo, std::int32_t hi) {
  const int words = in / 2;
  const bool odd = in % 2 != 0;
  alignas(32) std::int32_t mask_words[8];
  for (int k = 0; k < 8; ++k) mask_words[k] = k < words ? -1 : 0;
  const __m256i mask = _mm256_load_si256(reinterpret_cast<const __m256i*>(mask_words));
  const __m256i low16 = _mm256_set1_epi32(0xFFFF);
  const __m256i step = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
  const __m256i rq_index = _mm256_mullo_epi32(step, _mm256_set1_epi32(3));
  const __m256i lov = _mm256_set1_epi32(lo), hiv = _mm256_set1_epi32(hi);
  for (int r = 0; r < n; ++r) {
    const std::int16_t* x = X + static_cast<long>(r) * ldx;
    std::int16_t* y = Y + static_cast<long>(r) * ldy;
    const __m256i xv = _mm256_maskload_epi32(reinterpret_cast<const int*>(x), mask);
    auto finish = [&](int o, std::int64_t sum) {
      if (odd) sum += static_cast<std::int32_t>(W[static_cast<long>(o) * in + in - 1]) * x[in - 1];
      y[o] = requantize_wide(bias[o] + sum, requant + 3 * o, lo, hi);
    };
    int o = 0;
    for (; in >= 2 && o + 7 < out; o += 8) {
      __m256i h[8], l[8];
      for (int k = 0; k < 8; ++k) {
        const __m256i p = narrow_row(W + static_cast<long>(o + k) * in, mask, xv);
        h[k] = _mm256_srai_epi32(p, 16);
        l[k] = _mm256_and_si256(p, low16);
      }
      const __m256i hs = reduce8(h), ls = reduce8(l);
      // The odd last column of the eight rows (a gather of int16 at stride in), the
      // bias, then total = hs 2^16 + ls + odd + bias in int64, four lanes at a time.
      __m256i odd_sum = _mm256_setzero_si256();
      if (odd) {
        // The word of columns in - 2 and in - 1 of each row (in >= 3 here: inside the
        // row), its high half sign-extended.
        const __m256i col = _mm256_srai_epi32(
            _mm256_i32gather_epi32(reinterpret_cast<const int*>(W + static_cast<long>(o) * in + in - 2),
                                   _mm256_mullo_epi32(step, _mm256_set1_epi32(in)), 2),
            16);
        odd_sum = _mm256_mullo_epi32(col, _mm256_set1_epi32(x[in - 1]));
      }
      const __m256i b = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(bias + o));
      // (multiplier, shift, pre-shift) of the eight channels: stride-3 gathers.
      const __m256i m = _mm256_i32gather_epi32(requant + 3 * o, rq_index, 4);
      const __m256i sh = _mm256_i32gather_epi32(requant + 3 * o + 1, rq_index, 4);
      const __m256i pre = _mm256_i32gather_epi32(requant + 3 * o + 2, rq_index, 4);
      __m256i n32[2];
      for (int half = 0; half < 2; ++half) {
        const __m256i t = _mm256_add_epi64(_mm256_add_epi64(_mm256_slli_epi64(widen_half(hs, half), 16), widen_half(ls, half)),
                                           _mm256_add_epi64(widen_half(odd_sum, half), widen_half(b, half)));
        n32[half] = narrow4_avx2(t, widen_half(pre, half));
      }
      // The low 32 bits of the eight int64 lanes, in order.
      const __m256i pick = _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6);
      const __m256i acc = _mm256_permute2x128_si256(_mm256_permutevar8x32_epi32(n32[0], pick),
                                                    _mm256_permutevar8x32_epi32(n32[1], pick), 0x20);
      const __m256i c = requantize8_avx2(acc, m, sh, lov, hiv);
      _mm_storeu_si128(reinterpret_cast<__m128i*>(y + o),
                       _mm_packs_epi32(_mm256_castsi256_si128(c), _mm256_extracti128_si256(c, 1)));
    }
    for (; o < out; ++o) {
      const __m256i p = narrow_row(W + static_cast<long>(o) * in, mask, xv);
      finish(o, hsum_wide_avx2(_mm256_srai_epi32(p, 16), _mm256_and_si256(p, low16)));
    }
  }
}

__attribute__((target("avx2"))) void linear_w16_avx2(const std::int16_t* W, const std::int32_t* bias,
                                                     const std::int32_t* requant, int out, int in,
                                                     const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy,
                                                     std::int32_t lo, std::int32_t hi) {
  if (in <= kNarrowIn) {
    linear_w16_narrow_avx2(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
    return;
  }
  const int tail = in / 16 * 16;
  const __m256i low16 = _mm256_set1_epi32(0xFFFF);
  for (int r = 0; r < n; ++r) {
    const std::int16_t* x = X + static_cast<long>(r) * ldx;
    std::int16_t* y = Y + static_cast<long>(r) * ldy;
    int o = 0;
    for (; o + 1 < out; o += 2) {
      const std::int16_t* w0 = W + static_cast<long>(o) * in;
      const std::int16_t* w1 = w0 + in;
      __m256i h0 = _mm256_setzero_si256(), l0 = h0, h1 = h0, l1 = h0;
      for (int i = 0; i < tail; i += 16) {
        const __m256i xv = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(x + i));
        const __m256i p0 = _mm256_madd_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(w0 + i)), xv);
        const __m256i p1 = _mm256_madd_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(w1 + i)), xv);
        h0 = _mm256_add_epi32(h0, _mm256_srai_epi32(p0, 16));
        l0 = _mm256_add_epi32(l0, _mm256_and_si256(p0, low16));
        h1 = _mm256_add_epi32(h1, _mm256_srai_epi32(p1, 16));
        l1 = _mm256_add_epi32(l1, _mm256_and_si256(p1, low16));
      }
      std::int64_t a0 = bias[o] + hsum_wide_avx2(h0, l0), a1 = bias[o + 1] + hsum_wide_avx2(h1, l1);
      a0 += dot_wide(w0, x, tail, in);
      a1 += dot_wide(w1, x, tail, in);
      y[o] = requantize_wide(a0, requant + 3 * o, lo, hi);
      y[o + 1] = requantize_wide(a1, requant + 3 * o + 3, lo, hi);
    }
    linear_wide_rows(W, bias, requant, o, out, in, x, y, lo, hi);
  }
}
}  // namespace


inline __m128i widen_weights(const std::int8_t* w) {
  const __m128i w8 = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(w));
  return _mm_srai_epi16(_mm_unpacklo_epi8(w8, w8), 8);  // sign-extend int8 -> int16
}

// Four outputs share each activation load; their four partial-sum vectors are reduced
// together by one 4 x 4 transpose.
void linear_sse2(const std::int8_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
                 const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo, std::int32_t hi) {
  const int tail = in / 8 * 8;
  for (int r = 0; r < n; ++r) {
    const std::int16_t* x = X + static_cast<long>(r) * ldx;
    std::int16_t* y = Y + static_cast<long>(r) * ldy;
    int o = 0;
    for (; o + 3 < out; o += 4) {
      const std::int8_t* w0 = W + static_cast<long>(o) * in;
      const std::int8_t* w1 = w0 + in;
      const std::int8_t* w2 = w1 + in;
      const std::int8_t* w3 = w2 + in;
      __m128i a0 = _mm_setzero_si128(), a1 = a0, a2 = a0, a3 = a0;
      for (int i = 0; i < tail; i += 8) {
        const __m128i xv = _mm_loadu_si128(reinterpret_cast<const __m128i*>(x + i));
        a0 = _mm_add_epi32(a0, _mm_madd_epi16(widen_weights(w0 + i), xv));
        a1 = _mm_add_epi32(a1, _mm_madd_epi16(widen_weights(w1 + i), xv));
        a2 = _mm_add_epi32(a2, _mm_madd_epi16(widen_weights(w2 + i), xv));
        a3 = _mm_add_epi32(a3, _mm_madd_epi16(widen_weights(w3 + i), xv));
      }
      const __m128i t0 = _mm_unpacklo_epi32(a0, a1), t1 = _mm_unpackhi_epi32(a0, a1);
      const __m128i t2 = _mm_unpacklo_epi32(a2, a3), t3 = _mm_unpackhi_epi32(a2, a3);
      const __m128i sum = _mm_add_epi32(_mm_add_epi32(_mm_unpacklo_epi64(t0, t2), _mm_unpackhi_epi64(t0, t2)),
                                        _mm_add_epi32(_mm_unpacklo_epi64(t1, t3), _mm_unpackhi_epi64(t1, t3)));
      alignas(16) std::int32_t acc[4];
      _mm_store_si128(reinterpret_cast<__m128i*>(acc), sum);
      for (int k = 0; k < 4; ++k) {
        const std::int8_t* w = W + static_cast<long>(o + k) * in;
        std::int32_t a = bias[o + k] + acc[k];
        for (int i = tail; i < in; ++i) a += w[i] * x[i];
        y[o + k] = requantize(a, requant + 2 * (o + k), lo, hi);
      }
    }
    for (; o < out; ++o) {
      const std::int8_t* w = W + static_cast<long>(o) * in;
      __m128i acc = _mm_setzero_si128();
      for (int i = 0; i < tail; i += 8)
        acc = _mm_add_epi32(acc, _mm_madd_epi16(widen_weights(w + i),
                                                _mm_loadu_si128(reinterpret_cast<const __m128i*>(x + i))));
      acc = _mm_add_epi32(acc, _mm_shuffle_epi32(acc, 0x4E));
      acc = _mm_add_epi32(acc, _mm_shuffle_epi32(acc, 0xB1));
      std::int32_t a = bias[o] + _mm_cvtsi128_si32(acc);
      for (int i = tail; i < in; ++i) a += w[i] * x[i];
      y[o] = requantize(a, requant + 2 * o, lo, hi);
    }
  }
}

namespace {

// AVX2 (x86-64-v3), chosen at run time: the build stays baseline x86-64, this one
// function is compiled for AVX2 and used when the CPU reports it.
__attribute__((target("avx2"))) inline void requantize_row_avx2(const std::int32_t* acc, const std::int32_t* bias,
                                                                const std::int32_t* rq, int out, std::int16_t* y,
                                                                std::int32_t lo, std::int32_t hi);

// a += v. With one row (R = 1) the empty asm keeps the sum in a's register: without it
// GCC 12 renames the four accumulators each turn and copies them back (four VMOVDQA in a
// 20-instruction loop); with two rows the tie has the opposite effect (eight VMOVDQA), so
// it is left to the compiler there. Checked in the object code (objdump).
template <int R>
__attribute__((target("avx2"))) inline void add_into(__m256i& a, __m256i v) {
  a = _mm256_add_epi32(a, v);
  if (R == 1) __asm__("" : "+x"(a));
}

// Outputs o .. o + 3 of R (1 or 2) input rows: each widened weight vector serves the R
// rows (R = 2: 8 accumulators, 4 weight and 2 activation vectors, 14 of the 16 registers).
template <int R>
__attribute__((target("avx2"))) inline void tile4_avx2(const std::int8_t* w0, int in, int tail,
                                                      const std::int16_t* const* x, std::int32_t* const* sums, int o) {
  // Named accumulators: with an array GCC 12 rotates them through a register copy each
  // (eight VMOVDQA per iteration).
  __m256i a00 = _mm256_setzero_si256(), a01 = a00, a02 = a00, a03 = a00;
  __m256i a10 = a00, a11 = a00, a12 = a00, a13 = a00;
  for (int i = 0; i < tail; i += 16) {
    const std::int8_t* w = w0 + i;  // rows in apart
    const __m256i v0 = _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(w)));
    const __m256i v1 = _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(w + in)));
    const __m256i v2 = _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(w + 2 * in)));
    const __m256i v3 = _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(w + 3 * in)));
    const __m256i x0 = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(x[0] + i));
    add_into<R>(a00, _mm256_madd_epi16(v0, x0));
    add_into<R>(a01, _mm256_madd_epi16(v1, x0));
    add_into<R>(a02, _mm256_madd_epi16(v2, x0));
    add_into<R>(a03, _mm256_madd_epi16(v3, x0));
    if (R == 2) {
      const __m256i x1 = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(x[R - 1] + i));
      add_into<R>(a10, _mm256_madd_epi16(v0, x1));
      add_into<R>(a11, _mm256_madd_epi16(v1, x1));
      add_into<R>(a12, _mm256_madd_epi16(v2, x1));
      add_into<R>(a13, _mm256_madd_epi16(v3, x1));
    }
  }
  const __m256i a[2][4] = {{a00, a01, a02, a03}, {a10, a11, a12, a13}};
  for (int r = 0; r < R; ++r) {
    // Horizontal sums of the four accumulators at once.
    const __m256i h01 = _mm256_hadd_epi32(a[r][0], a[r][1]), h23 = _mm256_hadd_epi32(a[r][2], a[r][3]);
    const __m256i h = _mm256_hadd_epi32(h01, h23);
    const __m128i sum = _mm_add_epi32(_mm256_castsi256_si128(h), _mm256_extracti128_si256(h, 1));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(sums[r] + o), sum);
    if (tail < in)  // the all-int8 model's 6- and 13-wide input layers; every other layer is whole
      for (int k = 0; k < 4; ++k) {
        const std::int8_t* w = w0 + static_cast<long>(k) * in;
        std::int32_t t = sums[r][o + k];
        for (int i = tail; i < in; ++i) t += w[i] * x[r][i];
        sums[r][o + k] = t;
      }
  }
}

// R input rows through every output, then their requantization.
template <int R>
__attribute__((target("avx2"))) inline void rows_avx2(const std::int8_t* W, const std::int32_t* bias,
                                                     const std::int32_t* requant, int out, int in,
                                                     const std::int16_t* const* x, std::int16_t* const* y,
                                                     std::int32_t* const* sums, std::int32_t lo, std::int32_t hi) {
  const int tail = in / 16 * 16;
  int o = 0;
  for (; o + 3 < out; o += 4) tile4_avx2<R>(W + static_cast<long>(o) * in, in, tail, x, sums, o);
  for (; o < out; ++o) {
    const std::int8_t* w = W + static_cast<long>(o) * in;
    for (int r = 0; r < R; ++r) {
      std::int32_t a = 0;
      for (int i = 0; i < in; ++i) a += w[i] * x[r][i];
      sums[r][o] = a;
    }
  }
  for (int r = 0; r < R; ++r) requantize_row_avx2(sums[r], bias, requant, out, y[r], lo, hi);
}

// Candidates two at a time (each weight load and widening serves both), an odd last one
// alone.
__attribute__((target("avx2"))) void linear_avx2(const std::int8_t* W, const std::int32_t* bias,
                                                 const std::int32_t* requant, int out, int in, const std::int16_t* X,
                                                 int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo,
                                                 std::int32_t hi) {
  alignas(32) std::int32_t sums0[1024], sums1[1024];  // the loader's widest layer; requantized 8 at a time
  std::int32_t* const sums[2] = {sums0, sums1};
  int r = 0;
  for (; r + 1 < n; r += 2) {
    const std::int16_t* const x[2] = {X + static_cast<long>(r) * ldx, X + static_cast<long>(r + 1) * ldx};
    std::int16_t* const y[2] = {Y + static_cast<long>(r) * ldy, Y + static_cast<long>(r + 1) * ldy};
    rows_avx2<2>(W, bias, requant, out, in, x, y, sums, lo, hi);
  }
  if (r < n) {
    const std::int16_t* const x[1] = {X + static_cast<long>(r) * ldx};
    std::int16_t* const y[1] = {Y + static_cast<long>(r) * ldy};
    rows_avx2<1>(W, bias, requant, out, in, x, y, sums, lo, hi);
  }
}

// ---- AVX-512 VNNI (x86-64-v4 with VNNI, e.g. Zen 4, Ice Lake), chosen at run time.
// VPDPWSSD multiplies int16 pairs and adds them to int32 lanes (no saturation): the
// int8 weights widened to int16 (VPMOVSXBW) against the int16 activations, exact under
// the loader's accumulator bounds. Tiles of 4 outputs x up to 4 candidates share each
// weight and activation load; the sums go to a row buffer and are requantized eight
// channels at a time (per-lane multiplier and shift, the same integer steps as
// multiply_by_quantized_multiplier: a saturating left shift by max(shift, 0), the
// rounding doubling high multiply as floor((x M + 2^30) / 2^31), which equals the
// reference's for M >= 2^30, then the rounding right shift by max(-shift, 0)).

__attribute__((target("avx2"))) inline void requantize_row_avx2(const std::int32_t* acc, const std::int32_t* bias,
                                                                const std::int32_t* rq, int out, std::int16_t* y,
                                                                std::int32_t lo, std::int32_t hi) {
  const __m256i idx = _mm256_setr_epi32(0, 2, 4, 6, 1, 3, 5, 7);
  const __m256i lov = _mm256_set1_epi32(lo), hiv = _mm256_set1_epi32(hi);
  int o = 0;
  for (; o + 7 < out; o += 8) {
    const __m256i pa = _mm256_permutevar8x32_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(rq + 2 * o)), idx);
    const __m256i pb = _mm256_permutevar8x32_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(rq + 2 * o + 8)), idx);
    const __m256i m = _mm256_permute2x128_si256(pa, pb, 0x20);
    const __m256i sh = _mm256_permute2x128_si256(pa, pb, 0x31);
    const __m256i x = _mm256_add_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(acc + o)),
                                       _mm256_loadu_si256(reinterpret_cast<const __m256i*>(bias + o)));
    const __m256i c = requantize8_avx2(x, m, sh, lov, hiv);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(y + o),
                     _mm_packs_epi32(_mm256_castsi256_si128(c), _mm256_extracti128_si256(c, 1)));
  }
  for (; o < out; ++o) y[o] = requantize(bias[o] + acc[o], rq + 2 * o, lo, hi);
}

#define DC_Q_VNNI __attribute__((target("avx512f,avx512bw,avx512vnni,avx2")))
// GCC 12's AVX-512 headers pass _mm512_undefined_*() operands into masked builtins and
// trip -Wmaybe-uninitialized (GCC bug 105593); the warning is about the header.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"

// The two 256-bit halves of a 512-bit accumulator, added (a shuffle, not
// VEXTRACTI64X4: GCC 12's intrinsic trips -Wmaybe-uninitialized).
DC_Q_VNNI inline __m256i fold256(__m512i a) {
  return _mm256_add_epi32(_mm512_castsi512_si256(a), _mm512_castsi512_si256(_mm512_shuffle_i64x2(a, a, 0xEE)));
}

// Sums of four 16-lane accumulators -> four int32.
DC_Q_VNNI inline __m128i hsum4(__m512i a0, __m512i a1, __m512i a2, __m512i a3) {
  const __m256i b0 = fold256(a0);
  const __m256i b1 = fold256(a1);
  const __m256i b2 = fold256(a2);
  const __m256i b3 = fold256(a3);
  const __m256i h = _mm256_hadd_epi32(_mm256_hadd_epi32(b0, b1), _mm256_hadd_epi32(b2, b3));
  return _mm_add_epi32(_mm256_castsi256_si128(h), _mm256_extracti128_si256(h, 1));
}

// acc[j * out + o + k] = sum_i W[o + k][i] X[r + j][i] for k < 4, j < R.
template <int R>
DC_Q_VNNI inline void tile_vnni(const std::int8_t* W, int in, int o, const std::int16_t* X, int ldx, int r,
                                std::int32_t* acc, int out) {
  const int tail = in / 32 * 32;
  const std::int8_t* w0 = W + static_cast<long>(o) * in;
  __m512i a[R][4];
#pragma GCC unroll 4
  for (int j = 0; j < R; ++j)
#pragma GCC unroll 4
    for (int k = 0; k < 4; ++k) a[j][k] = _mm512_setzero_si512();
  for (int i = 0; i < tail; i += 32) {
    __m512i w[4];
#pragma GCC unroll 4
    for (int k = 0; k < 4; ++k)
      w[k] = _mm512_cvtepi8_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(w0 + static_cast<long>(k) * in + i)));
#pragma GCC unroll 4
    for (int j = 0; j < R; ++j) {
      const __m512i xv = _mm512_loadu_si512(X + static_cast<long>(r + j) * ldx + i);
#pragma GCC unroll 4
      for (int k = 0; k < 4; ++k) a[j][k] = _mm512_dpwssd_epi32(a[j][k], w[k], xv);
    }
  }
#pragma GCC unroll 4
  for (int j = 0; j < R; ++j) {
    std::int32_t* s = acc + j * out + o;
    _mm_storeu_si128(reinterpret_cast<__m128i*>(s), hsum4(a[j][0], a[j][1], a[j][2], a[j][3]));
    if (tail == in) continue;  // every layer but the all-int8 model's 6- and 13-wide inputs
    const std::int16_t* x = X + static_cast<long>(r + j) * ldx;
    for (int k = 0; k < 4; ++k) {
      const std::int8_t* w = w0 + static_cast<long>(k) * in;
      for (int i = tail; i < in; ++i) s[k] += w[i] * x[i];
    }
  }
}

DC_Q_VNNI void linear_vnni(const std::int8_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
                           const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo,
                           std::int32_t hi) {
  constexpr int kRows = 4, kMaxOut = 1024;  // the loader's widest layer
  alignas(32) std::int32_t acc[kRows * kMaxOut];
  for (int r = 0; r < n; r += kRows) {
    const int rows = n - r < kRows ? n - r : kRows;
    int o = 0;
    for (; o + 3 < out; o += 4) {
      switch (rows) {
        case 4: tile_vnni<4>(W, in, o, X, ldx, r, acc, out); break;
        case 3: tile_vnni<3>(W, in, o, X, ldx, r, acc, out); break;
        case 2: tile_vnni<2>(W, in, o, X, ldx, r, acc, out); break;
        default: tile_vnni<1>(W, in, o, X, ldx, r, acc, out); break;
      }
    }
    for (; o < out; ++o)
      for (int j = 0; j < rows; ++j) {
        const std::int8_t* w = W + static_cast<long>(o) * in;
        const std::int16_t* x = X + static_cast<long>(r + j) * ldx;
        std::int32_t t = 0;
        for (int i = 0; i < in; ++i) t += w[i] * x[i];
        acc[j * out + o] = t;
      }
    for (int j = 0; j < rows; ++j)
      requantize_row_avx2(acc + j * out, bias, requant, out, Y + static_cast<long>(r + j) * ldy, lo, hi);
  }
}

// int16 weights on AVX-512 (BW): VPMADDWD pair sums split into high and low 16 bits as
// in the SSE2 twin, tiles of 4 outputs x up to 2 candidates, scalar requantization.
template <int R>
DC_Q_VNNI inline void tile_w16_avx512(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant,
                                      int in, int o, const std::int16_t* X, int ldx, int r, std::int16_t* Y, int ldy,
                                      std::int32_t lo, std::int32_t hi) {
  const int tail = in / 32 * 32;
  const std::int16_t* w0 = W + static_cast<long>(o) * in;
  const __m512i low16 = _mm512_set1_epi32(0xFFFF);
  __m512i h[R][4], l[R][4];
#pragma GCC unroll 4
  for (int j = 0; j < R; ++j)
#pragma GCC unroll 4
    for (int k = 0; k < 4; ++k) h[j][k] = l[j][k] = _mm512_setzero_si512();
  for (int i = 0; i < tail; i += 32) {
    __m512i w[4];
#pragma GCC unroll 4
    for (int k = 0; k < 4; ++k) w[k] = _mm512_loadu_si512(w0 + static_cast<long>(k) * in + i);
#pragma GCC unroll 4
    for (int j = 0; j < R; ++j) {
      const __m512i xv = _mm512_loadu_si512(X + static_cast<long>(r + j) * ldx + i);
#pragma GCC unroll 4
      for (int k = 0; k < 4; ++k) {
        const __m512i p = _mm512_madd_epi16(w[k], xv);
        h[j][k] = _mm512_add_epi32(h[j][k], _mm512_srai_epi32(p, 16));
        l[j][k] = _mm512_add_epi32(l[j][k], _mm512_and_si512(p, low16));
      }
    }
  }
#pragma GCC unroll 4
  for (int j = 0; j < R; ++j) {
    alignas(16) std::int32_t sh[4], sl[4];
    _mm_store_si128(reinterpret_cast<__m128i*>(sh), hsum4(h[j][0], h[j][1], h[j][2], h[j][3]));
    _mm_store_si128(reinterpret_cast<__m128i*>(sl), hsum4(l[j][0], l[j][1], l[j][2], l[j][3]));
    const std::int16_t* x = X + static_cast<long>(r + j) * ldx;
    for (int k = 0; k < 4; ++k) {
      const std::int16_t* w = w0 + static_cast<long>(k) * in;
      std::int64_t t = bias[o + k] + static_cast<std::int64_t>(sh[k]) * 65536 + sl[k];
      for (int i = tail; i < in; ++i) t += static_cast<std::int32_t>(w[i]) * x[i];
      Y[static_cast<long>(r + j) * ldy + o + k] = requantize_wide(t, requant + 3 * (o + k), lo, hi);
    }
  }
}

DC_Q_VNNI void linear_w16_avx512(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant, int out,
                                 int in, const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy,
                                 std::int32_t lo, std::int32_t hi) {
  for (int r = 0; r < n; r += 2) {
    const bool pair = r + 1 < n;
    int o = 0;
    for (; o + 3 < out; o += 4) {
      if (pair)
        tile_w16_avx512<2>(W, bias, requant, in, o, X, ldx, r, Y, ldy, lo, hi);
      else
        tile_w16_avx512<1>(W, bias, requant, in, o, X, ldx, r, Y, ldy, lo, hi);
    }
    for (; o < out; ++o)
      for (int j = 0; j < (pair ? 2 : 1); ++j) {
        const std::int16_t* w = W + static_cast<long>(o) * in;
        const std::int16_t* x = X + static_cast<long>(r + j) * ldx;
        std::int64_t t = bias[o];
        for (int i = 0; i < in; ++i) t += static_cast<std::int32_t>(w[i]) * x[i];
        Y[static_cast<long>(r + j) * ldy + o] = requantize_wide(t, requant + 3 * o, lo, hi);
      }
  }
}

#pragma GCC diagnostic pop

bool cpu_has_vnni() {
  static const bool has = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                          __builtin_cpu_supports("avx512vnni");
  return has;
}
#endif

}  // namespace

#if DC_Q_LINEAR_SSE2
void linear_avx2_twin(const std::int8_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
                      const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo, std::int32_t hi) {
  if (x86::has_avx2() && out <= 1024)
    linear_avx2(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
  else
    linear_reference(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
}
void linear_avx2_twin(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant, int out, int in,
                      const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo, std::int32_t hi) {
  if (x86::has_avx2())
    linear_w16_avx2(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
  else
    linear_reference(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
}
#endif

const char* linear_variant() {
#if DC_Q_LINEAR_M7
  return "m7-smlad";
#elif DC_Q_LINEAR_NEON
  return "neon";
#elif DC_Q_LINEAR_SSE2
  return cpu_has_vnni() ? "avx512-vnni" : (x86::has_avx2() ? "avx2" : "sse2");
#else
  return "reference";
#endif
}

void linear(const std::int8_t* W, const std::int32_t* bias, const std::int32_t* requant, int out,
            int in, const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo,
            std::int32_t hi) {
#if DC_Q_LINEAR_M7
  if (in <= kMaxIn) {
    linear_m7(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
    return;
  }
#elif DC_Q_LINEAR_NEON
  linear_neon(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
  return;
#elif DC_Q_LINEAR_SSE2
  if (cpu_has_vnni() && out <= 1024)
    linear_vnni(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
  else if (x86::has_avx2() && out <= 1024)
    linear_avx2(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
  else
    linear_sse2(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
  return;
#endif
  linear_reference(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
}

void linear(const std::int16_t* W, const std::int32_t* bias, const std::int32_t* requant, int out,
            int in, const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo,
            std::int32_t hi) {
#if DC_Q_LINEAR_M7
  linear_w16_m7(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
#elif DC_Q_LINEAR_NEON
  linear_w16_neon(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
#elif DC_Q_LINEAR_SSE2
  if (cpu_has_vnni() && in > kNarrowIn)
    linear_w16_avx512(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
  else if (x86::has_avx2())
    linear_w16_avx2(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
  else
    linear_sse2(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
#else
  linear_reference(W, bias, requant, out, in, X, ldx, n, Y, ldy, lo, hi);
#endif
}

}  // namespace q
}  // namespace dc
