// The cross-target golden run of the integer world models (tests/core/test_quant.cpp,
// test_quant_rssm.cpp): a bound model, integer-derived inputs and an integer plant, the
// execution cycle for 8 replanning cycles (N = 6, H = 8, s = 6, d = 1, 12 observations,
// 3 actions). The hash covers every encoded latent, every dream of every pool and every
// selection; every preset must reproduce it.
#pragma once

#include <doctest/doctest.h>

#include <cstdint>

#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/fnv1a.hpp"
#include "dreamchunk/quant/fixed_point.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"
#include "dreamchunk/rng.hpp"

namespace dc {
namespace test {

struct GoldenCounts {
  std::uint32_t hash = 0;
  int matched = 0;   // ticks with a matched action
  int exact = 0;     // the cycle's choice is the exact integer argmin over the current phase
  int distinct = 0;  // the phase's dreams differ between the first and the last candidate
};

template <class Caps, class Model, class Cycle>
GoldenCounts golden_cycle(Model& model, Cycle& cycle, std::uint64_t seed) {
  using L = typename Model::Latent;
  constexpr int kN = 6, kH = 8, kS = 6, kObs = 12, kAct = 3;
  CycleConfig c;
  c.candidates = kN;
  c.chunk_length = kH;
  c.execution_horizon = kS;
  c.inference_delay = 1;
  REQUIRE(cycle.configure(c, &model) == Error::kOk);
  Pcg32 rng(seed);
  auto random_i32 = [&rng](std::int32_t lo, std::int32_t hi) {
    return lo + static_cast<std::int32_t>(rng.bounded(static_cast<std::uint32_t>(hi - lo + 1)));
  };
  std::int32_t state[kObs];  // plant state in steps of 1/1024
  for (std::int32_t& s : state) s = random_i32(-1024, 1024);
  static float chunks[kN * kH * kAct];
  float obs[kObs];
  GoldenCounts g;
  std::uint32_t h = kFnvBasis;
  for (int t = 0; t < 8 * kS; ++t) {
    for (int i = 0; i < kObs; ++i) obs[i] = static_cast<float>(state[i]) / 1024.0f;
    cycle.begin_tick(obs);
    h = fnv1a(h, cycle.observation_latent(), sizeof(L) * static_cast<std::size_t>(model.latent_dim()));
    if (cycle.request_pending()) {
      for (float& a : chunks) a = static_cast<float>(random_i32(-1536, 1536)) / 1024.0f;
      REQUIRE(cycle.submit(cycle.request().cycle, chunks, kN * kH * kAct) == Error::kOk);
    }
    const TickTelemetry& tel = cycle.end_tick();
    if (tel.action_valid) {
      ++g.matched;
      const auto& pool = cycle.front();
      std::int64_t best = INT64_MAX;
      int best_n = 0;
      for (int j = 0; j < kN; ++j) {
        const std::int64_t d = q::squared_distance(cycle.observation_latent(), pool.latent(j, tel.pool_index),
                                                   model.latent_dim());
        if (d < best) {
          best = d;
          best_n = j;
        }
      }
      g.exact += tel.chosen == best_n;
      g.distinct += pool.latent(0, tel.pool_index)[0] != pool.latent(kN - 1, tel.pool_index)[0];
    }
    const std::int16_t chosen = tel.chosen;
    h = fnv1a(h, &chosen, sizeof chosen);
    if (tel.swapped) {
      const auto& pool = cycle.front();
      for (int k = 0; k < kH; ++k) h = fnv1a(h, pool.phase(k), sizeof(L) * kN * Caps::kMaxLatent);
    }
    // Integer plant: decay plus the executed action (read back as Q10) through a mix.
    const float* a = cycle.action();
    for (int i = 0; i < kObs; ++i) {
      std::int32_t u = 0;
      for (int j = 0; a != nullptr && j < kAct; ++j) u += ((i + 2 * j) % 5 - 2) * q::float_to_fixed(a[j], 10);
      state[i] = state[i] * 7 / 8 + u / 4 + ((t + i) % 7) * 16 - 48;
    }
  }
  g.hash = h;
  CHECK(g.matched == 8 * kS - 1);
  CHECK(g.exact == g.matched);
  CHECK(g.distinct > g.matched / 2);  // the dreams really differ: the hash is not of a constant
  return g;
}

}  // namespace test
}  // namespace dc
