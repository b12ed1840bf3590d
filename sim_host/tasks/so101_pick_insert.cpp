// so101_pick_insert: pick a block and insert it into a fixture's hole (the paper's
// "pick and insert toy" task, where servo oscillation matters).
//
// Observation (13): 6 joint angles (rad, from the servo encoders); block x, y, z (m)
// and yaw modulo 90 deg (rad, in [-pi/4, pi/4)); hole x, y, z of its opening (m).
// Action (6): absolute joint position targets (rad) at 30 Hz.
// Perturbation: the fixture is shoved once, at a random time just before the block goes
// in (a bump on the table).
// Success: the block is in the hole (its bottom more than 15 mm below the opening and
// its centre within the hole) and the gripper has let go of it (jaw opened). Failures:
// block_lost (off the table), block_toppled (lying on a side: neither the expert nor a
// learned policy has the skill to stand it up again).
#include <cmath>
#include <limits>
#include <memory>

#include "experts/so101_cartesian.hpp"
#include "experts/step_towards.hpp"
#include "tasks/mocap_push.hpp"
#include "tasks/so101_tasks.hpp"

namespace dc {
namespace sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kBlockHalf[3] = {0.01, 0.01, 0.02};
constexpr double kHoleHalf = 0.0115;   // inner half width: 1.5 mm clearance per side
constexpr double kFixtureTop = 0.025;  // opening height
constexpr double kInsertedBottom = kFixtureTop - 0.015;

// World z of the block's long axis: 1 upright, 0 lying on a side.
double block_uprightness(const double* q) { return 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]); }
constexpr double kToppled = 0.5;  // tilted more than 60 deg

TaskSpec pick_insert_spec() {
  return so101_spec("so101_pick_insert", 450 /* 15 s */, "q[6] rad (encoders); block x,y,z m, block yaw mod 90 deg rad; hole x,y,z m");
}

class PickInsert final : public So101Task {
 public:
  explicit PickInsert(MjModelPtr model) : So101Task(pick_insert_spec(), model, 7) {
    const mjModel* m = plant().model();
    block_body_ = body_id(m, "block");
    fixture_body_ = body_id(m, "fixture");
    const int j = joint_id(m, "block");
    block_qpos_ = m->jnt_qposadr[j];
    mocap_ = m->body_mocapid[fixture_body_];
    jaw_ = joint_id(m, "gripper");
  }
  PickInsert(const PickInsert&) = default;

 protected:
  void randomize(Gaussian& rng, const Stochasticity& st) override {
    mjData* d = plant().data();
    const double bx = rng.uniform(0.15, 0.22), by = rng.uniform(-0.10, -0.04), byaw = rng.uniform(-0.5, 0.5);
    const double hx = rng.uniform(0.15, 0.22), hy = rng.uniform(0.04, 0.10);
    double* bq = d->qpos + block_qpos_;
    bq[0] = bx;
    bq[1] = by;
    bq[2] = kBlockHalf[2];
    bq[3] = std::cos(byaw / 2);
    bq[4] = 0.0;
    bq[5] = 0.0;
    bq[6] = std::sin(byaw / 2);
    d->mocap_pos[3 * mocap_ + 0] = hx;
    d->mocap_pos[3 * mocap_ + 1] = hy;
    d->mocap_pos[3 * mocap_ + 2] = 0.0;
    // The perturbation: when the block is about to go in (over the hole, its bottom less
    // than 5 mm above the opening), after a random delay of up to 0.2 s, the fixture is
    // shoved 1.5-3 cm (times the perturbation knob) in a random direction, sliding for
    // 0.2 s, staying reachable. A plan made before the shove lowers the block onto the
    // wall or the table beside it and lets go there: the 4 cm block topples.
    const double hole_xy[2] = {hx, hy};
    push_.plan(rng, hole_xy, 6.0, 0.015, 0.03, st.perturbation, {0.14, 0.23, 0.03, 0.11}, kPushTicks);
  }

  void forget_future() override { push_.forget_future(ticks_); }

  void on_period() override {
    mjData* d = plant().data();
    bool over_hole = false;
    if (!push_.armed()) {
      const double* bp = d->xpos + 3 * block_body_;
      const double dx = bp[0] - d->mocap_pos[3 * mocap_], dy = bp[1] - d->mocap_pos[3 * mocap_ + 1];
      over_hole = std::hypot(dx, dy) < 0.01 && bp[2] - kBlockHalf[2] < kFixtureTop + 0.005;
    }
    push_.on_period(ticks_, over_hole, d->mocap_pos + 3 * mocap_);
  }

  void read_features(float* f) const override {
    const mjData* d = plant().data();
    const double* bp = d->xpos + 3 * block_body_;
    f[0] = static_cast<float>(bp[0]);
    f[1] = static_cast<float>(bp[1]);
    f[2] = static_cast<float>(bp[2]);
    f[3] = static_cast<float>(wrap_period(yaw_of_quat(d->xquat + 4 * block_body_), kPi / 2));
    f[4] = static_cast<float>(d->mocap_pos[3 * mocap_ + 0]);
    f[5] = static_cast<float>(d->mocap_pos[3 * mocap_ + 1]);
    f[6] = static_cast<float>(kFixtureTop);
  }

  TaskStatus evaluate() const override {
    TaskStatus s;
    const mjData* d = plant().data();
    const double* bp = d->xpos + 3 * block_body_;
    const double dx = bp[0] - d->mocap_pos[3 * mocap_], dy = bp[1] - d->mocap_pos[3 * mocap_ + 1];
    const bool inside = std::fabs(dx) < kHoleHalf && std::fabs(dy) < kHoleHalf;
    const bool deep = bp[2] - kBlockHalf[2] < kInsertedBottom;
    const bool released = plant().joint_angle(5) > 0.25;
    s.success = inside && deep && released;
    if (bp[2] < -0.05 || std::hypot(bp[0], bp[1]) > 0.6) {
      s.failed = true;
      s.failure = "block_lost";
    } else if (block_uprightness(d->xquat + 4 * block_body_) < kToppled && bp[2] < kBlockHalf[2] - 0.002) {
      s.failed = true;
      s.failure = "block_toppled";
    }
    return s;
  }

  std::unique_ptr<So101Task> clone() const override { return std::make_unique<PickInsert>(*this); }

  void plot_target(double* xyz) const override {
    const mjData* d = plant().data();
    xyz[0] = d->mocap_pos[3 * mocap_];
    xyz[1] = d->mocap_pos[3 * mocap_ + 1];
    xyz[2] = kFixtureTop;
  }

 private:
  static constexpr int kPushTicks = 6;
  int block_body_ = -1, fixture_body_ = -1, block_qpos_ = 0, mocap_ = 0, jaw_ = -1;
  MocapPush push_;
};

// The expert: a phase machine over Cartesian targets, closed loop on the observation.
// Every target is recomputed from the observed block and hole each tick; a grasp that
// did not take (the block does not rise) or a block off the hole's axis during the
// descent sends it back a phase: these are the corrections demonstrations must show.
class PickInsertExpert final : public Expert {
 public:
  explicit PickInsertExpert(MjModelPtr model) : servo_(std::move(model)) {}
  PickInsertExpert(const PickInsertExpert&) = default;

  void reset(std::uint64_t) override {
    phase_ = Phase::kApproach;
    wait_ = 0;
    servo_.reset();
  }
  std::unique_ptr<Expert> clone() const override { return std::make_unique<PickInsertExpert>(*this); }

  bool act(const float* obs, int, float* action, int) override {
    double q[6];
    for (int i = 0; i < 6; ++i) q[i] = obs[i];
    const double block[3] = {obs[6], obs[7], obs[8]};
    const double block_yaw = obs[9];
    const double hole[3] = {obs[10], obs[11], obs[12]};
    double ee[3];
    servo_.observe(q, ee);
    const double* target = servo_.target();
    double goal[3];
    double jaw = kOpen;
    // Heights of the ee site (1.1 cm behind the fingertips). The block is held by its
    // top 1.5 cm so the fingers stay above the fixture when it is in; the SO-101 keeps
    // its tool vertical only below about 8 cm, so it carries the block just clear.
    const double grasp_z = block[2] + 0.014;
    const double carry_z = 0.068;
    // Where the ee must be for the block to be over the hole: the grasp offset is
    // observed, block relative to ee.
    const double off[2] = {ee[0] - block[0], ee[1] - block[1]};
    const double align = std::hypot(block[0] - hole[0], block[1] - hole[1]);
    const double bottom = block[2] - kBlockHalf[2];
    // The fixed finger's tip lip reaches 8 mm from the ee site (so101_body.xml): the
    // block is taken 4 mm towards the moving jaw, along the closing direction.
    const double cy = servo_.observed_closing_yaw(q);
    const double pick[2] = {block[0] - 0.004 * std::cos(cy), block[1] - 0.004 * std::sin(cy)};
    switch (phase_) {
      case Phase::kApproach:
        set_point(goal, pick[0], pick[1], carry_z);
        servo_.align_closing(q, block_yaw, kPi / 2, 0.5);
        if (near_xy(ee, goal, 0.003) && std::fabs(ee[2] - carry_z) < 0.01) phase_ = Phase::kDescend;
        break;
      case Phase::kDescend:
        set_point(goal, pick[0], pick[1], grasp_z);
        servo_.align_closing(q, block_yaw, kPi / 2, 0.5);
        if (!near_xy(ee, pick, 0.006)) phase_ = Phase::kApproach;  // pushed it: start over
        if (std::fabs(ee[2] - grasp_z) < 0.003) {
          phase_ = Phase::kClose;
          wait_ = 0;
        }
        break;
      case Phase::kClose:
        set_point(goal, target[0], target[1], target[2]);
        jaw = kClosed;
        if (++wait_ > 12) phase_ = Phase::kLift;
        break;
      case Phase::kLift:
        jaw = kClosed;
        set_point(goal, ee[0], ee[1], carry_z);
        if (ee[2] - block[2] > 0.030) {  // the block did not come along: grasp again
          phase_ = Phase::kApproach;
          break;
        }
        if (bottom > kFixtureTop + 0.004) {
          phase_ = Phase::kTransport;
          wait_ = 0;
        }
        break;
      case Phase::kTransport:
        jaw = kClosed;
        set_point(goal, hole[0] + off[0], hole[1] + off[1], carry_z);
        servo_.turn_held(q, block_yaw, kPi / 2, 0.5);  // the square block's faces to the hole's
        if (ee[2] - block[2] > 0.030) phase_ = Phase::kApproach;  // dropped
        // Held down (the block caught on the rim, the fingers on a wall) for 1.5 s: let
        // go and take it again.
        if (ee[2] < carry_z - 0.006) {
          if (++wait_ > 45) {
            phase_ = Phase::kRelease;
            wait_ = 0;
            break;
          }
        } else {
          wait_ = 0;
        }
        if (align < 0.0012 && std::fabs(block_yaw) < 0.03) {
          phase_ = Phase::kInsert;
          wait_ = 0;
          best_bottom_ = bottom;
        }
        break;
      case Phase::kInsert:
        jaw = kClosed;
        set_point(goal, hole[0] + off[0], hole[1] + off[1], std::fmax(target[2] - 0.004, kFixtureTop + 0.002));
        servo_.turn_held(q, block_yaw, kPi / 2, 0.3);
        if (bottom < best_bottom_ - 0.001) {
          best_bottom_ = bottom;
          wait_ = 0;
        }
        // Off the axis above the opening, or jammed for half a second: back up, realign.
        if ((align > 0.003 && bottom > kFixtureTop - 0.003) || ++wait_ > 15) {
          phase_ = Phase::kTransport;
          wait_ = 0;
          servo_.set_target_z(carry_z);
        }
        if (bottom < kInsertedBottom - 0.003) {
          phase_ = Phase::kRelease;
          wait_ = 0;
        }
        break;
      case Phase::kRelease:
        set_point(goal, target[0], target[1], target[2]);
        jaw = kOpen;
        if (++wait_ > 10) phase_ = Phase::kRetreat;
        break;
      case Phase::kRetreat:
        set_point(goal, target[0], target[1], carry_z);
        jaw = kOpen;
        // Let go but the block is not in: it missed or came out with the fingers. Again.
        if (align > kHoleHalf - kBlockHalf[0] + 0.001 || bottom > kInsertedBottom + 0.002) phase_ = Phase::kApproach;
        break;
    }
    // Slow near the block and the hole: the servos' P loop lags a moving target.
    const bool careful = phase_ == Phase::kDescend || phase_ == Phase::kInsert || phase_ == Phase::kLift;
    servo_.command(q, goal, careful ? 0.0012 : 0.003, jaw, action);
    return true;
  }

 private:
  enum class Phase { kApproach, kDescend, kClose, kLift, kTransport, kInsert, kRelease, kRetreat };
  static constexpr double kOpen = 0.7;
  static constexpr double kClosed = -0.17;


  So101CartesianServo servo_;
  Phase phase_ = Phase::kApproach;
  int wait_ = 0;
  double best_bottom_ = 0.0;
};

}  // namespace

std::unique_ptr<So101Task> make_so101_pick_insert(MjModelPtr model) { return std::make_unique<PickInsert>(std::move(model)); }
std::unique_ptr<Expert> make_so101_pick_insert_expert(MjModelPtr model) {
  return std::make_unique<PickInsertExpert>(std::move(model));
}

}  // namespace sim
}  // namespace dc
