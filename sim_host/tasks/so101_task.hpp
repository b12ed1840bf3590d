// Base of the SO-101 tasks: the simulated plant, its servo bus, the SO-101 board and
// the firmware control loop, wired as on a real arm. A task adds its scene objects,
// their randomisation, the object features and the success test.
#pragma once

#include <memory>

#include "dreamchunk/firmware/control_loop.hpp"
#include "sim/so101_plant.hpp"
#include "so101/so101_board.hpp"
#include "tasks/task.hpp"

namespace dc {
namespace sim {

class So101Task : public SimTask {
 public:
  static constexpr int kMaxObs = 32;
  static constexpr int kJoints = So101Plant::kJoints;

  const TaskSpec& spec() const override { return spec_; }
  void reset(std::uint64_t seed, const Stochasticity& stochasticity) override;
  hal::Status control_tick(firmware::ActionSource& source) override;
  void advance() override;
  std::unique_ptr<SimTask> clean_copy() const override;
  const float* last_observation() const override { return loop_.observation(); }
  const float* last_action() const override { return loop_.action(); }
  void set_safety_filter(bool on) override {
    if (on) loop_.enable_safety(board_.safety_config(1.0f / static_cast<float>(spec_.control_hz)));
    else loop_.disable_safety();
  }
  SafetyCounters safety_counters() const override {
    return loop_.safety_on() ? loop_.safety().counters() : SafetyCounters{};
  }
  double time() const override { return plant_.time(); }
  TaskStatus status() const override { return evaluate(); }
  void trace(std::vector<double>* values, std::vector<std::string>* names) const override;

  So101Plant& plant() { return plant_; }
  const So101Plant& plant() const { return plant_; }

  // For a board outside this process (the HIL emulator, docs/hil.md), instead of
  // control_tick(): goals go through the same bus (and its action noise) as the
  // simulated board's, the features are what its object sensor reads, and advance()
  // steps one period.
  SimServoBus& servo_bus() { return bus_; }
  int feature_count() const { return sensor_.n_; }
  void features(float* out) const { read_features(out); }
  const boards::so101::Calibration& board_calibration() const { return board_.calibration(); }

 protected:
  So101Task(TaskSpec spec, MjModelPtr model, int feature_count);
  So101Task(const So101Task& other);

  // Scene objects at random initial conditions (the arm is reset by the base).
  virtual void randomize(Gaussian& rng, const Stochasticity& stochasticity) = 0;
  // The object sensor: task features (positions of objects and targets).
  virtual void read_features(float* features) const = 0;
  // After each control period: success, failure.
  virtual TaskStatus evaluate() const = 0;
  // Per-period dynamics of the scene (a push, a moving object); default none.
  virtual void on_period() {}
  virtual std::unique_ptr<So101Task> clone() const = 0;
  // In the planning copy: drop every future random event (a push that has not begun):
  // the plan may know the present, not what will happen to the world.
  virtual void forget_future() {}
  // The point the end effector is heading for, for the path plot (world frame).
  virtual void plot_target(double* xyz) const = 0;
  TaskSpec spec_;
  Gaussian rng_;             // the task's randomness (scene, perturbations)
  Stochasticity stochasticity_;
  int ticks_ = 0;

 private:
  class Sensor : public hal::ObjectSensor {
   public:
    Sensor(const So101Task* task, int n) : task_(task), n_(n) {}
    int feature_count() const override { return n_; }
    hal::Status read(float* features, int n) override;
    const So101Task* task_;
    int n_;
  };

  // The home pose every episode starts from: tool pointing down, its site 7 cm above the
  // table and 20 cm in front of the base (IK from a folded seed), wrist roll 0, jaw half
  // open; the same for every SO-101 task.
  double home_[kJoints] = {};
  So101Plant plant_;
  SimServoBus bus_;
  Sensor sensor_;
  boards::so101::So101Board board_;
  ForwardingSource forward_;
  firmware::ControlLoop<boards::so101::So101Board, kMaxObs, kJoints> loop_;
};

// The spec every SO-101 task shares (the paper's hardware settings: 30 Hz, chunk 30,
// execution horizon 30; one normalised action unit is 2 deg on the arm joints and 5 deg on
// the jaw), with the task's name, episode limit and observation layout.
TaskSpec so101_spec(std::string name, int episode_steps, std::string observation_doc);

// Rotation about world z of a body frame's quaternion (w, x, y, z).
double yaw_of_quat(const double* q);

// Calibration of the simulated arm: 0 rad at count 2048, ranges from the model's joints.
boards::so101::Calibration sim_calibration(const mjModel* m);

}  // namespace sim
}  // namespace dc
