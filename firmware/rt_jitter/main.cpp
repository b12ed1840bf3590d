// dreamchunk-rt-jitter: the firmware's real-time runner (firmware/linux/rt_runner.hpp) on
// its own, pacing the full DREAM-Chunk tick at the SO-101's capacities (N candidates,
// chunk 30, 6 actions, the SO-101 latent; a seeded JEPA world model and a random policy
// stand-in, as so101_footprint) at a fixed rate, and printing the wake-up latency and tick
// duration (p50, p99, max) with the overruns and missed cycles. scripts/bench_jitter.sh
// runs it at normal priority and at SCHED_FIFO, idle and beside a CPU load
// (docs/realtime.md).
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/firmware/linux/rt_runner.hpp"
#include "dreamchunk/jepa_model.hpp"
#include "so101/so101_caps.hpp"
#include "test_models.hpp"

namespace {

namespace lfw = dc::firmware::linux_fw;
using Caps = dc::boards::so101::Caps;
using Model = dc::JepaModel<Caps>;
using Cycle = dc::ExecutionCycle<Caps, Model>;

constexpr int kObs = 24;  // 6 positions + 6 velocities + object features
constexpr int kH = dc::boards::so101::kChunkLength;
constexpr int kA = dc::boards::so101::kServos;
const dc::ModelDims kDims = dc::test::jepa_dims(kObs, kA, 128, 64, dc::boards::so101::kLatent, 64, 64, 128);

alignas(16) std::uint8_t g_model_file[640 * 1024];
Model g_model;
Cycle g_cycle;
float g_chunks[dc::boards::so101::kMaxCandidates * kH * kA];
lfw::PeriodicTimer g_timer;

struct Options {
  long ticks = 100000;
  double rate_hz = 1000.0;
  int candidates = 20;
  bool work = true;
  lfw::RtOptions rt;
};

int usage() {
  std::fprintf(stderr,
               "usage: dreamchunk-rt-jitter [--ticks N] [--rate-hz R] [--candidates N] [--no-work]\n"
               "                            [--priority P] [--lock] [--cpu C]\n"
               "  --ticks N        ticks to pace (default 100000)\n"
               "  --rate-hz R      tick rate (default 1000)\n"
               "  --candidates N   DREAM-Chunk candidates per tick, 1..%d (default 20)\n"
               "  --no-work        pace empty ticks (the runner's own jitter)\n"
               "  --priority P     SCHED_FIFO at priority P (1..99; default: normal scheduling)\n"
               "  --lock           mlockall, malloc kept, stack pre-faulted\n"
               "  --cpu C          pin to CPU C\n"
               "Prints one 'summary' line; exit 0, 1 on a usage error, 2 if the runtime refuses its setup.\n",
               dc::boards::so101::kMaxCandidates);
  return 1;
}

bool parse(int argc, char** argv, Options* o) {
  for (int i = 1; i < argc; ++i) {
    const char* a = argv[i];
    const bool has = i + 1 < argc;
    if (std::strcmp(a, "--no-work") == 0) o->work = false;
    else if (std::strcmp(a, "--lock") == 0) o->rt.lock_memory = true;
    else if (has && std::strcmp(a, "--ticks") == 0) o->ticks = std::atol(argv[++i]);
    else if (has && std::strcmp(a, "--rate-hz") == 0) o->rate_hz = std::atof(argv[++i]);
    else if (has && std::strcmp(a, "--candidates") == 0) o->candidates = std::atoi(argv[++i]);
    else if (has && std::strcmp(a, "--priority") == 0) o->rt.fifo_priority = std::atoi(argv[++i]);
    else if (has && std::strcmp(a, "--cpu") == 0) o->rt.cpu = std::atoi(argv[++i]);
    else return false;
  }
  return o->ticks > 0 && o->rate_hz > 0.0 && o->rate_hz <= 100000.0 && o->candidates >= 1 &&
         o->candidates <= dc::boards::so101::kMaxCandidates && o->rt.fifo_priority >= 0 && o->rt.fifo_priority <= 99;
}

// One tick: encode, hand the cycle a batch when it asks (the stand-in), roll out, match, act.
void control_tick(float* obs, dc::Pcg32* rng, int n) {
  g_cycle.begin_tick(obs);
  if (g_cycle.request_pending()) {
    for (int i = 0; i < n * kH * kA; ++i) g_chunks[i] = 2.0f * rng->uniform() - 1.0f;
    g_cycle.submit(g_cycle.request().cycle, g_chunks, n * kH * kA);
  }
  g_cycle.end_tick();
  if (const float* a = g_cycle.action())
    for (int i = 0; i < kObs; ++i) obs[i] = 0.9f * obs[i] + 0.1f * a[i % kA];
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  if (!parse(argc, argv, &o)) return usage();
  const std::size_t size = dc::test::make_seeded_model(dc::ModelKind::kJepa, kDims, 1, g_model_file, sizeof g_model_file);
  dc::ModelView view;
  dc::Error e = dc::parse_model(dc::ByteSpan{g_model_file, size}, &view);
  if (e == dc::Error::kOk) e = g_model.bind(view);
  dc::CycleConfig config;
  config.candidates = o.candidates;
  config.chunk_length = kH;
  config.execution_horizon = dc::boards::so101::kExecutionHorizon;
  config.inference_delay = 1;
  if (e == dc::Error::kOk) e = g_cycle.configure(config, &g_model);
  if (e != dc::Error::kOk) {
    std::printf("dreamchunk-rt-jitter: %s\n", dc::error_name(e));
    return 2;
  }
  const lfw::RtStatus rs = lfw::rt_setup(o.rt);
  lfw::print_rt_status(o.rt, rs, stdout);
  dc::Pcg32 rng(7);
  float obs[kObs] = {};
  // One untimed tick first: the first batch's rollout is the cycle's largest.
  control_tick(obs, &rng, o.candidates);
  g_timer.start(static_cast<std::uint64_t>(1e9 / o.rate_hz));
  for (long t = 0; t < o.ticks; ++t) {
    if (o.work) control_tick(obs, &rng, o.candidates);
    g_timer.wait();
  }
  std::printf("summary rate_hz=%.0f candidates=%d work=%s fifo=%s locked=%s", o.rate_hz, o.candidates,
              o.work ? "so101_tick" : "none", rs.fifo ? "yes" : "no", rs.locked ? "yes" : "no");
  lfw::print_jitter(g_timer, stdout);
  std::printf("\n");
  return 0;
}
