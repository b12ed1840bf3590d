// SO-101 board: six STS3215 servos (ids 1..6) on a ServoBus plus an ObjectSensor.
// Turns raw counts into the observation vector and joint targets back into goal
// counts, clamping every command to the calibrated range (counted, never silent).
#pragma once

#include <cmath>
#include <cstdint>

#include "dreamchunk/hal/object_sensor.hpp"
#include "dreamchunk/hal/servo_bus.hpp"
#include "dreamchunk/safety_filter.hpp"
#include "so101/so101_caps.hpp"

namespace dc {
namespace boards {
namespace so101 {

constexpr double kCountsPerTurn = 4096.0;  // STS3215 magnetic encoder
constexpr double kPi = 3.14159265358979323846;

// Per joint: the count at 0 rad, the sign, and the allowed range in counts.
struct JointCalibration {
  std::uint16_t zero_count = 2048;
  std::int8_t direction = 1;
  std::uint16_t range_min = 0;
  std::uint16_t range_max = 4095;
};

struct Calibration {
  JointCalibration joint[kServos];
  std::uint8_t ids[kServos] = {1, 2, 3, 4, 5, 6};
};

struct BoardCounters {
  std::uint32_t clamped_commands = 0;   // a target outside the calibrated range
  std::uint32_t non_finite_commands = 0;
  std::uint32_t bus_errors = 0;
};

class So101Board {
 public:
  So101Board(hal::ServoBus& bus, hal::ObjectSensor* sensor, const Calibration& cal)
      : bus_(bus), sensor_(sensor), cal_(cal) {}

  static float counts_to_rad(const JointCalibration& j, std::uint16_t counts) {
    return static_cast<float>(j.direction * (static_cast<double>(counts) - j.zero_count) * (2.0 * kPi / kCountsPerTurn));
  }
  // Rounds to the nearest count; the result is clamped to the joint's range.
  static std::uint16_t rad_to_counts(const JointCalibration& j, float rad, bool* clamped) {
    double c = j.zero_count + j.direction * static_cast<double>(rad) * (kCountsPerTurn / (2.0 * kPi));
    c = std::floor(c + 0.5);
    *clamped = c < j.range_min || c > j.range_max;
    if (c < j.range_min) c = j.range_min;
    if (c > j.range_max) c = j.range_max;
    return static_cast<std::uint16_t>(c);
  }

  int feature_count() const { return sensor_ != nullptr ? sensor_->feature_count() : 0; }
  int observation_dim() const { return kServos + feature_count(); }

  // obs = [6 joint positions (rad); object features]. On a bus error the last good
  // reading is kept and the status returned.
  hal::Status observe(float* obs) {
    std::uint16_t counts[kServos];
    hal::Status s = bus_.read_positions(cal_.ids, kServos, counts);
    if (s == hal::Status::kOk) {
      for (int i = 0; i < kServos; ++i) q_[i] = counts_to_rad(cal_.joint[i], counts[i]);
    } else {
      ++counters_.bus_errors;
    }
    for (int i = 0; i < kServos; ++i) obs[i] = q_[i];
    if (sensor_ != nullptr) {
      const hal::Status fs = sensor_->read(obs + kServos, sensor_->feature_count());
      if (s == hal::Status::kOk) s = fs;
    }
    return s;
  }

  // The goals the servos hold (register 42, read back), in rad: where each one drives now,
  // also a servo that missed writes while it did not answer. On error q is untouched.
  hal::Status read_goals(float* q) {
    std::uint16_t counts[kServos];
    const hal::Status s = bus_.read_goal_positions(cal_.ids, kServos, counts);
    if (s != hal::Status::kOk) return s;
    for (int i = 0; i < kServos; ++i) q[i] = counts_to_rad(cal_.joint[i], counts[i]);
    return s;
  }

  // Absolute joint targets (rad) -> goal counts within the calibrated range. A
  // non-finite target is replaced by the last command of that joint.
  hal::Status command(const float* q_target) {
    std::uint16_t goal[kServos];
    for (int i = 0; i < kServos; ++i) {
      float q = q_target[i];
      if (!std::isfinite(q)) {
        ++counters_.non_finite_commands;
        q = have_command_ ? last_command_[i] : q_[i];
      }
      bool clamped = false;
      goal[i] = rad_to_counts(cal_.joint[i], q, &clamped);
      counters_.clamped_commands += clamped;
      last_command_[i] = counts_to_rad(cal_.joint[i], goal[i]);
    }
    have_command_ = true;
    const hal::Status s = bus_.write_goal_positions(cal_.ids, kServos, goal);
    if (s != hal::Status::kOk) ++counters_.bus_errors;
    return s;
  }

  // Re-sends the last command (or, before the first one, the last measured position):
  // what a firmware writes on a tick without an action, so every tick ends with one sync
  // write (a servo that rebooted gets its goal back; the HIL emulator's lockstep clock
  // advances on it).
  hal::Status hold() {
    float q[kServos];
    for (int i = 0; i < kServos; ++i) q[i] = have_command_ ? last_command_[i] : q_[i];
    return command(q);
  }

  // A scene reset (a new episode, the operator moved the arm): the last command belongs to
  // the old scene, so until the next command hold() keeps the arm where it is measured.
  void forget_command() { have_command_ = false; }

  const BoardCounters& counters() const { return counters_; }
  const Calibration& calibration() const { return cal_; }

  // The safety filter's limits at the task period dt: each joint's calibrated range (in
  // rad, what command() clamps to), the STS3215's no-load speed and the profile
  // acceleration the firmware configures; no jerk limit (the servo's own profile has none).
  SafetyFilter<kServos>::Config safety_config(float dt_s) const {
    SafetyFilter<kServos>::Config c;
    c.joints = kServos;
    c.dt_s = dt_s;
    for (int i = 0; i < kServos; ++i) {
      const float a = counts_to_rad(cal_.joint[i], cal_.joint[i].range_min);
      const float b = counts_to_rad(cal_.joint[i], cal_.joint[i].range_max);
      SafetyJointLimits& l = c.joint[i];
      l.q_min = a < b ? a : b;
      l.q_max = a < b ? b : a;
      l.dq_max = kServoMaxSpeedRadS;
      l.ddq_max = kServoMaxAccelRadS2;
    }
    return c;
  }

 private:
  hal::ServoBus& bus_;
  hal::ObjectSensor* sensor_;
  Calibration cal_;
  BoardCounters counters_;
  float q_[kServos] = {};
  float last_command_[kServos] = {};
  bool have_command_ = false;
};

}  // namespace so101
}  // namespace boards
}  // namespace dc
