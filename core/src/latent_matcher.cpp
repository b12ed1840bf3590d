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

MatchResult match_latent(const float* z, const float* column, int ld, int n, int dim,
                         Selection selection, Pcg32& rng) {
  MatchResult m;
  float best_sq = 0.0f;
  float best_cos = -2.0f;
  int best_cos_index = 0;
  const float z_norm = std::sqrt(kernels::dot(z, z, dim));
  float chosen_sq = 0.0f;
  const int random_pick = selection == Selection::kRandomSwitch
                              ? static_cast<int>(rng.bounded(static_cast<std::uint32_t>(n)))
                              : -1;
  for (int i = 0; i < n; ++i) {
    const float* p = column + static_cast<long>(i) * ld;
    const float sq = kernels::squared_distance(z, p, dim);
    if (i == 0 || sq < best_sq) {
      best_sq = sq;
      m.nearest = i;
    }
    if (selection == Selection::kNearestCos) {
      const float p_norm = std::sqrt(kernels::dot(p, p, dim));
      const float denom = z_norm * p_norm;
      const float c = denom > 0.0f ? kernels::dot(z, p, dim) / denom : 0.0f;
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
      chosen_sq = kernels::squared_distance(z, column + static_cast<long>(m.chosen) * ld, dim);
      break;
    case Selection::kRandomSwitch:
      m.chosen = random_pick;
      break;
  }
  m.nearest_distance = std::sqrt(best_sq);
  m.chosen_distance = std::sqrt(chosen_sq);
  return m;
}

namespace {
// Integer latents: the choice on the exact squared distance (Acc: int32 for int8, int64
// for int16 latents), ties to the lowest index.
template <class L, class Acc>
MatchResult match_integer(const L* z, const L* column, int ld, int n, int dim, Selection selection, Pcg32& rng) {
  MatchResult m;
  Acc best_sq = 0;
  Acc chosen_sq = 0;
  float best_cos = -2.0f;
  int best_cos_index = 0;
  const Acc z_sq = q::dot(z, z, dim);
  const int random_pick = selection == Selection::kRandomSwitch
                              ? static_cast<int>(rng.bounded(static_cast<std::uint32_t>(n)))
                              : -1;
  for (int i = 0; i < n; ++i) {
    const L* p = column + static_cast<long>(i) * ld;
    const Acc sq = q::squared_distance(z, p, dim);
    if (i == 0 || sq < best_sq) {
      best_sq = sq;
      m.nearest = i;
    }
    if (selection == Selection::kNearestCos) {
      const float denom = std::sqrt(static_cast<float>(z_sq) * static_cast<float>(q::dot(p, p, dim)));
      const float c = denom > 0.0f ? static_cast<float>(q::dot(z, p, dim)) / denom : 0.0f;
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
      chosen_sq = q::squared_distance(z, column + static_cast<long>(m.chosen) * ld, dim);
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

MatchResult match_latent(const std::int8_t* z, const std::int8_t* column, int ld, int n, int dim,
                         Selection selection, Pcg32& rng) {
  return match_integer<std::int8_t, std::int32_t>(z, column, ld, n, dim, selection, rng);
}

MatchResult match_latent(const std::int16_t* z, const std::int16_t* column, int ld, int n, int dim,
                         Selection selection, Pcg32& rng) {
  return match_integer<std::int16_t, std::int64_t>(z, column, ld, n, dim, selection, rng);
}

}  // namespace dc
