// Panda arm simulation: the MJCF model (kinematics, inertia, limits, includability), the
// 1 kHz joint impedance controller with its 10 Hz motion generator, and every reflex.
#include <doctest/doctest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <random>
#include <string>

#include <unistd.h>

#include "panda/panda_arm.hpp"

namespace {

using dc::sim::JointMotionGenerator;
using dc::sim::kPandaJoints;
using dc::sim::kPandaLimits;
using dc::sim::MotionGeneratorConfig;
using dc::sim::MotionLimits;
using dc::sim::PandaArm;
using dc::sim::PandaArmConfig;
using dc::sim::PandaJoints;
using dc::sim::Reflex;
using dc::sim::ReflexSet;

constexpr double kPi = 3.14159265358979323846;
// libfranka's usual start pose ("ready").
const PandaJoints kReady = {{0.0, -kPi / 4, 0.0, -3 * kPi / 4, 0.0, kPi / 2, kPi / 4}};

struct Sim {
  explicit Sim(const std::string& file = std::string(DC_MODELS_DIR) + "/panda.xml") {
    char err[1000] = "";
    m = mj_loadXML(file.c_str(), nullptr, err, sizeof err);
    if (m == nullptr) std::printf("mj_loadXML(%s): %s\n", file.c_str(), err);
    REQUIRE(m != nullptr);
    // Without exceptions a failed REQUIRE only reports; nothing below can run without a model.
    if (m == nullptr) std::abort();
    d = mj_makeData(m);
  }
  ~Sim() {
    mj_deleteData(d);
    mj_deleteModel(m);
  }
  Sim(const Sim&) = delete;
  Sim& operator=(const Sim&) = delete;
  mjModel* m = nullptr;
  mjData* d = nullptr;
};

int ticks(double seconds) { return static_cast<int>(std::lround(seconds * 1000.0)); }

// Runs n ticks; every 100 ticks (10 Hz) asks `target` for the next command.
void run(PandaArm& arm, mjData* d, int n, const std::function<bool(int, PandaJoints&)>& target = {}) {
  for (int k = 0; k < n; ++k) {
    PandaJoints q;
    if (target && k % 100 == 0 && target(k, q)) arm.set_target(q);
    arm.step(d);
  }
}

double max_abs_dq(const mjData* d, const PandaArm& arm) {
  double v = 0.0;
  for (int i = 0; i < kPandaJoints; ++i) v = std::max(v, std::fabs(d->qvel[arm.dof_adr(i)]));
  return v;
}

// Runs until the first reflex latches (at most n ticks); returns the tick or -1.
int run_until_reflex(PandaArm& arm, mjData* d, int n, const std::function<void(int)>& before_tick = {}) {
  for (int k = 0; k < n; ++k) {
    if (before_tick) before_tick(k);
    arm.step(d);
    if (arm.in_reflex()) return k;
  }
  return -1;
}

// After a reflex: the arm comes to rest within 0.5 s (brakes engaged) and then stays put
// although 10 Hz targets 0.5 rad away keep arriving.
void check_stops(PandaArm& arm, mjData* d) {
  PandaJoints away = arm.state().q;
  away[0] += 0.5;
  arm.set_target(away);
  run(arm, d, ticks(0.5));
  CHECK(max_abs_dq(d, arm) < 2e-3);
  CHECK(arm.state().brakes_engaged);
  PandaJoints rest;
  for (int i = 0; i < kPandaJoints; ++i) rest[i] = d->qpos[arm.qpos_adr(i)];
  run(arm, d, ticks(0.5), [&](int, PandaJoints& q) { q = away; return true; });
  double moved = 0;
  for (int i = 0; i < kPandaJoints; ++i) moved = std::max(moved, std::fabs(d->qpos[arm.qpos_adr(i)] - rest[i]));
  CHECK(moved < 1e-3);
  CHECK(max_abs_dq(d, arm) < 1e-3);
  CHECK(arm.in_reflex());
}

// Independent forward kinematics from Franka's modified DH table, flange and hand TCP.
void dh_fk(const PandaJoints& q, double pos[3], double rot[9]) {
  const double a[8] = {0, 0, 0, 0.0825, -0.0825, 0, 0.088, 0};
  const double dd[8] = {0.333, 0, 0.316, 0, 0.384, 0, 0, 0.107};
  const double al[8] = {0, -kPi / 2, kPi / 2, kPi / 2, -kPi / 2, kPi / 2, kPi / 2, 0};
  double T[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  auto mul = [&](const double B[16]) {
    double R[16];
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) {
        R[4 * r + c] = 0;
        for (int k = 0; k < 4; ++k) R[4 * r + c] += T[4 * r + k] * B[4 * k + c];
      }
    std::memcpy(T, R, sizeof R);
  };
  for (int i = 0; i < 8; ++i) {
    const double th = i < 7 ? q[i] : 0.0;
    const double ct = std::cos(th), st = std::sin(th), ca = std::cos(al[i]), sa = std::sin(al[i]);
    // RotX(alpha) TransX(a) RotZ(theta) TransZ(d)
    const double A[16] = {ct, -st, 0, a[i], st * ca, ct * ca, -sa, -sa * dd[i],
                          st * sa, ct * sa, ca, ca * dd[i], 0, 0, 0, 1};
    mul(A);
  }
  // F_T_EE of the Franka Hand: RotZ(-pi/4), 0.1034 m along z.
  const double c = std::cos(-kPi / 4), s = std::sin(-kPi / 4);
  const double E[16] = {c, -s, 0, 0, s, c, 0, 0, 0, 0, 1, 0.1034, 0, 0, 0, 1};
  mul(E);
  for (int r = 0; r < 3; ++r) {
    pos[r] = T[4 * r + 3];
    for (int k = 0; k < 3; ++k) rot[3 * r + k] = T[4 * r + k];
  }
}

// Finite-difference check of a commanded trajectory against limits.
struct DiffCheck {
  PandaJoints q{}, dq{}, ddq{};
  double worst_v = 0, worst_a = 0, worst_j = 0;  // max ratio to the limit
  void start(const PandaJoints& q0) { q = q0; dq.fill(0); ddq.fill(0); }
  void add(const PandaJoints& qn, const MotionLimits& lim) {
    for (int i = 0; i < kPandaJoints; ++i) {
      const double v = (qn[i] - q[i]) / 1e-3, a = (v - dq[i]) / 1e-3, j = (a - ddq[i]) / 1e-3;
      worst_v = std::max(worst_v, std::fabs(v) / lim.dq[i]);
      worst_a = std::max(worst_a, std::fabs(a) / lim.ddq[i]);
      worst_j = std::max(worst_j, std::fabs(j) / lim.dddq[i]);
      q[i] = qn[i]; dq[i] = v; ddq[i] = a;
    }
  }
};

}  // namespace

// ---------------------------------------------------------------------------------------
// Model
// ---------------------------------------------------------------------------------------
TEST_CASE("model: 7 hinge joints with the SPEC ranges, torque motors limited to tau_max, 1 kHz") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE_MESSAGE(arm.ok(), arm.error());
  CHECK(sim.m->opt.timestep == doctest::Approx(0.001));
  for (int i = 0; i < kPandaJoints; ++i) {
    char name[16];
    std::snprintf(name, sizeof name, "joint%d", i + 1);
    const int j = mj_name2id(sim.m, mjOBJ_JOINT, name);
    REQUIRE(j >= 0);
    CHECK(sim.m->jnt_type[j] == mjJNT_HINGE);
    CHECK(sim.m->jnt_limited[j] == 1);
    CHECK(sim.m->jnt_range[2 * j] == doctest::Approx(kPandaLimits.q_min[i]).epsilon(1e-12));
    CHECK(sim.m->jnt_range[2 * j + 1] == doctest::Approx(kPandaLimits.q_max[i]).epsilon(1e-12));
    const int a = arm.actuator_id(i);
    CHECK(sim.m->actuator_ctrllimited[a] == 1);
    CHECK(sim.m->actuator_ctrlrange[2 * a] == doctest::Approx(-kPandaLimits.tau_max[i]));
    CHECK(sim.m->actuator_ctrlrange[2 * a + 1] == doctest::Approx(kPandaLimits.tau_max[i]));
    CHECK(sim.m->actuator_gear[6 * a] == doctest::Approx(1.0));
  }
  CHECK(arm.ee_site_id() >= 0);
  CHECK(arm.gripper_actuator_id() >= 0);
  // Two slide fingers driven by one position actuator with a 70 N force limit.
  const int g = arm.gripper_actuator_id();
  CHECK(sim.m->actuator_forcelimited[g] == 1);
  CHECK(sim.m->actuator_forcerange[2 * g + 1] == doctest::Approx(70.0));
  CHECK(sim.m->nq == 9);
  CHECK(sim.m->nu == 8);
}

TEST_CASE("model: site ee follows Franka's DH table plus the hand's F_T_EE") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  std::mt19937 rng(7);
  for (int n = 0; n < 50; ++n) {
    PandaJoints q;
    for (int i = 0; i < kPandaJoints; ++i) {
      std::uniform_real_distribution<double> u(kPandaLimits.q_min[i], kPandaLimits.q_max[i]);
      q[i] = n == 0 ? 0.0 : u(rng);
    }
    for (int i = 0; i < kPandaJoints; ++i) sim.d->qpos[arm.qpos_adr(i)] = q[i];
    mj_kinematics(sim.m, sim.d);
    double pos[3], rot[9];
    dh_fk(q, pos, rot);
    const int s = arm.ee_site_id();
    for (int k = 0; k < 3; ++k) CHECK(std::fabs(sim.d->site_xpos[3 * s + k] - pos[k]) < 1e-9);
    for (int k = 0; k < 9; ++k) CHECK(std::fabs(sim.d->site_xmat[9 * s + k] - rot[k]) < 1e-7);
  }
  // Known values: q = 0 puts the flange at (0.088, 0, 0.926); the ready pose puts the
  // hand's TCP at (0.307, 0, 0.487), the O_T_EE libfranka reports there.
  arm.reset(sim.d, PandaJoints{});
  CHECK(std::fabs(arm.ee_position()[0] - 0.088) < 1e-12);
  CHECK(std::fabs(arm.ee_position()[2] - (0.926 - 0.1034)) < 1e-12);
  arm.reset(sim.d, kReady);
  CHECK(std::fabs(arm.ee_position()[0] - 0.3069) < 1e-4);
  CHECK(std::fabs(arm.ee_position()[1]) < 1e-9);
  CHECK(std::fabs(arm.ee_position()[2] - 0.4869) < 1e-4);
}

TEST_CASE("model: link masses are Gaz et al.'s, the hand is libfranka's 0.73 kg default load") {
  Sim sim;
  const double gaz[7] = {4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522};
  for (int i = 0; i < 7; ++i) {
    char name[16];
    std::snprintf(name, sizeof name, "link%d", i + 1);
    const int b = mj_name2id(sim.m, mjOBJ_BODY, name);
    REQUIRE(b >= 0);
    CHECK(sim.m->body_mass[b] == doctest::Approx(gaz[i]));
  }
  const double hand = sim.m->body_mass[mj_name2id(sim.m, mjOBJ_BODY, "hand")] +
                      sim.m->body_mass[mj_name2id(sim.m, mjOBJ_BODY, "left_finger")] +
                      sim.m->body_mass[mj_name2id(sim.m, mjOBJ_BODY, "right_finger")];
  CHECK(hand == doctest::Approx(0.73));
  // Gaz friction: zero at rest, odd-ish and bounded by phi1.
  for (int i = 0; i < kPandaJoints; ++i) {
    CHECK(std::fabs(dc::sim::gaz_friction_torque(i, 0.0)) < 1e-15);
    CHECK(dc::sim::gaz_friction_torque(i, 1.0) > 0.0);
    CHECK(dc::sim::gaz_friction_torque(i, -1.0) < 0.0);
  }
  CHECK(dc::sim::gaz_friction_torque(3, 10.0) == doctest::Approx(1.2794 - 1.2794 / (1 + std::exp(-5.5903 * 0.036194))).epsilon(1e-6));
}

TEST_CASE("model: a model compiled in degrees is refused") {
  Sim sim;
  mjModel* m = mj_copyModel(nullptr, sim.m);
  m->jnt_range[2 * mj_name2id(m, mjOBJ_JOINT, "joint4")] *= 180.0 / kPi;
  PandaArm arm(m);
  CHECK_FALSE(arm.ok());
  MESSAGE(arm.error());
  mj_deleteModel(m);
}

// ---------------------------------------------------------------------------------------
// Motion generator alone
// ---------------------------------------------------------------------------------------
TEST_CASE("motion generator: random 10 Hz targets never break its limits and are reached") {
  MotionGeneratorConfig cfg;
  JointMotionGenerator gen(cfg);
  gen.reset(kReady);
  DiffCheck diff;
  diff.start(kReady);
  std::mt19937 rng(3);
  PandaJoints target = kReady;
  for (int k = 0; k < ticks(20.0); ++k) {
    if (k % 100 == 0 && k < ticks(18.0)) {
      for (int i = 0; i < kPandaJoints; ++i) {
        // inside the range with a 0.05 rad margin; 30 % of the time a huge jump
        std::uniform_real_distribution<double> u(kPandaLimits.q_min[i] + 0.05, kPandaLimits.q_max[i] - 0.05);
        std::uniform_real_distribution<double> small(-0.1, 0.1);
        target[i] = (rng() % 10 < 3) ? u(rng) : std::clamp(target[i] + small(rng), kPandaLimits.q_min[i] + 0.05, kPandaLimits.q_max[i] - 0.05);
      }
      gen.set_target(target);
    }
    gen.step(1e-3);
    diff.add(gen.q(), cfg.limits);
    for (int i = 0; i < kPandaJoints; ++i) {
      REQUIRE(gen.q()[i] >= kPandaLimits.q_min[i]);
      REQUIRE(gen.q()[i] <= kPandaLimits.q_max[i]);
    }
  }
  MESSAGE("worst v/a/j ratio to the generator limits: " << diff.worst_v << " " << diff.worst_a << " " << diff.worst_j);
  CHECK(diff.worst_v <= 1.0 + 1e-9);
  CHECK(diff.worst_a <= 1.0 + 1e-6);
  CHECK(diff.worst_j <= 1.0 + 1e-3);
  for (int i = 0; i < kPandaJoints; ++i) CHECK(std::fabs(gen.q()[i] - target[i]) < 1e-6);
}

TEST_CASE("motion generator: a target at the joint limit is approached without overshoot") {
  JointMotionGenerator gen;
  PandaJoints q0 = kReady;
  q0[3] = -2.9;  // joint 4 far from its upper limit
  gen.reset(q0);
  PandaJoints t = q0;
  t[3] = kPandaLimits.q_max[3] - 1e-4;
  gen.set_target(t);
  double highest = -10;
  for (int k = 0; k < ticks(4.0); ++k) {
    gen.step(1e-3);
    highest = std::max(highest, gen.q()[3]);
  }
  CHECK(highest <= t[3] + 1e-9);
  CHECK(std::fabs(gen.q()[3] - t[3]) < 1e-9);
}

// ---------------------------------------------------------------------------------------
// Controller
// ---------------------------------------------------------------------------------------
TEST_CASE("arm: holds a pose under gravity") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  PandaJoints q0 = {{0.3, 0.6, -0.2, -1.2, 0.3, 1.9, 0.5}};  // stretched forward: large gravity load
  arm.reset(sim.d, q0);
  arm.set_target(q0);
  run(arm, sim.d, ticks(2.0));
  double err = 0;
  for (int i = 0; i < kPandaJoints; ++i) err = std::max(err, std::fabs(arm.q()[i] - q0[i]));
  MESSAGE("steady-state error " << err << " rad, joint 2 torque " << arm.state().tau_cmd[1] << " N m");
  CHECK(err < 1e-4);
  CHECK(max_abs_dq(sim.d, arm) < 1e-4);
  CHECK(std::fabs(arm.state().tau_cmd[1]) > 10.0);  // gravity really is carried by the motors
  CHECK_FALSE(arm.in_reflex());
}

TEST_CASE("arm: tracks a 10 Hz target sequence") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  arm.reset(sim.d, kReady);
  const double amp[7] = {0.4, 0.3, 0.4, 0.3, 0.5, 0.4, 0.6};
  auto target_at = [&](double t, PandaJoints& q) {
    for (int i = 0; i < kPandaJoints; ++i) q[i] = kReady[i] + amp[i] * std::sin(2 * kPi * 0.5 * t + i);
    for (int i = 0; i < kPandaJoints; ++i) q[i] -= amp[i] * std::sin(static_cast<double>(i));  // start at kReady
  };
  DiffCheck diff;
  diff.start(kReady);
  double worst_track = 0, worst_cmd = 0;
  PandaJoints last{};
  for (int k = 0; k < ticks(4.0); ++k) {
    if (k % 100 == 0 && k <= ticks(3.0)) {
      target_at(k * 1e-3, last);
      arm.set_target(last);
    }
    arm.step(sim.d);
    diff.add(arm.state().q_d, MotionLimits::spec());
    const double t = k * 1e-3;
    if (t > 0.5 && t < 3.0) {
      // The reference is the target stream delayed by one period (linear ramps).
      PandaJoints expect;
      target_at(t - 0.1, expect);
      for (int i = 0; i < kPandaJoints; ++i) {
        worst_track = std::max(worst_track, std::fabs(arm.q()[i] - expect[i]));
        worst_cmd = std::max(worst_cmd, std::fabs(arm.q()[i] - arm.state().q_d[i]));
      }
    }
  }
  MESSAGE("max |q - delayed targets| " << worst_track << " rad, max |q - q_d| " << worst_cmd
          << " rad; command v/a/j ratio to SPEC " << diff.worst_v << " " << diff.worst_a << " " << diff.worst_j);
  CHECK(worst_track < 0.03);
  CHECK(worst_cmd < 5e-3);
  CHECK(diff.worst_v < 1.0);
  CHECK(diff.worst_a < 1.0);
  CHECK(diff.worst_j < 1.0);
  CHECK_FALSE(arm.in_reflex());
  // The last target is held exactly.
  for (int i = 0; i < kPandaJoints; ++i) CHECK(std::fabs(arm.q()[i] - last[i]) < 1e-3);
}

TEST_CASE("arm: the gripper opens and closes; width is q_finger1 + q_finger2") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  arm.reset(sim.d, kReady, 0.08);
  CHECK(std::fabs(arm.gripper_width() - 0.08) < 1e-12);
  arm.set_target(kReady);
  arm.set_gripper_width(0.0);
  int closed_at = -1;
  for (int k = 0; k < ticks(2.0); ++k) {
    arm.step(sim.d);
    if (closed_at < 0 && arm.state().gripper_width < 1e-3) closed_at = k;
  }
  MESSAGE("closed from 0.08 m to < 1 mm in " << closed_at << " ms");
  CHECK(closed_at > 300);  // a geared hand, not an instant servo
  CHECK(closed_at < 1500);
  CHECK(arm.state().gripper_width < 1e-4);
  arm.set_gripper_width(0.05);
  run(arm, sim.d, ticks(1.5));
  CHECK(std::fabs(arm.state().gripper_width - 0.05) < 1e-3);
  const int f1 = mj_name2id(sim.m, mjOBJ_JOINT, "finger_joint1"), f2 = mj_name2id(sim.m, mjOBJ_JOINT, "finger_joint2");
  CHECK(std::fabs(sim.d->qpos[sim.m->jnt_qposadr[f1]] - sim.d->qpos[sim.m->jnt_qposadr[f2]]) < 1e-3);
  CHECK_FALSE(arm.in_reflex());
}

TEST_CASE("arm: a nominal random 10 Hz motion fires no reflex") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  arm.reset(sim.d, kReady);
  std::mt19937 rng(11);
  PandaJoints t = kReady;
  run(arm, sim.d, ticks(10.0), [&](int, PandaJoints& q) {
    for (int i = 0; i < kPandaJoints; ++i) {
      std::uniform_real_distribution<double> u(-0.15, 0.15);  // up to 1.5 rad/s per joint
      t[i] = std::clamp(t[i] + u(rng), kPandaLimits.q_min[i] + 0.1, kPandaLimits.q_max[i] - 0.1);
    }
    q = t;
    return true;
  });
  MESSAGE("reflex after 10 s of random motion: " << arm.reflex().to_string());
  CHECK_FALSE(arm.in_reflex());
}

// ---------------------------------------------------------------------------------------
// Reflexes
// ---------------------------------------------------------------------------------------
TEST_CASE("reflex: a target outside the joint range -> joint_motion_generator_position_limits_violation") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  arm.reset(sim.d, kReady);
  PandaJoints t = kReady;
  t[3] = 0.3;  // joint 4 upper limit is -0.0698
  arm.set_target(t);
  double highest = -10;
  const int k = run_until_reflex(arm, sim.d, ticks(5.0), [&](int) { highest = std::max(highest, sim.d->qpos[arm.qpos_adr(3)]); });
  MESSAGE("fired after " << k << " ms: " << arm.reflex().to_string() << ", refused q4_c "
          << arm.generator().q()[3] << ", measured q4 " << arm.reflex_state().q[3]);
  CHECK(arm.generator().q()[3] > kPandaLimits.q_max[3]);
  REQUIRE(k > 0);
  CHECK(arm.reflex() == ReflexSet(static_cast<std::uint32_t>(Reflex::kJointMotionGeneratorPositionLimitsViolation)));
  CHECK(arm.reflex_count(Reflex::kJointMotionGeneratorPositionLimitsViolation) == 1);
  check_stops(arm, sim.d);
  for (int i = 0; i < 200; ++i) highest = std::max(highest, sim.d->qpos[arm.qpos_adr(3)]);
  CHECK(highest < kPandaLimits.q_max[3]);  // the measured joint never crossed its limit
  // libfranka's automaticErrorRecovery: moving again works.
  arm.recover(sim.d);
  CHECK_FALSE(arm.in_reflex());
  arm.set_target(kReady);
  run(arm, sim.d, ticks(3.0));
  CHECK_FALSE(arm.in_reflex());
  CHECK(std::fabs(arm.q()[3] - kReady[3]) < 1e-3);
  CHECK(arm.reflex_count(Reflex::kJointMotionGeneratorPositionLimitsViolation) == 1);
}

TEST_CASE("reflex: with rate limiting, a huge target step fires nothing and stays inside SPEC") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  arm.reset(sim.d, kReady);
  PandaJoints t = {{2.0, 1.0, -2.0, -0.5, 2.0, 3.0, -2.0}};
  arm.set_target(t);
  DiffCheck diff;
  diff.start(kReady);
  for (int k = 0; k < ticks(4.0); ++k) {
    arm.step(sim.d);
    diff.add(arm.state().q_d, MotionLimits::spec());
  }
  MESSAGE("command v/a/j ratio to SPEC " << diff.worst_v << " " << diff.worst_a << " " << diff.worst_j
          << ", reflex " << arm.reflex().to_string());
  CHECK_FALSE(arm.in_reflex());
  CHECK(diff.worst_v <= 0.9 + 1e-9);
  CHECK(diff.worst_a <= 0.9 + 1e-6);
  CHECK(diff.worst_j <= 0.9 + 1e-3);
  for (int i = 0; i < kPandaJoints; ++i) CHECK(std::fabs(arm.q()[i] - t[i]) < 1e-3);
}

TEST_CASE("reflex: without rate limiting, the raw 10 Hz ramps are velocity/acceleration discontinuities") {
  Sim sim;
  PandaArmConfig cfg;
  cfg.generator.rate_limiting = false;
  PandaArm arm(sim.m, cfg);
  REQUIRE(arm.ok());
  arm.reset(sim.d, kReady);
  PandaJoints t = kReady;
  t[0] += 0.05;  // a modest step: 0.5 rad/s, but starting in one millisecond
  arm.set_target(t);
  const int k = run_until_reflex(arm, sim.d, 100);
  MESSAGE("fired after " << k << " ms: " << arm.reflex().to_string());
  CHECK(k == 0);
  CHECK(arm.reflex().has(Reflex::kJointMotionGeneratorVelocityDiscontinuity));
  CHECK(arm.reflex().has(Reflex::kJointMotionGeneratorAccelerationDiscontinuity));
  CHECK_FALSE(arm.reflex().has(Reflex::kJointMotionGeneratorVelocityLimitsViolation));
  check_stops(arm, sim.d);
}

TEST_CASE("reflex: a generator allowed above dq_max -> joint_motion_generator_velocity_limits_violation") {
  Sim sim;
  PandaArmConfig cfg;
  cfg.generator.limits.dq = MotionLimits::spec(2.0).dq;
  PandaArm arm(sim.m, cfg);
  REQUIRE(arm.ok());
  PandaJoints q0 = kReady;
  q0[0] = -2.0;
  arm.reset(sim.d, q0);
  PandaJoints t = q0;
  t[0] = 2.0;
  arm.set_target(t);
  const int k = run_until_reflex(arm, sim.d, ticks(3.0));
  MESSAGE("fired after " << k << " ms: " << arm.reflex().to_string() << ", refused command dq1_c "
          << arm.generator().dq()[0] << ", measured dq1 " << arm.reflex_state().dq[0]);
  CHECK(arm.generator().dq()[0] > kPandaLimits.dq_max[0]);
  CHECK(arm.reflex_state().dq[0] < kPandaLimits.dq_max[0]);
  REQUIRE(k > 0);
  CHECK(arm.reflex() == ReflexSet(static_cast<std::uint32_t>(Reflex::kJointMotionGeneratorVelocityLimitsViolation)));
  check_stops(arm, sim.d);
}

TEST_CASE("reflex: a generator allowed above ddq_max -> joint_motion_generator_velocity_discontinuity") {
  Sim sim;
  PandaArmConfig cfg;
  cfg.generator.limits.ddq = MotionLimits::spec(2.0).ddq;
  PandaArm arm(sim.m, cfg);
  REQUIRE(arm.ok());
  arm.reset(sim.d, kReady);
  PandaJoints t = kReady;
  t[1] += 1.0;
  arm.set_target(t);
  const int k = run_until_reflex(arm, sim.d, ticks(3.0));
  MESSAGE("fired after " << k << " ms: " << arm.reflex().to_string() << ", refused ddq2_c " << arm.generator().ddq()[1]);
  REQUIRE(k > 0);
  CHECK(std::fabs(arm.generator().ddq()[1]) > kPandaLimits.ddq_max[1]);
  CHECK(arm.reflex() == ReflexSet(static_cast<std::uint32_t>(Reflex::kJointMotionGeneratorVelocityDiscontinuity)));
  check_stops(arm, sim.d);
}

TEST_CASE("reflex: a generator allowed above dddq_max -> joint_motion_generator_acceleration_discontinuity") {
  Sim sim;
  PandaArmConfig cfg;
  cfg.generator.limits.dddq = MotionLimits::spec(2.0).dddq;
  PandaArm arm(sim.m, cfg);
  REQUIRE(arm.ok());
  arm.reset(sim.d, kReady);
  PandaJoints t = kReady;
  t[1] += 1.0;
  arm.set_target(t);
  const int k = run_until_reflex(arm, sim.d, ticks(3.0));
  MESSAGE("fired after " << k << " ms: " << arm.reflex().to_string());
  REQUIRE(k >= 0);
  CHECK(arm.reflex() == ReflexSet(static_cast<std::uint32_t>(Reflex::kJointMotionGeneratorAccelerationDiscontinuity)));
  check_stops(arm, sim.d);
}

TEST_CASE("reflex: a push while moving fast -> joint_velocity_violation (measured)") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  PandaJoints q0 = kReady;
  q0[0] = -2.0;
  arm.reset(sim.d, q0);
  PandaJoints t = q0;
  t[0] = 2.5;
  arm.set_target(t);
  const int link1 = mj_name2id(sim.m, mjOBJ_BODY, "link1");
  // Cruise at the generator's 0.9 dq_max for a while, then a 15 N m shove about joint 1
  // (below the 20 N m collision threshold) in the direction of motion.
  const int k = run_until_reflex(arm, sim.d, ticks(3.0), [&](int tick) {
    if (tick == ticks(1.0)) sim.d->xfrc_applied[6 * link1 + 5] = 15.0;
  });
  sim.d->xfrc_applied[6 * link1 + 5] = 0.0;
  MESSAGE("fired after " << k << " ms: " << arm.reflex().to_string() << ", dq1 " << arm.reflex_state().dq[0]
          << ", tau_ext1 " << arm.reflex_state().tau_ext[0] << ", tau_d1 " << arm.reflex_state().tau_d[0]);
  CHECK(arm.reflex_state().dq[0] > kPandaLimits.dq_max[0]);
  REQUIRE(k > ticks(1.0));
  CHECK(arm.reflex() == ReflexSet(static_cast<std::uint32_t>(Reflex::kJointVelocityViolation)));
  check_stops(arm, sim.d);
}

TEST_CASE("reflex: a slowly growing twist on joint 5 -> tau_j_range_violation (measured)") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  arm.reset(sim.d, kReady);
  arm.set_target(kReady);
  const int link5 = mj_name2id(sim.m, mjOBJ_BODY, "link5");
  const int j5 = arm.joint_id(4);
  // torque about joint 5's axis, rising at 100 N m/s: the arm resists with Kp (q_d - q)
  // until the demand passes tau_max = 12 N m, before the 16 N m collision threshold.
  const int k = run_until_reflex(arm, sim.d, ticks(1.0), [&](int tick) {
    const double torque = 100.0 * tick * 1e-3;
    for (int c = 0; c < 3; ++c) sim.d->xfrc_applied[6 * link5 + 3 + c] = torque * sim.d->xaxis[3 * j5 + c];
  });
  const dc::sim::PandaState& at = arm.reflex_state();
  MESSAGE("fired after " << k << " ms: " << arm.reflex().to_string() << ", tau_d5 " << at.tau_d[4]
          << ", tau_ext5 " << at.tau_ext[4] << ", dq5 " << at.dq[4]);
  CHECK(std::fabs(at.tau_d[4]) > kPandaLimits.tau_max[4]);
  for (int c = 0; c < 6; ++c) sim.d->xfrc_applied[6 * link5 + c] = 0.0;
  REQUIRE(k > 0);
  CHECK(arm.reflex() == ReflexSet(static_cast<std::uint32_t>(Reflex::kTauJRangeViolation)));
  check_stops(arm, sim.d);
}

TEST_CASE("reflex: a shove on the hand -> joint_reflex (collision threshold)") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  arm.reset(sim.d, kReady);
  arm.set_target(kReady);
  run(arm, sim.d, 100);
  const int hand = mj_name2id(sim.m, mjOBJ_BODY, "hand");
  sim.d->xfrc_applied[6 * hand + 2] = -80.0;  // 80 N downwards
  const int k = run_until_reflex(arm, sim.d, ticks(0.5));
  sim.d->xfrc_applied[6 * hand + 2] = 0.0;
  MESSAGE("fired after " << k << " ms: " << arm.reflex().to_string() << ", tau_ext2/4/6 "
          << arm.reflex_state().tau_ext[1] << " " << arm.reflex_state().tau_ext[3] << " "
          << arm.reflex_state().tau_ext[5]);
  REQUIRE(k >= 0);
  CHECK(arm.reflex() == ReflexSet(static_cast<std::uint32_t>(Reflex::kJointReflex)));
  CHECK(arm.reflex_contacts().empty());  // a push, nothing touched
  check_stops(arm, sim.d);
}

TEST_CASE("reflex: driving the hand into the floor -> joint_reflex, and the arm stops there") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  arm.reset(sim.d, kReady);
  PandaJoints t = kReady;
  t[1] = 1.2;  // shoulder forward and down: the hand would end below the floor
  t[3] = -1.0;
  arm.set_target(t);
  double lowest = 10;
  const int k = run_until_reflex(arm, sim.d, ticks(4.0), [&](int) { lowest = std::min(lowest, arm.ee_position()[2]); });
  MESSAGE("fired after " << k << " ms: " << arm.reflex().to_string() << ", ee z " << arm.ee_position()[2]
          << ", contacts " << sim.d->ncon);
  REQUIRE(k > 0);
  CHECK(arm.reflex().has(Reflex::kJointReflex));
  CHECK(sim.d->ncon > 0);
  // The record names what touched, each pair sorted: the fingers on the floor geom.
  MESSAGE("contacts at the reflex: " << arm.reflex_contacts());
  CHECK(arm.reflex_contacts().find("floor/") != std::string::npos);
  CHECK(arm.reflex_contacts().find("finger") != std::string::npos);
  check_stops(arm, sim.d);
  arm.reset(sim.d, kReady);
  CHECK(arm.reflex_contacts().empty());
}

TEST_CASE("reflex: pressing joint 6 past its lower limit -> joint_position_limits_violation (measured)") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  PandaJoints q0 = kReady;
  q0[5] = 0.02;  // joint 6 lower limit is -0.0175
  arm.reset(sim.d, q0);
  arm.set_target(q0);
  const int link6 = mj_name2id(sim.m, mjOBJ_BODY, "link6");
  const int j6 = arm.joint_id(5);
  // A slowly growing twist about joint 6 (20 N m/s) presses it against the end stop.
  const int k = run_until_reflex(arm, sim.d, ticks(1.0), [&](int tick) {
    const double torque = -20.0 * tick * 1e-3;
    for (int c = 0; c < 3; ++c) sim.d->xfrc_applied[6 * link6 + 3 + c] = torque * sim.d->xaxis[3 * j6 + c];
  });
  for (int c = 0; c < 6; ++c) sim.d->xfrc_applied[6 * link6 + c] = 0.0;
  MESSAGE("fired after " << k << " ms: " << arm.reflex().to_string() << ", q6 " << arm.reflex_state().q[5]
          << ", tau_d6 " << arm.reflex_state().tau_d[5] << ", tau_ext6 " << arm.reflex_state().tau_ext[5]);
  CHECK(arm.reflex_state().q[5] < kPandaLimits.q_min[5]);
  REQUIRE(k > 0);
  CHECK(arm.reflex() == ReflexSet(static_cast<std::uint32_t>(Reflex::kJointPositionLimitsViolation)));
  CHECK(arm.reflex_count(Reflex::kJointPositionLimitsViolation) == 1);
  check_stops(arm, sim.d);
}

TEST_CASE("reflex: names are libfranka's and a disarmed reflex does not fire") {
  CHECK(std::string(dc::sim::reflex_name(Reflex::kJointPositionLimitsViolation)) == "joint_position_limits_violation");
  CHECK(std::string(dc::sim::reflex_name(Reflex::kJointVelocityViolation)) == "joint_velocity_violation");
  CHECK(std::string(dc::sim::reflex_name(Reflex::kTauJRangeViolation)) == "tau_j_range_violation");
  CHECK(std::string(dc::sim::reflex_name(Reflex::kJointReflex)) == "joint_reflex");
  CHECK(std::string(dc::sim::reflex_name(Reflex::kJointMotionGeneratorVelocityDiscontinuity)) ==
        "joint_motion_generator_velocity_discontinuity");
  CHECK(std::string(dc::sim::reflex_name(Reflex::kJointMotionGeneratorAccelerationDiscontinuity)) ==
        "joint_motion_generator_acceleration_discontinuity");
  for (int i = 0; i < dc::sim::kReflexKinds; ++i) {
    CHECK(dc::sim::reflex_index(dc::sim::reflex_from_index(i)) == i);
  }
  CHECK(ReflexSet().to_string() == "none");
  CHECK(ReflexSet(static_cast<std::uint32_t>(Reflex::kJointReflex) | static_cast<std::uint32_t>(Reflex::kJointVelocityViolation))
            .to_string() == "joint_velocity_violation|joint_reflex");

  Sim sim;
  PandaArmConfig cfg;
  cfg.enabled_reflexes = ReflexSet::all().without(Reflex::kJointMotionGeneratorPositionLimitsViolation)
                             .without(Reflex::kJointPositionLimitsViolation)
                             .without(Reflex::kJointReflex)
                             .without(Reflex::kTauJRangeViolation);
  PandaArm arm(sim.m, cfg);
  arm.reset(sim.d, kReady);
  PandaJoints t = kReady;
  t[3] = std::nan("");
  CHECK_FALSE(arm.set_target(t));  // not finite: refused
  t[3] = 0.3;
  CHECK(arm.set_target(t));
  run(arm, sim.d, ticks(2.0));
  CHECK_FALSE(arm.in_reflex());
  CHECK(arm.q()[3] > kPandaLimits.q_max[3] - 0.01);  // it ran into the end stop instead
}

// ---------------------------------------------------------------------------------------
// Scene inclusion and cost
// ---------------------------------------------------------------------------------------
TEST_CASE("scene: panda_body.xml includes into a task scene; the gripper lifts a cube") {
  // MuJoCo resolves <include file> relative to the main model file's folder (absolute
  // paths too), so a scene lives next to panda_body.xml: here a temporary folder with a
  // copy of it.
  char path[] = "/tmp/dc_panda_sceneXXXXXX";
  REQUIRE(mkdtemp(path) != nullptr);
  const std::string body = std::string(path) + "/panda_body.xml";
  {
    FILE* in = std::fopen((std::string(DC_MODELS_DIR) + "/panda_body.xml").c_str(), "rb");
    FILE* out = std::fopen(body.c_str(), "wb");
    REQUIRE(in != nullptr);
    REQUIRE(out != nullptr);
    char buf[4096];
    std::size_t n;
    while ((n = std::fread(buf, 1, sizeof buf, in)) > 0) std::fwrite(buf, 1, n, out);
    std::fclose(in);
    std::fclose(out);
  }
  const std::string scene = std::string(path) + "/scene.xml";
  // Cube centred on the TCP of the ready pose (0.3069, 0, 0.4869), on a pedestal.
  const char* fmt =
      "<mujoco model=\"pick\">\n"
      "  <include file=\"%s\"/>\n"
      "  <option timestep=\"0.001\"/>\n"
      "  <worldbody>\n"
      "    <geom name=\"floor\" type=\"plane\" size=\"2 2 0.05\"/>\n"
      "    <body name=\"pedestal\" pos=\"0.3069 0 0.23345\"><geom type=\"box\" size=\"0.05 0.05 0.23345\"/></body>\n"
      "    <body name=\"cube\" pos=\"0.3069 0 0.4869\"><freejoint/>\n"
      "      <geom type=\"box\" size=\"0.02 0.02 0.02\" mass=\"0.1\" friction=\"1 0.005 0.0001\"/></body>\n"
      "  </worldbody>\n"
      "</mujoco>\n";
  FILE* f = std::fopen(scene.c_str(), "w");
  REQUIRE(f != nullptr);
  std::fprintf(f, fmt, "panda_body.xml");
  std::fclose(f);
  {
    Sim sim(scene);
    PandaArm arm(sim.m);
    REQUIRE_MESSAGE(arm.ok(), arm.error());
    CHECK(sim.m->nq == 9 + 7);
    const int cube = mj_name2id(sim.m, mjOBJ_BODY, "cube");
    arm.reset(sim.d, kReady, 0.08);
    arm.set_target(kReady);
    arm.set_gripper_width(0.0);
    run(arm, sim.d, ticks(1.5));
    MESSAGE("grasp width " << arm.gripper_width() << ", reflex " << arm.reflex().to_string());
    CHECK(std::fabs(arm.gripper_width() - 0.04) < 1.5e-3);
    const double z0 = sim.d->xpos[3 * cube + 2];
    PandaJoints up = kReady;
    up[3] += 0.4;  // elbow opens: the hand rises
    run(arm, sim.d, ticks(2.0), [&](int, PandaJoints& q) { q = up; return true; });
    const double z1 = sim.d->xpos[3 * cube + 2];
    MESSAGE("cube lifted from z " << z0 << " to " << z1 << ", ee z " << arm.ee_position()[2]
            << ", reflex " << arm.reflex().to_string());
    CHECK_FALSE(arm.in_reflex());
    CHECK(z1 > z0 + 0.05);
    CHECK(std::fabs(z1 - arm.ee_position()[2]) < 0.01);  // still between the fingers
  }
  std::remove(scene.c_str());
  std::remove(body.c_str());
  rmdir(path);
}

TEST_CASE("cost: one 1 kHz step") {
  Sim sim;
  PandaArm arm(sim.m);
  REQUIRE(arm.ok());
  arm.reset(sim.d, kReady);
  const int n = 5000;
  std::mt19937 rng(5);
  PandaJoints t = kReady;
  using Clock = std::chrono::steady_clock;
  double control_us = 0.0;
  const auto t0 = Clock::now();
  for (int k = 0; k < n; ++k) {
    if (k % 100 == 0) {
      for (int i = 0; i < kPandaJoints; ++i) {
        std::uniform_real_distribution<double> u(-0.1, 0.1);
        t[i] = std::clamp(t[i] + u(rng), kPandaLimits.q_min[i] + 0.1, kPandaLimits.q_max[i] - 0.1);
      }
      arm.set_target(t);
    }
    // PandaArm::step, unrolled to time the controller part on its own.
    mj_step1(sim.m, sim.d);
    const auto c0 = Clock::now();
    arm.control(sim.d);
    control_us += std::chrono::duration<double, std::micro>(Clock::now() - c0).count();
    mj_step2(sim.m, sim.d);
  }
  const double us = std::chrono::duration<double, std::micro>(Clock::now() - t0).count() / n;
  MESSAGE("one 1 kHz tick: " << us << " us, of which PandaArm::control " << control_us / n << " us");
  CHECK_FALSE(arm.in_reflex());
  CHECK(us < 1000.0);  // faster than real time by a wide margin on any machine
}
