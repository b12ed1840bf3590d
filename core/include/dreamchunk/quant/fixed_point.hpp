// Fixed-point arithmetic of the int8 world models (docs/quantization.md).
//
// The one requantization routine is multiply_by_quantized_multiplier(): the gemmlowp
// pair SaturatingRoundingDoublingHighMul (x * M / 2^31, rounded to nearest, ties away
// from zero) followed by RoundingDivideByPOT (ties away from zero), with M in
// [2^30, 2^31) and a shift in [kMinShift, kMaxShift] (left when positive, saturating).
// Everything else here is integer too: the float -> fixed conversion of the boundary
// inputs reads the IEEE-754 bits, the square root is the bitwise floor sqrt. Nothing
// depends on the target's float unit, so the same model gives the same bits everywhere.
// Right shifts of negative values are arithmetic (GCC defines it on every target).
#pragma once

#include <cstdint>
#include <cstring>

namespace dc {
namespace q {

constexpr std::int32_t kMinMultiplier = 1 << 30;  // M in [2^30, 2^31)
constexpr int kMinShift = -31;
constexpr int kMaxShift = 30;
constexpr int kNormFracBits = 11;  // normalised values (RMSNorm / LayerNorm) in Q11
constexpr int kNormFracBitsFine = 15;  // ... or Q15 with kFlagNormQ15

inline std::int32_t saturate_i32(std::int64_t x) {
  return x > INT32_MAX ? INT32_MAX : (x < INT32_MIN ? INT32_MIN : static_cast<std::int32_t>(x));
}

inline std::int32_t clamp_i32(std::int32_t x, std::int32_t lo, std::int32_t hi) {
  return x < lo ? lo : (x > hi ? hi : x);
}

// round(a * b / 2^31), ties away from zero; the single overflow case saturates.
inline std::int32_t saturating_rounding_doubling_high_mul(std::int32_t a, std::int32_t b) {
  if (a == INT32_MIN && b == INT32_MIN) return INT32_MAX;
  const std::int64_t ab = static_cast<std::int64_t>(a) * b;
  const std::int64_t nudge = ab >= 0 ? (std::int64_t{1} << 30) : (1 - (std::int64_t{1} << 30));
  return static_cast<std::int32_t>((ab + nudge) / (std::int64_t{1} << 31));
}

// round(x / 2^exponent), ties away from zero; 0 <= exponent <= 31. 32-bit operations
// only (a Cortex-M7 has no 64-bit shifts).
inline std::int32_t rounding_divide_by_pot(std::int32_t x, int exponent) {
  const auto mask = static_cast<std::int32_t>((std::uint32_t{1} << exponent) - 1u);
  const std::int32_t remainder = x & mask;
  const std::int32_t threshold = (mask >> 1) + (x < 0 ? 1 : 0);
  return (x >> exponent) + (remainder > threshold ? 1 : 0);
}

// x * M * 2^(shift - 31), rounded as above: THE requantization routine. A positive
// shift multiplies x by 2^shift first, saturating at the int32 range.
inline std::int32_t multiply_by_quantized_multiplier(std::int32_t x, std::int32_t m, int shift) {
  if (shift > 0) {
    const std::int32_t limit = INT32_MAX >> shift;
    x = x > limit ? INT32_MAX : (x < -limit - 1 ? INT32_MIN : static_cast<std::int32_t>(static_cast<std::uint32_t>(x) << shift));
    return saturating_rounding_doubling_high_mul(x, m);
  }
  return rounding_divide_by_pot(saturating_rounding_doubling_high_mul(x, m), -shift);
}

// int16 weights: the int64 accumulator is narrowed to int32 by round(acc / 2^pre_shift)
// before the requantization; the quantizer picks the smallest pre-shift for which the
// worst case of the channel fits.
constexpr int kMaxPreShift = 32;

// round(x / 2^exponent) of an int64, ties away from zero, saturated to the int32 range;
// 0 <= exponent <= kMaxPreShift.
inline std::int32_t rounding_narrow_i64(std::int64_t x, int exponent) {
  const std::int64_t mask = (std::int64_t{1} << exponent) - 1;
  const std::int64_t remainder = x & mask;
  const std::int64_t threshold = (mask >> 1) + (x < 0 ? 1 : 0);
  return saturate_i32((x >> exponent) + (remainder > threshold ? 1 : 0));
}

// One Linear output channel's requantization, int32 accumulator to int16 in [lo, hi]:
// rq = (multiplier, shift) for int8 weights; requantize_wide: rq = (multiplier, shift,
// pre-shift) for int16 weights, the int64 accumulator narrowed first.
inline std::int16_t requantize(std::int32_t acc, const std::int32_t* rq, std::int32_t lo, std::int32_t hi) {
  return static_cast<std::int16_t>(clamp_i32(multiply_by_quantized_multiplier(acc, rq[0], rq[1]), lo, hi));
}
inline std::int16_t requantize_wide(std::int64_t acc, const std::int32_t* rq, std::int32_t lo, std::int32_t hi) {
  return requantize(rounding_narrow_i64(acc, rq[2]), rq, lo, hi);
}

inline bool valid_multiplier(std::int32_t m, std::int32_t shift) {
  return m >= kMinMultiplier && shift >= kMinShift && shift <= kMaxShift;
}

// round(x * 2^frac_bits) of an IEEE-754 single, ties away from zero, saturated to
// +-(2^31 - 1); NaN gives 0. Integer operations on the bit pattern only.
inline std::int32_t float_to_fixed(float x, int frac_bits) {
  std::uint32_t bits;
  std::memcpy(&bits, &x, sizeof bits);
  const bool negative = (bits >> 31) != 0;
  const int exponent = static_cast<int>((bits >> 23) & 0xFFu);
  if (exponent == 0) return 0;  // zero and subnormals: far below any fixed-point step used
  if (exponent == 0xFF) {
    if ((bits & 0x7FFFFFu) != 0) return 0;
    return negative ? -INT32_MAX : INT32_MAX;
  }
  const std::int32_t mantissa = static_cast<std::int32_t>((bits & 0x7FFFFFu) | 0x800000u);
  const int shift = exponent - 150 + frac_bits;  // value = mantissa * 2^(exponent - 150)
  std::int32_t magnitude;
  if (shift >= 0) {
    magnitude = shift > 7 ? INT32_MAX : saturate_i32(static_cast<std::int64_t>(mantissa) << shift);
  } else if (shift < -25) {
    magnitude = 0;
  } else {
    magnitude = rounding_divide_by_pot(mantissa, -shift);
  }
  return negative ? -magnitude : magnitude;
}

// A float input vector (observation, action) to the int16 step of its first layer: Q16.16
// from the bit pattern, then requantized and clamped to +-32767.
inline void quantize_input(const float* x, int dim, std::int32_t m, std::int32_t shift, std::int16_t* out) {
  for (int i = 0; i < dim; ++i) {
    const std::int32_t fixed = float_to_fixed(x[i], 16);
    out[i] = static_cast<std::int16_t>(clamp_i32(multiply_by_quantized_multiplier(fixed, m, shift), -32767, 32767));
  }
}

// floor(sqrt(v)), bit by bit.
inline std::uint64_t isqrt_u64(std::uint64_t v) {
  std::uint64_t result = 0;
  std::uint64_t bit = std::uint64_t{1} << 62;
  while (bit > v) bit >>= 2;
  while (bit != 0) {
    if (v >= result + bit) {
      v -= result + bit;
      result = (result >> 1) + bit;
    } else {
      result >>= 1;
    }
    bit >>= 2;
  }
  return result;
}

struct QuantizedMultiplier {
  std::int32_t multiplier;
  int shift;
};

// 1 / sqrt(v) as a quantized multiplier (v clamped to [1, 2^60]): v is scaled by 4^k
// into [2^60, 2^62), s = floor(sqrt) lies in [2^30, 2^31) and M = floor(2^61 / s), so
// 1/sqrt(v) = M * 2^(k - 61) = (M / 2^31) * 2^(k - 30).
inline QuantizedMultiplier reciprocal_sqrt(std::int64_t v) {
  if (v < 1) v = 1;
  if (v > (std::int64_t{1} << 60)) v = std::int64_t{1} << 60;
  auto u = static_cast<std::uint64_t>(v);
  // The least k with u 4^k >= 2^60, from u's bit length b: b + 2k >= 61.
  const int bits = 64 - __builtin_clzll(u);
  const int k = bits >= 61 ? 0 : (62 - bits) / 2;
  u <<= 2 * k;
  const std::uint64_t s = isqrt_u64(u);
  std::uint64_t m = (std::uint64_t{1} << 61) / s;
  int shift = k - 30;
  if (m >= (std::uint64_t{1} << 31)) {  // s == 2^30 exactly
    m >>= 1;
    ++shift;
  }
  return QuantizedMultiplier{static_cast<std::int32_t>(m), shift};
}

}  // namespace q
}  // namespace dc
