#include "tasks/so101_task.hpp"

#include <cmath>
#include <cstring>

#include "experts/so101_kinematics.hpp"

namespace dc {
namespace sim {

TaskSpec so101_spec(std::string name, int episode_steps, std::string observation_doc) {
  TaskSpec s;
  s.name = std::move(name);
  s.control_hz = 30;
  s.chunk_length = 30;
  s.execution_horizon = 30;
  s.episode_steps = episode_steps;
  s.action_scale = {0.0349, 0.0349, 0.0349, 0.0349, 0.0349, 0.0873};
  s.observation_doc = std::move(observation_doc);
  s.action_doc = "joint position targets[6] rad: shoulder_pan shoulder_lift elbow_flex wrist_flex wrist_roll gripper";
  return s;
}

double yaw_of_quat(const double* q) {
  return std::atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
}

boards::so101::Calibration sim_calibration(const mjModel* m) {
  boards::so101::Calibration cal;
  for (int i = 0; i < So101Plant::kJoints; ++i) {
    const int j = joint_id(m, So101Plant::kJointNames[i]);
    boards::so101::JointCalibration& c = cal.joint[i];
    c.zero_count = 2048;
    c.direction = 1;
    if (j >= 0 && m->jnt_limited[j]) {
      c.range_min = Sts3215Servo::quantize(m->jnt_range[2 * j]);
      c.range_max = Sts3215Servo::quantize(m->jnt_range[2 * j + 1]);
    }
  }
  return cal;
}

So101Task::So101Task(TaskSpec spec, MjModelPtr model, int feature_count)
    : spec_(std::move(spec)),
      plant_(model, So101Plant::servo_config()),
      bus_(&plant_),
      sensor_(this, feature_count),
      board_(bus_, &sensor_, sim_calibration(plant_.model())),
      loop_(board_, forward_, kJoints) {
  spec_.obs_dim = kJoints + feature_count;
  spec_.action_dim = kJoints;
  So101Kinematics kin(std::move(model));
  const double target[3] = {0.20, 0.0, 0.07};
  const double seed[kJoints] = {0.0, 0.2, 0.2, 1.1, 0.0487, 0.0};
  double q[kJoints];
  kin.solve(target, seed, q);
  for (int i = 0; i < 4; ++i) home_[i] = q[i];
  home_[4] = 0.0487;  // wrist roll
  home_[5] = 0.0;     // jaw
}

So101Task::So101Task(const So101Task& other)
    : SimTask(),
      spec_(other.spec_),
      rng_(other.rng_),
      stochasticity_(other.stochasticity_),
      ticks_(other.ticks_),
      plant_(other.plant_),
      bus_(&plant_),
      sensor_(this, other.sensor_.n_),
      board_(bus_, &sensor_, other.board_.calibration()),
      loop_(board_, forward_, kJoints) {
  bus_.copy_noise_state(other.bus_);
  std::memcpy(home_, other.home_, sizeof home_);
  set_safety_filter(other.loop_.safety_on());
}

void So101Task::reset(std::uint64_t seed, const Stochasticity& stochasticity) {
  stochasticity_ = stochasticity;
  rng_.reseed(seed);
  ticks_ = 0;
  mj_resetData(plant_.model(), plant_.data());
  plant_.set_backlash(stochasticity.backlash_deg * 3.14159265358979323846 / 180.0);
  plant_.reset_arm(home_);
  randomize(rng_, stochasticity);
  mj_forward(plant_.model(), plant_.data());
  double scale[kJoints];
  for (int i = 0; i < kJoints; ++i) scale[i] = spec_.action_scale[static_cast<std::size_t>(i)];
  bus_.set_action_noise(stochasticity.sigma, scale, seed ^ 0xA5A5A5A5A5A5A5A5ULL);
  loop_.scene_reset();  // the safety filter starts from the arm's new pose
}

hal::Status So101Task::control_tick(firmware::ActionSource& source) {
  forward_.target = &source;
  return loop_.tick();
}

void So101Task::advance() {
  plant_.step(1.0 / spec_.control_hz);
  ++ticks_;
  on_period();
}

std::unique_ptr<SimTask> So101Task::clean_copy() const {
  std::unique_ptr<So101Task> c = clone();
  c->stochasticity_.sigma = 0.0;
  c->stochasticity_.backlash_deg = 0.0;
  c->bus_.set_action_noise(0.0, nullptr, 0);
  c->plant_.set_backlash(0.0);
  c->forget_future();
  return c;
}

hal::Status So101Task::Sensor::read(float* features, int n) {
  if (n != n_) return hal::Status::kBadReply;
  task_->read_features(features);
  return hal::Status::kOk;
}

void So101Task::trace(std::vector<double>* v, std::vector<std::string>* names) const {
  constexpr double kDeg = 180.0 / 3.14159265358979323846;
  const int j = 1;  // shoulder_lift: the most loaded joint shows backlash best
  const Sts3215Servo& s = plant_.servo(j);
  double target[3];
  plot_target(target);
  const int ee = site_id(plant_.model(), "ee");
  const double* p = ee >= 0 ? plant_.data()->site_xpos + 3 * ee : target;
  *names = {"t", "servo_goal_deg", "servo_measured_deg", "servo_rotor_deg", "servo_true_deg",
            "ee_x", "ee_y", "ee_z", "target_x", "target_y", "target_z"};
  *v = {plant_.time(), Sts3215Servo::counts_to_rad(s.goal_position()) * kDeg,
        Sts3215Servo::counts_to_rad(s.present_position()) * kDeg, s.rotor_angle() * kDeg,
        plant_.joint_angle(j) * kDeg, p[0], p[1], p[2], target[0], target[1], target[2]};
}

}  // namespace sim
}  // namespace dc
