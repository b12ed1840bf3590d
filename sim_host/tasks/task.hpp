// A simulated task: plant + scene + randomised initial conditions + success test,
// seen by the firmware only through its board (HAL) - the simulator is one more back
// end. Time is owned by the simulator: advance() runs one control period (lockstep).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "dreamchunk/firmware/control_loop.hpp"

namespace dc {
namespace sim {

struct TaskSpec {
  std::string name;
  int control_hz = 30;
  int chunk_length = 30;        // H
  int execution_horizon = 30;   // s, the paper's hardware setting
  int episode_steps = 300;      // episode limit in control ticks
  int obs_dim = 0;
  int action_dim = 0;
  std::vector<double> action_scale;  // one normalised action unit per dimension (rad)
  std::string observation_doc;  // what each observation entry is
  std::string action_doc;
};

// Stochasticity knobs common to every task.
struct Stochasticity {
  double sigma = 0.0;          // executed-action noise, normalised action units
  double backlash_deg = 0.5;   // SO-101 gearbox dead band (STS3215 datasheet <= 0.5 deg)
  double perturbation = 1.0;   // scale of the task's perturbation (pushes, object speed spread)
};

// Episode outcome flags beyond success.
struct TaskStatus {
  bool success = false;
  bool failed = false;       // unrecoverable: a reflex, an object out of reach
  std::string failure;       // the named reason
  std::string detail;        // what the failure involved, if the task knows (Panda: the contacts at a reflex)
};

class SimTask {
 public:
  virtual ~SimTask() = default;
  virtual const TaskSpec& spec() const = 0;
  // New episode: randomised initial conditions from `seed`.
  virtual void reset(std::uint64_t seed, const Stochasticity& stochasticity) = 0;
  // The firmware tick against this task's board: observe, act, command.
  virtual hal::Status control_tick(firmware::ActionSource& source) = 0;
  // One control period of simulated time (lockstep).
  virtual void advance() = 0;
  virtual TaskStatus status() const = 0;
  // A copy of the current world with no action noise and no backlash, for planning:
  // what the expert would do next in an ideal plant.
  virtual std::unique_ptr<SimTask> clean_copy() const = 0;
  // The last observation the board produced and the last command it sent.
  virtual const float* last_observation() const = 0;
  virtual const float* last_action() const = 0;
  // Simulated time, seconds.
  virtual double time() const = 0;
  // The safety filter between the action and the board (firmware/control_loop.hpp). Off by
  // default for now (the README's figures were measured without it); off, the board gets
  // the actions as they come (clamped to its range).
  virtual void set_safety_filter(bool on) = 0;
  // Its interventions so far (zeros when off).
  virtual SafetyCounters safety_counters() const = 0;
  // Quantities for plots: commanded vs measured joint, end effector vs target.
  virtual void trace(std::vector<double>* values, std::vector<std::string>* names) const = 0;
};

// A scripted expert: closed loop on the observation, with memory of its own (a phase
// machine, velocity estimates). clone() copies that memory for open-loop planning.
class Expert : public firmware::ActionSource {
 public:
  virtual ~Expert() = default;
  virtual void reset(std::uint64_t seed) = 0;
  virtual std::unique_ptr<Expert> clone() const = 0;
};

// The firmware loop is built once with a fixed source; a task's tick points this at
// whichever source drives it now (the expert, an open-loop plan, a recorder).
struct ForwardingSource : firmware::ActionSource {
  firmware::ActionSource* target = nullptr;
  bool act(const float* obs, int obs_dim, float* action, int action_dim) override {
    return target->act(obs, obs_dim, action, action_dim);
  }
};

std::vector<std::string> task_names();
// nullptr for an unknown name.
std::unique_ptr<SimTask> make_task(const std::string& name);
std::unique_ptr<Expert> make_expert(const std::string& task_name);

}  // namespace sim
}  // namespace dc
