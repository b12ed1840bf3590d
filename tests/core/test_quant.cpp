// The int8 world model: the fixed-point routines against exact arithmetic, every int8
// kernel against a plain double reference, the optimised linear() against
// linear_reference() bit for bit, the loader's named errors for kind 4, and the
// cross-target golden hash of dreams and selections (host, qemu-aarch64, Cortex-M7).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <initializer_list>

#include "dreamchunk/crc32.hpp"
#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/fnv1a.hpp"
#include "dreamchunk/jepa_model.hpp"
#include "dreamchunk/quant/fixed_point.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"
#include "dreamchunk/quant/jepa_int8_model.hpp"
#include "golden_cycle.hpp"
#include "model_file_edit.hpp"
#include "test_caps.hpp"
#include "test_int8_model.hpp"
#include "test_models.hpp"

using namespace dc;
using test::TestCaps;
using test::put_i32;
using test::random_i32;
using test::reseal;

namespace {

alignas(16) std::uint8_t g_file[64 * 1024];
ModelView g_view;
JepaInt8Model<TestCaps> g_model;
ExecutionCycle<TestCaps, JepaInt8Model<TestCaps>> g_cycle;

std::size_t make_model() {
  return test::make_int8_seeded_model(test::small_jepa_dims(), 77, g_file, sizeof g_file);
}
std::size_t offset_of(TensorId id, std::size_t n) { return test::tensor_offset(g_file, n, id); }
Error parse(std::size_t n) {
  ModelView v;
  return parse_model(ByteSpan{g_file, n}, &v);
}

}  // namespace

TEST_CASE("fixed point: rounding divide by a power of two rounds ties away from zero") {
  CHECK(q::rounding_divide_by_pot(5, 1) == 3);
  CHECK(q::rounding_divide_by_pot(-5, 1) == -3);
  CHECK(q::rounding_divide_by_pot(3, 1) == 2);
  CHECK(q::rounding_divide_by_pot(-3, 1) == -2);
  CHECK(q::rounding_divide_by_pot(6, 2) == 2);
  CHECK(q::rounding_divide_by_pot(-6, 2) == -2);
  CHECK(q::rounding_divide_by_pot(5, 2) == 1);
  CHECK(q::rounding_divide_by_pot(-5, 2) == -1);
  CHECK(q::rounding_divide_by_pot(INT32_MIN, 31) == -1);
  CHECK(q::saturating_rounding_doubling_high_mul(1 << 30, 1 << 30) == (1 << 29));
  CHECK(q::saturating_rounding_doubling_high_mul(INT32_MIN, INT32_MIN) == INT32_MAX);
}

TEST_CASE("fixed point: the requantization routine is within one step of exact") {
  Pcg32 rng(1);
  for (int t = 0; t < 20000; ++t) {
    const std::int32_t x = random_i32(rng, -(1 << 24), 1 << 24);
    const std::int32_t m = q::kMinMultiplier + static_cast<std::int32_t>(rng.next() >> 2);
    const int shift = random_i32(rng, -24, 4);
    const double exact = static_cast<double>(x) * (m / 2147483648.0) * std::ldexp(1.0, shift);
    const std::int32_t r = q::multiply_by_quantized_multiplier(x, m, shift);
    if (std::fabs(exact) < 2e9) REQUIRE(std::fabs(r - exact) <= 1.0);
  }
}

TEST_CASE("fixed point: float -> Q16.16 from the bits equals round-half-away") {
  Pcg32 rng(2);
  for (int t = 0; t < 20000; ++t) {
    const float x = (static_cast<float>(random_i32(rng, -(1 << 23), 1 << 23)) / 256.0f) *
                    (t % 3 == 0 ? 1.0f / 1024.0f : 1.0f);
    const double want = std::round(static_cast<double>(x) * 65536.0);  // std::round: ties away
    REQUIRE(q::float_to_fixed(x, 16) == static_cast<std::int32_t>(want));
  }
  CHECK(q::float_to_fixed(1e30f, 16) == INT32_MAX);
  CHECK(q::float_to_fixed(-1e30f, 16) == -INT32_MAX);
  CHECK(q::float_to_fixed(NAN, 16) == 0);
  CHECK(q::float_to_fixed(0.5f / 65536.0f, 16) == 1);
  CHECK(q::float_to_fixed(-0.5f / 65536.0f, 16) == -1);
}

TEST_CASE("fixed point: integer sqrt and reciprocal sqrt") {
  Pcg32 rng(3);
  for (int t = 0; t < 5000; ++t) {
    const std::uint64_t v = ((static_cast<std::uint64_t>(rng.next()) << 28) ^ rng.next()) >> (t % 40);
    const std::uint64_t r = q::isqrt_u64(v);
    REQUIRE(r * r <= v);
    REQUIRE((r + 1) * (r + 1) > v);
    const auto iv = static_cast<std::int64_t>(v == 0 ? 1 : v);
    const q::QuantizedMultiplier m = q::reciprocal_sqrt(iv);
    REQUIRE(q::valid_multiplier(m.multiplier, m.shift + 11));
    const double got = m.multiplier / 2147483648.0 * std::ldexp(1.0, m.shift);
    REQUIRE(std::fabs(got * std::sqrt(static_cast<double>(iv)) - 1.0) < 1e-8);
  }
  CHECK(q::reciprocal_sqrt(1).shift == 1);  // 1/sqrt(1) = (2^30 / 2^31) 2^1
  // The scaling as first written (a loop of u <<= 2, now k from the bit length): the same
  // multiplier and shift for every v, powers of two and squares and their neighbours
  // included.
  const auto loops = [](std::int64_t v) {
    if (v < 1) v = 1;
    if (v > (std::int64_t{1} << 60)) v = std::int64_t{1} << 60;
    auto u = static_cast<std::uint64_t>(v);
    int k = 0;
    for (; u < (std::uint64_t{1} << 60); ++k) u <<= 2;
    std::uint64_t root = 0, bit = std::uint64_t{1} << 62;
    while (bit > u) bit >>= 2;
    for (; bit != 0; bit >>= 2) {
      if (u >= root + bit) {
        u -= root + bit;
        root = (root >> 1) + bit;
      } else {
        root >>= 1;
      }
    }
    std::uint64_t m = (std::uint64_t{1} << 61) / root;
    int shift = k - 30;
    if (m >= (std::uint64_t{1} << 31)) {
      m >>= 1;
      ++shift;
    }
    return q::QuantizedMultiplier{static_cast<std::int32_t>(m), shift};
  };
  static std::int64_t vs[20300];
  int nv = 0;
  for (std::int64_t v : {std::int64_t{0}, std::int64_t{1}, std::int64_t{2}, std::int64_t{3}, std::int64_t{4},
                         (std::int64_t{1} << 60) - 1, std::int64_t{1} << 60, (std::int64_t{1} << 60) + 1, INT64_MAX})
    vs[nv++] = v;
  for (int b = 0; b < 62; ++b)
    for (std::int64_t d : {-1, 0, 1}) vs[nv++] = (std::int64_t{1} << b) + d;
  for (std::int64_t r : {std::int64_t{3}, std::int64_t{1000}, std::int64_t{46341}, std::int64_t{3037000499}})
    for (std::int64_t d : {-1, 0, 1}) vs[nv++] = r * r + d;
  for (int t = 0; t < 20000; ++t)
    vs[nv++] = static_cast<std::int64_t>(((static_cast<std::uint64_t>(rng.next()) << 32) | rng.next()) >> (t % 63 + 1));
  for (int j = 0; j < nv; ++j) {
    const std::int64_t v = vs[j];
    INFO("v = " << v);
    const q::QuantizedMultiplier a = q::reciprocal_sqrt(v), b = loops(v);
    REQUIRE(a.multiplier == b.multiplier);
    REQUIRE(a.shift == b.shift);
  }
}

// Runs one shape through the build's twin, the reference and (x86-64) the SSE2 and AVX2
// twins; every twin must equal the reference, and want(r, o) is the double-precision value
// the reference must be within `tolerance` of (W: int8 or int16 weights).
template <class W, class Want>
void check_linear_twins(const W* w, const std::int32_t* b, const std::int32_t* rq, int out, int in, const std::int16_t* x,
                        int n, double tolerance, Want&& want) {
  static std::int16_t y[7 * 96], y_ref[7 * 96];
  q::linear(w, b, rq, out, in, x, 96, n, y, 96, -32767, 32767);
  q::linear_reference(w, b, rq, out, in, x, 96, n, y_ref, 96, -32767, 32767);
#if defined(__x86_64__)
  static std::int16_t y_sse2[7 * 96], y_avx2[7 * 96];
  q::linear_sse2(w, b, rq, out, in, x, 96, n, y_sse2, 96, -32767, 32767);
  q::linear_avx2_twin(w, b, rq, out, in, x, 96, n, y_avx2, 96, -32767, 32767);
#endif
  for (int r = 0; r < n; ++r)
    for (int o = 0; o < out; ++o) {
      REQUIRE(y[r * 96 + o] == y_ref[r * 96 + o]);
#if defined(__x86_64__)
      REQUIRE(y_sse2[r * 96 + o] == y_ref[r * 96 + o]);
      REQUIRE(y_avx2[r * 96 + o] == y_ref[r * 96 + o]);
#endif
      REQUIRE(std::fabs(y_ref[r * 96 + o] - want(r, o)) <= tolerance);
    }
}

TEST_CASE("int8 linear: the build's twin equals the reference; the reference is within a step of double") {
  std::printf("int8 linear twin on this build: %s\n", q::linear_variant());
  Pcg32 rng(4);
  static std::int8_t w[96 * 80];
  static std::int16_t x[7 * 96];
  static std::int32_t b[96], rq[2 * 96];
  const int shapes[][3] = {{1, 1, 1}, {5, 3, 2}, {33, 17, 7}, {96, 80, 7}, {64, 64, 3}, {16, 13, 1}, {40, 6, 5}};
  for (const auto& s : shapes) {
    const int out = s[0], in = s[1], n = s[2];
    for (int t = 0; t < 4; ++t) {
      const bool wide = t % 2 == 1;  // int16 inputs (observation / action layers)
      for (int i = 0; i < out * in; ++i) w[i] = static_cast<std::int8_t>(random_i32(rng, -127, 127));
      for (int i = 0; i < n * 96; ++i) x[i] = static_cast<std::int16_t>(wide ? random_i32(rng, -32767, 32767) : random_i32(rng, -127, 127));
      for (int o = 0; o < out; ++o) {
        b[o] = random_i32(rng, -100000, 100000);
        rq[2 * o] = q::kMinMultiplier + static_cast<std::int32_t>(rng.next() >> 2);
        // t == 3: positive shifts too (the saturating left shift of the requantization).
        rq[2 * o + 1] = random_i32(rng, wide ? -18 : -10, t == 3 ? 6 : 0);
      }
      check_linear_twins(w, b, rq, out, in, x, n, 1.0, [&](int r, int o) {
        double acc = b[o];
        for (int i = 0; i < in; ++i) acc += static_cast<double>(w[o * in + i]) * x[r * 96 + i];
        const double want = acc * (rq[2 * o] / 2147483648.0) * std::ldexp(1.0, rq[2 * o + 1]);
        return want > 32767 ? 32767 : (want < -32767 ? -32767 : want);
      });
    }
  }
}

TEST_CASE("int16-weight linear: the build's twin equals the reference; the reference is within a step of double") {
  Pcg32 rng(5);
  alignas(16) static std::int16_t w[96 * 80];  // aligned: the Cortex-M7 twin's LDRD path
  alignas(16) static std::int16_t x[7 * 96];
  static std::int32_t b[96], rq[3 * 96];
  const int shapes[][3] = {{1, 1, 1}, {5, 3, 2}, {33, 17, 7}, {96, 80, 7}, {64, 64, 3}, {16, 13, 1}, {40, 6, 5}};
  for (const auto& s : shapes) {
    const int out = s[0], in = s[1], n = s[2];
    for (int t = 0; t < 4; ++t) {
      const bool extreme = t == 3;  // every weight and input at +-32767: the widest accumulator
      for (int i = 0; i < out * in; ++i)
        w[i] = static_cast<std::int16_t>(extreme ? (i % 3 == 0 ? -32767 : 32767) : random_i32(rng, -32767, 32767));
      for (int i = 0; i < n * 96; ++i)
        x[i] = static_cast<std::int16_t>(extreme ? (i % 3 == 0 ? -32767 : 32767) : random_i32(rng, -32767, 32767));
      for (int o = 0; o < out; ++o) {
        b[o] = random_i32(rng, -100000000, 100000000);
        rq[3 * o] = q::kMinMultiplier + static_cast<std::int32_t>(rng.next() >> 2);
        rq[3 * o + 1] = random_i32(rng, -12, 0);
        rq[3 * o + 2] = random_i32(rng, t == 0 ? 0 : 8, 16);
      }
      check_linear_twins(w, b, rq, out, in, x, n, 1.5, [&](int r, int o) {
        double acc = b[o];
        for (int i = 0; i < in; ++i) acc += static_cast<double>(w[o * in + i]) * x[r * 96 + i];
        acc = std::ldexp(acc, -rq[3 * o + 2]);
        acc = acc > 2147483647.0 ? 2147483647.0 : (acc < -2147483648.0 ? -2147483648.0 : acc);
        const double want = acc * (rq[3 * o] / 2147483648.0) * std::ldexp(1.0, rq[3 * o + 1]);
        return want > 32767 ? 32767 : (want < -32767 ? -32767 : want);
      });
    }
  }
}

TEST_CASE("fixed point: narrowing an int64 accumulator rounds ties away from zero and saturates") {
  CHECK(q::rounding_narrow_i64(5, 1) == 3);
  CHECK(q::rounding_narrow_i64(-5, 1) == -3);
  CHECK(q::rounding_narrow_i64(7, 0) == 7);
  CHECK(q::rounding_narrow_i64(-(std::int64_t{3} << 29), 1) == -(3 << 28));
  CHECK(q::rounding_narrow_i64(-(std::int64_t{3} << 31), 1) == INT32_MIN);
  CHECK(q::rounding_narrow_i64(std::int64_t{1} << 40, 8) == INT32_MAX);
  CHECK(q::rounding_narrow_i64(-(std::int64_t{1} << 40), 8) == INT32_MIN);
  CHECK(q::rounding_narrow_i64((std::int64_t{1} << 40) + (std::int64_t{1} << 15), 16) == (1 << 24) + 1);
}

TEST_CASE("SiLU table: interpolation between entries, rounded and clamped to int8") {
  static std::int16_t lut[q::kSiluLutSize];
  // Entries hold 128 x the int8 output: y = t / 512.
  for (int j = 0; j < q::kSiluLutSize; ++j) lut[j] = static_cast<std::int16_t>((256 * j - 32768) / 4);
  Pcg32 rng(5);
  for (int t = 0; t < 5000; ++t) {
    const std::int32_t v = random_i32(rng, -32768, 32767);
    const double want = std::fmin(127.0, std::fmax(-127.0, std::round(v / 512.0)));
    REQUIRE(std::fabs(q::silu_lut(v, lut) - want) <= 1.0);
  }
  CHECK(q::silu_lut(0, lut) == 0);
  CHECK(q::silu_lut(1024, lut) == 2);
  CHECK(q::silu_lut(-32768, lut) == -64);
  CHECK(q::silu_lut(256, lut) == 1);   // 0.5 rounds away from zero
  CHECK(q::silu_lut(-256, lut) == -1);
}

TEST_CASE("RMSNorm and LayerNorm in fixed point against double") {
  static std::int16_t lut[q::kSiluLutSize];
  for (int j = 0; j < q::kSiluLutSize; ++j) lut[j] = static_cast<std::int16_t>((256 * j - 32768) / 2);  // y = t / 256
  Pcg32 rng(6);
  const int dim = 48, n = 3;
  static std::int16_t x[n * 64], x0[n * 64], g[64];
  static std::int32_t beta[64];
  static std::int8_t y[n * 64];
  for (int t = 0; t < 50; ++t) {
    const std::int32_t amp = random_i32(rng, 20, 30000);
    for (int i = 0; i < n * 64; ++i) x0[i] = x[i] = static_cast<std::int16_t>(random_i32(rng, -amp, amp));
    for (int i = 0; i < 64; ++i) {
      g[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
      beta[i] = random_i32(rng, -20, 20);
    }
    q::NormParams p;
    p.eps = random_i32(rng, 0, 10);
    p.gamma_multiplier = q::kMinMultiplier + static_cast<std::int32_t>(rng.next() >> 2);
    // Output steps as a quantized model has them: a normalised unit x the largest gamma
    // is a few thousand int16 steps before the SiLU table, a few dozen int8 steps at the
    // LayerNorm's output.
    q::NormParams pl = p;
    p.gamma_shift = -12;
    pl.gamma_shift = -20;
    const double gscale = p.gamma_multiplier / 2147483648.0 * std::ldexp(1.0, p.gamma_shift) * 2048.0;
    const double gscale_ln = gscale * std::ldexp(1.0, -8);
    q::rms_norm_silu(x, 64, n, dim, g, p, lut);
    q::layer_norm(x0, 64, n, dim, g, beta, pl, y, 64);
    for (int r = 0; r < n; ++r) {
      double ss = 0, mean = 0;
      for (int i = 0; i < dim; ++i) {
        ss += static_cast<double>(x0[r * 64 + i]) * x0[r * 64 + i];
        mean += x0[r * 64 + i];
      }
      mean /= dim;
      double var = 0;
      for (int i = 0; i < dim; ++i) var += (x0[r * 64 + i] - mean) * (x0[r * 64 + i] - mean);
      var /= dim;
      const double inv_rms = 1.0 / std::sqrt(ss / dim + p.eps);
      const double inv_std = 1.0 / std::sqrt(var + p.eps / (static_cast<double>(dim) * dim));  // LayerNorm eps is x dim^2
      for (int i = 0; i < dim; ++i) {
        const double tr = x0[r * 64 + i] * inv_rms * g[i] * gscale / 256.0;
        REQUIRE(std::fabs(x[r * 64 + i] - std::fmin(127.0, std::fmax(-127.0, tr))) <= 1.5);
        const double ln = (x0[r * 64 + i] - mean) * inv_std * g[i] * gscale_ln + beta[i];
        REQUIRE(std::fabs(y[r * 64 + i] - std::fmin(127.0, std::fmax(-127.0, ln))) <= 1.5);
      }
    }
  }
}

// 64 random gammas and betas (+-100) and the constants of a LayerNorm whose normalised
// unit x the largest gamma is ~16000 int16 output steps (an int16 latent).
namespace {
q::NormParams random_layer_norm(Pcg32& rng, std::int16_t* g, std::int32_t* beta) {
  for (int i = 0; i < 64; ++i) {
    g[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
    beta[i] = random_i32(rng, -100, 100);
  }
  q::NormParams p;
  p.eps = random_i32(rng, 0, 10);
  p.gamma_multiplier = q::kMinMultiplier + static_cast<std::int32_t>(rng.next() >> 2);
  p.gamma_shift = -12;
  return p;
}
}  // namespace

TEST_CASE("LayerNorm with Q15 normalised values: within a step of double at int16 outputs, where Q11 is not") {
  // A normalised unit x the largest gamma is ~16000 int16 output steps (an int16 latent):
  // Q11 rounds n to 1/2048 before the product, up to ~4 steps of error; Q15 rounds after.
  Pcg32 rng(61);
  const int dim = 64, n = 4;
  static std::int16_t x[n * 64], g[64];
  static std::int32_t beta[64];
  static std::int16_t y11[n * 64], y15[n * 64];
  double worst11 = 0, worst15 = 0;
  for (int t = 0; t < 40; ++t) {
    const std::int32_t amp = random_i32(rng, 2000, 30000);
    for (int i = 0; i < n * 64; ++i) x[i] = static_cast<std::int16_t>(random_i32(rng, -amp, amp));
    q::NormParams p = random_layer_norm(rng, g, beta);
    const double gscale = p.gamma_multiplier / 2147483648.0 * std::ldexp(1.0, p.gamma_shift) * 2048.0;
    q::layer_norm_reference(x, 64, n, dim, g, beta, p, y11, 64);
    p.norm_frac_bits = q::kNormFracBitsFine;
    q::layer_norm_reference(x, 64, n, dim, g, beta, p, y15, 64);
    for (int r = 0; r < n; ++r) {
      double mean = 0, var = 0;
      for (int i = 0; i < dim; ++i) mean += x[r * 64 + i];
      mean /= dim;
      for (int i = 0; i < dim; ++i) var += (x[r * 64 + i] - mean) * (x[r * 64 + i] - mean);
      var /= dim;
      const double inv_std = 1.0 / std::sqrt(var + p.eps / (static_cast<double>(dim) * dim));
      for (int i = 0; i < dim; ++i) {
        const double exact = std::fmin(32767.0, std::fmax(-32767.0, (x[r * 64 + i] - mean) * inv_std * g[i] * gscale + beta[i]));
        // (Plain comparisons: GCC 12's aarch64 vectoriser fails on an fmax reduction here.)
        const double e11 = std::fabs(y11[r * 64 + i] - exact), e15 = std::fabs(y15[r * 64 + i] - exact);
        if (e11 > worst11) worst11 = e11;
        if (e15 > worst15) worst15 = e15;
      }
    }
  }
  std::printf("LayerNorm, int16 output, worst error against double: Q11 %.2f steps, Q15 %.2f steps\n", worst11, worst15);
  CHECK(worst15 <= 1.0);
  CHECK(worst11 > 2.0 * worst15);
}

TEST_CASE("RMSNorm + SiLU and LayerNorm: the build's twins equal the references bit for bit") {
  std::printf("norm twin on this build: %s\n", q::norm_variant());
  Pcg32 rng(8);
  static std::int16_t lut[q::kSiluLutSize];
  static std::int16_t x[5 * 72], xr[5 * 72], g[72], y16[5 * 72], y16r[5 * 72];
  static std::int32_t beta[72];
  static std::int8_t y8[5 * 72], y8r[5 * 72];
  const int dims[] = {1, 7, 8, 13, 48, 64, 72};
  for (int t = 0; t < 400; ++t) {
    const int dim = dims[t % 7], n = 1 + t % 5;
    const bool wide = t % 2 == 0;  // int16 activations: table entries and clamp as such
    const std::int32_t limit = wide ? 32767 : 127 * 128;
    for (int j = 0; j < q::kSiluLutSize; ++j) lut[j] = static_cast<std::int16_t>(random_i32(rng, -limit, limit));
    const int kind = t % 4;  // 0 random, 1 extreme +-32767, 2 zeros, 3 small
    const std::int32_t amp = kind == 3 ? random_i32(rng, 1, 40) : random_i32(rng, 20, 32767);
    for (int i = 0; i < 5 * 72; ++i) {
      const std::int32_t v = kind == 1 ? (rng.bounded(2) != 0 ? 32767 : -32767) : (kind == 2 ? 0 : random_i32(rng, -amp, amp));
      x[i] = xr[i] = static_cast<std::int16_t>(v);
    }
    for (int i = 0; i < 72; ++i) {
      g[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
      // Betas up to the int32 limits: the sum v + beta must saturate like the reference.
      beta[i] = t % 8 == 1 ? (rng.bounded(2) != 0 ? INT32_MAX : INT32_MIN + 1) : random_i32(rng, -40000, 40000);
    }
    q::NormParams p;
    p.eps = random_i32(rng, 0, 1000);
    p.gamma_multiplier = test::random_multiplier(rng);
    p.gamma_shift = random_i32(rng, -31, 4);  // both branches of the requantization, to its end
    p.lut_frac_bits = wide ? 0 : 7;
    p.out_max = wide ? 32767 : 127;
    p.norm_frac_bits = t % 3 == 0 ? q::kNormFracBitsFine : q::kNormFracBits;  // both Q formats in every twin
    q::rms_norm_silu(x, 72, n, dim, g, p, lut);
    q::rms_norm_silu_reference(xr, 72, n, dim, g, p, lut);
    q::layer_norm(xr, 72, n, dim, g, beta, p, y16, 72);  // xr: the same input rows again
    q::layer_norm_reference(xr, 72, n, dim, g, beta, p, y16r, 72);
    q::layer_norm(xr, 72, n, dim, g, beta, p, y8, 72);
    q::layer_norm_reference(xr, 72, n, dim, g, beta, p, y8r, 72);
    for (int r = 0; r < n; ++r)
      for (int i = 0; i < dim; ++i) {
        REQUIRE(x[r * 72 + i] == xr[r * 72 + i]);
        REQUIRE(y16[r * 72 + i] == y16r[r * 72 + i]);
        REQUIRE(y8[r * 72 + i] == y8r[r * 72 + i]);
      }
  }
}

TEST_CASE("RMSNorm + SiLU: the build's twin equals the reference on whole-layer calls") {
  // A candidate batch of a hidden layer (16 x 256 elements): the Cortex-M7 twin checks
  // the table's range once per call from 1024 elements on and leaves out the final clamp
  // where it cannot bite, which the small calls above never reach.
  Pcg32 rng(81);
  constexpr int kRows = 16, kDim = 256;
  static std::int16_t lut[q::kSiluLutSize], x[kRows * kDim], xr[kRows * kDim], g[kDim];
  for (int t = 0; t < 24; ++t) {
    const bool wide = t % 2 == 0;
    // Tables inside the output range (no clamp needed) or beyond it (t % 4 >= 2).
    const std::int32_t limit = t % 4 >= 2 ? 32767 : (wide ? 32767 : 127 * 128);
    for (int j = 0; j < q::kSiluLutSize; ++j) lut[j] = static_cast<std::int16_t>(random_i32(rng, -limit, limit));
    for (int i = 0; i < kRows * kDim; ++i) x[i] = xr[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
    for (int i = 0; i < kDim; ++i) g[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
    q::NormParams p;
    p.eps = random_i32(rng, 0, 1000);
    p.gamma_multiplier = test::random_multiplier(rng);
    p.gamma_shift = random_i32(rng, -24, -1);
    p.lut_frac_bits = wide ? 0 : 7;
    p.out_max = wide ? 32767 : 127;
    p.norm_frac_bits = t % 3 == 0 ? q::kNormFracBits : q::kNormFracBitsFine;
    q::rms_norm_silu(x, kDim, kRows, kDim, g, p, lut);
    q::rms_norm_silu_reference(xr, kDim, kRows, kDim, g, p, lut);
    for (int i = 0; i < kRows * kDim; ++i) REQUIRE(x[i] == xr[i]);
  }
}

TEST_CASE("wide residual: the build's twins equal the references bit for bit") {
  Pcg32 rng(63);
  const int dims[] = {1, 7, 8, 13, 64, 128, 130};
  static std::int16_t p16[4 * 136], g[136], y16[4 * 136], y16r[4 * 136], z16[136];
  static std::int8_t y8[4 * 136], y8r[4 * 136], z8[136];
  static std::int32_t x[4 * 136], beta[136], r[136], rr[136];
  for (int t = 0; t < 200; ++t) {
    const int dim = dims[t % 7], n = 1 + t % 4;
    // Rows up to the wide residual's +-2^18, or at its ends (t % 5 == 1).
    for (int i = 0; i < 4 * 136; ++i)
      x[i] = t % 5 == 1 ? (rng.bounded(2) != 0 ? q::kWideResidualMax : -q::kWideResidualMax)
                        : random_i32(rng, -q::kWideResidualMax, q::kWideResidualMax);
    for (int i = 0; i < 136; ++i) {
      g[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
      beta[i] = random_i32(rng, -40000, 40000);
      p16[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
      z16[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
      z8[i] = static_cast<std::int8_t>(random_i32(rng, -127, 127));
    }
    q::NormParams p;
    p.eps = random_i32(rng, 0, 1000);
    p.gamma_multiplier = test::random_multiplier(rng);
    p.gamma_shift = random_i32(rng, -31, 2);
    p.norm_frac_bits = t % 2 == 0 ? q::kNormFracBitsFine : q::kNormFracBits;
    q::layer_norm_wide(x, 136, n, dim, g, beta, p, y16, 136);
    q::layer_norm_wide_reference(x, 136, n, dim, g, beta, p, y16r, 136);
    q::layer_norm_wide(x, 136, n, dim, g, beta, p, y8, 136);
    q::layer_norm_wide_reference(x, 136, n, dim, g, beta, p, y8r, 136);
    for (int row = 0; row < n; ++row)
      for (int i = 0; i < dim; ++i) {
        REQUIRE(y16[row * 136 + i] == y16r[row * 136 + i]);
        REQUIRE(y8[row * 136 + i] == y8r[row * 136 + i]);
      }
    const std::int32_t m = test::random_multiplier(rng);
    const std::int32_t sh = random_i32(rng, -31, 8);  // both branches, and the clamp
    q::add_residual_wide(p16, z16, dim, m, sh, r);
    q::add_residual_wide_reference(p16, z16, dim, m, sh, rr);
    for (int i = 0; i < dim; ++i) REQUIRE(r[i] == rr[i]);
    q::add_residual_wide(p16, z8, dim, m, sh, r);
    q::add_residual_wide_reference(p16, z8, dim, m, sh, rr);
    for (int i = 0; i < dim; ++i) REQUIRE(r[i] == rr[i]);
  }
}

TEST_CASE("the predictor's residual: the build's twin equals the reference") {
  Pcg32 rng(9);
  static std::int16_t y[77], yr[77], z16[77];
  static std::int8_t z8[77];
  for (int t = 0; t < 300; ++t) {
    const int dim = 1 + static_cast<int>(rng.bounded(77));
    for (int i = 0; i < 77; ++i) {
      y[i] = yr[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
      z8[i] = static_cast<std::int8_t>(random_i32(rng, -127, 127));
      z16[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
    }
    const std::int32_t m = test::random_multiplier(rng);
    const std::int32_t shift = random_i32(rng, -31, 30);  // both branches, saturation included
    if (t % 2 == 0) {
      q::add_requantized(y, z8, dim, m, shift);
      q::add_requantized_reference(yr, z8, dim, m, shift);
    } else {
      q::add_requantized(y, z16, dim, m, shift);
      q::add_requantized_reference(yr, z16, dim, m, shift);
    }
    for (int i = 0; i < 77; ++i) REQUIRE(y[i] == yr[i]);
  }
}

TEST_CASE("int8 distance and dot are exact") {
  Pcg32 rng(7);
  static std::int8_t a[300], b[300];
  for (int i = 0; i < 300; ++i) {
    a[i] = static_cast<std::int8_t>(random_i32(rng, -127, 127));
    b[i] = static_cast<std::int8_t>(random_i32(rng, -127, 127));
  }
  std::int64_t sq = 0, d = 0;
  for (int i = 0; i < 300; ++i) {
    sq += (a[i] - b[i]) * (a[i] - b[i]);
    d += a[i] * b[i];
  }
  CHECK(q::squared_distance(a, b, 300) == sq);
  CHECK(q::squared_distance_reference(a, b, 300) == sq);
  CHECK(q::dot(a, b, 300) == d);
  static std::int8_t hi8[64], lo8[64];
  for (int i = 0; i < 64; ++i) {
    hi8[i] = 127;
    lo8[i] = -127;
  }
  CHECK(q::squared_distance(hi8, lo8, 64) == 64 * 254 * 254);
  for (int i = 0; i < 64; ++i) lo8[i] = -128;  // the type's end, beyond the latents' +-127
  CHECK(q::squared_distance(hi8, lo8, 64) == 64 * 255 * 255);
  CHECK(q::squared_distance(lo8, hi8, 61) == q::squared_distance_reference(lo8, hi8, 61));
  for (int len : {0, 1, 3, 4, 7, 8, 9, 15, 16, 17, 31, 32, 33, 128, 129}) {
    INFO("int8 length " << len);
    CHECK(q::squared_distance(a, b, len) == q::squared_distance_reference(a, b, len));
  }
  static std::int16_t a16[300], b16[300];
  for (int i = 0; i < 300; ++i) {
    a16[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
    b16[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
  }
  std::int64_t sq16 = 0, d16 = 0;
  for (int i = 0; i < 300; ++i) {
    sq16 += static_cast<std::int64_t>(a16[i] - b16[i]) * (a16[i] - b16[i]);
    d16 += static_cast<std::int64_t>(a16[i]) * b16[i];
  }
  CHECK(q::squared_distance(a16, b16, 300) == sq16);  // beyond int32: 300 x 65534^2
  CHECK(q::squared_distance_reference(a16, b16, 300) == sq16);
  // The build's twin on every length around its 8-element turn, and at the extremes.
  for (int len : {0, 1, 3, 4, 7, 8, 9, 15, 16, 17, 128, 129}) {
    INFO("length " << len);
    CHECK(q::squared_distance(a16, b16, len) == q::squared_distance_reference(a16, b16, len));
  }
  static std::int16_t hi16[64], lo16[64];
  for (int i = 0; i < 64; ++i) {
    hi16[i] = 32767;
    lo16[i] = -32767;
  }
  CHECK(q::squared_distance(hi16, lo16, 64) == 64 * std::int64_t{65534} * 65534);
  for (int i = 0; i < 64; ++i) lo16[i] = -32768;
  CHECK(q::squared_distance(hi16, lo16, 64) == 64 * std::int64_t{65535} * 65535);
  CHECK(q::squared_distance(lo16, hi16, 61) == q::squared_distance_reference(lo16, hi16, 61));
  CHECK(q::dot(a16, b16, 300) == d16);
  CHECK(q::dot_reference(a16, b16, 300) == d16);
  CHECK(q::dot_reference(a, b, 300) == d);
  // The build's dot twins on every length around their turns, and at the types' ends.
  for (int len : {0, 1, 3, 4, 7, 8, 9, 15, 16, 17, 31, 32, 33, 128, 129}) {
    INFO("dot length " << len);
    CHECK(q::dot(a, b, len) == q::dot_reference(a, b, len));
    CHECK(q::dot(a16, b16, len) == q::dot_reference(a16, b16, len));
  }
  CHECK(q::dot(lo16, lo16, 64) == 64 * std::int64_t{32768} * 32768);  // lo16 is -32768 here
  CHECK(q::dot(lo8, lo8, 64) == 64 * 128 * 128);
}

TEST_CASE("int8 model file: parses, binds, and refuses the float model types") {
  const std::size_t n = make_model();
  REQUIRE(n > 0);
  CHECK(n == model_file_size(ModelKind::kJepaInt8, test::small_jepa_dims()));
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  CHECK(v.kind == ModelKind::kJepaInt8);
  CHECK(v.tensor_count == 42);
  CHECK(v.tensor(TensorId::kEncW0) == nullptr);  // int8: no float view
  CHECK(v.tensor_i8(TensorId::kEncW0) != nullptr);
  CHECK(v.tensor_i16(TensorId::kEncW0) == nullptr);
  CHECK(g_model.bind(v) == Error::kOk);
  static JepaModel<TestCaps> float_model;
  CHECK(float_model.bind(v) == Error::kWrongModelKind);
  using Tiny = Capacity<2, 4, 4, 16, 8, 96>;  // latent capacity 8 < 16
  static JepaInt8Model<Tiny> tiny;
  CHECK(tiny.bind(v) == Error::kOverCapacity);
  test::check_refuses_float_file(g_model, ModelKind::kJepa, ModelKind::kJepaInt8, test::small_jepa_dims());
}

TEST_CASE("int8 model file: one named error per bad quantization value") {
  std::size_t n = make_model();
  const std::size_t rq = offset_of(TensorId::kQPredRq1, n), qp = offset_of(TensorId::kQParams, n),
                    lut = offset_of(TensorId::kQProjLut0, n);
  REQUIRE(rq > 0);
  put_i32(g_file + rq + 8 * 3, (1 << 30) - 1);  // channel 3's multiplier below 2^30
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadRequantMultiplier);
  n = make_model();
  put_i32(g_file + rq + 8 * 5 + 4, 31);  // shift past 30
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadRequantShift);
  n = make_model();
  put_i32(g_file + rq + 8 * 5 + 4, -32);
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadRequantShift);
  n = make_model();
  put_i32(g_file + qp + 4 * kQpResidualMultiplier, 0);
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadRequantMultiplier);
  n = make_model();
  put_i32(g_file + qp + 4 * kQpPredLnGammaShift, 99);
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadRequantShift);
  n = make_model();
  put_i32(g_file + qp + 4 * kQpAct0Eps, -1);
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadQuantParams);
  n = make_model();
  put_i32(g_file + qp + 4 * kQpLatentScaleBits, 0x7FC00000);  // NaN latent step
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadQuantParams);
  n = make_model();
  put_i32(g_file + qp + 4 * kQpActivationBits, 12);
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadQuantParams);
  n = make_model();
  put_i32(g_file + qp + 4 * kQpLatentBits, 4);
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadQuantParams);
  n = make_model();
  const std::int16_t too_big = 127 * 128 + 1;
  std::memcpy(g_file + lut + 2 * 100, &too_big, 2);
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadLut);
  n = make_model();
  // The table entry of the first weight claims f32: a dtype other than the layout's.
  const std::size_t entry = kModelHeaderSize + kTensorEntrySize * 1;
  g_file[entry + 2] = static_cast<std::uint8_t>(DType::kF32);
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadLayerTable);
  // Found by fuzzing (fuzz/fuzz_model_loader.cpp): act.b0 = INT32_MIN + 68 passed the loader
  // and the first dream step overflowed bias + sum in the int32 accumulator (undefined in the
  // reference, wrapped in the twins): the dimension limits below bound the products only.
  // Every int8-weight Linear's accumulator, bias included, is now bounded as in kind 5.
  for (const TensorId b : {TensorId::kActB0, TensorId::kEncB1, TensorId::kProjB0, TensorId::kPredB0,
                           TensorId::kPredB2}) {
    for (const std::int32_t big : {INT32_MIN + 68, INT32_MAX - 1000}) {
      CAPTURE(tensor_name(b));
      n = make_model();
      put_i32(g_file + offset_of(b, n) + 4 * 1, big);
      reseal(g_file, n);
      CHECK(parse(n) == Error::kAccumulatorOverflow);
    }
  }
  n = make_model();
  CHECK(parse(n) == Error::kOk);
  // Observation sizes past 512 would overflow the int32 accumulator of the int16 layer.
  ModelDims d = test::small_jepa_dims();
  d[kDimObs] = 600;
  CHECK(model_file_size(ModelKind::kJepaInt8, d) == 0);
  n = make_model();
  const std::uint32_t big = 600;
  std::memcpy(g_file + 32 + 4 * kDimObs, &big, 4);
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadDimensions);
  // int16 activations or an int16 latent are int16 inputs of the next Linear: its input
  // must stay <= 516. A wide seeded model (hidden 520) parses with int8 activations only.
  alignas(16) static std::uint8_t wide[256 * 1024];
  const ModelDims wd = test::jepa_dims(12, 3, 520, 16, 16, 16, 16, 32);
  const std::size_t wn = test::make_int8_seeded_model(wd, 5, wide, sizeof wide);
  REQUIRE(wn > 0);
  ModelView wv;
  CHECK(parse_model(ByteSpan{wide, wn}, &wv) == Error::kOk);
  ModelView qv;
  REQUIRE(parse_model(ByteSpan{wide, wn}, &qv) == Error::kOk);
  const std::size_t wqp = static_cast<std::size_t>(reinterpret_cast<const std::uint8_t*>(qv.tensor_i32(TensorId::kQParams)) - wide);
  put_i32(wide + wqp + 4 * kQpActivationBits, 16);
  reseal(wide, wn);
  CHECK(parse_model(ByteSpan{wide, wn}, &wv) == Error::kBadDimensions);
  // latent + action embedding 512 + 16 > 516 with an int16 latent.
  const ModelDims ld = test::jepa_dims(12, 3, 32, 16, 512, 16, 16, 32);
  const std::size_t ln = test::make_int8_seeded_model(ld, 5, wide, sizeof wide, 16);
  REQUIRE(ln > 0);
  CHECK(parse_model(ByteSpan{wide, ln}, &wv) == Error::kBadDimensions);
}

// The golden run (tests/support/golden_cycle.hpp) of a seeded int8 model: integer-derived
// inputs and an integer plant, 8 replanning cycles; all presets must reproduce the hash.
using test::fill_wide;
using test::WideFromInt8;

alignas(16) std::uint8_t g_wide_file[96 * 1024];

template <class Model, class Cycle>
std::uint32_t golden_run(Model& model, Cycle& cycle, int latent_bits, std::uint32_t layout_flags = 0) {
  std::size_t n = test::make_int8_seeded_model(test::small_jepa_dims(), 77, g_file, sizeof g_file, latent_bits);
  REQUIRE(parse_model(ByteSpan{g_file, n}, &g_view) == Error::kOk);
  if (layout_flags != 0) {
    WideFromInt8 ctx{&g_view, Pcg32(78), layout_flags};
    n = 0;
    REQUIRE(write_model_raw(ModelKind::kJepaInt8, g_view.dims, g_view.rms_eps, g_view.ln_eps, fill_wide, &ctx,
                            g_wide_file, sizeof g_wide_file, &n, nullptr, 0, layout_flags) == Error::kOk);
    REQUIRE(parse_model(ByteSpan{g_wide_file, n}, &g_view) == Error::kOk);
    REQUIRE(g_view.flags == layout_flags);
    REQUIRE((g_view.tensor_i16(TensorId::kPredW1) != nullptr) == ((layout_flags & kFlagInt16Weights) != 0));
    REQUIRE((g_view.tensor_i32(TensorId::kQObsInRq) != nullptr) == ((layout_flags & kFlagElementInputs) != 0));
  }
  REQUIRE(model.bind(g_view) == Error::kOk);
  const test::GoldenCounts g = test::golden_cycle<TestCaps>(model, cycle, 2026);
  std::printf("golden hash, int%d latent, int%d weights%s, layout flags 0x%x: 0x%08x (%d matched ticks, %d with distinct dreams)\n",
              latent_bits, (layout_flags & kFlagInt16Weights) != 0 ? 16 : 8,
              (layout_flags & kFlagInt16InputLayers) != 0 ? " (int16 input layers)" : "", static_cast<unsigned>(layout_flags),
              static_cast<unsigned>(g.hash), g.matched, g.distinct);
  return g.hash;
}

JepaInt16LatentModel<TestCaps> g_model16;
ExecutionCycle<TestCaps, JepaInt16LatentModel<TestCaps>> g_cycle16;

TEST_CASE("golden: int8 dreams and selections hash the same on every target") {
  CHECK(golden_run(g_model, g_cycle, 8) == 0xbecb8f80u);
}

TEST_CASE("golden: int16-latent dreams and selections hash the same on every target") {
  CHECK(golden_run(g_model16, g_cycle16, 16) == 0x2c6fcbcau);
  // The file's latent bits decide the model type.
  CHECK(g_model.bind(g_view) == Error::kWrongModelKind);
}

TEST_CASE("golden: int16-weight, int16-latent dreams and selections hash the same on every target") {
  CHECK(golden_run(g_model16, g_cycle16, 16, kFlagInt16Weights) == 0x010f6497u);
}

TEST_CASE("golden: per-element inputs and Q15 norms hash the same on every target") {
  const std::uint32_t h = golden_run(g_model16, g_cycle16, 16, kFlagInt16Weights | kFlagElementInputs | kFlagNormQ15);
  CHECK(h != 0x010f6497u);  // the tables and the norms' precision change the results
  CHECK(h == 0xb4325bffu);
}

TEST_CASE("golden: the shipped layout (and the wide residual) hashes the same on every target") {
  const std::uint32_t h =
      golden_run(g_model16, g_cycle16, 16, kFlagInt16Weights | kFlagElementInputs | kFlagNormQ15 | kFlagWideResidual);
  CHECK(h != 0xb4325bffu);
  CHECK(h == 0x5c87f257u);
  // int8 latent and weights with every other layout flag.
  CHECK(golden_run(g_model, g_cycle, 8, kFlagElementInputs | kFlagNormQ15 | kFlagWideResidual) == 0x26ba7b12u);
}

TEST_CASE("golden: int8 weights with int16 input layers hash the same on every target") {
  // The layout of the int8-weight LeWM (docs/quantization.md): int16 latent, int16 enc.w0
  // and act.w0, every other weight int8.
  constexpr std::uint32_t kFlags = kFlagElementInputs | kFlagNormQ15 | kFlagWideResidual | kFlagInt16InputLayers;
  const std::uint32_t h = golden_run(g_model16, g_cycle16, 16, kFlags);
  REQUIRE(g_view.tensor_i16(TensorId::kEncW0) != nullptr);
  REQUIRE(g_view.tensor_i16(TensorId::kActW0) != nullptr);
  REQUIRE(g_view.tensor_i8(TensorId::kEncW1) != nullptr);
  REQUIRE(g_view.tensor_i8(TensorId::kPredW0) != nullptr);
  CHECK(h != golden_run(g_model16, g_cycle16, 16, kFlags & ~kFlagInt16InputLayers));
  CHECK(h == 0x575efde3u);
}

TEST_CASE("wide residual: LayerNorm of int32 rows equals the int16 one on int16 values; the sum is exact") {
  Pcg32 rng(62);
  const int dim = 40, n = 3;
  static std::int16_t x[n * 64], g[64], y16[n * 64], yw[n * 64];
  static std::int32_t x32[n * 64], beta[64], r[64];
  static std::int8_t z8[64];
  for (int t = 0; t < 30; ++t) {
    for (int i = 0; i < n * 64; ++i) x[i] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
    for (int row = 0; row < n; ++row)
      for (int i = 0; i < dim; ++i) x32[row * 64 + i] = x[row * 64 + i];
    q::NormParams p = random_layer_norm(rng, g, beta);
    p.norm_frac_bits = t % 2 == 0 ? q::kNormFracBitsFine : q::kNormFracBits;
    q::layer_norm_reference(x, 64, n, dim, g, beta, p, y16, 64);
    q::layer_norm_wide(x32, 64, n, dim, g, beta, p, yw, 64);
    for (int row = 0; row < n; ++row)
      for (int i = 0; i < dim; ++i) REQUIRE(yw[row * 64 + i] == y16[row * 64 + i]);
    // r = 4 p + MBQM(z, m, shift), clamped to +-2^18.
    const std::int32_t m = q::kMinMultiplier + static_cast<std::int32_t>(rng.next() >> 2), sh = random_i32(rng, -2, 12);
    for (int i = 0; i < 64; ++i) z8[i] = static_cast<std::int8_t>(random_i32(rng, -127, 127));
    q::add_residual_wide(x, z8, 64, m, sh, r);
    for (int i = 0; i < 64; ++i) {
      const double exact = 4.0 * x[i] + z8[i] * (m / 2147483648.0) * std::ldexp(1.0, sh);
      const double clamped = std::fmin(262144.0, std::fmax(-262144.0, exact));
      REQUIRE(std::fabs(r[i] - clamped) <= 1.0);
    }
  }
}

TEST_CASE("per-element input tables: named errors, and the flags belong to kind 4") {
  std::size_t n = test::make_int8_seeded_model(test::small_jepa_dims(), 77, g_file, sizeof g_file, 8);
  REQUIRE(parse_model(ByteSpan{g_file, n}, &g_view) == Error::kOk);
  WideFromInt8 ctx{&g_view, Pcg32(79), kFlagElementInputs};
  REQUIRE(write_model_raw(ModelKind::kJepaInt8, g_view.dims, g_view.rms_eps, g_view.ln_eps, fill_wide, &ctx,
                          g_wide_file, sizeof g_wide_file, &n, nullptr, 0, kFlagElementInputs) == Error::kOk);
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_wide_file, n}, &v) == Error::kOk);
  CHECK(g_model.bind(v) == Error::kOk);
  const std::size_t off =
      static_cast<std::size_t>(reinterpret_cast<const std::uint8_t*>(v.tensor_i32(TensorId::kQActInRq)) - g_wide_file);
  put_i32(g_wide_file + off + 8, q::kMinMultiplier - 1);  // element 1's multiplier
  reseal(g_wide_file, n);
  CHECK(parse_model(ByteSpan{g_wide_file, n}, &v) == Error::kBadRequantMultiplier);
  put_i32(g_wide_file + off + 8, q::kMinMultiplier);
  put_i32(g_wide_file + off + 12, q::kMaxShift + 1);
  reseal(g_wide_file, n);
  CHECK(parse_model(ByteSpan{g_wide_file, n}, &v) == Error::kBadRequantShift);
  for (std::uint32_t f : {kFlagElementInputs, kFlagNormQ15, kFlagWideResidual, kFlagInt16InputLayers}) {
    CHECK(write_model_raw(ModelKind::kJepa, g_view.dims, 1e-6f, 1e-5f, fill_wide, &ctx, g_wide_file, sizeof g_wide_file,
                          &n, nullptr, 0, f) == Error::kUnsupportedVersion);
  }
  // A bit no kind knows.
  CHECK(model_file_size(ModelKind::kJepaInt8, g_view.dims, 0, kInt8LayoutFlags << 1) == 0);
  // The wide residual's int64 sums bound the latent width.
  ModelDims wide_latent = test::small_jepa_dims();
  wide_latent[kDimLatent] = q::kWideResidualMaxDim + 1;
  static std::uint8_t big[256 * 1024];
  n = test::make_int8_seeded_model(wide_latent, 77, big, sizeof big, 8);
  REQUIRE(n > 0);
  REQUIRE(parse_model(ByteSpan{big, n}, &g_view) == Error::kOk);
  WideFromInt8 wide_ctx{&g_view, Pcg32(80), kFlagWideResidual};
  REQUIRE(write_model_raw(ModelKind::kJepaInt8, g_view.dims, g_view.rms_eps, g_view.ln_eps, fill_wide, &wide_ctx,
                          g_wide_file, sizeof g_wide_file, &n, nullptr, 0, kFlagWideResidual) == Error::kOk);
  CHECK(parse_model(ByteSpan{g_wide_file, n}, &v) == Error::kBadDimensions);
}

TEST_CASE("int16-weight model file: named errors for the pre-shift and the flag") {
  WideFromInt8 ctx{&g_view, Pcg32(78), kFlagInt16Weights};
  std::size_t n = test::make_int8_seeded_model(test::small_jepa_dims(), 77, g_file, sizeof g_file, 16);
  REQUIRE(parse_model(ByteSpan{g_file, n}, &g_view) == Error::kOk);
  REQUIRE(write_model_raw(ModelKind::kJepaInt8, g_view.dims, g_view.rms_eps, g_view.ln_eps, fill_wide, &ctx,
                          g_wide_file, sizeof g_wide_file, &n, nullptr, 0, kFlagInt16Weights) == Error::kOk);
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_wide_file, n}, &v) == Error::kOk);
  const TensorSpec* rq = v.spec(TensorId::kQPredRq1);
  REQUIRE(rq != nullptr);
  CHECK(rq->cols == 3);
  const std::size_t off = static_cast<std::size_t>(reinterpret_cast<const std::uint8_t*>(v.tensor_i32(TensorId::kQPredRq1)) - g_wide_file);
  put_i32(g_wide_file + off + 8, q::kMaxPreShift + 1);
  reseal(g_wide_file, n);
  CHECK(parse_model(ByteSpan{g_wide_file, n}, &v) == Error::kBadRequantShift);
  put_i32(g_wide_file + off + 8, -1);
  reseal(g_wide_file, n);
  CHECK(parse_model(ByteSpan{g_wide_file, n}, &v) == Error::kBadRequantShift);
  // The flag belongs to kind 4 only.
  CHECK(write_model_raw(ModelKind::kJepa, g_view.dims, 1e-6f, 1e-5f, fill_wide, &ctx, g_wide_file,
                        sizeof g_wide_file, &n, nullptr, 0, kFlagInt16Weights) == Error::kUnsupportedVersion);
  CHECK(model_file_size(ModelKind::kJepa, g_view.dims, 0, kFlagInt16Weights) == 0);
}
