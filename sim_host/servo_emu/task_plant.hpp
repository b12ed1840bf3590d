// Hardware in the loop (docs/hil.md): a MuJoCo SO-101 task behind the emulated bus.
// The six servos of the ServoEmulator are the task's joints (So101Plant: the arm with
// the STS3215 model and backlash, the objects, the perturbations); goal writes go to the
// task through its SimServoBus - the path, and the action noise, of the simulated
// board in `dreamchunk eval` - and present positions come from its servos.
//
// Episodes as `dreamchunk eval` runs them: episode i resets the task with
// episode_seed(seed, i) and the stochasticity; each control period is one firmware tick
// (real time: the periods follow the emulator's clock; lockstep: a tick starts at a sync
// read of the present positions and its period is simulated at its first sync write of
// goal positions - the firmware ends every tick with one, re-sending its goals when it
// holds); it ends on success, failure or spec.episode_steps periods.
//
//   waiting  the scene is at the episode's initial conditions (the arm at the task's
//            home pose), frozen; the first sync read of the present positions with the
//            torque on in all six servos starts it: running, step 0
//   running  every period: the goals written, task->advance(), task->status()
//   ended    frozen; the next sync read's side-channel frame reports success / failed
//            / timeout; the one after it resets the scene to the next episode (as an
//            operator would), or reports done_all after the last
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "servo_emu/bench_episodes.hpp"
#include "dreamchunk/hal/posix/udp_object_sensor.hpp"
#include "servo_emu/servo_physics.hpp"
#include "so101/lerobot_calibration.hpp"
#include "tasks/so101_task.hpp"

namespace dc {
namespace sim {

struct TaskPlantConfig {
  std::string task;
  int episodes = 1;
  std::uint64_t seed = 1;  // episode i: episode_seed(seed, i), as dreamchunk eval
  Stochasticity stochasticity;
  bool lockstep = true;    // false: the periods follow the emulator's clock (real time)
};

using HilEpisode = BenchEpisode;

struct TaskPlantCounters {
  std::uint64_t periods = 0;            // control periods simulated
  std::uint64_t frames = 0;             // side-channel frames built (one per sync read of present positions)
  std::uint64_t frozen_goal_syncs = 0;  // sync writes of goals while not running (ignored by the physics)
  std::uint64_t hold_syncs = 0;         // lockstep: ticks ended by a sync write without goals (a period, the goals kept)
  std::uint64_t ticks_without_goals = 0; // lockstep: a tick (sync read) that no sync write ended (its period never ran)
  std::uint64_t extra_goal_syncs = 0;   // lockstep: a further sync write (of goals or not) in the same tick
  std::uint64_t retried_reads = 0;      // sync reads of present positions that were a driver's retry
  std::uint64_t task_clamped_goals = 0; // goals outside the simulated board's range, clamped as it clamps
  std::uint64_t config_mismatches = 0;  // servos whose gain/profile registers differ from the task's at an episode start
};

using EpisodeState = hal::posix::sensor_wire::EpisodeState;

class TaskPlant final : public ServoPhysics {
 public:
  // nullptr and a named reason for an unknown task, a task not on the Feetech bus (the
  // Panda) or a bad configuration.
  static std::unique_ptr<TaskPlant> create(const TaskPlantConfig& config, std::string* error);

  void place(int index, double counts) override;
  void rebuild(int index, const Sts3215Config& config, bool torque, int goal) override;
  void set_goal(int index, std::uint16_t counts) override;
  void set_torque(int index, bool on) override;
  void shift_frame(int index, int delta) override;
  ServoReadout readout(int index) const override;
  void step(double dt) override;
  void goals_synced() override;
  void synced_without_goals() override;
  void presents_requested(bool new_tick) override;

  // Receives every side-channel frame as it is built (before the sync read's replies).
  void set_publisher(std::function<void(const std::uint8_t*, std::size_t)> publish) { publish_ = std::move(publish); }
  // The status reply (type 17, no features) as of now.
  std::vector<std::uint8_t> status_frame();
  const std::vector<std::uint8_t>& last_frame() const { return last_frame_; }

  EpisodeState state() const { return state_; }
  int episode() const { return episode_; }
  std::uint64_t episode_seed_now() const { return seed_now_; }
  int step_in_episode() const { return step_; }
  bool finished() const { return finished_; }  // the done_all frame has gone out
  const std::vector<HilEpisode>& results() const { return results_; }
  const TaskPlantCounters& counters() const { return counters_; }
  const TaskPlantConfig& config() const { return cfg_; }
  So101Task& task() { return *task_; }
  // Per-episode results, successes, the Wilson 95 % interval (the keys of dreamchunk eval --json).
  std::string summary_json() const;

 private:
  TaskPlant(const TaskPlantConfig& config, std::unique_ptr<So101Task> task);
  void begin_episode(int index);
  void run_period();
  void end_episode(const TaskStatus& s, bool timeout);
  void publish_frame();
  std::size_t build_frame(hal::posix::sensor_wire::Type type, std::uint8_t* out, std::size_t capacity, bool features);

  TaskPlantConfig cfg_;
  std::unique_ptr<So101Task> task_;
  boards::so101::Calibration sim_cal_;
  EpisodeState state_ = EpisodeState::kWaiting;
  bool reported_ = false;  // the ended state has gone out in a frame
  bool tick_open_ = false; // lockstep: a sync read started a tick whose period has not run yet
  bool finished_ = false;
  int episode_ = 0;
  std::uint64_t seed_now_ = 0;
  int step_ = 0;
  double clock_s_ = 0.0;  // real time: emulator time not yet simulated
  int offset_[So101Task::kJoints] = {};
  bool torque_[So101Task::kJoints] = {};
  Sts3215Config config_[So101Task::kJoints];
  std::uint32_t sequence_ = 0;
  std::vector<HilEpisode> results_;
  TaskPlantCounters counters_;
  std::vector<std::uint8_t> last_frame_;
  std::function<void(const std::uint8_t*, std::size_t)> publish_;
};

// A LeRobot calibration whose board calibration (to_board_calibration) is the simulated
// board's (sim_calibration): zero at count 2048, direction +1, homing offset 0. The
// board puts its zero at the middle of the file's range, so each range is the
// simulation's made symmetric about 2048 (the wider side mirrored: wrist_roll and the
// gripper; the other four are equal); the TaskPlant then clamps goals to the
// simulation's own range, as the in-process board does, so the counts reaching the
// task are the same.
boards::so101::LerobotCalibration hil_lerobot_calibration(const boards::so101::Calibration& sim);
std::string lerobot_calibration_json(const boards::so101::LerobotCalibration& cal);

}  // namespace sim
}  // namespace dc
