// panda_insert_perturbed: the Panda picks a can standing on the table and inserts it into
// the slot of a container that is pushed at a random time (the paper's Franka insertion
// under perturbation).
//
// Observation (14): q[7] rad (joint encoders); gripper width m; can centre x, y, z (m);
// slot x, y (centre) and z (opening height) (m).
// Action (8): joint position targets[7] rad at 10 Hz (the arm's motion generator turns
// them into a 1 kHz motion); gripper width target m.
// Perturbation: when the carried can first comes within 1.5 cm of the slot's axis, after a
// random delay of 0-0.3 s, the container is shoved 3-5 cm (times the perturbation knob)
// in a random direction, sliding for 0.3 s, staying reachable.
// Success: the can is in the slot (its bottom more than 3 cm below the opening, its centre
// within the slot, upright) and the hand has let go of it (gripper open past 72 mm).
#include <cmath>
#include <limits>
#include <memory>

#include "experts/panda_kinematics.hpp"
#include "experts/step_towards.hpp"
#include "tasks/mocap_push.hpp"
#include "tasks/panda_tasks.hpp"

namespace dc {
namespace sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kCanRadius = 0.033;
constexpr double kCanHalf = 0.05;
constexpr double kSlotHalf = 0.0375;   // inner half width: 4.5 mm clearance per side
constexpr double kWallTop = 0.05;      // opening height
constexpr double kInsertedBottom = kWallTop - 0.03;
constexpr double kReleasedWidth = 0.072;

TaskSpec insert_spec() {
  TaskSpec s;
  s.name = "panda_insert_perturbed";
  s.control_hz = 10;
  s.chunk_length = 10;
  s.execution_horizon = 10;
  s.episode_steps = 250;  // 25 s
  // One normalised action unit: 0.5 deg on joints 1-4 (2.5-5 mm at the hand over this
  // workspace), 1 deg on the wrist joints 5-7 (1-2 mm), 5 mm on the gripper width.
  s.action_scale = {0.00873, 0.00873, 0.00873, 0.00873, 0.01745, 0.01745, 0.01745, 0.005};
  s.observation_doc = "q[7] rad; gripper width m; can x,y,z m; slot x,y m, slot opening z m";
  s.action_doc = "joint position targets[7] rad (joint1..joint7); gripper width target m";
  return s;
}

class InsertPerturbed final : public PandaTask {
 public:
  explicit InsertPerturbed(MjModelPtr model) : PandaTask(insert_spec(), model, 6) {
    const mjModel* m = this->model();
    can_body_ = body_id(m, "can");
    container_body_ = body_id(m, "container");
    can_qpos_ = m->jnt_qposadr[joint_id(m, "can")];
    mocap_ = m->body_mocapid[container_body_];
  }
  InsertPerturbed(const InsertPerturbed&) = default;

 protected:
  void randomize(Gaussian& rng, const Stochasticity& st) override {
    mjData* d = data();
    const double cx = rng.uniform(0.45, 0.62), cy = rng.uniform(-0.26, -0.10);
    const double hx = rng.uniform(0.45, 0.62), hy = rng.uniform(0.10, 0.26);
    double* cq = d->qpos + can_qpos_;
    cq[0] = cx;
    cq[1] = cy;
    cq[2] = kCanHalf;
    cq[3] = 1.0;
    cq[4] = cq[5] = cq[6] = 0.0;
    d->mocap_pos[3 * mocap_ + 0] = hx;
    d->mocap_pos[3 * mocap_ + 1] = hy;
    d->mocap_pos[3 * mocap_ + 2] = 0.0;
    const double slot_xy[2] = {hx, hy};
    push_.plan(rng, slot_xy, 4.0, 0.03, 0.05, st.perturbation, {0.41, 0.66, 0.06, 0.30}, kPushTicks);
  }

  void forget_future() override { push_.forget_future(ticks_); }

  void on_period() override {
    mjData* d = data();
    bool near_slot = false;
    if (!push_.armed()) {
      const double* cp = d->xpos + 3 * can_body_;
      const double dx = cp[0] - d->mocap_pos[3 * mocap_], dy = cp[1] - d->mocap_pos[3 * mocap_ + 1];
      near_slot = std::hypot(dx, dy) < 0.015 && cp[2] - kCanHalf > kWallTop;
    }
    push_.on_period(ticks_, near_slot, d->mocap_pos + 3 * mocap_);
  }

  void read_features(float* f) const override {
    const mjData* d = data();
    const double* cp = d->xpos + 3 * can_body_;
    for (int k = 0; k < 3; ++k) f[k] = static_cast<float>(cp[k]);
    f[3] = static_cast<float>(d->mocap_pos[3 * mocap_ + 0]);
    f[4] = static_cast<float>(d->mocap_pos[3 * mocap_ + 1]);
    f[5] = static_cast<float>(kWallTop);
  }

  TaskStatus evaluate() const override {
    TaskStatus s;
    const mjData* d = data();
    const double* cp = d->xpos + 3 * can_body_;
    const double* R = d->xmat + 9 * can_body_;
    const double upright = R[8];  // cos of the can axis' tilt
    const double dx = cp[0] - d->mocap_pos[3 * mocap_], dy = cp[1] - d->mocap_pos[3 * mocap_ + 1];
    const double lim = kSlotHalf - kCanRadius + 0.002;
    const bool inside = std::fabs(dx) < lim && std::fabs(dy) < lim;
    const bool deep = cp[2] - kCanHalf < kInsertedBottom;
    const bool released = arm().gripper_width() > kReleasedWidth;
    s.success = inside && deep && upright > 0.95 && released;
    if (cp[2] < -0.05 || std::hypot(cp[0], cp[1]) > 0.9) {
      s.failed = true;
      s.failure = "can_lost";
    } else if (upright < 0.5 && cp[2] < 0.06) {
      s.failed = true;
      s.failure = "can_fell";
    }
    return s;
  }

  std::unique_ptr<PandaTask> clone() const override { return std::make_unique<InsertPerturbed>(*this); }

  void plot_target(double* xyz) const override {
    const mjData* d = data();
    xyz[0] = d->mocap_pos[3 * mocap_];
    xyz[1] = d->mocap_pos[3 * mocap_ + 1];
    xyz[2] = kWallTop;
  }

 private:
  static constexpr int kPushTicks = 3;
  int can_body_ = -1, container_body_ = -1, can_qpos_ = 0, mocap_ = 0;
  MocapPush push_;
};

// The expert: a phase machine over Cartesian targets of the hand (top-down grasp, the
// hand's orientation of the ready pose), closed loop on the observation. Every goal is
// recomputed each tick from the observed can and slot (so it follows the push); a can
// off the slot's axis above the opening sends it back to re-align, a can that is no
// longer in the hand (slipped, dropped) or a grasp that closed on nothing sends it back
// to grasp again.
class InsertExpert final : public Expert {
 public:
  explicit InsertExpert(MjModelPtr model) : kin_(std::move(model)) {
    const double ready[7] = {0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398};
    double ee[3];
    for (int i = 0; i < 7; ++i) rest_[i] = ready[i];
    kin_.forward(ready, ee, rot_);
  }
  InsertExpert(const InsertExpert&) = default;

  void reset(std::uint64_t) override {
    phase_ = Phase::kApproach;
    wait_ = 0;
    have_target_ = false;
    have_sol_ = false;
  }
  std::unique_ptr<Expert> clone() const override { return std::make_unique<InsertExpert>(*this); }

  bool act(const float* obs, int, float* action, int) override {
    double q[7];
    for (int i = 0; i < 7; ++i) q[i] = obs[i];
    const double width = obs[7];
    const double can[3] = {obs[8], obs[9], obs[10]};
    const double slot[3] = {obs[11], obs[12], obs[13]};
    double ee[3];
    kin_.forward(q, ee);
    if (!have_target_) {
      for (int k = 0; k < 3; ++k) target_[k] = prev_ee_[k] = ee[k];
      have_target_ = true;
    }
    double speed = std::sqrt((ee[0] - prev_ee_[0]) * (ee[0] - prev_ee_[0]) + (ee[1] - prev_ee_[1]) * (ee[1] - prev_ee_[1]) +
                             (ee[2] - prev_ee_[2]) * (ee[2] - prev_ee_[2]));
    for (int k = 0; k < 3; ++k) prev_ee_[k] = ee[k];
    const double can_top = can[2] + kCanHalf, bottom = can[2] - kCanHalf;
    const double grasp_z = can[2] + 0.02;     // pads over the can's upper 4 cm
    const double above_z = can_top + 0.05;
    const double carry_bottom = kWallTop + 0.03;
    const double off[3] = {ee[0] - can[0], ee[1] - can[1], ee[2] - can[2]};
    const double align = std::hypot(can[0] - slot[0], can[1] - slot[1]);
    // Held: the can is where the fingers hold it (not slipped down, not left behind).
    const bool held = std::hypot(off[0], off[1]) < 0.015 && std::fabs(off[2] - 0.02) < 0.015 && width > 0.05;
    double goal[3] = {target_[0], target_[1], target_[2]};
    double grip = kOpen;
    double max_step = 0.03;
    switch (phase_) {
      case Phase::kApproach:
        set_point(goal, can[0], can[1], above_z);
        if (std::hypot(ee[0] - can[0], ee[1] - can[1]) < 0.004 && std::fabs(ee[2] - above_z) < 0.01) phase_ = Phase::kDescend;
        break;
      case Phase::kDescend:
        set_point(goal, can[0], can[1], grasp_z);
        max_step = 0.01;
        if (std::hypot(ee[0] - can[0], ee[1] - can[1]) > 0.008) phase_ = Phase::kApproach;  // moved: start over
        if (std::fabs(ee[2] - grasp_z) < 0.004) {
          phase_ = Phase::kClose;
          wait_ = 0;
        }
        break;
      case Phase::kClose:
        grip = kClosed;
        if (++wait_ > 6) {
          if (width < 0.05) {  // closed on nothing
            phase_ = Phase::kRecover;
          } else {
            phase_ = Phase::kLift;
          }
        }
        break;
      case Phase::kLift:
        grip = kClosed;
        set_point(goal, target_[0], target_[1], carry_bottom + kCanHalf + 0.02 + 0.005);
        max_step = 0.02;
        if (!held) phase_ = Phase::kRecover;
        else if (bottom > carry_bottom - 0.005) phase_ = Phase::kTransport;
        break;
      case Phase::kTransport:
        grip = kClosed;
        set_point(goal, slot[0] + off[0], slot[1] + off[1], carry_bottom + off[2] + kCanHalf);
        max_step = 0.025;
        if (!held) phase_ = Phase::kRecover;
        wait_ = (align < 0.003 && speed < 0.008 && bottom > kWallTop + 0.01) ? wait_ + 1 : 0;
        if (wait_ >= 2) phase_ = Phase::kInsert;
        break;
      case Phase::kInsert:
        grip = kClosed;
        set_point(goal, slot[0] + off[0], slot[1] + off[1], kWallTop - 0.04 + kCanHalf + off[2]);
        max_step = 0.01;
        if (!held) phase_ = Phase::kRecover;
        // Off the axis above the opening: back up and re-align.
        else if (align > 0.004 && bottom > kWallTop - 0.008) phase_ = Phase::kTransport;
        else if (bottom < kWallTop - 0.035) {
          phase_ = Phase::kRelease;
          wait_ = 0;
        }
        break;
      case Phase::kRelease:
        grip = kOpen;
        if (++wait_ > 4 && width > kReleasedWidth + 0.003) phase_ = Phase::kRetreat;
        break;
      case Phase::kRetreat:
        set_point(goal, target_[0], target_[1], 0.25);
        break;
      case Phase::kRecover:  // open, rise clear, grasp again
        grip = kOpen;
        set_point(goal, target_[0], target_[1], std::fmax(target_[2], can_top + 0.05));
        if (width > 0.075 && ee[2] > can_top + 0.03) phase_ = Phase::kApproach;
        break;
    }
    step_towards(target_, goal, max_step);
    double seed[7], sol[7];
    for (int i = 0; i < 7; ++i) seed[i] = have_sol_ ? sol_[i] : q[i];
    kin_.solve(target_, rot_, seed, rest_, sol);
    for (int i = 0; i < 7; ++i) {
      sol_[i] = sol[i];
      action[i] = static_cast<float>(sol[i]);
    }
    have_sol_ = true;
    action[7] = static_cast<float>(grip);
    return true;
  }

 private:
  enum class Phase { kApproach, kDescend, kClose, kLift, kTransport, kInsert, kRelease, kRetreat, kRecover };
  static constexpr double kOpen = 0.08;
  static constexpr double kClosed = 0.0;  // 66 mm can: the fingers saturate at 70 N each


  PandaKinematics kin_;
  double rot_[9] = {};
  double rest_[7] = {};
  Phase phase_ = Phase::kApproach;
  int wait_ = 0;
  bool have_target_ = false;
  double target_[3] = {};
  double prev_ee_[3] = {};
  double sol_[7] = {};
  bool have_sol_ = false;
};

}  // namespace

std::unique_ptr<PandaTask> make_panda_insert_perturbed(MjModelPtr model) {
  return std::make_unique<InsertPerturbed>(std::move(model));
}
std::unique_ptr<Expert> make_panda_insert_perturbed_expert(MjModelPtr model) {
  return std::make_unique<InsertExpert>(std::move(model));
}

}  // namespace sim
}  // namespace dc
