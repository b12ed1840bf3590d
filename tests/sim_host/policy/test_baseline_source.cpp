// The baselines' chunk queue keeps the execution cycle's timing: naive through the queue
// gives, tick for tick, the actions of the core's ExecutionCycle with N = 1 fed as eval feeds
// it (sampled at phase 0 on that tick's observation, submitted d ticks later), for every
// d < s; with d >= s (which the cycle refuses) each chunk is used at index tick - origin.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "dreamchunk/execution_cycle.hpp"
#include "fake_models.hpp"
#include "policy/flow_policy.hpp"
#include "policy/flow_vjp.hpp"
#include "run/baseline_source.hpp"
#include "test_caps.hpp"
#include "test_models.hpp"

using namespace dc;

namespace {

alignas(16) std::uint8_t g_file[64 * 1024];

// obs 5, action 2, chunk 8.
std::size_t make_policy(std::uint64_t seed) {
  ModelDims d;
  d[kDimObs] = 5;
  d[kDimAction] = 2;
  d[kDimHidden] = 16;
  d[kDimChunk] = 8;
  d[kDimTimeFeatures] = 6;
  Pcg32 rng(seed);
  auto fill = [](void* c, const TensorSpec& spec, float* dst) {
    test::fill_seeded(c, spec, dst);
    if (spec.id == TensorId::kPolObsStd || spec.id == TensorId::kPolActStd)
      for (std::uint32_t i = 0; i < spec.rows; ++i) dst[i] = 0.5f + std::fabs(dst[i]);
  };
  std::size_t written = 0;
  return write_model(ModelKind::kFlowPolicy, d, 1e-6f, 1e-5f, fill, &rng, g_file, sizeof g_file, &written) == Error::kOk
             ? written
             : 0;
}

void observation(int t, float* o) {
  for (int i = 0; i < 5; ++i) o[i] = std::sin(0.3f * static_cast<float>(t) + static_cast<float>(i));
}

struct Policy {
  ModelView view;
  policy::FlowPolicy pol;
  policy::FlowNet net;
  Policy() {
    const std::size_t n = make_policy(17);
    REQUIRE(n > 0);
    REQUIRE(parse_model(ByteSpan{g_file, n}, &view) == Error::kOk);
    REQUIRE(pol.bind(view) == Error::kOk);
    REQUIRE(net.bind(view) == Error::kOk);
  }
};

}  // namespace

TEST_CASE("baseline queue: naive equals the core's cycle with N = 1 for every d < s") {
  Policy p;
  for (int s = 1; s <= 8; ++s)
    for (int d = 0; d < s; ++d) {
      CAPTURE(s);
      CAPTURE(d);
      test::IntegratorModel model;
      ExecutionCycle<test::TestCaps, test::IntegratorModel> cycle;
      CycleConfig c;
      c.candidates = 1;
      c.chunk_length = 8;
      c.execution_horizon = s;
      c.inference_delay = d;
      REQUIRE(cycle.configure(c, &model) == Error::kOk);
      sim::BaselineSource q(&p.pol, &p.net, nullptr);
      q.start(sim::BaselineKind::kNaive, s, d, 99);
      Pcg32 rng(99);
      std::vector<float> chunk(16);
      bool pending = false;
      std::uint32_t due = 0, cyc = 0;
      int mismatches = 0, holds = 0;
      for (int t = 0; t < 40; ++t) {
        float o[5], a[2] = {0, 0};
        observation(t, o);
        cycle.begin_tick(o);
        if (cycle.request_pending() && !pending) {
          p.pol.sample(o, 1, rng, chunk.data());
          pending = true;
          due = static_cast<std::uint32_t>(t + d);
          cyc = cycle.request().cycle;
        }
        if (pending && static_cast<std::uint32_t>(t) >= due) {
          REQUIRE(cycle.submit(cyc, chunk.data(), 16) == Error::kOk);
          pending = false;
        }
        cycle.end_tick();
        const float* want = cycle.action();
        const bool got = q.act(o, 5, a, 2);
        CHECK(got == (want != nullptr));
        if (want == nullptr) {
          ++holds;
          continue;
        }
        if (a[0] != want[0] || a[1] != want[1]) ++mismatches;
      }
      CHECK(mismatches == 0);
      CHECK(holds == d);  // the first chunk arrives d ticks late
      CHECK(q.counters().holds == d);
    }
}

TEST_CASE("baseline queue: with s = d = 1 each chunk is used once, at index 1, one tick after its observation") {
  Policy p;
  sim::BaselineSource q(&p.pol, &p.net, nullptr);
  q.start(sim::BaselineKind::kNaive, 1, 1, 5);
  Pcg32 rng(5);
  std::vector<std::vector<float>> chunks;
  for (int t = 0; t < 12; ++t) {
    float o[5], a[2];
    observation(t, o);
    chunks.emplace_back(16);
    p.pol.sample(o, 1, rng, chunks.back().data());
    const bool got = q.act(o, 5, a, 2);
    CHECK(got == (t >= 1));
    if (t >= 1) {
      CHECK(a[0] == chunks[static_cast<std::size_t>(t - 1)][2]);
      CHECK(a[1] == chunks[static_cast<std::size_t>(t - 1)][3]);
      CHECK(q.current_origin() == static_cast<std::uint32_t>(t - 1));
    }
  }
  CHECK(q.counters().requests == 12);
}

TEST_CASE("baseline queue: adaptive chunking replans every tick and switches by its rule") {
  Policy p;
  sim::BaselineSource q(&p.pol, &p.net, nullptr);
  q.start(sim::BaselineKind::kAdaptive, 30, 1, 8);  // the horizon is forced to 1
  Pcg32 rng(8);
  std::vector<std::vector<float>> chunks;
  std::vector<float> queue;
  std::uint32_t origin = 0;
  long switches = 0;
  for (int t = 0; t < 30; ++t) {
    float o[5], a[2];
    observation(t, o);
    chunks.emplace_back(16);
    p.pol.sample(o, 1, rng, chunks.back().data());
    // The rule by hand: at tick t the chunk of t - 1 arrives; keep the queue if its action at
    // t and the new chunk's index d = 1 point the same way (cos >= 0.97, normalised units).
    if (t >= 1) {
      const std::vector<float>& fresh = chunks[static_cast<std::size_t>(t - 1)];
      const int age = t - static_cast<int>(origin);
      bool replace = queue.empty() || age >= 8;
      if (!replace) {
        float qn[16], pn[16];
        p.net.normalise_chunk(queue.data(), o, qn);
        p.net.normalise_chunk(fresh.data(), o, pn);
        replace = !policy::ac_keep_queue(qn + 2 * age, pn + 2, 2);
      }
      if (!queue.empty() && replace) ++switches;
      if (replace) {
        queue = fresh;
        origin = static_cast<std::uint32_t>(t - 1);
      }
    }
    const bool got = q.act(o, 5, a, 2);
    CHECK(got == (t >= 1));
    if (t >= 1) {
      CHECK(q.current_origin() == origin);
      CHECK(a[0] == queue[static_cast<std::size_t>(2 * (t - static_cast<int>(origin)))]);
    }
  }
  CHECK(q.counters().requests == 30);
  CHECK(q.counters().decisions == 28);  // every delivery after the first
  CHECK(q.counters().switches == switches);
}
