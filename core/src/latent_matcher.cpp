#include "dreamchunk/latent_matcher.hpp"

#include <cmath>

#include "dreamchunk/kernels.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"

namespace dc {

const char* selection_name(Selection s) {
  switch (s) {
    case Selection::kNearestL2: return "l2";
    case Selection::kNearestCos: return "cos";
    case Selection::kRandomSwitch: return "random-switch";
  }
  return "?";
}

namespace {

// The distance kernels of each latent type: float (Eigen), int8 (exact int32), int16
// (exact int64).
float squared_distance(const float* a, const float* b, int dim) { return kernels::squared_distance(a, b, dim); }
float dot(const float* a, const float* b, int dim) { return kernels::dot(a, b, dim); }
std::int32_t squared_distance(const std::int8_t* a, const std::int8_t* b, int dim) { return q::squared_distance(a, b, dim); }
std::int32_t dot(const std::int8_t* a, const std::int8_t* b, int dim) { return q::dot(a, b, dim); }
std::int64_t squared_distance(const std::int16_t* a, const std::int16_t* b, int dim) { return q::squared_distance(a, b, dim); }
std::int64_t dot(const std::int16_t* a, const std::int16_t* b, int dim) { return q::dot(a, b, dim); }

// One matcher for every latent type: the L2 choice is made on the squared distance in
// the type's own arithmetic (exact for the integer latents), ties to the lowest index;
// the cosine and the reported distances go through float.
template <class L>
MatchResult match(const L* z, const L* column, int ld, int n, int dim, Selection selection, Pcg32& rng) {
  using Acc = decltype(squared_distance(z, z, dim));
  MatchResult m;
  Acc best_sq = 0;
  float best_cos = -2.0f;
  int best_cos_index = 0;
  const float z_norm = std::sqrt(static_cast<float>(dot(z, z, dim)));
  Acc chosen_sq = 0;
  const int random_pick = selection == Selection::kRandomSwitch
                              ? static_cast<int>(rng.bounded(static_cast<std::uint32_t>(n)))
                              : -1;
  for (int i = 0; i < n; ++i) {
    const L* p = column + static_cast<long>(i) * ld;
    const Acc sq = squared_distance(z, p, dim);
    if (i == 0 || sq < best_sq) {
      best_sq = sq;
      m.nearest = i;
    }
    if (selection == Selection::kNearestCos) {
      const float p_norm = std::sqrt(static_cast<float>(dot(p, p, dim)));
      const float denom = z_norm * p_norm;
      const float c = denom > 0.0f ? static_cast<float>(dot(z, p, dim)) / denom : 0.0f;
      if (c > best_cos) {
        best_cos = c;
        best_cos_index = i;
      }
    }
    if (i == random_pick) chosen_sq = sq;
  }
  switch (selection) {
    case Selection::kNearestL2:
      m.chosen = m.nearest;
      chosen_sq = best_sq;
      break;
    case Selection::kNearestCos:
      m.chosen = best_cos_index;
      chosen_sq = squared_distance(z, column + static_cast<long>(m.chosen) * ld, dim);
      break;
    case Selection::kRandomSwitch:
      m.chosen = random_pick;
      break;
  }
  m.nearest_distance = std::sqrt(static_cast<float>(best_sq));
  m.chosen_distance = std::sqrt(static_cast<float>(chosen_sq));
  return m;
}

}  // namespace

MatchResult match_latent(const float* z, const float* column, int ld, int n, int dim,
                         Selection selection, Pcg32& rng) {
  return match(z, column, ld, n, dim, selection, rng);
}

MatchResult match_latent(const std::int8_t* z, const std::int8_t* column, int ld, int n, int dim,
                         Selection selection, Pcg32& rng) {
  return match(z, column, ld, n, dim, selection, rng);
}

MatchResult match_latent(const std::int16_t* z, const std::int16_t* column, int ld, int n, int dim,
                         Selection selection, Pcg32& rng) {
  return match(z, column, ld, n, dim, selection, rng);
}

}  // namespace dc
