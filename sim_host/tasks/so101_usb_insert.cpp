// so101_usb_insert: unplug a USB-A-like plug from port A of a two-port hub and insert it
// into port B (the paper's SO-101 USB unplug / insert experiment; precision: 0.7 mm
// clearance per side behind a 2 mm lead-in chamfer). Scene and sources:
// sim_host/models/so101_usb_insert.xml, docs/task-so101_usb_insert.md.
//
// Observation (14): 6 joint angles (rad, from the servo encoders); plug tip x, y, z (m,
// the centre of the shell's front face) and plug yaw modulo 180 deg (rad, the direction
// of its thin axis, in [-pi/2, pi/2)); port B x, y (centre of its opening) and z (opening
// height) (m) and port B yaw modulo 180 deg (rad, the direction of its thin axis).
// Action (6): absolute joint position targets (rad) at 30 Hz.
// Randomised: hub position (x 0.175-0.215 m, y -0.04-0.04 m) and yaw (+-0.6 rad), which
// of the two ports holds the plug (the other one is the target B).
// Latch: over the last 2 mm of a port a 10 N pull holds the plug in (the receptacle's
// spring tabs in the shell's dimples; 10 N is the USB 2.0 minimum extraction force):
// unplugging takes a real pull straight up, the arm winds up against it and the plug
// snaps free (stick-slip). The insertion force is not modelled (the latch pulls the plug
// home over the last 2 mm).
// Perturbation: when the carried plug first comes over port B (within 1.5 mm of its axis,
// its tip less than 12 mm above the opening), after a random delay of up to 0.2 s the hub
// is bumped 1.5-3 cm (times the perturbation knob) in a random direction over 0.13 s
// (a knock on the desk, a tug on the hub's own cable). The expert settles over the port
// (entering within 1.5 mm) for at least 0.27 s before it inserts, so the bump always
// comes before the plug is in.
// Success: the plug is seated in port B (its tip less than 2.5 mm above the seated depth,
// within 2 mm of the port's axis, upright) and the gripper has let go (jaw opened).
// Failure: the plug toppled (tilted past 45 deg): its cable pulls a plug that is let go
// anywhere but in a port over, and a top-down gripper cannot stand a lying plug up again;
// or the plug was lost off the table.
#include <cmath>
#include <memory>

#include "experts/so101_cartesian.hpp"
#include "experts/step_towards.hpp"
#include "tasks/mocap_push.hpp"
#include "tasks/so101_tasks.hpp"

namespace dc {
namespace sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Geometry of so101_usb_insert.xml.
constexpr double kHubTop = 0.020;          // port opening height
constexpr double kSeatedTip = 0.008;       // tip height of a seated plug (12 mm shell)
constexpr double kPlugHeight = 0.034;      // shell 12 mm + overmold 22 mm
constexpr double kPortOffset = 0.020;      // ports at hub-local y = -+20 mm
constexpr double kHoleHalf[2] = {0.00295, 0.0067};  // hole half sizes, hub-local x, y
constexpr double kSeatedTol = 0.0025;      // success: tip within 2.5 mm of seated
constexpr double kLatchTravel = 0.002;     // the latch acts in the last 2 mm
constexpr double kLatchForce = 10.0;       // N, USB 2.0 minimum extraction force

TaskSpec usb_insert_spec() {
  return so101_spec("so101_usb_insert", 450 /* 15 s */, "q[6] rad (encoders); plug tip x,y,z m, plug yaw mod 180 deg rad; port B x,y m, opening z m, port B yaw mod 180 deg rad");
}

class UsbInsert final : public So101Task {
 public:
  explicit UsbInsert(MjModelPtr model) : So101Task(usb_insert_spec(), model, 8) {
    const mjModel* m = plant().model();
    plug_body_ = body_id(m, "plug");
    hub_body_ = body_id(m, "hub");
    plug_qpos_ = m->jnt_qposadr[joint_id(m, "plug")];
    mocap_ = m->body_mocapid[hub_body_];
  }
  UsbInsert(const UsbInsert&) = default;

  // Port k's opening centre (x, y) and the hub's yaw.
  void port(int k, double* xy) const {
    const mjData* d = plant().data();
    const double yaw = hub_yaw();
    const double ly = k == 0 ? -kPortOffset : kPortOffset;
    xy[0] = d->mocap_pos[3 * mocap_ + 0] - std::sin(yaw) * ly;
    xy[1] = d->mocap_pos[3 * mocap_ + 1] + std::cos(yaw) * ly;
  }
  double hub_yaw() const { return yaw_of_quat(plant().data()->mocap_quat + 4 * mocap_); }
  int target_port() const { return target_; }

 protected:
  void randomize(Gaussian& rng, const Stochasticity& st) override {
    mjData* d = plant().data();
    const double hx = rng.uniform(0.175, 0.215), hy = rng.uniform(-0.04, 0.04), yaw = rng.uniform(-0.6, 0.6);
    target_ = rng.uniform(0.0, 1.0) < 0.5 ? 0 : 1;
    d->mocap_pos[3 * mocap_ + 0] = hx;
    d->mocap_pos[3 * mocap_ + 1] = hy;
    d->mocap_pos[3 * mocap_ + 2] = 0.0;
    double* hq = d->mocap_quat + 4 * mocap_;
    hq[0] = std::cos(yaw / 2);
    hq[1] = hq[2] = 0.0;
    hq[3] = std::sin(yaw / 2);
    // The plug seated in the other port (A), its thin axis along the hub's x.
    double a[2];
    port(1 - target_, a);
    double* pq = d->qpos + plug_qpos_;
    pq[0] = a[0];
    pq[1] = a[1];
    pq[2] = kSeatedTip;
    pq[3] = hq[0];
    pq[4] = pq[5] = 0.0;
    pq[6] = hq[3];
    // The bump (see the header): delay up to 12 ticks, 1.5-3 cm, sliding 4 ticks, the hub
    // staying within reach.
    const double hub_xy[2] = {hx, hy};
    push_.plan(rng, hub_xy, 6.0, 0.015, 0.03, st.perturbation, {0.165, 0.225, -0.06, 0.06}, kPushTicks);
    mj_kinematics(plant().model(), d);
    latch();
  }

  void forget_future() override { push_.forget_future(ticks_); }

  void on_period() override {
    mjData* d = plant().data();
    const double* tip = d->xpos + 3 * plug_body_;
    bool over_b = false;
    if (!push_.armed()) {
      double b[2];
      port(target_, b);
      over_b = std::hypot(tip[0] - b[0], tip[1] - b[1]) < 0.0015 && tip[2] < kHubTop + 0.012;
    }
    push_.on_period(ticks_, over_b, d->mocap_pos + 3 * mocap_);
    latch();
  }

  // The latch: a pull into whichever port the plug's tip is in, over its last 2 mm; set
  // for the coming control period.
  void latch() {
    mjData* d = plant().data();
    const double* tip = d->xpos + 3 * plug_body_;
    double* f = d->xfrc_applied + 6 * plug_body_;
    f[2] = 0.0;
    for (int k = 0; k < 2; ++k)
      if (in_port(k) && tip[2] < kSeatedTip + kLatchTravel) f[2] = -kLatchForce;
  }

  void read_features(float* f) const override {
    const mjData* d = plant().data();
    const double* tip = d->xpos + 3 * plug_body_;
    double b[2];
    port(target_, b);
    f[0] = static_cast<float>(tip[0]);
    f[1] = static_cast<float>(tip[1]);
    f[2] = static_cast<float>(tip[2]);
    f[3] = static_cast<float>(wrap_period(yaw_of_quat(d->xquat + 4 * plug_body_), kPi));
    f[4] = static_cast<float>(b[0]);
    f[5] = static_cast<float>(b[1]);
    f[6] = static_cast<float>(kHubTop);
    f[7] = static_cast<float>(wrap_period(hub_yaw(), kPi));
  }

  TaskStatus evaluate() const override {
    TaskStatus s;
    const mjData* d = plant().data();
    const double* tip = d->xpos + 3 * plug_body_;
    const double upright = d->xmat[9 * plug_body_ + 8];
    double b[2];
    port(target_, b);
    const bool seated = std::hypot(tip[0] - b[0], tip[1] - b[1]) < 0.002 && tip[2] < kSeatedTip + kSeatedTol && upright > 0.95;
    const bool released = plant().joint_angle(5) > 0.25;
    s.success = seated && released;
    if (tip[2] < -0.05 || std::hypot(tip[0], tip[1]) > 0.6) {
      s.failed = true;
      s.failure = "plug_lost";
    } else if (upright < 0.7) {
      s.failed = true;
      s.failure = "plug_toppled";
    }
    return s;
  }

  std::unique_ptr<So101Task> clone() const override { return std::make_unique<UsbInsert>(*this); }

  void plot_target(double* xyz) const override {
    port(target_, xyz);
    xyz[2] = kHubTop;
  }

 private:
  static constexpr int kPushTicks = 4;

  // The plug's tip inside port k's hole (hub frame), below the opening.
  bool in_port(int k) const {
    const mjData* d = plant().data();
    const double* tip = d->xpos + 3 * plug_body_;
    double c[2];
    port(k, c);
    const double yaw = hub_yaw(), dx = tip[0] - c[0], dy = tip[1] - c[1];
    const double lx = std::cos(yaw) * dx + std::sin(yaw) * dy, ly = -std::sin(yaw) * dx + std::cos(yaw) * dy;
    return std::fabs(lx) < kHoleHalf[0] && std::fabs(ly) < kHoleHalf[1] && tip[2] < kHubTop;
  }

  int plug_body_ = -1, hub_body_ = -1, plug_qpos_ = 0, mocap_ = 0;
  int target_ = 1;
  MocapPush push_;
};

// The expert: a phase machine over Cartesian targets, closed loop on the observation.
// Take the plug by its overmold, pull it straight up out of port A, carry it over port B
// turning it to the port's yaw, settle, insert, let go. Corrections: a plug that did not
// come along (the grasp slipped) or is no longer in the hand is grasped again; a plug off
// the port's axis above the opening (the hub moved) or jammed sends it back to align; a
// plug left anywhere but seated in port B is picked up again.
class UsbInsertExpert final : public Expert {
 public:
  explicit UsbInsertExpert(MjModelPtr model) : servo_(std::move(model)) {}
  UsbInsertExpert(const UsbInsertExpert&) = default;

  void reset(std::uint64_t) override {
    phase_ = Phase::kApproach;
    wait_ = 0;
    blocked_ = 0;
    filt_[0] = filt_[1] = 0.0;
    servo_.reset();
  }
  std::unique_ptr<Expert> clone() const override { return std::make_unique<UsbInsertExpert>(*this); }

  bool act(const float* obs, int, float* action, int) override {
    double q[6];
    for (int i = 0; i < 6; ++i) q[i] = obs[i];
    const double tip[3] = {obs[6], obs[7], obs[8]};
    const double plug_yaw = obs[9];
    const double port[3] = {obs[10], obs[11], obs[12]};
    const double port_yaw = obs[13];
    double ee[3];
    servo_.observe(q, ee);
    const double* target = servo_.target();
    double goal[3];
    double jaw = kOpen;
    // Heights of the ee site (1.1 cm behind the fingertips): grasp 6 mm below the
    // overmold's top (the fingertips 5 mm above its bottom, clear of the hub); carry with
    // the tip 4 mm above the opening; approach with the fingertips 10 mm over the cable.
    const double grasp_z = tip[2] + kGraspAbove;
    const double approach_z = tip[2] + kPlugHeight + 0.026;
    const double carry_z = kHubTop + 0.004 + kGraspAbove;
    const double insert_z = kSeatedTip - 0.001 + kGraspAbove;
    const double off[2] = {ee[0] - tip[0], ee[1] - tip[1]};
    const double align = std::hypot(tip[0] - port[0], tip[1] - port[1]);
    const double yaw_err = wrap_period(plug_yaw - port_yaw, kPi);
    for (int k = 0; k < 2; ++k) filt_[k] += 0.25 * (tip[k] - port[k] - filt_[k]);
    const double filt_align = std::hypot(filt_[0], filt_[1]);
    const double hold = ee[2] - tip[2];  // about kGraspAbove while held
    const bool seated_b = align < 0.002 && tip[2] < kSeatedTip + kSeatedTol;
    // The ee over the plug's axis: the fixed finger's lip, 8.2 mm behind the ee site along
    // the closing direction, is 2.2 mm clear of the 12 mm overmold; the closing jaw
    // presses the plug onto it.
    const double cy = servo_.observed_closing_yaw(q);
    const double pick[2] = {tip[0], tip[1]};
    const double grip_yaw_err = std::fabs(wrap_period(cy - plug_yaw, kPi));
    switch (phase_) {
      case Phase::kApproach:
        set_point(goal, pick[0], pick[1], approach_z);
        servo_.align_closing(q, plug_yaw, kPi, 0.5);
        if (near_xy(ee, goal, 0.003) && std::fabs(ee[2] - approach_z) < 0.005 && grip_yaw_err < 0.06) {
          phase_ = Phase::kDescend;
          blocked_ = 0;
        }
        break;
      case Phase::kDescend:
        set_point(goal, pick[0], pick[1], grasp_z);
        servo_.align_closing(q, plug_yaw, kPi, 0.5);
        // Moved, or a finger landed on the overmold (the arm stays behind its target):
        // start over.
        blocked_ = ee[2] - target[2] > 0.005 ? blocked_ + 1 : 0;
        if (!near_xy(ee, pick, 0.005) || blocked_ > 6) phase_ = Phase::kApproach;
        if (std::fabs(ee[2] - grasp_z) < 0.003) {
          phase_ = Phase::kClose;
          wait_ = 0;
        }
        break;
      case Phase::kClose:
        set_point(goal, target[0], target[1], target[2]);
        jaw = kClosed;
        if (++wait_ > 12) {
          phase_ = Phase::kPull;
          wait_ = 0;
        }
        break;
      case Phase::kPull:
        // Straight up, slowly: the latch lets go after a real pull.
        jaw = kClosed;
        set_point(goal, target[0], target[1], carry_z);
        if (hold > kGraspAbove + 0.008) {  // the plug stayed behind: grasp again
          phase_ = Phase::kApproach;
          break;
        }
        if (tip[2] > kHubTop + 0.002) phase_ = Phase::kTransport;
        break;
      case Phase::kTransport:
        jaw = kClosed;
        set_point(goal, port[0] + off[0], port[1] + off[1], carry_z);
        servo_.turn_held(q, yaw_err, kPi, 0.5);  // the plug's long side to the port's
        if (std::fabs(hold - kGraspAbove) > 0.008 || std::hypot(off[0], off[1]) > 0.012) {
          phase_ = Phase::kRetreat;  // no longer in the hand
          break;
        }
        if (filt_align < 0.0015 && align < 0.0015 && std::fabs(yaw_err) < 0.05 && std::fabs(ee[2] - carry_z) < 0.004) {
          phase_ = Phase::kSettle;
          wait_ = 0;
        }
        break;
      case Phase::kSettle:
        // Let the servos' oscillation die down over the port before a 0.7 mm fit.
        jaw = kClosed;
        set_point(goal, port[0] + off[0], port[1] + off[1], carry_z);
        servo_.turn_held(q, yaw_err, kPi, 0.3);
        // The executed-action noise jitters the plug by +-1.5 mm: judge the filtered
        // offset; a jump of several mm means the hub moved.
        if (filt_align > 0.004 || align > 0.006 || std::fabs(yaw_err) > 0.1) phase_ = Phase::kTransport;
        else if (++wait_ >= kSettleTicks && filt_align < 0.0012) {
          phase_ = Phase::kInsert;
          wait_ = 0;
          best_tip_ = tip[2];
        }
        break;
      case Phase::kInsert:
        jaw = kClosed;
        set_point(goal, port[0] + off[0], port[1] + off[1], insert_z);
        servo_.turn_held(q, yaw_err, kPi, 0.3);
        if (tip[2] < best_tip_ - 0.0005) {
          best_tip_ = tip[2];
          wait_ = 0;
        }
        // Off the axis above the opening (the hub moved), or jammed for half a second:
        // back up, realign.
        if (((filt_align > 0.003 || align > 0.005) && tip[2] > kHubTop - 0.001) || ++wait_ > 15) {
          phase_ = Phase::kTransport;
          servo_.set_target_z(carry_z);
        }
        if (tip[2] < kSeatedTip + 0.0015 && align < 0.002) {
          phase_ = Phase::kRelease;
          wait_ = 0;
        }
        break;
      case Phase::kRelease:
        set_point(goal, target[0], target[1], target[2]);
        jaw = kOpen;
        if (++wait_ > 8) phase_ = Phase::kRetreat;
        break;
      case Phase::kRetreat:
        // Up and clear of the plug; if it is anywhere but seated in port B, take it again.
        jaw = kOpen;
        set_point(goal, target[0], target[1], std::fmax(approach_z, carry_z));
        if (!seated_b && ee[2] > approach_z - 0.008) phase_ = Phase::kApproach;
        break;
    }
    const bool careful = phase_ == Phase::kDescend || phase_ == Phase::kPull;
    servo_.command(q, goal, careful ? 0.0012 : phase_ == Phase::kInsert ? 0.0025 : 0.003, jaw, action);
    return true;
  }

 private:
  enum class Phase { kApproach, kDescend, kClose, kPull, kTransport, kSettle, kInsert, kRelease, kRetreat };
  static constexpr double kOpen = 0.35;
  static constexpr double kClosed = -0.17;
  static constexpr double kGraspAbove = kPlugHeight - 0.006;  // ee above the tip when held
  static constexpr int kSettleTicks = 8;


  So101CartesianServo servo_;
  Phase phase_ = Phase::kApproach;
  int wait_ = 0;
  int blocked_ = 0;
  double best_tip_ = 0.0;
  double filt_[2] = {};  // low-pass filtered plug-to-port offset (x, y)
};

}  // namespace

std::unique_ptr<So101Task> make_so101_usb_insert(MjModelPtr model) { return std::make_unique<UsbInsert>(std::move(model)); }
std::unique_ptr<Expert> make_so101_usb_insert_expert(MjModelPtr model) {
  return std::make_unique<UsbInsertExpert>(std::move(model));
}

}  // namespace sim
}  // namespace dc
