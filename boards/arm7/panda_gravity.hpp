// Gravity torque model of the simulated Franka Emika Panda (docs/damiao.md, "Gravity
// feed-forward"): given the 7 joint angles q (rad) the joint torques (N m) that hold the
// arm and its hand at rest against gravity, g = 9.81 m/s^2 along -z of the base (link0's
// frame, z up). What Arm7CanBoard adds to each MIT command's tau_ff on the Panda instance,
// since a Damiao motor does not compensate gravity itself.
//
// Parameters: sim_host/models/panda_body.xml (the MJCF every Panda scene of the simulation
// includes; `dreamchunk can-emu` loads it through sim_host/models/panda_insert_perturbed.xml,
// whose option sets gravity 0 0 -9.81), copied number by number into kPandaGravityBodies
// below: each body's pos and quat in its parent, its hinge (the body's z axis, through its
// origin), its inertial mass and pos. Where those numbers come from (Franka's DH table, Gaz
// et al. 2019 for links 1..7, libfranka's Franka Hand load) is in that file's header and
// in docs/panda-model.md. Inertia tensors and armature do not enter the static torque.
//
// Bodies included: link1 .. link7, and the hand bodies welded to / sliding on link 7:
//   hand          0.70 kg, welded to link 7 at the flange (0.107 m, RotZ(-pi/4));
//   left_finger   0.015 kg, right_finger 0.015 kg: slide joints along the hand's +y / -y.
// The fingers are taken at their MJCF body positions (opening 0). With a symmetric opening
// (the model's equality finger_coupling keeps q_f2 = q_f1) their pair's centre of mass
// does not depend on the opening (it moves +w/2 on one finger, -w/2 on the other), so the
// torque holds for every gripper width; an asymmetry of 1 mm would move 0.015 kg by 1 mm
// (<= 2e-4 N m). link0 is the fixed base (no joint: carries no torque). Objects in the hand
// (a grasped can) are not part of the model.
//
// Method: forward kinematics of the chain (frame b = frame parent * Trans(pos) * Rot(quat) *
// RotZ(q_j)), then for each joint j the sum over its subtree of m_k g x lever:
//   tau_j = g (z_j,x d_j,y - z_j,y d_j,x),   d_j = sum_{k in subtree(j)} m_k (c_k - o_j),
// z_j the joint axis and o_j its anchor in the base frame, c_k body k's centre of mass:
// the static recursive Newton-Euler result (= sum of m_k J_com,k^T g), equal to MuJoCo's
// qfrc_bias at zero velocity. tests/boards/test_panda_gravity_mujoco.cpp compares it with
// MuJoCo on the simulation's model (host only), tests/boards/test_panda_gravity.cpp checks
// hand-checkable cases on every preset.
//
// Freestanding: no heap, no exceptions, no OS headers, float math on the board (the
// template also runs in double, which the MuJoCo test uses to check the parameters).
#pragma once

#include <cmath>
#include <cstdint>

namespace dc {
namespace boards {
namespace arm7 {

constexpr int kPandaGravityJoints = 7;
constexpr double kPandaGravity = 9.81;  // m/s^2, sim_host/models/panda_insert_perturbed.xml (MuJoCo's default too)

enum class GravityError : std::uint8_t {
  kOk = 0,
  kNonFinite,  // a joint angle is NaN or infinite: every torque is 0
};
constexpr const char* gravity_error_name(GravityError e) {
  return e == GravityError::kOk ? "ok" : e == GravityError::kNonFinite ? "non_finite" : "unknown";
}

// One rigid body exactly as sim_host/models/panda_body.xml writes it.
struct GravityBody {
  const char* name;
  int parent;      // index in the table, -1: link0 (the base frame)
  int joint;       // hinge about the body's own z axis through its origin: joint index 0..6; -1: welded / not modelled
  double pos[3];   // body origin in the parent's frame (m)
  double quat[4];  // body orientation in the parent's frame (w x y z as written; MuJoCo normalises it, so do we)
  double mass;     // kg (inertial mass)
  double com[3];   // centre of mass in the body's frame (inertial pos, m)
};

constexpr int kPandaGravityBodyCount = 10;
// Every body after a joint's body belongs to that joint's subtree (a chain with the hand
// and its fingers last): checked by panda_gravity_table_ok() below.
constexpr GravityBody kPandaGravityBodies[kPandaGravityBodyCount] = {
    {"link1", -1, 0, {0, 0, 0.333}, {1, 0, 0, 0}, 4.970684, {0.003875, 0.002081, 0}},
    {"link2", 0, 1, {0, 0, 0}, {0.70710678, -0.70710678, 0, 0}, 0.646926, {-0.003141, -0.02872, 0.003495}},
    {"link3", 1, 2, {0, -0.316, 0}, {0.70710678, 0.70710678, 0, 0}, 3.228604, {0.027518, 0.039252, -0.066502}},
    {"link4", 2, 3, {0.0825, 0, 0}, {0.70710678, 0.70710678, 0, 0}, 3.587895, {-0.05317, 0.104419, 0.027454}},
    {"link5", 3, 4, {-0.0825, 0.384, 0}, {0.70710678, -0.70710678, 0, 0}, 1.225946, {-0.011953, 0.041065, -0.038437}},
    {"link6", 4, 5, {0, 0, 0}, {0.70710678, 0.70710678, 0, 0}, 1.666555, {0.060149, -0.014117, -0.010517}},
    {"link7", 5, 6, {0.088, 0, 0}, {0.70710678, 0.70710678, 0, 0}, 0.735522, {0.010517, -0.004252, 0.061597}},
    {"hand", 6, -1, {0, 0, 0.107}, {0.92387953, 0, 0, -0.38268343}, 0.70, {-0.00707107, -0.00707107, 0.03}},
    {"left_finger", 7, -1, {0, 0, 0.0584}, {1, 0, 0, 0}, 0.015, {0, 0.006, 0.027}},
    {"right_finger", 7, -1, {0, 0, 0.0584}, {1, 0, 0, 0}, 0.015, {0, -0.006, 0.027}},
};

constexpr bool panda_gravity_table_ok() {
  int joints = 0;
  for (int b = 0; b < kPandaGravityBodyCount; ++b) {
    const GravityBody& body = kPandaGravityBodies[b];
    if (body.parent >= b) return false;  // parents first
    if (body.joint >= 0) {
      if (body.joint != joints++) return false;  // joints in order
      for (int k = b + 1; k < kPandaGravityBodyCount; ++k) {
        int a = k;
        while (a > b) a = kPandaGravityBodies[a].parent;
        if (a != b) return false;  // k is not in joint b's subtree
      }
    }
  }
  return joints == kPandaGravityJoints;
}
static_assert(panda_gravity_table_ok(), "kPandaGravityBodies: not a chain of 7 joints with the hand bodies last");

constexpr double panda_gravity_total_mass() {
  double m = 0.0;
  for (const GravityBody& b : kPandaGravityBodies) m += b.mass;
  return m;
}

namespace detail {

// The table in the board's scalar type, rotations as matrices (row-major), computed at
// compile time: no double arithmetic at run time in the float instance.
template <class T>
struct GravityFrame {
  T r[9] = {};
  T pos[3] = {};
  T mass = 0;
  T com[3] = {};
  int parent = -1;
  int joint = -1;
};
template <class T>
struct GravityTable {
  GravityFrame<T> body[kPandaGravityBodyCount];
};

template <class T>
constexpr GravityTable<T> make_gravity_table() {
  GravityTable<T> t{};
  for (int b = 0; b < kPandaGravityBodyCount; ++b) {
    const GravityBody& s = kPandaGravityBodies[b];
    const double w = s.quat[0], x = s.quat[1], y = s.quat[2], z = s.quat[3];
    const double n = w * w + x * x + y * y + z * z;  // the rotation of q / |q|: each entry / |q|^2
    const double r[9] = {(w * w + x * x - y * y - z * z) / n, 2 * (x * y - w * z) / n, 2 * (x * z + w * y) / n,
                         2 * (x * y + w * z) / n, (w * w - x * x + y * y - z * z) / n, 2 * (y * z - w * x) / n,
                         2 * (x * z - w * y) / n, 2 * (y * z + w * x) / n, (w * w - x * x - y * y + z * z) / n};
    GravityFrame<T>& f = t.body[b];
    for (int i = 0; i < 9; ++i) f.r[i] = static_cast<T>(r[i]);
    for (int i = 0; i < 3; ++i) {
      f.pos[i] = static_cast<T>(s.pos[i]);
      f.com[i] = static_cast<T>(s.com[i]);
    }
    f.mass = static_cast<T>(s.mass);
    f.parent = s.parent;
    f.joint = s.joint;
  }
  return t;
}

template <class T>
inline constexpr GravityTable<T> kGravityTable = make_gravity_table<T>();

}  // namespace detail

// The holding torques tau[7] (N m, joint frame as the MJCF's hinges) at q[7] (rad).
// potential, when given: the gravitational potential energy g sum m_k c_k,z (J, zero at the
// base plane), whose gradient is tau. A NaN or infinite q: every torque 0, kNonFinite.
template <class T>
GravityError panda_gravity_torque_t(const T* q, T* tau, T* potential = nullptr) {
  for (int j = 0; j < kPandaGravityJoints; ++j) tau[j] = T(0);
  if (potential != nullptr) *potential = T(0);
  for (int j = 0; j < kPandaGravityJoints; ++j)
    if (!std::isfinite(q[j])) return GravityError::kNonFinite;
  const detail::GravityTable<T>& t = detail::kGravityTable<T>;
  T rw[kPandaGravityBodyCount][9];  // body frames in the base frame
  T pw[kPandaGravityBodyCount][3];
  T cw[kPandaGravityBodyCount][3];  // centres of mass in the base frame
  for (int b = 0; b < kPandaGravityBodyCount; ++b) {
    const detail::GravityFrame<T>& f = t.body[b];
    T rp[9] = {T(1), T(0), T(0), T(0), T(1), T(0), T(0), T(0), T(1)};
    T pp[3] = {T(0), T(0), T(0)};
    if (f.parent >= 0) {
      for (int i = 0; i < 9; ++i) rp[i] = rw[f.parent][i];
      for (int i = 0; i < 3; ++i) pp[i] = pw[f.parent][i];
    }
    T* r = rw[b];
    for (int i = 0; i < 3; ++i) {
      pw[b][i] = pp[i] + rp[3 * i] * f.pos[0] + rp[3 * i + 1] * f.pos[1] + rp[3 * i + 2] * f.pos[2];
      for (int k = 0; k < 3; ++k) r[3 * i + k] = rp[3 * i] * f.r[k] + rp[3 * i + 1] * f.r[3 + k] + rp[3 * i + 2] * f.r[6 + k];
    }
    if (f.joint >= 0) {  // R * RotZ(q): columns x, y turn about z
      const T c = std::cos(q[f.joint]), s = std::sin(q[f.joint]);
      for (int i = 0; i < 3; ++i) {
        const T x = r[3 * i], y = r[3 * i + 1];
        r[3 * i] = c * x + s * y;
        r[3 * i + 1] = c * y - s * x;
      }
    }
    for (int i = 0; i < 3; ++i)
      cw[b][i] = pw[b][i] + r[3 * i] * f.com[0] + r[3 * i + 1] * f.com[1] + r[3 * i + 2] * f.com[2];
  }
  // Backwards over the bodies: the subtree sums of m and m c reach joint j at its body.
  const T g = static_cast<T>(kPandaGravity);
  T m = T(0), sx = T(0), sy = T(0), v = T(0);
  for (int b = kPandaGravityBodyCount - 1; b >= 0; --b) {
    const detail::GravityFrame<T>& f = t.body[b];
    m += f.mass;
    sx += f.mass * cw[b][0];
    sy += f.mass * cw[b][1];
    v += f.mass * cw[b][2];
    if (f.joint >= 0) {
      const T* r = rw[b];
      const T dx = sx - m * pw[b][0], dy = sy - m * pw[b][1];
      tau[f.joint] = g * (r[2] * dy - r[5] * dx);  // z axis = the frame's third column
    }
  }
  if (potential != nullptr) *potential = g * v;
  return GravityError::kOk;
}

// The board's instance: float.
inline GravityError panda_gravity_torque(const float q[kPandaGravityJoints], float tau[kPandaGravityJoints],
                                         float* potential = nullptr) {
  return panda_gravity_torque_t<float>(q, tau, potential);
}

}  // namespace arm7
}  // namespace boards
}  // namespace dc
