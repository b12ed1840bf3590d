// Base of the Panda tasks: the MuJoCo scene, the simulated Panda (PandaArm: 1 kHz joint
// impedance, motion generator, reflexes) behind a hal::JointBus, the hand behind the
// board's gripper port, the Panda board and the firmware control loop, wired as on a
// real robot. A task adds its scene objects, their randomisation, the object features
// and the success test.
//
// Time: one control period (0.1 s at 10 Hz) = 100 arm ticks of 1 ms.
// Executed-action noise (SPEC: a + eps, eps ~ N(0, sigma^2 I) in normalised action
// units, TaskSpec::action_scale per dimension) is added on the way to the arm, after the
// board's clamp, so every action source meets it in the same place. A reflex ends the
// episode as failed, TaskStatus::failure = the reflex's libfranka name.
#pragma once

#include <memory>

#include "dreamchunk/firmware/control_loop.hpp"
#include "panda/panda_arm.hpp"
#include "panda/panda_board.hpp"
#include "sim/gaussian.hpp"
#include "sim/mujoco_model.hpp"
#include "tasks/task.hpp"

namespace dc {
namespace sim {

class PandaTask : public SimTask {
 public:
  static constexpr int kMaxObs = 32;
  static constexpr int kJoints = kPandaJoints;
  static constexpr int kActionDim = boards::panda::kActionDim;

  const TaskSpec& spec() const override { return spec_; }
  void reset(std::uint64_t seed, const Stochasticity& stochasticity) override;
  hal::Status control_tick(firmware::ActionSource& source) override;
  void advance() override;
  std::unique_ptr<SimTask> clean_copy() const override;
  const float* last_observation() const override { return loop_.observation(); }
  const float* last_action() const override { return loop_.action(); }
  void set_safety_filter(bool on) override {
    if (on) loop_.enable_safety(boards::panda::safety_config(1.0f / static_cast<float>(spec_.control_hz)));
    else loop_.disable_safety();
  }
  SafetyCounters safety_counters() const override {
    return loop_.safety_on() ? loop_.safety().counters() : SafetyCounters{};
  }
  double time() const override { return data_->time; }
  TaskStatus status() const override;
  void trace(std::vector<double>* values, std::vector<std::string>* names) const override;

  // External drives (`dreamchunk can-emu`: MIT-mode motors with a command cycle of their
  // own): n arm ticks of simulated time; each control period completed on the way runs
  // the period's events (the push) as advance() does. Mixing it with advance() keeps the
  // period count right.
  void step_ticks(int n);
  // The object features the board's sensor reads (feature_count() of them).
  void object_features(float* features) const { read_features(features); }
  int feature_count() const { return sensor_.n_; }

  PandaArm& arm() { return arm_; }
  const PandaArm& arm() const { return arm_; }
  const mjModel* model() const { return model_.get(); }
  mjData* data() { return data_.get(); }
  const mjData* data() const { return data_.get(); }
  const boards::panda::PandaBoard& board() const { return board_; }
  const firmware::LoopCounters& loop_counters() const { return loop_.counters(); }

 protected:
  PandaTask(TaskSpec spec, MjModelPtr model, int feature_count);
  PandaTask(const PandaTask& other);

  virtual void randomize(Gaussian& rng, const Stochasticity& stochasticity) = 0;
  virtual void read_features(float* features) const = 0;
  // After each control period: success, task failures (reflexes are the base's).
  virtual TaskStatus evaluate() const = 0;
  virtual void on_period() {}
  virtual std::unique_ptr<PandaTask> clone() const = 0;
  // In the planning copy: drop every future random event (see So101Task::forget_future).
  virtual void forget_future() {}
  virtual void plot_target(double* xyz) const = 0;
  virtual void home_pose(double* q) const;

  TaskSpec spec_;
  Gaussian rng_;
  Stochasticity stochasticity_;
  int ticks_ = 0;

 private:
  // The arm's joint interface, with the executed-action noise.
  class ArmBus : public hal::JointBus {
   public:
    explicit ArmBus(PandaTask* task) : task_(task) {}
    hal::Status read_state(float* q, float* dq, int n) override;
    hal::Status write_position_targets(const float* q, int n) override;
    hal::Status fault() const override;
    PandaTask* task_;
  };
  class Hand : public boards::panda::PandaGripper {
   public:
    explicit Hand(PandaTask* task) : task_(task) {}
    hal::Status read_width(float* width) override;
    hal::Status write_width_target(float width) override;
    PandaTask* task_;
  };
  class Sensor : public hal::ObjectSensor {
   public:
    Sensor(const PandaTask* task, int n) : task_(task), n_(n) {}
    int feature_count() const override { return n_; }
    hal::Status read(float* features, int n) override;
    const PandaTask* task_;
    int n_;
  };
  double noise(int i);
  int period_steps() const;

  int period_ticks_ = 0;  // arm ticks of step_ticks() into the current control period

  MjModelPtr model_;
  MjDataPtr data_;
  PandaArm arm_;
  Gaussian noise_;
  double sigma_ = 0.0;
  ArmBus bus_;
  Hand hand_;
  Sensor sensor_;
  boards::panda::PandaBoard board_;
  ForwardingSource forward_;
  firmware::ControlLoop<boards::panda::PandaBoard, kMaxObs, kActionDim> loop_;
};

}  // namespace sim
}  // namespace dc
