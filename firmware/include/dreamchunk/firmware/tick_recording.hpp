// A recorded SO-101 run for the Cortex-M7 tick image (firmware/m7_tick): per tick the
// observation, per replanning cycle the N candidate chunks the policy produced for it,
// and the FNV-1a hash the host computed by replaying it through the same execution
// cycle. `dreamchunk m7-record` writes it; the image links it into flash. Little-endian:
//
//   8   magic "DCM7REC1"
//   4 x u32   ticks, obs_dim, action_dim, candidates, chunk, cycles, expected_hash, 0
//   f32 obs[ticks][obs_dim], then f32 chunks[cycles][candidates][chunk][action_dim]
#pragma once

#include <cstdint>
#include <cstring>

#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/fnv1a.hpp"

namespace dc {
namespace firmware {

struct TickRecording {
  std::uint32_t ticks = 0, obs_dim = 0, action_dim = 0, candidates = 0, chunk = 0, cycles = 0;
  std::uint32_t expected_hash = 0;
  const float* obs = nullptr;
  const float* chunks = nullptr;

  static constexpr std::size_t kHeaderSize = 40;

  // Views a recording in place (4-byte aligned); false if it is not one or is short.
  bool parse(const std::uint8_t* p, std::size_t size) {
    if (size < kHeaderSize || std::memcmp(p, "DCM7REC1", 8) != 0) return false;
    std::uint32_t h[8];
    std::memcpy(h, p + 8, sizeof h);
    ticks = h[0], obs_dim = h[1], action_dim = h[2], candidates = h[3], chunk = h[4], cycles = h[5];
    expected_hash = h[6];
    const std::size_t floats = static_cast<std::size_t>(ticks) * obs_dim +
                               static_cast<std::size_t>(cycles) * candidates * chunk * action_dim;
    if (cycles == 0 || size < kHeaderSize + 4 * floats) return false;
    obs = reinterpret_cast<const float*>(p + kHeaderSize);
    chunks = obs + static_cast<std::size_t>(ticks) * obs_dim;
    return true;
  }
  const float* cycle_chunks(std::uint32_t cycle) const {
    return chunks + static_cast<std::size_t>((cycle - 1) % cycles) * candidates * chunk * action_dim;
  }
};

// One control tick of the replay: observe, hand over the cycle's chunks when the cycle
// asks (a synchronous producer), select; folds the selection and the observation's
// latent into *hash. The host and the image run exactly this.
template <class Cycle>
const TickTelemetry& replay_tick(Cycle& cycle, const TickRecording& rec, std::uint32_t t, int latent_dim,
                                 std::uint32_t* hash) {
  cycle.begin_tick(rec.obs + static_cast<std::size_t>(t) * rec.obs_dim);
  if (cycle.request_pending()) {
    const std::uint32_t c = cycle.request().cycle;
    cycle.submit(c, rec.cycle_chunks(c), static_cast<int>(rec.candidates * rec.chunk * rec.action_dim));
  }
  const TickTelemetry& tel = cycle.end_tick();
  const std::int16_t chosen = tel.chosen;
  *hash = fnv1a(*hash, &chosen, sizeof chosen);
  *hash = fnv1a(*hash, cycle.observation_latent(), sizeof(*cycle.observation_latent()) * static_cast<std::size_t>(latent_dim));
  return tel;
}

}  // namespace firmware
}  // namespace dc
