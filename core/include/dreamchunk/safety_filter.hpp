// The safety filter between the executed action and the board (issue 17): every command
// it gives lies inside each joint's position range, and the command sequence never moves
// faster than dq_max, accelerates harder than ddq_max or (where a jerk limit is given)
// changes its acceleration faster than dddq_max, whatever the actions are: steps, spikes,
// alternating extremes, huge values, NaN and infinity.
//
// How: one step of the joint interpolator's motion profile per task tick (dt = the task
// period; joint_interpolator.hpp): from the last command (p, v) towards the action,
// v[k+1] = clamp(v_des, v[k] - a dt, v[k] + a dt), p[k+1] = p[k] + v[k+1] dt, with v_des
// the largest velocity from which braking by a dt per tick still stops on the target (and
// at most dq_max). So the first differences of the commands are within dq_max dt, the
// second within a dt^2, and a command that starts inside the range never leaves it. This
// is rate limiting as libfranka's limitRate does it (the commanded derivatives bounded
// relative to the last command), with braking planned so the position limits hold too.
// Jerk: the acceleration of one tick is at most a, so it changes by at most 2 a per tick;
// with a jerk limit, a is min(ddq_max, dddq_max dt / 2) and the third differences are
// within dddq_max dt^3 by construction (at the Panda's 10 Hz the acceleration limit
// implies its jerk limit: a_eff = ddq_max; jerk_reduced_joints() says where it did not).
//
// A non-finite action (any value) is refused whole: the previous target holds and the
// motion goes on to it (counted). Each intervention has its own counter. Header-only, no
// heap, no exceptions, deterministic.
#pragma once

#include <cmath>
#include <cstdint>

#include "dreamchunk/error.hpp"
#include "dreamchunk/joint_interpolator.hpp"

namespace dc {

struct SafetyJointLimits {
  float q_min = -1.0f;    // rad
  float q_max = 1.0f;     // rad
  float dq_max = 1.0f;    // rad/s, > 0
  float ddq_max = 1.0f;   // rad/s^2, > 0
  float dddq_max = 0.0f;  // rad/s^3, > 0; 0: no jerk limit
};

struct SafetyCounters {
  std::uint32_t commands = 0;               // filter() calls that gave a command
  std::uint32_t non_finite_actions = 0;     // actions refused whole (NaN / infinity): the previous target held
  std::uint32_t position_clamped = 0;       // action values outside the range, brought into it (per value)
  std::uint32_t velocity_limited = 0;       // ticks in which a joint ran at its velocity limit
  std::uint32_t acceleration_limited = 0;   // ticks in which a joint's velocity change was cut
  std::uint32_t not_reached = 0;            // ticks whose command differs from the (clamped) action
  std::uint32_t braking_ticks = 0;          // ticks without an action that still moved (brake())
  std::uint32_t resets = 0;
  std::uint32_t refused_resets = 0;         // reset() with a non-finite state
};

template <int kMaxJoints>
class SafetyFilter {
 public:
  struct Config {
    int joints = kMaxJoints;
    float dt_s = 0.1f;  // the task period: one filter() per tick
    SafetyJointLimits joint[kMaxJoints];
  };

  // kBadConfig: joints outside 1..kMaxJoints, dt <= 0, an empty range, a non-positive or
  // non-finite limit. The counters start from zero.
  Error configure(const Config& c) {
    configured_ = false;
    if (c.joints < 1 || c.joints > kMaxJoints || !(c.dt_s > 0.0f) || !std::isfinite(c.dt_s)) return Error::kBadConfig;
    typename JointInterpolator<kMaxJoints>::Config ic;
    ic.joints = c.joints;
    ic.dt_s = c.dt_s;
    ic.task_period_s = c.dt_s;
    jerk_reduced_ = 0;
    for (int i = 0; i < c.joints; ++i) {
      const SafetyJointLimits& l = c.joint[i];
      if (!std::isfinite(l.q_min) || !std::isfinite(l.q_max) || !(l.q_min < l.q_max) || !(l.dq_max > 0.0f) ||
          !std::isfinite(l.dq_max) || !(l.ddq_max > 0.0f) || !std::isfinite(l.ddq_max) || !(l.dddq_max >= 0.0f) ||
          !std::isfinite(l.dddq_max))
        return Error::kBadConfig;
      float a = l.ddq_max;
      if (l.dddq_max > 0.0f) {
        const float a_jerk = l.dddq_max * c.dt_s * 0.5f;
        if (a_jerk < a) {
          a = a_jerk;
          ++jerk_reduced_;
        }
      }
      InterpolatorJointLimits& il = ic.joint[i];
      il.q_min = l.q_min;
      il.q_max = l.q_max;
      il.dq_max = l.dq_max;
      il.ddq_max = a;
    }
    interp_ = JointInterpolator<kMaxJoints>(ic);
    if (interp_.config_error() != InterpolatorError::kOk) return Error::kBadConfig;
    config_ = c;
    configured_ = true;
    started_ = false;
    counters_ = SafetyCounters{};
    return Error::kOk;
  }

  // (Re)starts at the measured positions, at rest (clamped into the range). kNonFiniteAction
  // for a non-finite value (nothing changes), kNotConfigured before configure().
  Error reset(const float* q_measured) {
    if (!configured_) return Error::kNotConfigured;
    if (q_measured == nullptr) return Error::kBadConfig;
    if (interp_.reset(q_measured, nullptr) != InterpolatorError::kOk) {
      ++counters_.refused_resets;
      return Error::kNonFiniteAction;
    }
    started_ = true;
    ++counters_.resets;
    return Error::kOk;
  }

  // One task tick: writes joints() commands that satisfy every limit. An action with a
  // non-finite value is refused (kNonFiniteAction, counted) and the command still comes,
  // towards the previous target. kNotConfigured before configure() and reset().
  Error filter(const float* action, float* command) {
    if (!configured_ || !started_) return Error::kNotConfigured;
    if (action == nullptr || command == nullptr) return Error::kBadConfig;
    Error result = Error::kOk;
    const InterpolatorCounters before = interp_.counters();
    if (interp_.set_target(action) == InterpolatorError::kNonFinite) {
      ++counters_.non_finite_actions;
      result = Error::kNonFiniteAction;
    }
    counters_.position_clamped += interp_.counters().clamped_targets - before.clamped_targets;
    JointSetpoint sp[kMaxJoints];
    interp_.step(sp);
    const InterpolatorCounters& after = interp_.counters();
    counters_.velocity_limited += after.velocity_limited_steps - before.velocity_limited_steps;
    counters_.acceleration_limited += after.acceleration_limited_steps - before.acceleration_limited_steps;
    bool reached = true;
    for (int i = 0; i < config_.joints; ++i) {
      command[i] = sp[i].q;
      if (sp[i].q != interp_.target(i)) reached = false;
    }
    if (!reached) ++counters_.not_reached;
    ++counters_.commands;
    return result;
  }

  // A tick without an action: the motion brakes as hard as the limits allow and stops
  // (the target becomes each joint's stopping point). Writes the tick's command and returns
  // true while the filter is still moving; false (nothing written) once at rest on its
  // target, where holding the last command is within every limit.
  bool brake(float* command) {
    if (!configured_ || !started_ || command == nullptr || interp_.settled()) return false;
    interp_.stop();
    JointSetpoint sp[kMaxJoints];
    interp_.step(sp);
    for (int i = 0; i < config_.joints; ++i) command[i] = sp[i].q;
    ++counters_.braking_ticks;
    ++counters_.commands;
    return true;
  }

  int joints() const { return config_.joints; }
  const Config& config() const { return config_; }
  // The acceleration limit the profile uses for joint i: ddq_max, or dddq_max dt / 2 when
  // that is lower (the jerk limit is then what binds).
  float effective_ddq_max(int i) const { return interp_.config().joint[i].ddq_max; }
  int jerk_reduced_joints() const { return jerk_reduced_; }
  const SafetyCounters& counters() const { return counters_; }
  bool started() const { return started_; }

 private:
  Config config_;
  JointInterpolator<kMaxJoints> interp_{typename JointInterpolator<kMaxJoints>::Config{}};
  SafetyCounters counters_;
  int jerk_reduced_ = 0;
  bool configured_ = false;
  bool started_ = false;
};

}  // namespace dc
