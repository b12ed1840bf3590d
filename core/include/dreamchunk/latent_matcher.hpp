// The latent matcher (paper section 3, SPEC section 1, step 4): compare the encoded
// real observation only with the dreams of the current phase and pick a candidate.
#pragma once

#include <cstdint>

#include "dreamchunk/rng.hpp"

namespace dc {

enum class Selection : std::uint8_t {
  kNearestL2,     // argmin_n ||z - P[n][k]||_2 (the paper's reported results)
  kNearestCos,    // argmax_n cos(z, P[n][k])
  kRandomSwitch,  // uniform among the current-phase candidates: same chunks, no world model
};

const char* selection_name(Selection s);

struct MatchResult {
  int chosen = 0;
  int nearest = 0;               // argmin of the L2 distance, whatever the selection
  float nearest_distance = 0.0f;  // min_n ||z - P[n][k]||_2: the coverage metric (Fig. 3b)
  float chosen_distance = 0.0f;   // ||z - P[chosen][k]||_2
};

// column: n latents of `dim` floats, `ld` floats apart (one phase of the pool).
// Ties go to the lowest index, so with identical dreams (phase 0, d = 0) the choice is 0.
// rng is used by kRandomSwitch only.
MatchResult match_latent(const float* z, const float* column, int ld, int n, int dim,
                         Selection selection, Pcg32& rng);

// The int8 latents of the quantized model: the L2 choice is decided on the exact int32
// squared distance (ties to the lowest index), so it is the same on every target.
// Distances are reported in latent steps (sqrt of the integer); kNearestCos compares
// integer dot products through a float cosine.
MatchResult match_latent(const std::int8_t* z, const std::int8_t* column, int ld, int n, int dim,
                         Selection selection, Pcg32& rng);
// The same on int16 latents (JepaInt16LatentModel), squared distances in int64.
MatchResult match_latent(const std::int16_t* z, const std::int16_t* column, int ld, int n, int dim,
                         Selection selection, Pcg32& rng);

}  // namespace dc
