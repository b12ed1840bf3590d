// The board's Panda gravity model (boards/arm7/panda_gravity.hpp) against MuJoCo's own
// gravity torque in the simulation's Panda: qfrc_bias of the 7 arm dofs at zero velocity
// (mj_forward), in the scene `dreamchunk can-emu` runs (panda_insert_perturbed.xml) and the
// standalone panda.xml, at the ready pose and 500 random poses inside the joint ranges
// (the gripper at a random symmetric opening). Host only (MuJoCo).
//
// Tolerances:
//   double instance 1e-9 N m: the parameters and the kinematics are MuJoCo's exactly (any
//     wrong digit in the table shows up as >= 1e-7 N m);
//   float instance (the board's) 1e-3 N m: float's 6e-8 relative rounding on lever sums of
//     about 15 kg m and torques up to 56 N m gives errors of order 1e-5 N m; 1e-3 N m
//     leaves margin and is still ten times below the finest torque step the MIT frame
//     carries on the Panda's motors (DM6006 0.0098 N m, DM10010L 0.098 N m).
#include <doctest/doctest.h>

#include <mujoco/mujoco.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>

#include "arm7/arm7_board.hpp"
#include "arm7/panda_gravity.hpp"

namespace {

namespace arm7 = dc::boards::arm7;

constexpr int kJ = arm7::kPandaGravityJoints;
constexpr double kPi = 3.14159265358979323846;

struct Sim {
  explicit Sim(const std::string& file) {
    char err[1000] = "";
    m = mj_loadXML(file.c_str(), nullptr, err, sizeof err);
    if (m == nullptr) std::printf("mj_loadXML(%s): %s\n", file.c_str(), err);
    REQUIRE(m != nullptr);
    if (m == nullptr) std::abort();  // no exceptions: REQUIRE only reports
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

int joint_id(const mjModel* m, const char* name) {
  const int id = mj_name2id(m, mjOBJ_JOINT, name);
  REQUIRE(id >= 0);
  return id;
}

// MuJoCo's holding torques at q (finger opening w each), zero velocity.
void mujoco_gravity(Sim& s, const double* q, double finger, double* tau) {
  mj_resetData(s.m, s.d);
  char name[16];
  for (int j = 0; j < kJ; ++j) {
    std::snprintf(name, sizeof name, "joint%d", j + 1);
    s.d->qpos[s.m->jnt_qposadr[joint_id(s.m, name)]] = q[j];
  }
  s.d->qpos[s.m->jnt_qposadr[joint_id(s.m, "finger_joint1")]] = finger;
  s.d->qpos[s.m->jnt_qposadr[joint_id(s.m, "finger_joint2")]] = finger;
  for (int i = 0; i < s.m->nv; ++i) s.d->qvel[i] = 0.0;
  mj_forward(s.m, s.d);
  for (int j = 0; j < kJ; ++j) {
    std::snprintf(name, sizeof name, "joint%d", j + 1);
    tau[j] = s.d->qfrc_bias[s.m->jnt_dofadr[joint_id(s.m, name)]];
  }
}

void check_parameters(const mjModel* m) {
  // Gravity along -z at 9.81.
  CHECK(m->opt.gravity[0] == 0.0);
  CHECK(m->opt.gravity[1] == 0.0);
  CHECK(m->opt.gravity[2] == -arm7::kPandaGravity);
  // The table is the MJCF's, body by body (MuJoCo normalises the quaternions).
  for (int b = 0; b < arm7::kPandaGravityBodyCount; ++b) {
    const arm7::GravityBody& t = arm7::kPandaGravityBodies[b];
    CAPTURE(t.name);
    const int id = mj_name2id(m, mjOBJ_BODY, t.name);
    REQUIRE(id >= 0);
    const int parent = t.parent < 0 ? mj_name2id(m, mjOBJ_BODY, "link0")
                                    : mj_name2id(m, mjOBJ_BODY, arm7::kPandaGravityBodies[t.parent].name);
    CHECK(m->body_parentid[id] == parent);
    CHECK(m->body_mass[id] == doctest::Approx(t.mass).epsilon(1e-12));
    double n = 0.0;
    for (double c : t.quat) n += c * c;
    for (int i = 0; i < 3; ++i) {
      CHECK(std::fabs(m->body_pos[3 * id + i] - t.pos[i]) < 1e-12);
      CHECK(std::fabs(m->body_ipos[3 * id + i] - t.com[i]) < 1e-12);
    }
    for (int i = 0; i < 4; ++i) CHECK(std::fabs(m->body_quat[4 * id + i] - t.quat[i] / std::sqrt(n)) < 1e-12);
    if (t.joint >= 0) {
      REQUIRE(m->body_jntnum[id] == 1);
      const int jid = m->body_jntadr[id];
      CHECK(m->jnt_type[jid] == mjJNT_HINGE);
      CHECK(m->jnt_axis[3 * jid] == 0.0);
      CHECK(m->jnt_axis[3 * jid + 1] == 0.0);
      CHECK(m->jnt_axis[3 * jid + 2] == 1.0);
      for (int i = 0; i < 3; ++i) CHECK(m->jnt_pos[3 * jid + i] == 0.0);
      // The joint ranges the random poses are drawn from are the board's (SPEC section 6).
      CHECK(m->jnt_range[2 * jid] == doctest::Approx(arm7::kPandaQMin[t.joint]).epsilon(1e-6));
      CHECK(m->jnt_range[2 * jid + 1] == doctest::Approx(arm7::kPandaQMax[t.joint]).epsilon(1e-6));
    }
  }
  // Nothing else moves with the arm: link1's subtree is exactly the table's bodies.
  const int link1 = mj_name2id(m, mjOBJ_BODY, "link1");
  CHECK(m->body_subtreemass[link1] == doctest::Approx(arm7::panda_gravity_total_mass()).epsilon(1e-12));
}

void compare(const char* scene) {
  Sim s(std::string(DC_MODELS_DIR) + "/" + scene);
  check_parameters(s.m);
  std::mt19937_64 rng(20240611);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  double err_f[kJ] = {}, err_d[kJ] = {}, peak[kJ] = {};
  constexpr int kRandom = 500;
  for (int k = 0; k <= kRandom; ++k) {
    double q[kJ];
    double finger = 0.04;
    if (k == 0) {
      const double ready[kJ] = {0.0, -kPi / 4, 0.0, -3 * kPi / 4, 0.0, kPi / 2, kPi / 4};
      for (int j = 0; j < kJ; ++j) q[j] = ready[j];
    } else {
      for (int j = 0; j < kJ; ++j) q[j] = arm7::kPandaQMin[j] + (arm7::kPandaQMax[j] - arm7::kPandaQMin[j]) * u(rng);
      finger = 0.04 * u(rng);
    }
    double want[kJ], got_d[kJ];
    mujoco_gravity(s, q, finger, want);
    REQUIRE(arm7::panda_gravity_torque_t<double>(q, got_d) == arm7::GravityError::kOk);
    float qf[kJ], got_f[kJ];
    for (int j = 0; j < kJ; ++j) qf[j] = static_cast<float>(q[j]);
    REQUIRE(arm7::panda_gravity_torque(qf, got_f) == arm7::GravityError::kOk);
    // The float model sees q rounded to float: compare it with MuJoCo at the same q.
    double qr[kJ], want_r[kJ];
    for (int j = 0; j < kJ; ++j) qr[j] = static_cast<double>(qf[j]);
    mujoco_gravity(s, qr, finger, want_r);
    for (int j = 0; j < kJ; ++j) {
      err_d[j] = std::fmax(err_d[j], std::fabs(got_d[j] - want[j]));
      err_f[j] = std::fmax(err_f[j], std::fabs(static_cast<double>(got_f[j]) - want_r[j]));
      peak[j] = std::fmax(peak[j], std::fabs(want[j]));
    }
    if (k == 0) {
      std::printf("%s: ready pose, MuJoCo gravity torque (N m):", scene);
      for (int j = 0; j < kJ; ++j) std::printf(" %.6f", want[j]);
      std::printf("\n");
    }
  }
  std::printf("%s: ready pose + %d random poses, max |model - MuJoCo| per joint (N m)\n", scene, kRandom);
  std::printf("  float : ");
  for (int j = 0; j < kJ; ++j) std::printf(" %.2e", err_f[j]);
  std::printf("\n  double: ");
  for (int j = 0; j < kJ; ++j) std::printf(" %.2e", err_d[j]);
  std::printf("\n  max |tau| seen: ");
  for (int j = 0; j < kJ; ++j) std::printf(" %.3f", peak[j]);
  std::printf("\n");
  for (int j = 0; j < kJ; ++j) {
    CAPTURE(j);
    CHECK(err_d[j] < 1e-9);
    CHECK(err_f[j] < 1e-3);
  }
  // Joint 1 is vertical (carries nothing), the shoulder the most.
  CHECK(peak[0] < 1e-9);
  CHECK(peak[1] > 30.0);
}

}  // namespace

TEST_CASE("panda gravity model = MuJoCo's qfrc_bias at rest, in the can-emu scene") {
  compare("panda_insert_perturbed.xml");
}

TEST_CASE("panda gravity model = MuJoCo's qfrc_bias at rest, in the standalone panda.xml") { compare("panda.xml"); }
