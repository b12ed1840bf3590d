// Point helpers of the scripted experts. step_towards moves a Cartesian target point
// towards a goal by at most max_step (m): the experts' bounded end-effector speed, so the
// joint controllers are never handed a jump.
#pragma once

#include <cmath>

namespace dc {
namespace sim {

inline void step_towards(double* target, const double* goal, double max_step) {
  double step[3], len = 0.0;
  for (int k = 0; k < 3; ++k) {
    step[k] = goal[k] - target[k];
    len += step[k] * step[k];
  }
  len = std::sqrt(len);
  const double f = len > max_step ? max_step / len : 1.0;
  for (int k = 0; k < 3; ++k) target[k] += f * step[k];
}

// g = (x, y, z).
inline void set_point(double* g, double x, double y, double z) {
  g[0] = x;
  g[1] = y;
  g[2] = z;
}

// Horizontal distance of two points below tol.
inline bool near_xy(const double* a, const double* b, double tol) { return std::hypot(a[0] - b[0], a[1] - b[1]) < tol; }

}  // namespace sim
}  // namespace dc
