// The full DREAM-Chunk tick on a Cortex-M7 (mps2-an500 under qemu-system-arm): the int8
// JEPA world model from flash, the execution cycle with N = 10, chunk 30, execution
// horizon 30, d = 1, replaying a recorded SO-101 run (observations per tick, the
// policy's chunks per cycle). Prints instructions per tick, the MACs of the worst tick,
// and the replay hash, which must equal the host's (the recording carries it).
//
// Instructions: run under `qemu-system-arm -icount shift=0` (one instruction = 1 ns of
// virtual time) and read the CMSDK APB timer 0 (25 MHz PCLK: one count = 40 ns = 40
// instructions). A calibration loop of known length checks the conversion.
#include <cstdint>
#include <cstdio>

#include "dreamchunk/capacity.hpp"
#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/firmware/tick_recording.hpp"
#include "dreamchunk/model_macs.hpp"
#include "dreamchunk/quant/jepa_int8_model.hpp"

extern "C" const std::uint8_t dc_m7_model[], dc_m7_model_end[], dc_m7_recording[], dc_m7_recording_end[];
// Linker script symbols (boards/mps2_an500/mps2_an500.ld) and the heap's break.
extern "C" std::uint8_t __stack_limit[], __stack_top[], end[];
extern "C" void* _sbrk(int);

namespace {

// SO-101 int8 capacities: N = 10, chunk 30, 6 servos, obs <= 16, latent 128, width 256
// (the shipped LeWM / EB-JEPA sizes).
using Caps = dc::Capacity<10, 30, 6, 16, 128, 256>;
#if DC_M7_TICK_LATENT_BITS == 16
using Model = dc::JepaInt16LatentModel<Caps>;
#else
using Model = dc::JepaInt8Model<Caps>;
#endif
using Cycle = dc::ExecutionCycle<Caps, Model>;

Model g_model;
Cycle g_cycle;

// CMSDK APB timer 0 (mps2-an500): a 32-bit down-counter at 25 MHz.
struct ApbTimer {
  volatile std::uint32_t ctrl, value, reload, intstatus;
};
ApbTimer* const kTimer = reinterpret_cast<ApbTimer*>(0x40000000u);
constexpr std::uint32_t kInstructionsPerCount = 40;

void timer_start() {
  kTimer->ctrl = 0;
  kTimer->reload = 0xFFFFFFFFu;
  kTimer->value = 0xFFFFFFFFu;
  kTimer->ctrl = 1;
}
std::uint32_t timer_now() { return 0xFFFFFFFFu - kTimer->value; }  // counts since start

}  // namespace

// Paints the unused stack below the current frame, so that the high-water mark can be
// read after the run.
__attribute__((noinline)) void paint_stack() {
  std::uint8_t* sp;
  __asm__ volatile("mov %0, sp" : "=r"(sp));
  for (std::uint8_t* p = __stack_limit; p < sp - 64; ++p) *p = 0xA5;
}
std::size_t stack_used() {
  const std::uint8_t* p = __stack_limit;
  while (p < __stack_top && *p == 0xA5) ++p;
  return static_cast<std::size_t>(__stack_top - p);
}

int main() {
  paint_stack();
  dc::ModelView view;
  const auto model_size = static_cast<std::size_t>(dc_m7_model_end - dc_m7_model);
  dc::Error e = dc::parse_model(dc::ByteSpan{dc_m7_model, model_size}, &view);
  if (e == dc::Error::kOk) e = g_model.bind(view);
  dc::firmware::TickRecording rec;
  const bool rec_ok = rec.parse(dc_m7_recording, static_cast<std::size_t>(dc_m7_recording_end - dc_m7_recording));
  dc::CycleConfig c;
  c.candidates = static_cast<int>(rec.candidates);
  c.chunk_length = static_cast<int>(rec.chunk);
  c.execution_horizon = static_cast<int>(rec.chunk);
  c.inference_delay = 1;
  if (e == dc::Error::kOk) e = g_cycle.configure(c, &g_model);
  if (e != dc::Error::kOk || !rec_ok) {
    std::printf("m7_tick: cannot start: %s%s\n", dc::error_name(e), rec_ok ? "" : ", bad recording");
    return 1;
  }
  std::printf("m7_tick: int8 model (int%d latent) %u bytes in flash, linear twin %s, N = %d, chunk %d, d = 1, %u ticks\n",
              Model::kLatentBits, static_cast<unsigned>(model_size), dc::q::linear_variant(), c.candidates, c.chunk_length,
              static_cast<unsigned>(rec.ticks));

  // Calibration: 2 instructions per iteration (subs, bne).
  timer_start();
  const std::uint32_t t0 = timer_now();
  std::uint32_t loops = 1000000;
  __asm__ volatile("1: subs %0, %0, #1\n bne 1b" : "+r"(loops) : : "cc");
  const std::uint32_t calib = (timer_now() - t0) * kInstructionsPerCount;
  std::printf("calibration: a 2,000,000-instruction loop measures %lu instructions\n", static_cast<unsigned long>(calib));

  std::uint32_t hash = dc::kFnvBasis;
  unsigned long long sum = 0;
  std::uint32_t max_cost = 0, min_cost = 0xFFFFFFFFu, max_tick = 0, acted = 0, max_steps = 0;
  for (std::uint32_t t = 0; t < rec.ticks; ++t) {
    const std::uint32_t start = timer_now();
    const dc::TickTelemetry& tel = dc::firmware::replay_tick(g_cycle, rec, t, g_model.latent_dim(), &hash);
    const std::uint32_t cost = (timer_now() - start) * kInstructionsPerCount;
    sum += cost;
    if (cost > max_cost) {
      max_cost = cost;
      max_tick = t;
    }
    if (cost < min_cost) min_cost = cost;
    if (tel.predictor_steps > max_steps) max_steps = tel.predictor_steps;
    acted += tel.action_valid ? 1u : 0u;
  }
  const dc::JepaMacs macs = dc::jepa_macs(view);
  const long encode_macs = static_cast<long>(macs.encode), predict_macs = static_cast<long>(macs.predict);
  const long worst_macs = encode_macs + static_cast<long>(max_steps) * predict_macs + c.candidates * g_model.latent_dim();
  std::printf("instructions per tick: mean %lu, min %lu, max %lu (tick %lu); %lu ticks acted\n",
              static_cast<unsigned long>(sum / rec.ticks), static_cast<unsigned long>(min_cost),
              static_cast<unsigned long>(max_cost), static_cast<unsigned long>(max_tick), static_cast<unsigned long>(acted));
  std::printf("MACs of the worst tick: %ld (encode %ld + %lu predictor steps x %ld + match %d)\n", worst_macs, encode_macs,
              static_cast<unsigned long>(max_steps), predict_macs, c.candidates * g_model.latent_dim());
  std::printf("static RAM: execution cycle %lu B (candidate pools %lu B), int8 model scratch %lu B\n",
              static_cast<unsigned long>(sizeof(Cycle)), static_cast<unsigned long>(2 * sizeof(Cycle::Pool)),
              static_cast<unsigned long>(sizeof(Model)));
  // Where a predictor step goes: its widest hidden layer (pred.w1) alone, as a plain
  // Linear and with RMSNorm + SiLU, for the N candidates; the model's own binding, whose
  // NormParams are the file's (a layer bound alone had none, and the norm's twins hand
  // such parameters to the reference).
  const dc::Int8DenseLayer& pred1 = g_model.pred1_layer();
  {
    static std::int16_t x[Caps::kMaxCandidates * Caps::kMaxWidth], y[Caps::kMaxCandidates * Caps::kMaxWidth];
    for (int i = 0; i < Caps::kMaxCandidates * Caps::kMaxWidth; ++i) x[i] = static_cast<std::int16_t>((i * 37) % 255 - 127);
    std::uint32_t s0 = timer_now();
    pred1.apply(x, Caps::kMaxWidth, c.candidates, y, Caps::kMaxWidth, -32767, 32767);
    const std::uint32_t lin = (timer_now() - s0) * kInstructionsPerCount;
    s0 = timer_now();
    dc::q::rms_norm_silu(y, Caps::kMaxWidth, c.candidates, pred1.out, pred1.norm, pred1.np, pred1.lut);
    const std::uint32_t norm = (timer_now() - s0) * kInstructionsPerCount;
    const long pred1_macs = static_cast<long>(pred1.out) * pred1.in * c.candidates;
    std::printf("pred.w1 (%d x %d) for N = %d: linear %lu instructions (%.2f per MAC), RMSNorm + SiLU %lu (%.1f per element)\n",
                pred1.out, pred1.in, c.candidates, static_cast<unsigned long>(lin), static_cast<double>(lin) / static_cast<double>(pred1_macs),
                static_cast<unsigned long>(norm), static_cast<double>(norm) / (pred1.out * c.candidates));
  }
  std::printf("stack high-water mark: %lu B; heap in use (newlib stdio): %lu B\n", static_cast<unsigned long>(stack_used()),
              static_cast<unsigned long>(static_cast<std::uint8_t*>(_sbrk(0)) - end));
  const bool match = hash == rec.expected_hash;
  std::printf("replay hash 0x%08lx, host 0x%08lx: %s\n", static_cast<unsigned long>(hash),
              static_cast<unsigned long>(rec.expected_hash), match ? "hash match" : "HASH MISMATCH");
  return match ? 0 : 1;
}
