// Panda board: a Franka Panda-like arm behind its own 1 kHz joint controller (a
// hal::JointBus), a parallel gripper (PandaGripper) and an ObjectSensor.
//
// Observation = [q(7) rad; gripper width m; object features].
// Action      = [q(7) joint position targets rad; gripper width target m].
// Every joint target is clamped into the SPEC section 6 joint range, shrunk by a safety
// margin (the motion generator stops on its target, so a target at the limit itself
// would let the measured joint graze the limit and trip
// joint_position_limits_violation); the gripper target into 0 .. 0.08 m. Clamps are
// counted, never silent. A non-finite value is replaced by the last command of that
// dimension (or the present reading before the first command) and counted.
#pragma once

#include <cmath>
#include <cstdint>

#include "dreamchunk/hal/joint_bus.hpp"
#include "dreamchunk/hal/object_sensor.hpp"
#include "dreamchunk/safety_filter.hpp"

namespace dc {
namespace boards {
namespace panda {

constexpr int kJoints = 7;
constexpr int kActionDim = kJoints + 1;  // + gripper width

// SPEC section 6 (Franka's published Panda joint limits), rad.
constexpr float kQMin[kJoints] = {-2.8973f, -1.7628f, -2.8973f, -3.0718f, -2.8973f, -0.0175f, -2.8973f};
constexpr float kQMax[kJoints] = {2.8973f, 1.7628f, 2.8973f, -0.0698f, 2.8973f, 3.7525f, 2.8973f};
constexpr float kLimitMargin = 0.005f;   // rad inside the SPEC range
constexpr float kGripperMax = 0.08f;     // m, Franka Hand maximum opening
// SPEC section 6: velocity (rad/s), acceleration (rad/s^2) and jerk (rad/s^3) limits.
constexpr float kDqMax[kJoints] = {2.175f, 2.175f, 2.175f, 2.175f, 2.61f, 2.61f, 2.61f};
constexpr float kDdqMax[kJoints] = {15.0f, 7.5f, 10.0f, 12.5f, 15.0f, 20.0f, 20.0f};
constexpr float kDddqMax[kJoints] = {7500.0f, 3750.0f, 5000.0f, 6250.0f, 7500.0f, 10000.0f, 10000.0f};
// The gripper width as the safety filter's 8th joint: 0.1 m/s (franka::Gripper's usual
// move speed; the hand's own limit), 1 m/s^2 (ours: SPEC gives none), no jerk limit.
constexpr float kGripperSpeedMax = 0.1f;
constexpr float kGripperAccelMax = 1.0f;

// The safety filter's limits for this board's actions at the task period dt: the joints'
// range shrunk by the margin (what command() clamps to) with SPEC's velocity, acceleration
// and jerk limits; the width 0 .. 0.08 m.
inline SafetyFilter<kActionDim>::Config safety_config(float dt_s) {
  SafetyFilter<kActionDim>::Config c;
  c.joints = kActionDim;
  c.dt_s = dt_s;
  for (int i = 0; i < kJoints; ++i) {
    SafetyJointLimits& l = c.joint[i];
    l.q_min = kQMin[i] + kLimitMargin;
    l.q_max = kQMax[i] - kLimitMargin;
    l.dq_max = kDqMax[i];
    l.ddq_max = kDdqMax[i];
    l.dddq_max = kDddqMax[i];
  }
  SafetyJointLimits& w = c.joint[kJoints];
  w.q_min = 0.0f;
  w.q_max = kGripperMax;
  w.dq_max = kGripperSpeedMax;
  w.ddq_max = kGripperAccelMax;
  return c;
}

// The hand: a separate device on the real robot (franka::Gripper).
class PandaGripper {
 public:
  virtual hal::Status read_width(float* width) = 0;        // m
  virtual hal::Status write_width_target(float width) = 0;  // m
 protected:
  ~PandaGripper() = default;
};

struct BoardCounters {
  std::uint32_t clamped_commands = 0;     // a target outside the allowed range (per value)
  std::uint32_t non_finite_commands = 0;  // per value
  std::uint32_t bus_errors = 0;
  std::uint32_t faulted_commands = 0;     // commands sent while the arm reported a fault
};

class PandaBoard {
 public:
  PandaBoard(hal::JointBus& bus, PandaGripper& gripper, hal::ObjectSensor* sensor)
      : bus_(bus), gripper_(gripper), sensor_(sensor) {}

  int feature_count() const { return sensor_ != nullptr ? sensor_->feature_count() : 0; }
  int observation_dim() const { return kJoints + 1 + feature_count(); }

  // On a bus error the last good reading is kept and the status returned.
  hal::Status observe(float* obs) {
    float q[kJoints], dq[kJoints];
    hal::Status s = bus_.read_state(q, dq, kJoints);
    if (s == hal::Status::kOk) {
      for (int i = 0; i < kJoints; ++i) q_[i] = q[i];
    } else {
      ++counters_.bus_errors;
    }
    float w = width_;
    const hal::Status gs = gripper_.read_width(&w);
    if (gs == hal::Status::kOk) {
      width_ = w;
    } else {
      ++counters_.bus_errors;
      if (s == hal::Status::kOk) s = gs;
    }
    for (int i = 0; i < kJoints; ++i) obs[i] = q_[i];
    obs[kJoints] = width_;
    if (sensor_ != nullptr) {
      const hal::Status fs = sensor_->read(obs + kJoints + 1, sensor_->feature_count());
      if (s == hal::Status::kOk) s = fs;
    }
    return s;
  }

  // Clamps and sends one action. The arm refuses targets while it is in a reflex; that
  // is reported as kDeviceFault (the command is still counted and remembered).
  hal::Status command(const float* action) {
    float q[kJoints];
    for (int i = 0; i < kJoints; ++i) {
      q[i] = sanitize(action[i], kQMin[i] + kLimitMargin, kQMax[i] - kLimitMargin, have_command_ ? last_[i] : q_[i]);
      last_[i] = q[i];
    }
    const float w = sanitize(action[kJoints], 0.0f, kGripperMax, have_command_ ? last_[kJoints] : width_);
    last_[kJoints] = w;
    have_command_ = true;
    if (bus_.fault() != hal::Status::kOk) ++counters_.faulted_commands;
    hal::Status s = bus_.write_position_targets(q, kJoints);
    if (s != hal::Status::kOk && s != hal::Status::kDeviceFault) ++counters_.bus_errors;
    const hal::Status gs = gripper_.write_width_target(w);
    if (gs != hal::Status::kOk) ++counters_.bus_errors;
    if (s == hal::Status::kOk) s = gs;
    return s;
  }

  // A new episode: forgets the last command (counters keep counting).
  void reset() { have_command_ = false; }
  // Takes over another board's state (a copy of the simulated world for planning).
  void copy_state(const PandaBoard& o) {
    counters_ = o.counters_;
    for (int i = 0; i < kJoints; ++i) q_[i] = o.q_[i];
    width_ = o.width_;
    for (int i = 0; i < kActionDim; ++i) last_[i] = o.last_[i];
    have_command_ = o.have_command_;
  }

  const BoardCounters& counters() const { return counters_; }
  // The last command sent (after clamping), action layout.
  const float* last_command() const { return last_; }

 private:
  float sanitize(float v, float lo, float hi, float fallback) {
    if (!std::isfinite(v)) {
      ++counters_.non_finite_commands;
      v = fallback;
    }
    if (v < lo || v > hi) {
      ++counters_.clamped_commands;
      v = v < lo ? lo : hi;
    }
    return v;
  }

  hal::JointBus& bus_;
  PandaGripper& gripper_;
  hal::ObjectSensor* sensor_;
  BoardCounters counters_;
  float q_[kJoints] = {};
  float width_ = 0.0f;
  float last_[kActionDim] = {};
  bool have_command_ = false;
};

}  // namespace panda
}  // namespace boards
}  // namespace dc
