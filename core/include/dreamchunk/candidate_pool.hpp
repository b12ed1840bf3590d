// The candidate pool of one replanning cycle: N sampled chunks A[n][k] and their dream
// rollout P[n][k], the latent *before* action k (SPEC section 1, step 2). P[n][0] is the
// latent of the observation the chunks were conditioned on; the pool is never reset
// by later observations. Latent is the world model's latent element: float for the
// float models, int8 for the quantized one (ModelLatent below).
#pragma once

#include <cstdint>
#include <type_traits>

namespace dc {

// The latent element of a world model: Model::Latent if it declares one, else float.
template <class Model, class = void>
struct ModelLatent {
  using type = float;
};
template <class Model>
struct ModelLatent<Model, std::void_t<typename Model::Latent>> {
  using type = typename Model::Latent;
};

template <class Caps, class Latent = float>
struct CandidatePool {
  static constexpr int kN = Caps::kMaxCandidates;
  static constexpr int kH = Caps::kMaxChunk;
  static constexpr int kA = Caps::kMaxAction;
  static constexpr int kZ = Caps::kMaxLatent;

  // A[n][k]: candidate-major, so one chunk is contiguous (row stride kH * kA).
  alignas(64) float actions[kN * kH * kA] = {};
  // P[n][k]: phase-major, so the dreams of one phase, matched together and advanced
  // together, are contiguous (rows kZ floats apart).
  alignas(64) Latent latents[kH * kN * kZ] = {};

  std::uint32_t cycle = 0;        // replanning cycle whose observation P[.][0] encodes
  std::uint32_t origin_tick = 0;  // tick of that observation: phase index = tick - origin
  int columns_built = 0;          // P[.][0 .. columns_built - 1] are valid
  bool has_chunks = false;        // A was submitted for `cycle`
  bool active = false;            // the pool has been swapped in (executed from)

  float* action(int n, int k) { return actions + (n * kH + k) * kA; }
  const float* action(int n, int k) const { return actions + (n * kH + k) * kA; }
  Latent* phase(int k) { return latents + k * kN * kZ; }  // P[0][k]; P[n][k] = phase(k) + n * kZ
  const Latent* phase(int k) const { return latents + k * kN * kZ; }
  const Latent* latent(int n, int k) const { return phase(k) + n * kZ; }

  void reset(std::uint32_t new_cycle, std::uint32_t tick) {
    cycle = new_cycle;
    origin_tick = tick;
    columns_built = 0;
    has_chunks = false;
    active = false;
  }
};

// Advances the dream rollout of `pool`: P[.][k+1] = f(P[.][k], A[.][k]) for all n
// candidates at once, from the first missing phase up to (excluding) `target_columns`
// (capped at chunk_length), computing at most `max_columns` phases. Returns the number
// of phases computed; each costs n predictor evaluations.
template <class Caps, class Latent, class Model>
int advance_rollout(CandidatePool<Caps, Latent>& pool, Model& model, int n, int chunk_length,
                    int target_columns, int max_columns) {
  using Pool = CandidatePool<Caps, Latent>;
  if (target_columns > chunk_length) target_columns = chunk_length;
  int done = 0;
  if (pool.columns_built < 1) return 0;  // P[.][0] is set when the cycle starts
  while (pool.columns_built < target_columns && done < max_columns) {
    const int k = pool.columns_built - 1;  // last valid phase
    model.predict(n, pool.phase(k), Pool::kZ, pool.action(0, k), Pool::kH * Pool::kA,
                  pool.phase(k + 1), Pool::kZ);
    ++pool.columns_built;
    ++done;
  }
  return done;
}

}  // namespace dc
