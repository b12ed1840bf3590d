// The safety filter (core/include/dreamchunk/safety_filter.hpp): its rules on hand-built
// cases, then the property the issue asks for: 10^6 random and adversarial chunks (steps,
// spikes, NaN, infinity, huge values, alternating extremes, noise) through it at the
// boards' limits (the Panda of SPEC section 6 at its 10 Hz task rate and at the 500 Hz motor
// rate, where its jerk limit binds; the SO-101's calibrated range and the STS3215's speed at
// 30 Hz) give zero commands outside any limit. Runs on every preset.
#include <doctest/doctest.h>

#include <cfloat>
#include <cmath>
#include <cstdint>
#include <limits>

#include "dreamchunk/rng.hpp"
#include "dreamchunk/safety_filter.hpp"
#include "panda/panda_board.hpp"
#include "so101/so101_caps.hpp"

using dc::Error;
using dc::SafetyFilter;

namespace {

constexpr int kJ = 7;
using Filter = SafetyFilter<kJ>;
namespace panda = dc::boards::panda;
namespace so101 = dc::boards::so101;

// The Panda board's own limits (boards/panda/panda_board.hpp, SPEC section 6) for its 7
// joints; the filter here has 7 joints (the width is the board's 8th, checked separately).
Filter::Config panda_arm(float dt) {
  const dc::SafetyFilter<panda::kActionDim>::Config b = panda::safety_config(dt);
  Filter::Config c;
  c.joints = 7;
  c.dt_s = dt;
  for (int i = 0; i < 7; ++i) c.joint[i] = b.joint[i];
  return c;
}

// The SO-101 in the simulation's calibrated range (about +-110 deg on the arm joints, the
// gripper 0..100 deg), the servo's speed and configured acceleration, no jerk limit.
Filter::Config so101_arm() {
  Filter::Config c;
  c.joints = 6;
  c.dt_s = 1.0f / static_cast<float>(so101::kControlHz);
  for (int i = 0; i < 6; ++i) {
    c.joint[i].q_min = i == 5 ? 0.0f : -1.92f;
    c.joint[i].q_max = i == 5 ? 1.75f : 1.92f;
    c.joint[i].dq_max = so101::kServoMaxSpeedRadS;
    c.joint[i].ddq_max = so101::kServoMaxAccelRadS2;
  }
  return c;
}

// Float rounding of the positions (a few ulps of |q| per difference order), no more: the
// profile meets each limit exactly in real arithmetic; a k-th difference of float positions
// carries up to 2^k ulps of |q| (at 500 Hz the jerk limit, 3750 rad/s^3 x (2 ms)^3 = 3e-5 rad,
// is only about 100 ulps of a 2 rad position, so the tolerance shows there: up to 1.03x).
float tol(float q, int order) { return static_cast<float>(4 << order) * FLT_EPSILON * (1.0f + std::fabs(q)); }

struct Checker {
  const Filter::Config& c;
  float q[3][kJ] = {};  // the last three commands (q[0] newest)
  int have = 0;
  long commands = 0, violations = 0;
  float worst_v = 0.0f, worst_a = 0.0f, worst_j = 0.0f;  // the largest |difference| / limit seen

  void start(const float* q0) {
    for (int i = 0; i < c.joints; ++i) q[0][i] = q[1][i] = q[2][i] = q0[i];
    have = 3;  // at rest: the filter starts with velocity and acceleration 0
  }
  void check(const float* cmd) {
    ++commands;
    const float dt = c.dt_s;
    for (int i = 0; i < c.joints; ++i) {
      const dc::SafetyJointLimits& l = c.joint[i];
      const float x = cmd[i];
      bool bad = !std::isfinite(x) || x < l.q_min || x > l.q_max;
      const float d1 = x - q[0][i];
      const float d2 = x - 2.0f * q[0][i] + q[1][i];
      const float d3 = x - 3.0f * q[0][i] + 3.0f * q[1][i] - q[2][i];
      const float v_lim = l.dq_max * dt, a_lim = l.ddq_max * dt * dt;
      if (std::fabs(d1) > v_lim + tol(x, 1)) bad = true;
      if (std::fabs(d2) > a_lim + tol(x, 2)) bad = true;
      worst_v = std::fmax(worst_v, std::fabs(d1) / v_lim);
      worst_a = std::fmax(worst_a, std::fabs(d2) / a_lim);
      if (l.dddq_max > 0.0f) {
        const float j_lim = l.dddq_max * dt * dt * dt;
        if (std::fabs(d3) > j_lim + tol(x, 3)) bad = true;
        worst_j = std::fmax(worst_j, std::fabs(d3) / j_lim);
      }
      violations += bad ? 1 : 0;
    }
    for (int i = 0; i < c.joints; ++i) {
      q[2][i] = q[1][i];
      q[1][i] = q[0][i];
      q[0][i] = cmd[i];
    }
  }
};

// One adversarial action for the tick: the kinds the issue names, and plain noise.
void make_action(dc::Pcg32& rng, const Filter::Config& c, int kind, int tick, const float* last, float* a) {
  const float inf = std::numeric_limits<float>::infinity();
  for (int i = 0; i < c.joints; ++i) {
    const dc::SafetyJointLimits& l = c.joint[i];
    const float span = l.q_max - l.q_min;
    switch (kind) {
      case 0: a[i] = l.q_min - span + 3.0f * span * rng.uniform(); break;            // uniform, far outside too
      case 1: a[i] = (tick / 3) % 2 ? l.q_max + 1.0f : l.q_min - 1.0f; break;        // steps between extremes
      case 2: a[i] = tick % 2 ? l.q_max : l.q_min; break;                           // alternating extremes
      case 3: a[i] = last[i] + (rng.uniform() < 0.2f ? (rng.uniform() < 0.5f ? 1e6f : -1e30f) : 0.0f); break;  // spikes
      case 4: a[i] = rng.uniform() < 0.5f ? 3.0e38f : -3.0e38f; break;               // huge
      case 5: a[i] = last[i] + 0.05f * (rng.uniform() - 0.5f); break;                // noise around the last command
      default: {                                                                      // NaN / infinity sprinkled
        const float u = rng.uniform();
        a[i] = u < 0.1f ? std::numeric_limits<float>::quiet_NaN() : u < 0.15f ? inf : u < 0.2f ? -inf
                                                                                  : l.q_min + span * rng.uniform();
      }
    }
  }
}

struct Run {
  long commands = 0, violations = 0;
  float worst_v = 0, worst_a = 0, worst_j = 0;
};

Run drive(const Filter::Config& c, long chunks, int horizon, std::uint64_t seed) {
  Filter f;
  REQUIRE(f.configure(c) == Error::kOk);
  dc::Pcg32 rng(seed);
  Checker chk{c};
  float q0[kJ], action[kJ], cmd[kJ];
  Run r;
  for (long k = 0; k < chunks; ++k) {
    if (k % 200 == 0) {  // a new episode: the arm wherever it is (sometimes outside the range)
      for (int i = 0; i < c.joints; ++i) {
        const dc::SafetyJointLimits& l = c.joint[i];
        q0[i] = l.q_min - 0.1f + (l.q_max - l.q_min + 0.2f) * rng.uniform();
      }
      REQUIRE(f.reset(q0) == Error::kOk);
      for (int i = 0; i < c.joints; ++i) q0[i] = q0[i] < c.joint[i].q_min ? c.joint[i].q_min : q0[i] > c.joint[i].q_max ? c.joint[i].q_max : q0[i];
      chk.start(q0);
    }
    const int kind = static_cast<int>(rng.next() % 7u);
    for (int t = 0; t < horizon; ++t) {
      make_action(rng, c, kind, t, chk.q[0], action);
      f.filter(action, cmd);
      chk.check(cmd);
    }
  }
  r.commands = chk.commands;
  r.violations = chk.violations;
  r.worst_v = chk.worst_v;
  r.worst_a = chk.worst_a;
  r.worst_j = chk.worst_j;
  return r;
}

}  // namespace

TEST_CASE("safety filter: configuration checks and the jerk-bound acceleration") {
  Filter f;
  Filter::Config c = panda_arm(0.1f);
  REQUIRE(f.configure(c) == Error::kOk);
  // At 10 Hz the acceleration limit implies the jerk limit (2 a / dt <= dddq_max).
  CHECK(f.jerk_reduced_joints() == 0);
  CHECK(f.effective_ddq_max(1) == doctest::Approx(7.5f));
  // At 500 Hz it does not: a = dddq_max dt / 2 where that is lower.
  REQUIRE(f.configure(panda_arm(0.002f)) == Error::kOk);
  CHECK(f.jerk_reduced_joints() == 7);
  CHECK(f.effective_ddq_max(1) == doctest::Approx(3750.0f * 0.002f / 2.0f));
  Filter::Config bad = c;
  bad.joint[2].dq_max = 0.0f;
  CHECK(f.configure(bad) == Error::kBadConfig);
  bad = c;
  bad.joint[0].q_min = bad.joint[0].q_max;
  CHECK(f.configure(bad) == Error::kBadConfig);
  bad = c;
  bad.joint[4].ddq_max = std::numeric_limits<float>::quiet_NaN();
  CHECK(f.configure(bad) == Error::kBadConfig);
  bad = c;
  bad.dt_s = 0.0f;
  CHECK(f.configure(bad) == Error::kBadConfig);
  bad = c;
  bad.joints = 8;
  CHECK(f.configure(bad) == Error::kBadConfig);
  float cmd[kJ];
  const float zero[kJ] = {};
  Filter fresh;
  CHECK(fresh.filter(zero, cmd) == Error::kNotConfigured);
}

TEST_CASE("safety filter: a step is rate limited, arrives without overshoot, NaN is refused and counted") {
  Filter::Config c = panda_arm(0.1f);
  Filter f;
  REQUIRE(f.configure(c) == Error::kOk);
  float q0[kJ] = {0.0f, 0.0f, 0.0f, -1.5f, 0.0f, 1.5f, 0.0f};
  REQUIRE(f.reset(q0) == Error::kOk);
  float target[kJ];
  for (int i = 0; i < kJ; ++i) target[i] = q0[i];
  target[0] = 1.0f;  // a 1 rad step on joint 1
  float cmd[kJ], prev = 0.0f, prev_v = 0.0f;
  int ticks = 0;
  float peak_v = 0.0f;
  for (; ticks < 100; ++ticks) {
    REQUIRE(f.filter(target, cmd) == Error::kOk);
    const float v = (cmd[0] - prev) / c.dt_s;
    CHECK(std::fabs(v) <= c.joint[0].dq_max * 1.0001f);
    CHECK(std::fabs(v - prev_v) / c.dt_s <= c.joint[0].ddq_max * 1.001f);
    CHECK(cmd[0] <= 1.0f);  // never past the target
    peak_v = std::fmax(peak_v, v);
    prev = cmd[0];
    prev_v = v;
    for (int i = 1; i < kJ; ++i) CHECK(cmd[i] == q0[i]);  // the others hold
    if (cmd[0] == 1.0f && v == 0.0f) break;
  }
  CHECK(cmd[0] == 1.0f);
  CHECK(ticks > 5);  // not in one tick: 1 rad at <= 2.175 rad/s and 15 rad/s^2 takes > 0.5 s
  CHECK(peak_v > 1.0f);
  CHECK(f.counters().acceleration_limited > 0);
  CHECK(f.counters().not_reached > 0);
  // A NaN anywhere refuses the whole action: the previous target holds.
  target[0] = 0.5f;
  target[3] = std::numeric_limits<float>::quiet_NaN();
  CHECK(f.filter(target, cmd) == Error::kNonFiniteAction);
  CHECK(f.counters().non_finite_actions == 1);
  CHECK(cmd[0] == 1.0f);
  CHECK(cmd[3] == q0[3]);
  target[3] = std::numeric_limits<float>::infinity();
  CHECK(f.filter(target, cmd) == Error::kNonFiniteAction);
  CHECK(f.counters().non_finite_actions == 2);
  // Out of range: clamped into it (counted per value).
  target[3] = 5.0f;
  REQUIRE(f.filter(target, cmd) == Error::kOk);
  CHECK(f.counters().position_clamped == 1);
  for (int t = 0; t < 100; ++t) f.filter(target, cmd);
  CHECK(cmd[3] == doctest::Approx(panda::kQMax[3] - panda::kLimitMargin));
  CHECK(cmd[0] == doctest::Approx(0.5f));
  // reset refuses a non-finite measurement and keeps going from where it was.
  float bad_q[kJ];
  for (int i = 0; i < kJ; ++i) bad_q[i] = cmd[i];
  bad_q[6] = std::numeric_limits<float>::quiet_NaN();
  CHECK(f.reset(bad_q) == Error::kNonFiniteAction);
  CHECK(f.counters().refused_resets == 1);
}

TEST_CASE("safety filter: 10^6 random and adversarial chunks, zero commands outside any limit") {
  // 10^6 chunks in all (1.4 x 10^7 commands): the Panda at 10 Hz (chunks of 10), the Panda
  // at the 500 Hz motor rate (the jerk limit binds; chunks of 50 sub-steps, one task tick),
  // the SO-101 at 30 Hz (chunks of 10). (About 14 s natively; the
  // Cortex-M7 preset runs it under qemu-system-arm in a few minutes.)
  struct Case {
    const char* name;
    Filter::Config config;
    long chunks;
    int horizon;
    float a_share;  // the acceleration the profile uses / ddq_max (0.5 where the jerk limit binds)
  } cases[] = {{"panda 10 Hz", panda_arm(0.1f), 500000, 10, 1.0f},
               {"panda 500 Hz", panda_arm(0.002f), 100000, 50, 0.5f},
               {"so101 30 Hz", so101_arm(), 400000, 10, 1.0f}};
  long total_chunks = 0;
  for (const Case& k : cases) {
    const Run r = drive(k.config, k.chunks, k.horizon, 0x5afe + static_cast<std::uint64_t>(k.chunks));
    total_chunks += k.chunks;
    MESSAGE(doctest::String(k.name) << ": " << r.commands << " commands, " << r.violations
                   << " outside a limit; largest |difference| / limit: velocity " << r.worst_v << ", acceleration "
                   << r.worst_a << ", jerk " << r.worst_j);
    CHECK(r.violations == 0);
    CHECK(r.worst_v > 0.99f);  // the adversarial chunks do drive it to its limits
    CHECK(r.worst_a > 0.99f * k.a_share);
  }
  CHECK(total_chunks == 1000000);
}
