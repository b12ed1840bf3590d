// Cartesian servoing for the SO-101 experts: a target point moved towards a goal at a
// bounded speed, top-down IK, the wrist roll set for the jaw's closing direction, and an
// integral correction of the servos' steady-state error (the STS3215's P-only loop sags
// under gravity: the encoders say where the joints are, the commands move until they
// agree with the IK solution).
#pragma once

#include "experts/so101_kinematics.hpp"

namespace dc {
namespace sim {

// An angle modulo `period` (pi/2 for a square, pi for a jaw), in [-period/2, period/2).
double wrap_period(double angle, double period);

class So101CartesianServo {
 public:
  explicit So101CartesianServo(MjModelPtr model);

  void reset();
  // First call of a tick: forward kinematics of the observed joints q[6] into ee[3].
  void observe(const double* q, double* ee);
  // Direction (yaw) along which the jaw closes with the commanded roll.
  double closing_yaw(const double* q);
  // ... and at the observed joints, roll included.
  double observed_closing_yaw(const double* q) { return kin_.closing_yaw(q); }
  // Turns the wrist so the jaw closes along `yaw` (modulo `period`).
  void align_closing(const double* q, double yaw, double period, double gain);
  // Turns the wrist so a held object's yaw (modulo `period`) goes to 0.
  void turn_held(const double* q, double held_yaw, double period, double gain);
  // Moves the target towards `goal` by at most `max_step` (m), solves the IK and writes
  // the six joint targets: arm joints with the integral correction, roll, jaw.
  void command(const double* q, const double* goal, double max_step, double jaw, float* action);

  const double* target() const { return target_; }
  void set_target_z(double z) { target_[2] = z; }

 private:
  // d(closing yaw)/d(roll) at q, about +-1 with the tool vertical.
  double roll_slope(const double* q, double period);
  // The roll target moved by whole symmetry periods back inside the joint's range: a
  // square turned by 90 deg is the same square, and a target past the limit would only
  // wind up the integrator against the stop.
  void keep_roll_in_range(double period);

  So101Kinematics kin_;
  bool started_ = false;
  bool have_solution_ = false;
  double target_[3] = {};
  double roll_ = 0.0;
  double roll_min_ = -1e9, roll_max_ = 1e9;  // wrist_roll joint range less a margin
  double bias_[4] = {};
  double solution_[6] = {};
};

}  // namespace sim
}  // namespace dc
