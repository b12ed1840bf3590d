// The integer RSSM (kind 5): the sigmoid / tanh tables against the float functions, the
// GRU's gated update against exact arithmetic, the loader's named errors for kind 5, the
// model's integer action clamp, and the cross-target golden hash of dreams and
// selections (host, qemu-aarch64, Cortex-M7).
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <initializer_list>

#include "dreamchunk/crc32.hpp"
#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/fnv1a.hpp"
#include "dreamchunk/quant/fixed_point.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"
#include "dreamchunk/quant/rssm_int8_model.hpp"
#include "dreamchunk/rssm_model.hpp"
#include "golden_cycle.hpp"
#include "model_file_edit.hpp"
#include "test_caps.hpp"
#include "test_rssm_int8_model.hpp"

using namespace dc;
using test::TestCaps;
using test::put_i32;
using test::random_i32;
using test::reseal;

namespace {

alignas(16) std::uint8_t g_file[64 * 1024];
alignas(16) std::uint8_t g_wide_file[96 * 1024];
RssmQuantModel<TestCaps> g_model;
ExecutionCycle<TestCaps, RssmQuantModel<TestCaps>> g_cycle;

std::size_t make_model() { return test::make_rssm_int8_seeded_model(91, g_file, sizeof g_file); }
std::size_t offset_of(TensorId id, std::size_t n) { return test::tensor_offset(g_file, n, id); }
Error parse(std::size_t n) {
  ModelView v;
  return parse_model(ByteSpan{g_file, n}, &v);
}

double sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }

// A gate table as the quantizer writes it: round(scale f(s_in (256 j - 32768))).
void make_table(std::int16_t* lut, double (*f)(double), double s_in, double scale, double lo) {
  for (int j = 0; j < q::kSiluLutSize; ++j) {
    const double v = std::round(scale * f(s_in * (256.0 * j - 32768.0)));
    lut[j] = static_cast<std::int16_t>(std::fmin(32767.0, std::fmax(lo, v)));
  }
}
double tanh_d(double x) { return std::tanh(x); }

}  // namespace

TEST_CASE("sigmoid and tanh tables: within a stated bound of the float functions") {
  // Input range +-8 (the step 8 / 32768): entries 1/16 apart. Linear interpolation errs by
  // at most h^2 max|f''| / 8 (sigmoid 0.0962, tanh 0.770), plus half a step for the
  // entries' rounding and half for the output's: sigmoid <= 3 Q15 steps, tanh <= 14
  // steps of 1 / 32767.
  static std::int16_t sig[q::kSiluLutSize], th[q::kSiluLutSize];
  const double s_in = 8.0 / 32768.0;
  make_table(sig, sigmoid, s_in, 32768.0, 0.0);
  make_table(th, tanh_d, s_in, 32767.0, -32767.0);
  const double h = 256.0 * s_in;
  const double sig_bound = h * h * 0.0962 / 8.0 * 32768.0 + 1.0, tanh_bound = h * h * 0.770 / 8.0 * 32767.0 + 1.0;
  CHECK(sig_bound < 3.0);
  CHECK(tanh_bound < 14.0);
  Pcg32 rng(11);
  double worst_sig = 0, worst_tanh = 0;
  for (int t = 0; t < 20000; ++t) {
    const std::int32_t x = random_i32(rng, -32768, 32767);
    const double es = std::fabs(q::sigmoid_lut(x, sig) - std::fmin(32767.0, 32768.0 * sigmoid(s_in * x)));
    const double et = std::fabs(q::tanh_lut(x, th) - 32767.0 * std::tanh(s_in * x));
    worst_sig = std::fmax(worst_sig, es);
    worst_tanh = std::fmax(worst_tanh, et);
    REQUIRE(es <= sig_bound);
    REQUIRE(et <= tanh_bound);
  }
  std::printf("gate tables over +-8: worst sigmoid error %.2f Q15 steps (bound %.2f), tanh %.2f steps (bound %.2f)\n",
              worst_sig, sig_bound, worst_tanh, tanh_bound);
  // Saturation: inputs beyond the table's ends clamp to its last entries.
  CHECK(q::sigmoid_lut(-40000, sig) == sig[0]);
  CHECK(q::sigmoid_lut(40000, sig) == sig[q::kSiluLutSize - 1]);
  CHECK(q::tanh_lut(-40000, th) == th[0]);
  CHECK(q::sigmoid_lut(0, sig) == 16384);
  CHECK(q::tanh_lut(0, th) == 0);
}

TEST_CASE("GRU gated update: the rounding of h + u (c - h) / 2^15, h' between h and c") {
  static std::int16_t sig[q::kSiluLutSize], th[q::kSiluLutSize];
  const double s_gate = 6.0 / 32768.0, s_rc = 4.0 / 32768.0;
  make_table(sig, sigmoid, s_gate, 32768.0, 0.0);
  make_table(th, tanh_d, s_rc, 32767.0, -32767.0);
  q::GruTables t;
  t.reset = t.update = sig;
  t.candidate = th;
  // r (Q15) x g_c (s_gate) -> s_rc: ratio s_gate / (32768 s_rc) = 1.5 / 32768.
  t.reset_multiplier = 3 << 29;  // 0.75 x 2^31
  t.reset_shift = -14;
  Pcg32 rng(12);
  constexpr int kBlocks = 3, kBlock = 5, kDeter = kBlocks * kBlock;
  static std::int16_t gates[3 * kDeter], h[kDeter], hn[kDeter];
  for (int rep = 0; rep < 2000; ++rep) {
    for (std::int16_t& g : gates) g = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
    for (std::int16_t& x : h) x = static_cast<std::int16_t>(rep % 7 == 0 ? (rng.bounded(2) ? 32767 : -32767) : random_i32(rng, -32767, 32767));
    q::gru_update_reference(gates, kBlocks, kBlock, h, t, hn);
    for (int g = 0; g < kBlocks; ++g)
      for (int j = 0; j < kBlock; ++j) {
        const int i = g * kBlock + j;
        const std::int16_t* gr = gates + 3 * kBlock * g;
        // Integer steps as documented, then the update against exact arithmetic.
        const std::int32_t r = q::sigmoid_lut(gr[j], sig);
        const std::int32_t rc = q::clamp_i32(q::multiply_by_quantized_multiplier(r * gr[kBlock + j], t.reset_multiplier, t.reset_shift), -32767, 32767);
        const std::int32_t c = q::tanh_lut(rc, th), u = q::sigmoid_lut(gr[2 * kBlock + j], sig);
        const double exact = h[i] + u * static_cast<double>(c - h[i]) / 32768.0;
        REQUIRE(std::fabs(hn[i] - exact) <= 0.5);
        REQUIRE(hn[i] >= (h[i] < c ? h[i] : c));
        REQUIRE(hn[i] <= (h[i] > c ? h[i] : c));
        // And the whole gate against the float GRU within a few latent steps.
        const double rf = sigmoid(gr[j] * s_gate), cf = std::tanh(rf * gr[kBlock + j] * s_gate);
        const double uf = sigmoid(gr[2 * kBlock + j] * s_gate);
        const double hf = 32767.0 * (uf * cf + (1.0 - uf) * h[i] / 32767.0);
        if (std::fabs(rf * gr[kBlock + j] * s_gate) < 4.0) REQUIRE(std::fabs(hn[i] - hf) <= 20.0);
      }
  }
}

TEST_CASE("GRU gated update: the build's twin equals the reference bit for bit") {
  std::printf("GRU update twin on this build: %s\n", q::norm_variant());
  Pcg32 rng(13);
  static std::int16_t sig[q::kSiluLutSize], up[q::kSiluLutSize], th[q::kSiluLutSize];
  static std::int16_t gates[3 * 4 * 40], h[4 * 40], hn[4 * 40], hr[4 * 40];
  // Blocks around the twins' turns (4 and 8 elements) and their tails.
  const int block_sizes[] = {1, 3, 4, 7, 8, 9, 16, 17, 32, 40};
  for (int t = 0; t < 300; ++t) {
    const int block = block_sizes[t % 10], blocks = 1 + t % 4;
    // Any table (monotonic or not), and multipliers and shifts over both branches.
    for (int j = 0; j < q::kSiluLutSize; ++j) {
      sig[j] = static_cast<std::int16_t>(random_i32(rng, 0, 32767));
      up[j] = static_cast<std::int16_t>(random_i32(rng, 0, 32767));
      th[j] = static_cast<std::int16_t>(random_i32(rng, -32767, 32767));
    }
    q::GruTables gt;
    gt.reset = sig;
    gt.update = up;
    gt.candidate = th;
    gt.reset_multiplier = test::random_multiplier(rng);
    gt.reset_shift = random_i32(rng, -31, 3);
    const int extreme = t % 5 == 1;  // every gate and h at +-32767
    for (int i = 0; i < 3 * blocks * block; ++i)
      gates[i] = static_cast<std::int16_t>(extreme ? (rng.bounded(2) ? 32767 : -32767) : random_i32(rng, -32767, 32767));
    for (int i = 0; i < blocks * block; ++i)
      h[i] = static_cast<std::int16_t>(extreme ? (rng.bounded(2) ? 32767 : -32767) : random_i32(rng, -32767, 32767));
    q::gru_update(gates, blocks, block, h, gt, hn);
    q::gru_update_reference(gates, blocks, block, h, gt, hr);
    for (int i = 0; i < blocks * block; ++i) REQUIRE(hn[i] == hr[i]);
  }
}

TEST_CASE("int8 RSSM file: parses, binds, and refuses the other model types") {
  const std::size_t n = make_model();
  REQUIRE(n > 0);
  CHECK(n == model_file_size(ModelKind::kRssmInt8, test::small_rssm_int8_dims()));
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  CHECK(v.kind == ModelKind::kRssmInt8);
  CHECK(v.tensor_count == 48);
  CHECK(v.tensor_i8(TensorId::kBlockW) != nullptr);
  CHECK(v.spec(TensorId::kQRssmLuts)->rows == kRssmLutCount);
  CHECK(g_model.bind(v) == Error::kOk);
  CHECK(g_model.latent_dim() == 32);
  static RssmModel<TestCaps> float_model;
  CHECK(float_model.bind(v) == Error::kWrongModelKind);
  static JepaInt16LatentModel<TestCaps> jepa;
  CHECK(jepa.bind(v) == Error::kWrongModelKind);
  using Narrow = Capacity<2, 4, 4, 16, 32, 72>;  // width 72 < 3 hidden + block 80
  static RssmQuantModel<Narrow> narrow;
  CHECK(narrow.bind(v) == Error::kOverCapacity);
  test::check_refuses_float_file(g_model, ModelKind::kRssm, ModelKind::kRssmInt8, test::small_rssm_int8_dims());
}

TEST_CASE("int8 RSSM file: one named error per bad quantization value") {
  std::size_t n = make_model();
  const std::size_t rq = offset_of(TensorId::kQGateRq, n), qp = offset_of(TensorId::kQParams, n),
                    luts = offset_of(TensorId::kQRssmLuts, n), post_b = offset_of(TensorId::kPostB0, n);
  const std::size_t row = 2 * q::kSiluLutSize;
  auto corrupt = [&](std::size_t at, std::int32_t v) {
    n = make_model();
    put_i32(g_file + at, v);
    reseal(g_file, n);
    return parse(n);
  };
  auto corrupt16 = [&](std::size_t at, std::int16_t v) {
    n = make_model();
    std::memcpy(g_file + at, &v, 2);
    reseal(g_file, n);
    return parse(n);
  };
  CHECK(corrupt(rq + 8 * 3, (1 << 30) - 1) == Error::kBadRequantMultiplier);
  CHECK(corrupt(rq + 8 * 5 + 4, 31) == Error::kBadRequantShift);
  CHECK(corrupt(rq + 8 * 5 + 4, -32) == Error::kBadRequantShift);
  CHECK(corrupt(qp + 4 * kRqpResetMultiplier, 0) == Error::kBadRequantMultiplier);
  CHECK(corrupt(qp + 4 * kRqpActShift, 40) == Error::kBadRequantShift);
  CHECK(corrupt(qp + 4 * kRqpEmbedLnGammaShift, -99) == Error::kBadRequantShift);
  CHECK(corrupt(qp + 4 * kRqpBlockEps, -1) == Error::kBadQuantParams);
  CHECK(corrupt(qp + 4 * kRqpActivationBits, 12) == Error::kBadQuantParams);
  // Tables: a SiLU entry beyond +-127 x 128 (int8 activations), a negative sigmoid, a
  // tanh of -32768.
  CHECK(corrupt16(luts + row * kLutPrior1 + 2 * 40, 127 * 128 + 1) == Error::kBadLut);
  CHECK(corrupt16(luts + row * kLutUpdateSigmoid + 2 * 3, -1) == Error::kBadLut);
  CHECK(corrupt16(luts + row * kLutCandidateTanh, -32768) == Error::kBadLut);
  // A bias that leaves the int32 accumulator no room for the products.
  CHECK(corrupt(post_b + 4 * 2, INT32_MAX - 1000) == Error::kAccumulatorOverflow);
  CHECK(corrupt(post_b + 4 * 2, INT32_MIN + 1) == Error::kAccumulatorOverflow);
  // The table tensor's entry claims 10 rows: its shape differs from the layout's.
  n = make_model();
  const std::size_t entry = kModelHeaderSize + kTensorEntrySize * 1;
  put_i32(g_file + entry + 4, 10);
  reseal(g_file, n);
  CHECK(parse(n) == Error::kLayerShapeMismatch);
  // A weight claims f32: a dtype other than the layout's.
  n = make_model();
  g_file[kModelHeaderSize + kTensorEntrySize * 2 + 2] = static_cast<std::uint8_t>(DType::kF32);
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadLayerTable);
  // Widths past 1024 (Q11 x gamma must fit int32), blocks that do not divide deter.
  ModelDims d = test::small_rssm_int8_dims();
  d[kDimHidden] = 1100;
  CHECK(model_file_size(ModelKind::kRssmInt8, d) == 0);
  n = make_model();
  const std::uint32_t blocks = 3;
  std::memcpy(g_file + 32 + 4 * kDimBlocks, &blocks, 4);
  reseal(g_file, n);
  CHECK(parse(n) == Error::kBadDimensions);
  // The weight-width flags are for the integer kinds only; kind 5 has no other layout flag.
  CHECK(model_file_size(ModelKind::kRssm, test::small_rssm_int8_dims(), 0, kFlagInt16Weights) == 0);
  CHECK(model_file_size(ModelKind::kRssm, test::small_rssm_int8_dims(), 0, kFlagInt16InputLayers) == 0);
  CHECK(model_file_size(ModelKind::kRssmInt8, test::small_rssm_int8_dims(), 0, kFlagInt16InputLayers) >
        model_file_size(ModelKind::kRssmInt8, test::small_rssm_int8_dims()));
  for (std::uint32_t f : {kFlagElementInputs, kFlagNormQ15, kFlagWideResidual})
    CHECK(model_file_size(ModelKind::kRssmInt8, test::small_rssm_int8_dims(), 0, f) == 0);
}

TEST_CASE("int8 RSSM: the action's a / max(|a|, 1) is an integer clamp to +-1") {
  const std::size_t n = make_model();
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  REQUIRE(g_model.bind(v) == Error::kOk);
  float obs[12];
  for (int i = 0; i < 12; ++i) obs[i] = 0.1f * static_cast<float>(i - 5);
  static std::int16_t s[32], out[4 * 32];
  g_model.encode(obs, s);
  int ones = 0;
  for (int i = 16; i < 32; ++i) ones += s[i] == 32767 ? 1 : (s[i] == 0 ? 0 : 100);
  CHECK(ones == 4);  // one class per categorical
  for (int i = 0; i < 16; ++i) CHECK(s[i] == 0);  // encoded from h = 0
  const float a[4 * 3] = {5.0f, -3.0f, 0.25f, 1.0f, -1.0f, 0.25f, 0.5f, -0.5f, 0.0f, 0.5f, -0.5f, 0.0f};
  static std::int16_t s4[4 * 32];
  for (int r = 0; r < 4; ++r) std::memcpy(s4 + 32 * r, s, sizeof s);
  g_model.predict(4, s4, 32, a, 3, out, 32);
  CHECK(std::memcmp(out, out + 32, sizeof(std::int16_t) * 32) == 0);       // (5, -3) acts as (1, -1)
  CHECK(std::memcmp(out + 64, out + 96, sizeof(std::int16_t) * 32) == 0);  // the same action twice
  CHECK(std::memcmp(out, out + 64, sizeof(std::int16_t) * 32) != 0);       // another action differs
}

namespace {

// The golden run (tests/support/golden_cycle.hpp) of the seeded kind-5 model, with int8
// weights or, by the layout flags, the int16 weights made from them (all of them, or the
// input layers only).
std::uint32_t golden_run(std::uint32_t flags) {
  std::size_t n = make_model();
  ModelView v;
  REQUIRE(parse_model(ByteSpan{g_file, n}, &v) == Error::kOk);
  if (flags != 0) {
    test::WideFromInt8 ctx{&v, Pcg32(92), flags};
    n = 0;
    REQUIRE(write_model_raw(ModelKind::kRssmInt8, v.dims, v.rms_eps, v.ln_eps, test::fill_wide, &ctx, g_wide_file,
                            sizeof g_wide_file, &n, nullptr, 0, flags) == Error::kOk);
    REQUIRE(parse_model(ByteSpan{g_wide_file, n}, &v) == Error::kOk);
    REQUIRE((v.tensor_i16(TensorId::kBlockW) != nullptr) == ((flags & kFlagInt16Weights) != 0));
    REQUIRE(v.tensor_i16(TensorId::kInAW) != nullptr);
    REQUIRE(v.tensor_i16(TensorId::kEncW0) != nullptr);
  }
  static ModelView view;
  view = v;
  REQUIRE(g_model.bind(view) == Error::kOk);
  const test::GoldenCounts g = test::golden_cycle<TestCaps>(g_model, g_cycle, 2027);
  std::printf("golden hash, int RSSM, int%d weights%s: 0x%08x (%d matched ticks, %d with distinct dreams)\n",
              (flags & kFlagInt16Weights) != 0 ? 16 : 8,
              (flags & kFlagInt16InputLayers) != 0 && (flags & kFlagInt16Weights) == 0 ? " (int16 input layers)" : "",
              static_cast<unsigned>(g.hash), g.matched, g.distinct);
  return g.hash;
}

}  // namespace

TEST_CASE("golden: integer RSSM dreams and selections hash the same on every target") {
  std::printf("int8 linear twin on this build: %s, norms: %s\n", q::linear_variant(), q::norm_variant());
  CHECK(golden_run(0) == 0x51615155u);
}

TEST_CASE("golden: integer RSSM with int16 weights hashes the same on every target") {
  CHECK(golden_run(kFlagInt16Weights) == 0x621661a6u);
}

TEST_CASE("golden: integer RSSM with int16 input layers hashes the same on every target") {
  CHECK(golden_run(kFlagInt16InputLayers) == 0xae372ad5u);
}
