// The board's Panda gravity model (boards/arm7/panda_gravity.hpp) on every preset, with
// cases checkable by hand: the table's masses, the vertical joint 1 carries nothing, a
// turn about the vertical changes nothing, the shoulder's torque of a rigid arm swung about
// a horizontal axis (tau(a) + tau(-a) = 2 cos(a) tau(0)), the torques as the gradient of the
// potential energy, the arm upright vs stretched, extreme and non-finite angles. The
// comparison with MuJoCo is tests/boards/test_panda_gravity_mujoco.cpp (host only).
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <string>

#include "arm7/arm7_board.hpp"
#include "arm7/panda_gravity.hpp"

namespace {

namespace arm7 = dc::boards::arm7;
constexpr int kJ = arm7::kPandaGravityJoints;
constexpr float kPi = 3.14159265f;

struct Torques {
  float t[kJ] = {};
  float v = 0.0f;
  arm7::GravityError e = arm7::GravityError::kOk;
};
Torques torques(const float* q) {
  Torques r;
  r.e = arm7::panda_gravity_torque(q, r.t, &r.v);
  return r;
}

// A few fixed poses inside the joint ranges.
const float kPoses[][kJ] = {
    {0.0f, -kPi / 4, 0.0f, -3 * kPi / 4, 0.0f, kPi / 2, kPi / 4},  // ready
    {0.3f, 0.6f, -0.2f, -1.2f, 0.3f, 1.9f, 0.5f},                   // stretched forward
    {-2.0f, 1.2f, 2.5f, -0.5f, -2.2f, 3.0f, -2.0f},
    {1.0f, -1.5f, -1.0f, -2.8f, 1.7f, 0.2f, 2.5f},
};

}  // namespace

TEST_CASE("panda gravity: the table is the MJCF's bodies, hand and fingers included") {
  CHECK(std::string(arm7::gravity_error_name(arm7::GravityError::kOk)) == "ok");
  CHECK(std::string(arm7::gravity_error_name(arm7::GravityError::kNonFinite)) == "non_finite");
  CHECK(std::string(arm7::kPandaGravityBodies[7].name) == "hand");
  // Gaz et al.'s links 1..7 plus the Franka Hand's 0.73 kg (docs/panda-model.md).
  double links = 0.0;
  for (int b = 0; b < 7; ++b) links += arm7::kPandaGravityBodies[b].mass;
  CHECK(links == doctest::Approx(4.970684 + 0.646926 + 3.228604 + 3.587895 + 1.225946 + 1.666555 + 0.735522));
  CHECK(arm7::panda_gravity_total_mass() - links == doctest::Approx(0.73));
}

TEST_CASE("panda gravity: joint 1 is vertical and carries nothing; turning it changes nothing") {
  for (const auto& pose : kPoses) {
    const Torques a = torques(pose);
    REQUIRE(a.e == arm7::GravityError::kOk);
    CHECK(a.t[0] == 0.0f);  // its axis is the base's z: no lever against gravity
    float q[kJ];
    for (int j = 0; j < kJ; ++j) q[j] = pose[j];
    for (float q1 : {-2.8f, -1.0f, 0.7f, 2.8f}) {
      q[0] = q1;
      const Torques b = torques(q);
      for (int j = 1; j < kJ; ++j) CHECK(b.t[j] == doctest::Approx(a.t[j]).epsilon(1e-5).scale(1.0));
      CHECK(b.v == doctest::Approx(a.v).epsilon(1e-5));
    }
  }
}

TEST_CASE("panda gravity: upright (q = 0) by hand; stretched the shoulder carries ~47 N m") {
  // q = 0 (joint 4 at 0 is just outside its range; the model does not care): every link
  // above the shoulder, link 7's z axis pointing down. The axes of joints 1, 3, 5, 7 are
  // vertical: exactly nothing to carry. Joints 2, 4, 6 (axes along the base's y) carry only
  // the links' centre-of-mass offsets and the elbow's 8.25 cm offsets in x. By hand for
  // joint 2 (anchor at x = 0, axis +y: tau_2 = -g sum m_k x_k), the centres' x in the base
  // frame from the MJCF's pos / inertial pos (link 7 and the hand are turned by pi about x,
  // which keeps x):
  //   link2 0.646926 x -0.003141   link3 3.228604 x 0.027518   link4 3.587895 x (0.0825 - 0.05317)
  //   link5 1.225946 x -0.011953   link6 1.666555 x 0.060149   link7 0.735522 x (0.088 + 0.010517)
  //   hand  0.70 x (0.088 - 0.01)  fingers 0.03 x 0.088
  const double sum_mx = 0.646926 * -0.003141 + 3.228604 * 0.027518 + 3.587895 * (0.0825 - 0.05317) +
                        1.225946 * -0.011953 + 1.666555 * 0.060149 + 0.735522 * (0.088 + 0.010517) +
                        0.70 * (0.088 - 0.01) + 0.03 * 0.088;
  const float up[kJ] = {};
  const Torques u = torques(up);
  REQUIRE(u.e == arm7::GravityError::kOk);
  CHECK(static_cast<double>(u.t[1]) == doctest::Approx(-9.81 * sum_mx).epsilon(1e-5));  // -3.996 N m
  for (int j : {0, 2, 4, 6}) {
    CAPTURE(j);
    CHECK(std::fabs(u.t[j]) < 1e-4f);
  }
  for (int j : {1, 3, 5}) {
    CAPTURE(j);
    CHECK(std::fabs(u.t[j]) < 5.0f);
  }
  // Arm pointed straight forward (shoulder at pi/2, the rest straight): joint 2 carries the
  // whole 11.8 kg beyond it at about 0.4 m; docs/panda-model.md's held pose carries 47 N m.
  const float forward[kJ] = {0.0f, kPi / 2, 0.0f, -0.0698f, 0.0f, 0.0f, 0.0f};
  const Torques f = torques(forward);
  const double beyond_2 = arm7::panda_gravity_total_mass() - arm7::kPandaGravityBodies[0].mass;
  CHECK(beyond_2 == doctest::Approx(11.821448));
  CHECK(std::fabs(f.t[1]) > 9.81 * beyond_2 * 0.3);
  CHECK(std::fabs(f.t[1]) < 9.81 * beyond_2 * 0.5);
  CHECK(std::fabs(torques(kPoses[1]).t[1]) == doctest::Approx(47.0).epsilon(0.05));
  // The ready pose: the hand hangs straight down, joint 7's axis is vertical: nothing.
  CHECK(std::fabs(torques(kPoses[0]).t[6]) < 1e-4f);
}

TEST_CASE("panda gravity: the shoulder swung about its horizontal axis, mirrored") {
  // With joints 3..7 fixed, everything beyond joint 2 is one rigid body turning about a
  // horizontal axis: tau_2(a) = A cos a + B sin a, so tau_2(a) + tau_2(-a) = 2 cos(a) tau_2(0)
  // and at a = pi/2 the torque changes sign with the mirror: tau_2(pi/2) = -tau_2(-pi/2).
  for (const auto& pose : kPoses) {
    float q[kJ];
    for (int j = 0; j < kJ; ++j) q[j] = pose[j];
    q[1] = 0.0f;
    const float t0 = torques(q).t[1];
    for (float a : {0.3f, 0.9f, 1.2f, kPi / 2, 1.7f}) {
      CAPTURE(a);
      q[1] = a;
      const float tp = torques(q).t[1];
      q[1] = -a;
      const float tm = torques(q).t[1];
      CHECK(tp + tm == doctest::Approx(2.0f * std::cos(a) * t0).epsilon(1e-4).scale(1.0));
      if (a == kPi / 2) CHECK(tp == doctest::Approx(-tm).epsilon(1e-4).scale(1.0));
    }
  }
}

TEST_CASE("panda gravity: the torques are the gradient of the potential energy (double instance)") {
  for (const auto& pose : kPoses) {
    double q[kJ], t[kJ], v = 0.0;
    for (int j = 0; j < kJ; ++j) q[j] = static_cast<double>(pose[j]);
    REQUIRE(arm7::panda_gravity_torque_t<double>(q, t, &v) == arm7::GravityError::kOk);
    for (int j = 0; j < kJ; ++j) {
      CAPTURE(j);
      const double h = 1e-5;
      double qp[kJ], qm[kJ], tt[kJ], vp = 0.0, vm = 0.0;
      for (int k = 0; k < kJ; ++k) qp[k] = qm[k] = q[k];
      qp[j] += h;
      qm[j] -= h;
      arm7::panda_gravity_torque_t<double>(qp, tt, &vp);
      arm7::panda_gravity_torque_t<double>(qm, tt, &vm);
      CHECK(t[j] == doctest::Approx((vp - vm) / (2 * h)).epsilon(1e-6).scale(1.0));
    }
    // And the float instance agrees with the double one.
    const Torques f = torques(pose);
    for (int j = 0; j < kJ; ++j) CHECK(static_cast<double>(f.t[j]) == doctest::Approx(t[j]).epsilon(1e-4).scale(1.0));
  }
}

TEST_CASE("panda gravity: extreme angles give finite torques, non-finite ones a named error and zeros") {
  const float extremes[][kJ] = {
      {1e30f, -1e30f, 3.4e38f, -3.4e38f, 1e6f, -1e6f, 12.5f},
      {arm7::kPandaQMin[0], arm7::kPandaQMin[1], arm7::kPandaQMin[2], arm7::kPandaQMin[3], arm7::kPandaQMin[4],
       arm7::kPandaQMin[5], arm7::kPandaQMin[6]},
      {arm7::kPandaQMax[0], arm7::kPandaQMax[1], arm7::kPandaQMax[2], arm7::kPandaQMax[3], arm7::kPandaQMax[4],
       arm7::kPandaQMax[5], arm7::kPandaQMax[6]},
  };
  // No pose needs more than g x total mass x reach (1.2 m) on any joint.
  const double bound = 9.81 * arm7::panda_gravity_total_mass() * 1.2;
  for (const auto& q : extremes) {
    const Torques r = torques(q);
    CHECK(r.e == arm7::GravityError::kOk);
    for (int j = 0; j < kJ; ++j) {
      CHECK(std::isfinite(r.t[j]));
      CHECK(std::fabs(static_cast<double>(r.t[j])) < bound);
    }
  }
  for (float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                    -std::numeric_limits<float>::infinity()}) {
    for (int j = 0; j < kJ; ++j) {
      float q[kJ];
      for (int k = 0; k < kJ; ++k) q[k] = kPoses[1][k];
      q[j] = bad;
      Torques r;
      for (float& t : r.t) t = 123.0f;
      r.e = arm7::panda_gravity_torque(q, r.t, &r.v);
      CHECK(r.e == arm7::GravityError::kNonFinite);
      for (int k = 0; k < kJ; ++k) CHECK(r.t[k] == 0.0f);
      CHECK(r.v == 0.0f);
    }
  }
}
