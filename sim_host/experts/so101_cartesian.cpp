#include "experts/so101_cartesian.hpp"

#include <cmath>

#include "experts/step_towards.hpp"

namespace dc {
namespace sim {

double wrap_period(double angle, double period) {
  double y = std::fmod(angle + period / 2, period);
  if (y < 0) y += period;
  return y - period / 2;
}

So101CartesianServo::So101CartesianServo(MjModelPtr model) : kin_(model) {
  const int j = joint_id(model.get(), "wrist_roll");
  if (j >= 0 && model->jnt_limited[j]) {
    constexpr double kMargin = 0.1;  // rad short of the stop
    roll_min_ = model->jnt_range[2 * j] + kMargin;
    roll_max_ = model->jnt_range[2 * j + 1] - kMargin;
  }
}

void So101CartesianServo::keep_roll_in_range(double period) {
  while (roll_ > roll_max_ && roll_ - period >= roll_min_) roll_ -= period;
  while (roll_ < roll_min_ && roll_ + period <= roll_max_) roll_ += period;
  roll_ = std::fmin(roll_max_, std::fmax(roll_min_, roll_));
}

void So101CartesianServo::reset() {
  started_ = false;
  have_solution_ = false;
  for (double& b : bias_) b = 0.0;
}

void So101CartesianServo::observe(const double* q, double* ee) {
  double axis[3];
  kin_.forward(q, ee, axis);
  if (!started_) {
    for (int k = 0; k < 3; ++k) target_[k] = ee[k];
    roll_ = q[4];
    started_ = true;
  }
}

double So101CartesianServo::closing_yaw(const double* q) {
  double qq[6];
  for (int i = 0; i < 6; ++i) qq[i] = q[i];
  qq[4] = roll_;
  return kin_.closing_yaw(qq);
}

double So101CartesianServo::roll_slope(const double* q, double period) {
  double qq[6];
  for (int i = 0; i < 6; ++i) qq[i] = q[i];
  qq[4] = roll_;
  const double yaw = kin_.closing_yaw(qq);
  qq[4] += 0.05;
  return wrap_period(kin_.closing_yaw(qq) - yaw, period) / 0.05;
}

void So101CartesianServo::align_closing(const double* q, double yaw, double period, double gain) {
  const double slope = roll_slope(q, period);
  if (std::fabs(slope) > 0.3) roll_ += gain * wrap_period(yaw - closing_yaw(q), period) / slope;
  keep_roll_in_range(period);
}

void So101CartesianServo::turn_held(const double* q, double held_yaw, double period, double gain) {
  const double slope = roll_slope(q, period);
  if (std::fabs(slope) > 0.3) roll_ -= gain * wrap_period(held_yaw, period) / slope;
  keep_roll_in_range(period);
}

void So101CartesianServo::command(const double* q, const double* goal, double max_step, double jaw, float* action) {
  step_towards(target_, goal, max_step);
  double seed[6], sol[6];
  for (int i = 0; i < 6; ++i) seed[i] = have_solution_ ? solution_[i] : q[i];
  seed[4] = roll_;
  kin_.solve(target_, seed, sol);
  for (int i = 0; i < 6; ++i) solution_[i] = sol[i];
  have_solution_ = true;
  for (int i = 0; i < 4; ++i) {
    const double e = sol[i] - q[i];
    if (std::fabs(e) < 0.05) bias_[i] = std::fmax(-0.06, std::fmin(0.06, bias_[i] + 0.15 * e));
    action[i] = static_cast<float>(sol[i] + bias_[i]);
  }
  action[4] = static_cast<float>(roll_);
  action[5] = static_cast<float>(jaw);
}

}  // namespace sim
}  // namespace dc
