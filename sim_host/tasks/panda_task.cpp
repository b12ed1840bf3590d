#include "tasks/panda_task.hpp"

#include <cmath>

namespace dc {
namespace sim {

PandaTask::PandaTask(TaskSpec spec, MjModelPtr model, int feature_count)
    : spec_(std::move(spec)),
      model_(std::move(model)),
      data_(mj_makeData(model_.get())),
      arm_(model_.get()),
      bus_(this),
      hand_(this),
      sensor_(this, feature_count),
      board_(bus_, hand_, &sensor_),
      loop_(board_, forward_, kActionDim) {
  spec_.obs_dim = kJoints + 1 + feature_count;
  spec_.action_dim = kActionDim;
}

PandaTask::PandaTask(const PandaTask& other)
    : SimTask(),
      spec_(other.spec_),
      rng_(other.rng_),
      stochasticity_(other.stochasticity_),
      ticks_(other.ticks_),
      period_ticks_(other.period_ticks_),
      model_(other.model_),
      data_(mj_makeData(other.model_.get())),
      arm_(other.arm_),
      noise_(other.noise_),
      sigma_(other.sigma_),
      bus_(this),
      hand_(this),
      sensor_(this, other.sensor_.n_),
      board_(bus_, hand_, &sensor_),
      loop_(board_, forward_, kActionDim) {
  mj_copyData(data_.get(), model_.get(), other.data_.get());
  board_.copy_state(other.board_);  // counters and the last command (the fallback of a NaN)
  set_safety_filter(other.loop_.safety_on());
}

void PandaTask::home_pose(double* q) const {
  const double ready[kJoints] = {0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398};
  for (int i = 0; i < kJoints; ++i) q[i] = ready[i];
}

void PandaTask::reset(std::uint64_t seed, const Stochasticity& stochasticity) {
  stochasticity_ = stochasticity;
  rng_.reseed(seed);
  ticks_ = 0;
  period_ticks_ = 0;
  mj_resetData(model_.get(), data_.get());
  double q[kJoints];
  home_pose(q);
  arm_.reset(data_.get(), q, 0.08);
  randomize(rng_, stochasticity);
  mj_forward(model_.get(), data_.get());
  arm_.reset(data_.get(), q, 0.08);  // captures the state with the scene in place
  board_.reset();
  loop_.scene_reset();  // the safety filter starts from the arm's new pose
  sigma_ = stochasticity.sigma;
  noise_.reseed(seed ^ 0xA5A5A5A5A5A5A5A5ULL);
}

double PandaTask::noise(int i) {
  if (sigma_ <= 0.0) return 0.0;
  return sigma_ * spec_.action_scale[static_cast<std::size_t>(i)] * noise_();
}

hal::Status PandaTask::ArmBus::read_state(float* q, float* dq, int n) {
  if (n != kJoints) return hal::Status::kBadReply;
  const PandaState& s = task_->arm_.state();
  for (int i = 0; i < n; ++i) {
    q[i] = static_cast<float>(s.q[static_cast<std::size_t>(i)]);
    dq[i] = static_cast<float>(s.dq[static_cast<std::size_t>(i)]);
  }
  return hal::Status::kOk;
}

hal::Status PandaTask::ArmBus::write_position_targets(const float* q, int n) {
  if (n != kJoints) return hal::Status::kBadReply;
  PandaJoints target;
  for (int i = 0; i < n; ++i) target[static_cast<std::size_t>(i)] = static_cast<double>(q[i]) + task_->noise(i);
  return task_->arm_.set_target(target) ? hal::Status::kOk : hal::Status::kDeviceFault;
}

hal::Status PandaTask::ArmBus::fault() const {
  return task_->arm_.in_reflex() ? hal::Status::kDeviceFault : hal::Status::kOk;
}

hal::Status PandaTask::Hand::read_width(float* width) {
  *width = static_cast<float>(task_->arm_.gripper_width());
  return hal::Status::kOk;
}

hal::Status PandaTask::Hand::write_width_target(float width) {
  const double w = static_cast<double>(width) + task_->noise(kJoints);
  return task_->arm_.set_gripper_width(w) ? hal::Status::kOk : hal::Status::kBadReply;
}

hal::Status PandaTask::Sensor::read(float* features, int n) {
  if (n != n_) return hal::Status::kBadReply;
  task_->read_features(features);
  return hal::Status::kOk;
}

hal::Status PandaTask::control_tick(firmware::ActionSource& source) {
  forward_.target = &source;
  return loop_.tick();
}

int PandaTask::period_steps() const {
  return static_cast<int>(std::lround(1.0 / (spec_.control_hz * model_->opt.timestep)));
}

void PandaTask::advance() {
  const int steps = period_steps();
  for (int k = 0; k < steps; ++k) arm_.step(data_.get());
  ++ticks_;
  on_period();
}

void PandaTask::step_ticks(int n) {
  const int steps = period_steps();
  for (int k = 0; k < n; ++k) {
    arm_.step(data_.get());
    if (++period_ticks_ >= steps) {
      period_ticks_ = 0;
      ++ticks_;
      on_period();
    }
  }
}

std::unique_ptr<SimTask> PandaTask::clean_copy() const {
  std::unique_ptr<PandaTask> c = clone();
  c->stochasticity_.sigma = 0.0;
  c->sigma_ = 0.0;
  c->forget_future();
  return c;
}

TaskStatus PandaTask::status() const {
  if (arm_.in_reflex()) {
    TaskStatus s;
    s.failed = true;
    const ReflexSet r = arm_.reflex();
    for (int i = 0; i < kReflexKinds; ++i) {
      if (r.has(reflex_from_index(i))) {
        s.failure = reflex_name(reflex_from_index(i));
        break;
      }
    }
    s.detail = arm_.reflex_contacts();
    return s;
  }
  return evaluate();
}

void PandaTask::trace(std::vector<double>* v, std::vector<std::string>* names) const {
  constexpr double kDeg = 180.0 / 3.14159265358979323846;
  const int j = 1;  // joint 2 (shoulder): the most loaded joint
  double target[3];
  plot_target(target);
  const PandaState& s = arm_.state();
  const auto& p = s.ee_pos;
  // Column names shared with the SO-101 plots: "servo" = the joint 2 drive here
  // (goal = generator target, measured = q, rotor = the 1 kHz command q_d, true = q).
  *names = {"t", "servo_goal_deg", "servo_measured_deg", "servo_rotor_deg", "servo_true_deg",
            "ee_x", "ee_y", "ee_z", "target_x", "target_y", "target_z"};
  *v = {data_->time, arm_.generator().target()[j] * kDeg, s.q[j] * kDeg, s.q_d[j] * kDeg, s.q[j] * kDeg,
        p[0], p[1], p[2], target[0], target[1], target[2]};
}

}  // namespace sim
}  // namespace dc
