// Float vs int8 world model on the host, the shipped SO-101 LeWM (obs 13, hidden 256,
// latent 128), quantized in process with the checked-in calibration demonstrations:
//
//   encode        z = e(o), one observation
//   predict       one batched dream phase, N predictor evaluations
//   match         the nearest of N dreams (float L2 / exact int32 L2)
//
// at N = 1, 5, 10, 20, 30 in one run (all-int8, the shipped variant: int16 latent and
// activations, int8 weights but the int16 input layers, GPTQ-rounded, and the
// 16/16/16-bit one), plus the MAC rate of each predict row against this core's measured
// MAC peak (peak_* rows). `--tick-callgrind` (`--tick-callgrind-shipped`, `--tick-callgrind-wide`: 16/16/16 bits,
// `--tick-callgrind-float`: the float core) instead
// runs 300 SO-101 ticks (N = 10, chunk 30, d = 1) through the int8 execution cycle, with
// the tick in `int8_control_tick` for valgrind --toggle-collect (scripts/bench_int8.sh).
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "dreamchunk/candidate_pool.hpp"
#include "dreamchunk/capacity.hpp"
#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/jepa_model.hpp"
#include "dreamchunk/latent_matcher.hpp"
#include "dreamchunk/model_macs.hpp"
#include "dreamchunk/quant/jepa_int8_model.hpp"
#include "quant/quantize.hpp"
#include "train/export.hpp"

namespace {

using Caps = dc::Capacity<30, 30, 8, 16, 128, 256>;

struct Setup {
  dc::train::LoadedModel float_file;
  std::vector<std::uint8_t> int8_file;
  dc::ModelView int8_view;
  dc::JepaModel<Caps> fm;
  dc::JepaInt8Model<Caps> qm;
  dc::CandidatePool<Caps, float> fpool;
  dc::CandidatePool<Caps, std::int8_t> qpool;
  // The shipped variant (models/so101_pick_insert/lewm.int8.dcm): int16 latent and
  // activations, int8 weights (int16 input layers, GPTQ), quantized the same way.
  std::vector<std::uint8_t> shipped_file;
  dc::ModelView shipped_view;
  dc::JepaInt16LatentModel<Caps> qs;
  dc::CandidatePool<Caps, std::int16_t> spool;
  // int16 latent, activations and weights.
  std::vector<std::uint8_t> wide_file;
  dc::ModelView wide_view;
  dc::JepaInt16LatentModel<Caps> qw;
  dc::CandidatePool<Caps, std::int16_t> wpool;
  std::vector<float> obs;
};

Setup& setup() {
  static Setup* s = [] {
    auto* p = new Setup();
    std::string error;
    dc::sim::DemoSet calib;
    dc::quant::QuantizeReport rep;
    const std::string models = std::string(DC_SHIPPED_MODELS_DIR) + "/so101_pick_insert/lewm.dcm";
    if (!dc::train::load_model_file(models, &p->float_file, &error) ||
        !dc::sim::read_demos(std::string(DC_TEST_DATA_DIR) + "/so101_pick_insert_calib5.demos", &calib, &error) ||
        !dc::quant::quantize_jepa(p->float_file.view, calib, dc::quant::QuantizeOptions{}, "{}", &p->int8_file, &rep, &error) ||
        dc::parse_model(dc::ByteSpan{p->int8_file.data(), p->int8_file.size()}, &p->int8_view) != dc::Error::kOk ||
        p->fm.bind(p->float_file.view) != dc::Error::kOk || p->qm.bind(p->int8_view) != dc::Error::kOk) {
      std::fprintf(stderr, "bench_int8: setup failed: %s\n", error.c_str());
      std::abort();
    }
    dc::quant::QuantizeOptions shipped, wide;
    shipped.latent_bits = shipped.activation_bits = 16;  // weights 8, the rest by default
    wide.latent_bits = wide.activation_bits = wide.weight_bits = 16;
    if (!dc::quant::quantize_jepa(p->float_file.view, calib, shipped, "{}", &p->shipped_file, &rep, &error) ||
        dc::parse_model(dc::ByteSpan{p->shipped_file.data(), p->shipped_file.size()}, &p->shipped_view) !=
            dc::Error::kOk ||
        p->qs.bind(p->shipped_view) != dc::Error::kOk ||
        !dc::quant::quantize_jepa(p->float_file.view, calib, wide, "{}", &p->wide_file, &rep, &error) ||
        dc::parse_model(dc::ByteSpan{p->wide_file.data(), p->wide_file.size()}, &p->wide_view) != dc::Error::kOk ||
        p->qw.bind(p->wide_view) != dc::Error::kOk) {
      std::fprintf(stderr, "bench_int8: setup failed: %s\n", error.c_str());
      std::abort();
    }
    p->obs = calib.observations;
    dc::Pcg32 rng(3);
    for (float& a : p->fpool.actions) a = 0.5f * rng.uniform() - 0.25f;
    std::memcpy(p->qpool.actions, p->fpool.actions, sizeof p->fpool.actions);
    std::memcpy(p->wpool.actions, p->fpool.actions, sizeof p->fpool.actions);
    std::memcpy(p->spool.actions, p->fpool.actions, sizeof p->fpool.actions);
    const int dim = p->fm.latent_dim();
    for (int n = 0; n < Caps::kMaxCandidates; ++n) {
      p->fm.encode(p->obs.data() + static_cast<std::size_t>(n) * 13, p->fpool.phase(0) + n * Caps::kMaxLatent);
      p->qm.encode(p->obs.data() + static_cast<std::size_t>(n) * 13, p->qpool.phase(0) + n * Caps::kMaxLatent);
      p->qw.encode(p->obs.data() + static_cast<std::size_t>(n) * 13, p->wpool.phase(0) + n * Caps::kMaxLatent);
      p->qs.encode(p->obs.data() + static_cast<std::size_t>(n) * 13, p->spool.phase(0) + n * Caps::kMaxLatent);
    }
    (void)dim;
    std::printf("int8 linear twin: %s, norms: %s; float file %zu B, int8 file %zu B, shipped (16/16/8) file %zu B, "
                "16/16/16-bit file %zu B\n",
                dc::q::linear_variant(), dc::q::norm_variant(), p->float_file.size, p->int8_file.size(),
                p->shipped_file.size(), p->wide_file.size());
    return p;
  }();
  return *s;
}

// Multiply-accumulates of one predictor evaluation: the rows x cols of its Linear layers
// (action MLP and predictor), from the float file's shapes.
long predictor_macs() { return static_cast<long>(dc::jepa_macs(setup().float_file.view).predict); }

template <class Model, class Pool>
void run_predict(benchmark::State& state, Model& m, Pool& pool) {
  const int n = static_cast<int>(state.range(0));
  for (auto _ : state) {
    m.predict(n, pool.phase(0), Caps::kMaxLatent, pool.action(0, 0), Caps::kMaxChunk * Caps::kMaxAction, pool.phase(1),
              Caps::kMaxLatent);
    benchmark::DoNotOptimize(pool.latents);
  }
  // MAC/s: compare with the peak_* rows (this machine's measured MAC peak, one core).
  state.counters["MAC/s"] = benchmark::Counter(static_cast<double>(predictor_macs()) * n, benchmark::Counter::kIsIterationInvariantRate);
}

void encode_float(benchmark::State& state) {
  Setup& s = setup();
  float z[Caps::kMaxLatent];
  for (auto _ : state) {
    s.fm.encode(s.obs.data(), z);
    benchmark::DoNotOptimize(z);
  }
}
void encode_int8(benchmark::State& state) {
  Setup& s = setup();
  std::int8_t z[Caps::kMaxLatent];
  for (auto _ : state) {
    s.qm.encode(s.obs.data(), z);
    benchmark::DoNotOptimize(z);
  }
}
template <class Model>
void run_encode16(benchmark::State& state, Model& m) {
  std::int16_t z[Caps::kMaxLatent];
  for (auto _ : state) {
    m.encode(setup().obs.data(), z);
    benchmark::DoNotOptimize(z);
  }
}
void encode_shipped(benchmark::State& state) { run_encode16(state, setup().qs); }
void encode_w16(benchmark::State& state) { run_encode16(state, setup().qw); }
void predict_float(benchmark::State& state) { run_predict(state, setup().fm, setup().fpool); }
void predict_int8(benchmark::State& state) { run_predict(state, setup().qm, setup().qpool); }
void predict_shipped(benchmark::State& state) { run_predict(state, setup().qs, setup().spool); }
void predict_w16(benchmark::State& state) { run_predict(state, setup().qw, setup().wpool); }
void match_float(benchmark::State& state) {
  Setup& s = setup();
  dc::Pcg32 rng(1);
  for (auto _ : state)
    benchmark::DoNotOptimize(dc::match_latent(s.fpool.phase(0), s.fpool.phase(0), Caps::kMaxLatent, static_cast<int>(state.range(0)),
                                              s.fm.latent_dim(), dc::Selection::kNearestL2, rng));
}
void match_int8(benchmark::State& state) {
  Setup& s = setup();
  dc::Pcg32 rng(1);
  for (auto _ : state)
    benchmark::DoNotOptimize(dc::match_latent(s.qpool.phase(0), s.qpool.phase(0), Caps::kMaxLatent, static_cast<int>(state.range(0)),
                                              s.qm.latent_dim(), dc::Selection::kNearestL2, rng));
}

// The machine's multiply-accumulate peak on one core, measured: 16 independent chains of
// VNNI dot-product instructions (no loads), as many MACs per instruction as the form does:
//   peak_vpdpbusd  u8 x s8, 4 per 32-bit lane: the int8 peak (64 MACs per 512-bit instruction)
//   peak_vpdpwssd  s16 x s16, 2 per lane: the 16-bit-activation form the int8 core's twin uses
// AVX-512 VNNI when the CPU has it, else AVX2's VPMADDWD + VPADDD (16 MACs per instruction
// pair) for both rows; the label says which.
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
__attribute__((target("avx512f,avx512vnni"))) long peak_loop_vnni512(long iters, bool bytes) {
  __m512i acc[16];
  for (int k = 0; k < 16; ++k) acc[k] = _mm512_set1_epi32(k);
  const __m512i a = _mm512_set1_epi32(0x01010101), b = _mm512_set1_epi32(0x01ff01ff);
  for (long i = 0; i < iters; ++i) {
    for (int k = 0; k < 16; ++k) {
      acc[k] = bytes ? _mm512_dpbusd_epi32(acc[k], a, b) : _mm512_dpwssd_epi32(acc[k], a, b);
      __asm__ volatile("" : "+v"(acc[k]));
    }
  }
  alignas(64) std::int32_t lanes[16 * 16];
  for (int k = 0; k < 16; ++k) _mm512_store_si512(lanes + 16 * k, acc[k]);
  long sum = 0;
  for (std::int32_t v : lanes) sum += v;
  return sum;
}
__attribute__((target("avx2"))) long peak_loop_avx2(long iters) {
  __m256i acc[8];
  for (int k = 0; k < 8; ++k) acc[k] = _mm256_set1_epi32(k);
  const __m256i a = _mm256_set1_epi32(0x00010001), b = _mm256_set1_epi32(0x00ff00ff);
  for (long i = 0; i < iters; ++i) {
    for (int k = 0; k < 8; ++k) {
      acc[k] = _mm256_add_epi32(acc[k], _mm256_madd_epi16(a, b));
      __asm__ volatile("" : "+x"(acc[k]));
    }
  }
  alignas(32) std::int32_t lanes[8 * 8];
  for (int k = 0; k < 8; ++k) _mm256_store_si256(reinterpret_cast<__m256i*>(lanes + 8 * k), acc[k]);
  long sum = 0;
  for (std::int32_t v : lanes) sum += v;
  return sum;
}
void run_peak(benchmark::State& state, bool bytes) {
  constexpr long kIters = 4096;
  const bool vnni = __builtin_cpu_supports("avx512vnni") && __builtin_cpu_supports("avx512f");
  double macs_per_iter = 0.0;
  for (auto _ : state) {
    if (vnni) {
      benchmark::DoNotOptimize(peak_loop_vnni512(kIters, bytes));
      macs_per_iter = 16.0 * (bytes ? 64 : 32) * kIters;
    } else if (__builtin_cpu_supports("avx2")) {
      benchmark::DoNotOptimize(peak_loop_avx2(kIters));
      macs_per_iter = 8.0 * 16 * kIters;
    } else {
      state.SkipWithError("no AVX2");
      return;
    }
  }
  state.SetLabel(vnni ? (bytes ? "AVX-512 VPDPBUSD" : "AVX-512 VPDPWSSD") : "AVX2 VPMADDWD+VPADDD");
  state.counters["MAC/s"] = benchmark::Counter(macs_per_iter, benchmark::Counter::kIsIterationInvariantRate);
}
void peak_vpdpbusd(benchmark::State& state) { run_peak(state, true); }
void peak_vpdpwssd(benchmark::State& state) { run_peak(state, false); }
BENCHMARK(peak_vpdpbusd)->Unit(benchmark::kMicrosecond);
BENCHMARK(peak_vpdpwssd)->Unit(benchmark::kMicrosecond);
#endif

#define DC_SWEEP ->Arg(1)->Arg(5)->Arg(10)->Arg(20)->Arg(30)->Unit(benchmark::kMicrosecond)
BENCHMARK(encode_float)->Unit(benchmark::kMicrosecond);
BENCHMARK(encode_int8)->Unit(benchmark::kMicrosecond);
BENCHMARK(encode_shipped)->Unit(benchmark::kMicrosecond);
BENCHMARK(encode_w16)->Unit(benchmark::kMicrosecond);
BENCHMARK(predict_float) DC_SWEEP;
BENCHMARK(predict_int8) DC_SWEEP;
BENCHMARK(predict_shipped) DC_SWEEP;
BENCHMARK(predict_w16) DC_SWEEP;
BENCHMARK(match_float) DC_SWEEP;
BENCHMARK(match_int8) DC_SWEEP;

// The SO-101 tick of the int8 cycle (N = 10, chunk 30, d = 1): callgrind's unit.
using TickCaps = dc::Capacity<10, 30, 6, 16, 128, 256>;
using TickModel = dc::JepaInt8Model<TickCaps>;
using TickCycle = dc::ExecutionCycle<TickCaps, TickModel>;
using WideTickModel = dc::JepaInt16LatentModel<TickCaps>;
using WideTickCycle = dc::ExecutionCycle<TickCaps, WideTickModel>;
using FloatTickModel = dc::JepaModel<TickCaps>;
using FloatTickCycle = dc::ExecutionCycle<TickCaps, FloatTickModel>;
TickModel g_tick_model;
TickCycle g_tick_cycle;
WideTickModel g_wide_tick_model;
WideTickCycle g_wide_tick_cycle;
FloatTickModel g_float_tick_model;
FloatTickCycle g_float_tick_cycle;
enum class TickKind { kInt8, kWide, kFloat };
TickKind g_kind = TickKind::kInt8;
float g_chunks[10 * 30 * 6];

template <class Cycle>
void tick(Cycle& cycle, const float* obs) {
  cycle.begin_tick(obs);
  if (cycle.request_pending()) cycle.submit(cycle.request().cycle, g_chunks, 10 * 30 * 6);
  cycle.end_tick();
}

extern "C" __attribute__((noinline)) void int8_control_tick(const float* obs) {
  if (g_kind == TickKind::kWide)
    tick(g_wide_tick_cycle, obs);
  else if (g_kind == TickKind::kFloat)
    tick(g_float_tick_cycle, obs);
  else
    tick(g_tick_cycle, obs);
}

// view: the all-int8 file (int8 latent), one of the int16-latent ones or the float file
// (the float core's tick, the same cycle, for the instruction ratio).
int tick_callgrind(const dc::ModelView& view, TickKind kind, const char* what) {
  Setup& s = setup();
  dc::CycleConfig c;
  c.candidates = 10;
  c.chunk_length = 30;
  c.execution_horizon = 30;
  c.inference_delay = 1;
  g_kind = kind;
  auto bind = [&](auto& model, auto& cycle) {
    return model.bind(view) == dc::Error::kOk && cycle.configure(c, &model) == dc::Error::kOk;
  };
  const bool bound = kind == TickKind::kWide    ? bind(g_wide_tick_model, g_wide_tick_cycle)
                     : kind == TickKind::kFloat ? bind(g_float_tick_model, g_float_tick_cycle)
                                                : bind(g_tick_model, g_tick_cycle);
  if (!bound) return 1;
  std::memcpy(g_chunks, s.fpool.actions, sizeof g_chunks);
  for (int t = 0; t < 300; ++t) int8_control_tick(s.obs.data() + static_cast<std::size_t>(t) * 13);
  long encode = 0, predict = 0;
  for (dc::TensorId id : {dc::TensorId::kEncW0, dc::TensorId::kEncW1, dc::TensorId::kProjW0, dc::TensorId::kProjW1})
    encode += static_cast<long>(s.int8_view.spec(id)->rows) * s.int8_view.spec(id)->cols;
  for (dc::TensorId id : {dc::TensorId::kActW0, dc::TensorId::kActW1, dc::TensorId::kPredW0, dc::TensorId::kPredW1, dc::TensorId::kPredW2})
    predict += static_cast<long>(s.int8_view.spec(id)->rows) * s.int8_view.spec(id)->cols;
  std::printf("300 %s ticks done (linear twin %s); MACs: encode %ld, one predictor step %ld, worst tick (encode + 10 steps + match) %ld\n",
              what, dc::q::linear_variant(), encode, predict, encode + 10 * predict + 10 * 128);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1 && std::strcmp(argv[1], "--tick-callgrind") == 0)
    return tick_callgrind(setup().int8_view, TickKind::kInt8, "int8");
  if (argc > 1 && std::strcmp(argv[1], "--tick-callgrind-shipped") == 0)
    return tick_callgrind(setup().shipped_view, TickKind::kWide, "shipped 16/16/8-bit");
  if (argc > 1 && std::strcmp(argv[1], "--tick-callgrind-wide") == 0)
    return tick_callgrind(setup().wide_view, TickKind::kWide, "16/16/16-bit");
  if (argc > 1 && std::strcmp(argv[1], "--tick-callgrind-float") == 0)
    return tick_callgrind(setup().float_file.view, TickKind::kFloat, "float core");
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
