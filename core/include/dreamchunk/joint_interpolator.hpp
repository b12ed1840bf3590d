// Joint setpoint streaming between task ticks (docs/damiao.md, "The board and the
// interpolator"), and the motion profile of the safety filter (safety_filter.hpp: one
// step per task tick). MIT-mode motors hold only their last command, so a board drives them at
// the motors' rate (500 Hz: 50 sub-steps per 10 Hz task tick) with setpoints that move
// from where the stream is towards the latest task target, never faster than the joint's
// dq_max and never accelerating harder than its ddq_max (SPEC section 6).
//
// The profile, per joint and sub-step (dt), is the discrete-time optimum with those two
// limits: a trapezoid (or a triangle for short moves) in velocity, re-planned at every
// sub-step from the present setpoint (p, v), so a new target continues the motion with
// continuous position and velocity. With the velocity sequence
//     v[k+1] = clamp(v_des, v[k] - a dt, v[k] + a dt),   p[k+1] = p[k] + v[k+1] dt
// (so both the velocity steps and the second differences of p stay within a = ddq_max),
// v_des = sign(e) min(dq_max, v_brake(|e|)) with e = target - p and v_brake(d) the largest
// velocity from which braking by a dt per step stops exactly on the target:
//     d / (a dt^2) = n (n + 1) / 2 + (n + 1) f,   n integer, 0 <= f < 1,  v_brake = a dt (n + f).
// Following v_brake lowers it by exactly a dt per step (n -> n - 1, f unchanged), so a move
// from rest lands exactly on its target (the last step is e / dt) without overshoot, and a
// setpoint that starts inside the joint range never leaves it (targets are clamped into
// it). Joints move independently (each time-optimal; no synchronisation). Jerk is not
// limited: an acceleration can flip sign from one sub-step to the next (Damiao motors
// have no jerk reflex; SPEC's Panda jerk limits are libfranka's).
//
// Header-only, no heap, no exceptions; errors are named values, every rejection is counted.
#pragma once

#include <cmath>
#include <cstdint>

namespace dc {

enum class InterpolatorError : std::uint8_t {
  kOk = 0,
  kBadConfig,    // joint count, dt, or a joint's limits unusable (see config_error())
  kNonFinite,    // a target or a state value is NaN / infinite: refused, the old target holds
  kBadArgument,  // a null pointer
};
constexpr const char* interpolator_error_name(InterpolatorError e) {
  return e == InterpolatorError::kOk            ? "ok"
         : e == InterpolatorError::kBadConfig   ? "bad_config"
         : e == InterpolatorError::kNonFinite   ? "non_finite"
         : e == InterpolatorError::kBadArgument ? "bad_argument"
                                                : "unknown";
}

struct InterpolatorJointLimits {
  float q_min = -1.0f;   // rad: targets are clamped into [q_min, q_max]
  float q_max = 1.0f;
  float dq_max = 1.0f;   // rad/s, > 0
  float ddq_max = 1.0f;  // rad/s^2, > 0
};

// One sub-step's setpoint for one joint: what an MIT command carries (tau_ff is always 0
// here: no dynamics model; the field is there for the command's layout).
struct JointSetpoint {
  float q = 0.0f;    // rad
  float dq = 0.0f;   // rad/s
  float ddq = 0.0f;  // rad/s^2 of this sub-step ((dq - previous dq) / dt)
  float tau_ff = 0.0f;
};

struct InterpolatorCounters {
  std::uint32_t steps = 0;                       // sub-steps produced
  std::uint32_t targets = 0;                     // targets accepted
  std::uint32_t velocity_limited_steps = 0;      // sub-steps in which a joint ran at dq_max
  std::uint32_t acceleration_limited_steps = 0;  // sub-steps in which a joint's velocity change was cut to ddq_max dt
  std::uint32_t clamped_targets = 0;             // target values outside [q_min, q_max] (per value)
  std::uint32_t non_finite_targets = 0;          // refused target vectors (the old target holds)
  std::uint32_t non_finite_states = 0;           // refused reset() calls
  std::uint32_t clamped_states = 0;              // reset() values brought into the range / limits (per value)
  std::uint32_t bad_arguments = 0;
  std::uint32_t resets = 0;
  std::uint32_t stops = 0;
};

template <int kMaxJoints>
class JointInterpolator {
  static_assert(kMaxJoints >= 1, "at least one joint");

 public:
  struct Config {
    int joints = kMaxJoints;
    float dt_s = 0.002f;          // motor period (500 Hz)
    float task_period_s = 0.1f;   // task tick (10 Hz): only for sub_steps_per_tick()
    InterpolatorJointLimits joint[kMaxJoints];
  };

  explicit JointInterpolator(const Config& config) : config_(config) {
    config_error_ = validate(config_);
    for (int i = 0; i < kMaxJoints; ++i) {
      const InterpolatorJointLimits& l = config_.joint[i];
      const float mid = 0.5f * (l.q_min + l.q_max);
      p_[i] = mid;
      target_[i] = mid;
      out_[i] = JointSetpoint{};
      out_[i].q = mid;
    }
  }

  InterpolatorError config_error() const { return config_error_; }
  const Config& config() const { return config_; }
  int joints() const { return config_.joints; }
  float dt_s() const { return config_.dt_s; }
  // round(task_period / dt): 50 at 500 Hz and 10 Hz.
  int sub_steps_per_tick() const {
    return config_.dt_s > 0.0f ? static_cast<int>(config_.task_period_s / config_.dt_s + 0.5f) : 0;
  }
  bool started() const { return started_; }

  // (Re)starts the stream at a measured state: setpoint = q clamped into the range,
  // velocity = dq clamped into +-dq_max and to what can still stop inside the range
  // (dq == nullptr: at rest); the target is the setpoint (hold). A non-finite value
  // refuses the whole call (kNonFinite, nothing changes).
  InterpolatorError reset(const float* q, const float* dq) {
    if (config_error_ != InterpolatorError::kOk) return config_error_;
    if (q == nullptr) return refuse_argument();
    for (int i = 0; i < config_.joints; ++i) {
      if (!std::isfinite(q[i]) || (dq != nullptr && !std::isfinite(dq[i]))) {
        ++counters_.non_finite_states;
        return InterpolatorError::kNonFinite;
      }
    }
    const float dt = config_.dt_s;
    for (int i = 0; i < config_.joints; ++i) {
      const InterpolatorJointLimits& l = config_.joint[i];
      float p = q[i];
      if (p < l.q_min || p > l.q_max) {
        ++counters_.clamped_states;
        p = p < l.q_min ? l.q_min : l.q_max;
      }
      float v = dq != nullptr ? dq[i] : 0.0f;
      const float v_up = fmin_(l.dq_max, brake_velocity(l.q_max - p, l.ddq_max, dt));
      const float v_down = fmin_(l.dq_max, brake_velocity(p - l.q_min, l.ddq_max, dt));
      if (v > v_up || v < -v_down) {
        ++counters_.clamped_states;
        v = v > v_up ? v_up : -v_down;
      }
      p_[i] = p;
      v_[i] = v;
      target_[i] = p;
      out_[i].q = p;
      out_[i].dq = v;
      out_[i].ddq = 0.0f;
      out_[i].tau_ff = 0.0f;
    }
    started_ = true;
    ++counters_.resets;
    return InterpolatorError::kOk;
  }

  // A new target for every joint (rad), clamped into each joint's range (counted per
  // value). Any non-finite value refuses the whole vector: the old target holds.
  InterpolatorError set_target(const float* q_target) {
    if (config_error_ != InterpolatorError::kOk) return config_error_;
    if (q_target == nullptr) return refuse_argument();
    for (int i = 0; i < config_.joints; ++i) {
      if (!std::isfinite(q_target[i])) {
        ++counters_.non_finite_targets;
        return InterpolatorError::kNonFinite;
      }
    }
    for (int i = 0; i < config_.joints; ++i) {
      const InterpolatorJointLimits& l = config_.joint[i];
      float t = q_target[i];
      if (t < l.q_min || t > l.q_max) {
        ++counters_.clamped_targets;
        t = t < l.q_min ? l.q_min : l.q_max;
      }
      target_[i] = t;
    }
    ++counters_.targets;
    return InterpolatorError::kOk;
  }

  // Brake as hard as ddq_max allows and stay where the motion stops: the target becomes
  // each joint's stopping point (inside the range).
  void stop() {
    const float dt = config_.dt_s;
    for (int i = 0; i < config_.joints; ++i) {
      const InterpolatorJointLimits& l = config_.joint[i];
      const float v = v_[i];
      const float s = v > 0.0f ? 1.0f : -1.0f;
      float t = p_[i] + s * stopping_distance(v < 0.0f ? -v : v, l.ddq_max, dt);
      t = t < l.q_min ? l.q_min : t > l.q_max ? l.q_max : t;
      target_[i] = t;
    }
    ++counters_.stops;
  }

  // One sub-step: advances every joint by dt and writes joints() setpoints to out (if not
  // null). Before reset() (or with a bad configuration) nothing moves: false.
  bool step(JointSetpoint* out) {
    if (!started_ || config_error_ != InterpolatorError::kOk) return false;
    const float dt = config_.dt_s;
    bool vel_limited = false;
    bool acc_limited = false;
    for (int i = 0; i < config_.joints; ++i) {
      const InterpolatorJointLimits& l = config_.joint[i];
      const float e = target_[i] - p_[i];
      const float d = e < 0.0f ? -e : e;
      const float s = e < 0.0f ? -1.0f : 1.0f;
      const float vb = brake_velocity(d, l.ddq_max, dt);
      const bool cruise = vb > l.dq_max;
      const float v_des = s * (cruise ? l.dq_max : vb);
      const float dv = l.ddq_max * dt;
      const float v = v_[i];
      float vn = v_des;
      if (vn > v + dv) vn = v + dv;
      if (vn < v - dv) vn = v - dv;
      const bool limited = vn != v_des;
      if (limited) acc_limited = true;
      if (!limited && cruise) vel_limited = true;
      float p = p_[i] + vn * dt;
      // The landing step (v_brake = e / dt): exactly on the target, no rounding residue.
      if (!limited && !cruise && vb <= dv) p = target_[i];
      // Rounding only (the profile itself never leaves the range).
      p = p < l.q_min ? l.q_min : p > l.q_max ? l.q_max : p;
      out_[i].ddq = (vn - v) / dt;
      out_[i].q = p;
      out_[i].dq = vn;
      out_[i].tau_ff = 0.0f;
      p_[i] = p;
      v_[i] = vn;
      if (out != nullptr) out[i] = out_[i];
    }
    ++counters_.steps;
    if (vel_limited) ++counters_.velocity_limited_steps;
    if (acc_limited) ++counters_.acceleration_limited_steps;
    return true;
  }

  // Every joint on its target and at rest.
  bool settled() const {
    for (int i = 0; i < config_.joints; ++i)
      if (p_[i] != target_[i] || v_[i] != 0.0f) return false;
    return true;
  }

  const JointSetpoint& setpoint(int i) const { return out_[i]; }
  float target(int i) const { return target_[i]; }
  const InterpolatorCounters& counters() const { return counters_; }

  // The largest velocity (>= 0) from which braking by a dt per sub-step stops exactly after
  // distance d (>= 0); the last step covers the remainder (e / dt when n == 0).
  static float brake_velocity(float d, float a, float dt) {
    if (!(d > 0.0f)) return 0.0f;
    const float adt2 = a * dt * dt;
    const float x = d / adt2;
    float n = std::floor((std::sqrt(1.0f + 8.0f * x) - 1.0f) * 0.5f);
    if (n < 0.0f) n = 0.0f;
    // Float guard: n (n + 1) / 2 <= x < (n + 1)(n + 2) / 2.
    while (n > 0.0f && n * (n + 1.0f) * 0.5f > x) n -= 1.0f;
    while ((n + 1.0f) * (n + 2.0f) * 0.5f <= x) n += 1.0f;
    float f = (x - n * (n + 1.0f) * 0.5f) / (n + 1.0f);
    f = f < 0.0f ? 0.0f : f > 1.0f ? 1.0f : f;
    return a * dt * (n + f);
  }
  // How far the stream still travels from speed v (>= 0) braking by a dt per sub-step
  // (the velocities v - a dt, v - 2 a dt, ... while positive).
  static float stopping_distance(float v, float a, float dt) {
    if (!(v > 0.0f)) return 0.0f;
    const float m = v / (a * dt);
    const float n = std::floor(m);
    const float f = m - n;
    return a * dt * dt * (n * f + n * (n - 1.0f) * 0.5f);
  }
  // Continuous-time optimum of a rest-to-rest move of distance d (the figure the discrete
  // profile meets within a few sub-steps): d / v + v / a when the move reaches v, else
  // 2 sqrt(d / a).
  static float min_move_time(float d, float v, float a) {
    if (!(d > 0.0f)) return 0.0f;
    return d >= v * v / a ? d / v + v / a : 2.0f * std::sqrt(d / a);
  }

 private:
  static float fmin_(float a, float b) { return a < b ? a : b; }

  static InterpolatorError validate(const Config& c) {
    if (c.joints < 1 || c.joints > kMaxJoints) return InterpolatorError::kBadConfig;
    if (!(c.dt_s > 0.0f) || !(c.dt_s < 1.0f) || !(c.task_period_s > 0.0f)) return InterpolatorError::kBadConfig;
    for (int i = 0; i < c.joints; ++i) {
      const InterpolatorJointLimits& l = c.joint[i];
      if (!std::isfinite(l.q_min) || !std::isfinite(l.q_max) || !(l.q_min <= l.q_max)) return InterpolatorError::kBadConfig;
      if (!(l.dq_max > 0.0f) || !(l.ddq_max > 0.0f) || !std::isfinite(l.dq_max) || !std::isfinite(l.ddq_max))
        return InterpolatorError::kBadConfig;
    }
    return InterpolatorError::kOk;
  }
  InterpolatorError refuse_argument() {
    ++counters_.bad_arguments;
    return InterpolatorError::kBadArgument;
  }

  Config config_;
  InterpolatorError config_error_ = InterpolatorError::kOk;
  InterpolatorCounters counters_;
  bool started_ = false;
  float p_[kMaxJoints] = {};
  float v_[kMaxJoints] = {};
  float target_[kMaxJoints] = {};
  JointSetpoint out_[kMaxJoints];
};

}  // namespace dc
