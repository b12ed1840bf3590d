// so101_catch_rolling: catch a ball rolling across the table at a random speed and
// heading, and drop it into a basket (the paper's SO-101 "catch moving object" task).
//
// Observation (13): 6 joint angles (rad, from the servo encoders); ball x, y, z (m);
// basket x, y (m, centre); ball vx, vy (m/s), what a ball tracker reports (here the
// simulator's velocity, without tracker noise). The chunk policy sees one observation
// per request, so it needs the velocity in it: a policy given positions only scored
// naive 0.10 (docs/learning.md). The expert does not read it: it estimates the velocity
// from its own memory of past positions.
// Action (6): absolute joint position targets (rad) at 30 Hz.
// Scene: the ball (35 mm, 20 g) is launched from one side (|y| = 14 cm) across the front
// of the arm at 0.08-0.15 m/s, crossing y = 0 at x 0.17-0.22 m with a heading within
// +-0.2 rad of the y axis; its rolling resistance coefficient is drawn per episode. The
// basket (70 mm inside, 30 mm high walls) stands on the side the ball comes from, off its
// path, 16-20 cm from the base.
// Perturbation: a bumpy table. While the ball rolls freely, each control period it hits
// a bump with probability 0.25, which turns its heading by a normal angle (0.15 rad rms)
// and changes its speed by a normal 10 % rms, both times the perturbation knob (0 = a
// flat table). The planning copy forgets the bumps to come (forget_future): a plan
// made a second ago places the finger where the ball would have rolled on a flat table.
// Success: the ball lies in the basket (its centre inside the walls, resting on the
// table) and the jaw has let go of it. Failure: the ball rolled out of reach (more than
// 32 cm from the base).
#include <cmath>
#include <memory>

#include "experts/so101_cartesian.hpp"
#include "experts/step_towards.hpp"
#include "tasks/so101_tasks.hpp"

namespace dc {
namespace sim {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kG = 9.81;
constexpr double kBallR = 0.0175;
constexpr double kBallMass = 0.02;
constexpr double kBasketHalf = 0.035;  // inner half width
constexpr double kBasketTop = 0.03;
constexpr double kOutOfReach = 0.32;    // m from the base: the arm cannot get there
constexpr double kBumpRate = 0.25;      // per control period while rolling
constexpr double kBumpYaw = 0.15;       // rad rms heading change per bump
constexpr double kBumpSpeed = 0.10;     // relative speed change rms per bump

TaskSpec catch_rolling_spec() {
  return so101_spec("so101_catch_rolling", 360 /* 12 s */, "q[6] rad (encoders); ball x,y,z m; basket x,y m; ball vx,vy m/s (tracker)");
}

class CatchRolling final : public So101Task {
 public:
  explicit CatchRolling(MjModelPtr model) : So101Task(catch_rolling_spec(), model, 7) {
    const mjModel* m = plant().model();
    ball_body_ = body_id(m, "ball");
    basket_body_ = body_id(m, "basket");
    const int j = joint_id(m, "ball");
    ball_qpos_ = m->jnt_qposadr[j];
    ball_dof_ = m->jnt_dofadr[j];
    mocap_ = m->body_mocapid[basket_body_];
    table_geom_ = mj_name2id(m, mjOBJ_GEOM, "table");
    ball_geom_ = mj_name2id(m, mjOBJ_GEOM, "ball");
  }
  CatchRolling(const CatchRolling&) = default;

 protected:
  void randomize(Gaussian& rng, const Stochasticity& st) override {
    mjData* d = plant().data();
    const double side = rng.uniform(0.0, 1.0) < 0.5 ? 1.0 : -1.0;  // the ball comes from +y or -y
    const double xc = rng.uniform(0.17, 0.22);                      // where it crosses y = 0
    const double dev = rng.uniform(-0.2, 0.2);                      // heading off the y axis
    const double speed = rng.uniform(0.08, 0.15);
    // Rolling resistance coefficient (resisting force / weight): 0.001-0.0025, a hard
    // ball on a hard table (engineering estimate; published values for hard rolling
    // pairs are of the order of 1e-3).
    crr_ = rng.uniform(0.001, 0.0025);
    const double heading = -side * kPi / 2 + side * dev;
    const double u[2] = {std::cos(heading), std::sin(heading)};
    const double back = 0.14 / std::fabs(u[1]);
    const double start[2] = {xc - back * u[0], -back * u[1]};
    double* bq = d->qpos + ball_qpos_;
    bq[0] = start[0];
    bq[1] = start[1];
    bq[2] = kBallR;
    bq[3] = 1.0;
    bq[4] = bq[5] = bq[6] = 0.0;
    double* bv = d->qvel + ball_dof_;
    bv[0] = speed * u[0];
    bv[1] = speed * u[1];
    bv[2] = 0.0;
    // Rolling without slipping: omega = z x v / r.
    bv[3] = -bv[1] / kBallR;
    bv[4] = bv[0] / kBallR;
    bv[5] = 0.0;
    // The basket: on the ball's side of the arm, off its path (its corner at least 2.5 cm
    // clear of the rolling ball), 16-20 cm from the base.
    double bx = 0.0, by = 0.0;
    for (int attempt = 0; attempt < 50; ++attempt) {
      const double rho = rng.uniform(0.16, 0.20), th = side * rng.uniform(0.95, 1.35);
      bx = rho * std::cos(th);
      by = rho * std::sin(th);
      const double dist = std::fabs((bx - start[0]) * u[1] - (by - start[1]) * u[0]);
      if (dist > kBasketHalf * std::sqrt(2.0) + kBallR + 0.025) break;
    }
    d->mocap_pos[3 * mocap_ + 0] = bx;
    d->mocap_pos[3 * mocap_ + 1] = by;
    d->mocap_pos[3 * mocap_ + 2] = 0.0;
    bump_scale_ = st.perturbation;
    bumps_on_ = st.perturbation > 0.0;
  }

  // The bumps to come are the future; the ball's present motion and the table's rolling
  // resistance are the present and stay.
  void forget_future() override { bumps_on_ = false; }

  void on_period() override {
    mjData* d = plant().data();
    double* bv = d->qvel + ball_dof_;
    const double* bp = d->xpos + 3 * ball_body_;
    const double speed = std::hypot(bv[0], bv[1]);
    const bool free_rolling = bp[2] < kBallR + 0.002 && !touching_other();
    double* f = d->xfrc_applied + 6 * ball_body_;
    for (int k = 0; k < 6; ++k) f[k] = 0.0;
    if (!free_rolling) return;
    // Rolling resistance as a force at the centre against the motion: on a rolling ball
    // it decelerates like the resisting torque crr * N * r would (a = crr g / (7/5)).
    // Slower than it loses in one period, it comes to rest (the resistance is static
    // friction in the rolling contact then, and a constant force would reverse it).
    const double period = 1.0 / spec_.control_hz;
    if (speed > crr_ * kG / 1.4 * period) {
      f[0] = -crr_ * kBallMass * kG * bv[0] / speed;
      f[1] = -crr_ * kBallMass * kG * bv[1] / speed;
    } else {
      bv[0] = bv[1] = bv[3] = bv[4] = 0.0;
      return;
    }
    if (!bumps_on_ || speed < 0.02) return;
    if (rng_.uniform(0.0, 1.0) >= kBumpRate) return;
    const double turn = kBumpYaw * bump_scale_ * rng_();
    const double gain = std::fmax(0.5, 1.0 + kBumpSpeed * bump_scale_ * rng_());
    const double c = std::cos(turn) * gain, s = std::sin(turn) * gain;
    // Turn (and scale) the linear and the rolling angular velocity together: the ball
    // keeps rolling without slipping on its new heading.
    for (int k : {0, 3}) {
      const double x = bv[k], y = bv[k + 1];
      bv[k] = c * x - s * y;
      bv[k + 1] = s * x + c * y;
    }
  }

  void read_features(float* f) const override {
    const mjData* d = plant().data();
    const double* bp = d->xpos + 3 * ball_body_;
    f[0] = static_cast<float>(bp[0]);
    f[1] = static_cast<float>(bp[1]);
    f[2] = static_cast<float>(bp[2]);
    f[3] = static_cast<float>(d->mocap_pos[3 * mocap_ + 0]);
    f[4] = static_cast<float>(d->mocap_pos[3 * mocap_ + 1]);
    const double* bv = d->qvel + ball_dof_;
    f[5] = static_cast<float>(bv[0]);
    f[6] = static_cast<float>(bv[1]);
  }

  TaskStatus evaluate() const override {
    TaskStatus s;
    const mjData* d = plant().data();
    const double* bp = d->xpos + 3 * ball_body_;
    const double dx = bp[0] - d->mocap_pos[3 * mocap_], dy = bp[1] - d->mocap_pos[3 * mocap_ + 1];
    const bool inside = std::fabs(dx) < kBasketHalf - 0.002 && std::fabs(dy) < kBasketHalf - 0.002;
    const bool resting = bp[2] < kBallR + 0.004;
    const bool released = plant().joint_angle(5) > 0.4;
    s.success = inside && resting && released;
    if (bp[2] < -0.05 || std::hypot(bp[0], bp[1]) > kOutOfReach) {
      s.failed = true;
      s.failure = "ball_out_of_reach";
    }
    return s;
  }

  std::unique_ptr<So101Task> clone() const override { return std::make_unique<CatchRolling>(*this); }

  void plot_target(double* xyz) const override {
    const double* bp = plant().data()->xpos + 3 * ball_body_;
    for (int k = 0; k < 3; ++k) xyz[k] = bp[k];
  }

 private:
  // The ball touches something other than the table (the arm, the basket).
  bool touching_other() const {
    const mjData* d = plant().data();
    for (int i = 0; i < d->ncon; ++i) {
      const mjContact& c = d->contact[i];
      if (c.geom1 != ball_geom_ && c.geom2 != ball_geom_) continue;
      const int other = c.geom1 == ball_geom_ ? c.geom2 : c.geom1;
      if (other != table_geom_) return true;
    }
    return false;
  }

  int ball_body_ = -1, basket_body_ = -1, ball_qpos_ = 0, ball_dof_ = 0, mocap_ = 0;
  int table_geom_ = -1, ball_geom_ = -1;
  double crr_ = 0.0;
  double bump_scale_ = 1.0;
  bool bumps_on_ = true;
};

// The expert: a phase machine closed loop on the observation. It estimates the ball's
// velocity by a least-squares line through its last observed positions, predicts the
// path, and places the fixed finger across it as a stop (the moving jaw raised wide open
// above the ball's path), correcting the stop sideways every tick as the path bends.
// When the ball has come to rest against the finger it closes the jaw, lifts, carries
// the ball over the basket and lets go. A ball that did not come along, was dropped, or
// passed the finger is caught again (chasing it down its new path, or picked from
// above when it has stopped).
class CatchRollingExpert final : public Expert {
 public:
  explicit CatchRollingExpert(MjModelPtr model) : servo_(std::move(model)) {}
  CatchRollingExpert(const CatchRollingExpert&) = default;

  void reset(std::uint64_t) override {
    phase_ = Phase::kTrack;
    wait_ = 0;
    count_ = 0;
    have_stop_ = false;
    have_heading_ = false;
    servo_.reset();
  }
  std::unique_ptr<Expert> clone() const override { return std::make_unique<CatchRollingExpert>(*this); }

  bool act(const float* obs, int, float* action, int) override {
    double q[6];
    for (int i = 0; i < 6; ++i) q[i] = obs[i];
    const double ball[3] = {obs[6], obs[7], obs[8]};
    const double basket[2] = {obs[9], obs[10]};
    remember(ball);
    double ee[3];
    servo_.observe(q, ee);
    const double* target = servo_.target();
    double vel[2];
    const bool have_vel = velocity(vel);
    const double speed = have_vel ? std::hypot(vel[0], vel[1]) : 0.0;
    if (have_vel && speed > 0.03) {
      heading_[0] = vel[0] / speed;
      heading_[1] = vel[1] / speed;
      have_heading_ = true;
    }
    // The ball relative to the jaw: along the closing axis (gripper x, pointing from the
    // fixed finger to the moving jaw) and across it.
    const double cy = servo_.observed_closing_yaw(q);
    const double ax[2] = {std::cos(cy), std::sin(cy)};
    const double rel[2] = {ball[0] - ee[0], ball[1] - ee[1]};
    const double along = rel[0] * ax[0] + rel[1] * ax[1];
    const double across = -rel[0] * ax[1] + rel[1] * ax[0];
    const bool on_table = ball[2] < kBallR + 0.006;
    double goal[3] = {target[0], target[1], target[2]};
    double jaw = kWide;
    double step = 0.005;
    switch (phase_) {
      case Phase::kTrack: {
        // At rest against the fixed finger, between the fingers: close.
        if (on_table && along > 0.002 && along < 0.024 && std::fabs(across) < 0.009 && recent_speed() < 0.03) {
          phase_ = Phase::kClose;
          wait_ = 0;
          break;
        }
        if (!have_vel) {
          set_point(goal, 0.20, 0.0, kLow);
          break;
        }
        if (speed < 0.02 && on_table) {  // at rest (or nearly) elsewhere: pick it from above
          phase_ = Phase::kPickAbove;
          break;
        }
        if (!have_heading_) break;
        // The stop point on the predicted path; it only moves sideways with the path,
        // unless the ball has passed it (chase: a new stop further down the path).
        const double s_stop = have_stop_ ? (stop_[0] - ball[0]) * heading_[0] + (stop_[1] - ball[1]) * heading_[1] : -1.0;
        const double dist = have_stop_ ? std::hypot(ball[0] - stop_[0], ball[1] - stop_[1]) : 1.0;
        if (!have_stop_ || s_stop < -0.015) {
          choose_stop(ball, ee, speed);
        } else if (dist > 0.03) {
          stop_[0] = ball[0] + s_stop * heading_[0];
          stop_[1] = ball[1] + s_stop * heading_[1];
        }
        have_stop_ = true;
        // The closing axis points back along the path: the fixed finger downstream.
        if (dist > 0.04) servo_.align_closing(q, std::atan2(-heading_[1], -heading_[0]), 2 * kPi, 0.5);
        // ee so the ball, stopped against the fixed finger's pad, is at the stop point.
        // Down to the catch height only near the spot: moving low, the finger's pad could
        // touch the table and its friction hold the arm back.
        set_point(goal, stop_[0] + kStopOffset * heading_[0], stop_[1] + kStopOffset * heading_[1], kCatchZ);
        const double off_spot = std::hypot(goal[0] - ee[0], goal[1] - ee[1]);
        goal[2] = kCatchZ + std::fmin(1.0, std::fmax(0.0, (off_spot - 0.006) / 0.02)) * (kLow - kCatchZ);
        step = 0.006;
        break;
      }
      case Phase::kPickAbove: {
        // Fixed finger 6 mm beyond the ball, along the current closing axis; straight up
        // first when low, not to sweep the ball away.
        set_point(goal, ball[0] - (kStopOffset + 0.006) * ax[0], ball[1] - (kStopOffset + 0.006) * ax[1], kLow);
        if (ee[2] < kLow - 0.012) set_point(goal, target[0], target[1], kLow);
        if (speed > 0.04) {
          phase_ = Phase::kTrack;
          have_stop_ = false;
        }
        if (std::hypot(ee[0] - goal[0], ee[1] - goal[1]) < 0.004 && std::fabs(ee[2] - kLow) < 0.01) phase_ = Phase::kPickDescend;
        break;
      }
      case Phase::kPickDescend:
        set_point(goal, ball[0] - (kStopOffset + 0.006) * ax[0], ball[1] - (kStopOffset + 0.006) * ax[1], kCatchZ);
        step = 0.002;
        if (speed > 0.04) {
          phase_ = Phase::kTrack;
          have_stop_ = false;
        }
        if (std::fabs(ee[2] - kCatchZ) < 0.003) {
          phase_ = Phase::kClose;
          wait_ = 0;
        }
        break;
      case Phase::kClose:
        jaw = kClosed;
        if (++wait_ > 12) phase_ = Phase::kLift;
        break;
      case Phase::kLift:
        jaw = kClosed;
        set_point(goal, target[0], target[1], kCarryZ);
        step = 0.002;
        if (ee[2] - ball[2] > 0.03) {  // the ball did not come along: catch it again
          phase_ = Phase::kTrack;
          have_stop_ = false;
          break;
        }
        if (ball[2] > kBallR + 0.025) phase_ = Phase::kTransport;
        break;
      case Phase::kTransport: {
        jaw = kClosed;
        const double off[2] = {ee[0] - ball[0], ee[1] - ball[1]};
        set_point(goal, basket[0] + off[0], basket[1] + off[1], kCarryZ);
        step = 0.004;
        if (ee[2] - ball[2] > 0.03) {  // dropped
          phase_ = Phase::kTrack;
          have_stop_ = false;
          break;
        }
        if (std::hypot(ball[0] - basket[0], ball[1] - basket[1]) < 0.008) {
          phase_ = Phase::kRelease;
          wait_ = 0;
        }
        break;
      }
      case Phase::kRelease:
        jaw = kOpen;
        if (++wait_ > 10) phase_ = Phase::kRetreat;
        break;
      case Phase::kRetreat:
        jaw = kOpen;
        set_point(goal, target[0], target[1], kCarryZ);
        if (!(std::fabs(ball[0] - basket[0]) < kBasketHalf && std::fabs(ball[1] - basket[1]) < kBasketHalf) && on_table) {
          phase_ = Phase::kTrack;  // it bounced out
          have_stop_ = false;
        }
        break;
    }
    servo_.command(q, goal, step, jaw, action);
    return true;
  }

 private:
  enum class Phase { kTrack, kPickAbove, kPickDescend, kClose, kLift, kTransport, kRelease, kRetreat };
  static constexpr double kWide = 1.4;     // moving jaw raised above the rolling ball
  static constexpr double kOpen = 0.7;
  static constexpr double kClosed = -0.17;
  // Heights of the ee site: at kCatchZ the fixed finger's pad (bottom 10.8 mm below the
  // ee) clears the table by 10 mm and meets the ball at its equator (the pad rubbing on
  // the table, friction 1.5, would hold the arm back); kLow clears the ball's top.
  static constexpr double kCatchZ = 0.021;
  static constexpr double kLow = 0.06;
  static constexpr double kCarryZ = 0.075;
  // The fixed finger's pad face is 8.2 mm from the ee axis (so101_body.xml): a ball
  // resting against it has its centre r - 8.2 mm from the axis, on the moving jaw's side.
  static constexpr double kStopOffset = kBallR - 0.0082;
  static constexpr int kHistory = 8;


  void remember(const double* ball) {
    for (int i = kHistory - 1; i > 0; --i) {
      hist_[i][0] = hist_[i - 1][0];
      hist_[i][1] = hist_[i - 1][1];
    }
    hist_[0][0] = ball[0];
    hist_[0][1] = ball[1];
    if (count_ < kHistory) ++count_;
  }

  // Speed over the last two periods only (m/s): has the ball come to rest?
  double recent_speed() const {
    if (count_ < 3) return 1.0;
    return std::hypot(hist_[0][0] - hist_[2][0], hist_[0][1] - hist_[2][1]) * 15.0;
  }

  // Least-squares slope through the remembered positions (m/s).
  bool velocity(double* v) const {
    const int n = count_;
    if (n < 4) return false;
    double tm = 0.0, xm = 0.0, ym = 0.0;
    for (int i = 0; i < n; ++i) {
      tm += -i;
      xm += hist_[i][0];
      ym += hist_[i][1];
    }
    tm /= n;
    xm /= n;
    ym /= n;
    double stt = 0.0, stx = 0.0, sty = 0.0;
    for (int i = 0; i < n; ++i) {
      const double t = -i - tm;
      stt += t * t;
      stx += t * (hist_[i][0] - xm);
      sty += t * (hist_[i][1] - ym);
    }
    v[0] = stx / stt * 30.0;
    v[1] = sty / stt * 30.0;
    return true;
  }

  // A stop point on the predicted path, far enough ahead that the finger gets there
  // before the ball, inside the band where the arm keeps its tool vertical.
  void choose_stop(const double* ball, const double* ee, double speed) {
    const double s_ee = (ee[0] - ball[0]) * heading_[0] + (ee[1] - ball[1]) * heading_[1];
    const double lat = std::fabs(-(ee[0] - ball[0]) * heading_[1] + (ee[1] - ball[1]) * heading_[0]);
    // The finger moves at about 0.12 m/s: time to cover the sideways gap, plus margin.
    const double s_min = 0.03 + speed * (lat / 0.12 + 0.3);
    double s = std::fmax(s_ee, s_min);
    for (int k = 0; k < 60; ++k, s += 0.005) {
      const double x = ball[0] + s * heading_[0], y = ball[1] + s * heading_[1];
      const double r = std::hypot(x, y);
      if (r > 0.16 && r < 0.25) break;
    }
    stop_[0] = ball[0] + s * heading_[0];
    stop_[1] = ball[1] + s * heading_[1];
  }

  So101CartesianServo servo_;
  Phase phase_ = Phase::kTrack;
  int wait_ = 0;
  double hist_[kHistory][2] = {};
  int count_ = 0;
  double heading_[2] = {0.0, -1.0};
  bool have_heading_ = false;
  double stop_[2] = {};
  bool have_stop_ = false;
};

}  // namespace

std::unique_ptr<So101Task> make_so101_catch_rolling(MjModelPtr model) { return std::make_unique<CatchRolling>(std::move(model)); }
std::unique_ptr<Expert> make_so101_catch_rolling_expert(MjModelPtr model) {
  return std::make_unique<CatchRollingExpert>(std::move(model));
}

}  // namespace sim
}  // namespace dc
