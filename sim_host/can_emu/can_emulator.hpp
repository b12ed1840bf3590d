// `dreamchunk can-emu` (docs/can-emu.md): the simulated Panda's 7 joints behind emulated
// Damiao motors in MIT mode (boards/arm7 panda_can_arm(): DM10010L on joints 1-4, DM6006
// on 5-7, send ids 0x01.., master ids 0x11..) and the hand as an 8th motor (DM4310, ids
// 0x08 / 0x18, position = width x kGripperRadPerMetre), on one CAN bus.
//
// The physics: the MIT law of each motor's last command, applied to the MuJoCo Panda at
// 1 kHz (PandaArm's external torque drive: no motion generator, no joint impedance, the
// reflexes and the hand as always), inside the task's scene (objects, the container push,
// success / failure).
//
// Time. Lockstep (default): one MIT command cycle stands for cycle_us of simulated time;
// a cycle is complete once every motor got an MIT frame since the last one, or when the
// frame for the last motor (the gripper, or joint 7 without it) arrives. The motors
// answer each frame at once with the state before the cycle's step; the step runs when
// the cycle completes. Wall clock: the physics follows the caller's clock (advance_to),
// commands act from the next 1 ms tick. The emulator's time (fault times, the motors'
// TIMEOUT) is simulated time in lockstep and the wall clock otherwise.
//
// Start: the scene is frozen (waiting) until a cycle in which every motor is enabled,
// driving, and every arm joint's target is within start_tolerance of the joint; without a
// task it then runs open-ended.
// Episodes (task mode, as servo-emu --task / dreamchunk eval): episode i resets the scene
// with episode_seed(seed, i); waiting (frozen at the initial conditions) until a cycle in
// which every motor is enabled, driving, and every arm joint's target is within
// start_tolerance of where the joint is; running; ended (success / failed / timeout
// after spec.episode_steps periods), frozen; the cycle after the ended state went out on
// the side channel resets to the next episode, or reports done_all after the last.
// Side channel: one frame (hal/posix/udp_object_sensor.hpp wire format, the task's object
// features) per completed cycle.
//
// Faults (times in seconds of emulator time): frames dropped with a probability (each
// direction), a bus-off burst (no traffic; the transport signals it: error frames on a
// frame transport, status flags and BEL replies on slcan), a joint that stops answering,
// a stuck joint (it stops moving; its motor reports the growing torque and trips overload
// 0xE after kStuckTripS), MOS over-temperature (0xB, torque off). Every event is counted.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "servo_emu/bench_episodes.hpp"
#include "can_emu/emulated_motor.hpp"
#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/posix/udp_object_sensor.hpp"
#include "tasks/panda_task.hpp"
#include "tasks/task.hpp"

namespace dc {
namespace sim {

constexpr int kCanEmuArmMotors = 7;
constexpr int kCanEmuMaxMotors = 8;
constexpr int kGripperMotor = 7;  // index of the hand's motor
constexpr std::uint16_t kGripperSendId = 0x08;
constexpr std::uint16_t kGripperMasterId = 0x18;
// The hand as a motor: position (rad) = opening width (m) x 12.5, so the Panda hand's
// 0 .. 0.08 m is 0 .. 1.0 rad; torque (Nm) = finger force (N) / 12.5 (the same power).
constexpr double kGripperRadPerMetre = 12.5;
constexpr double kStuckTripS = 0.5;  // a stuck joint's motor trips overload this long after it stuck

// A fault at a joint (1-based: joint1..joint7, 8 = the gripper motor) from at_s, for
// duration_s (<= 0: to the end).
struct JointFault {
  int joint = 0;  // 0: none
  double at_s = 0.0;
  double duration_s = 0.0;
  bool active(double t) const { return joint > 0 && t >= at_s && (duration_s <= 0.0 || t < at_s + duration_s); }
};

struct CanEmuFaults {
  double drop_probability = 0.0;
  double bus_off_at_s = -1.0;  // < 0: none
  double bus_off_duration_s = 0.1;
  JointFault silent, stuck, overtemp;
};

struct CanEmuConfig {
  std::string task = "panda_insert_perturbed";
  bool task_mode = false;  // episodes, results, the side channel; false: the scene runs open-ended
  int episodes = 1;
  std::uint64_t seed = 1;
  Stochasticity stochasticity;
  bool lockstep = true;
  std::uint32_t cycle_us = 2000;
  std::uint32_t motor_timeout_units = 2000;  // TIMEOUT at power-up (50 us units): 100 ms; 0 = off
  bool gripper = true;                       // the 8th motor
  double start_tolerance = 0.1;              // rad; <= 0: an episode starts without the check
  // Emulator aid (--gravity-comp): the motors add the model's gravity torque to their
  // command's tau_ff (PandaArm MitJointCommand::bias_feedforward). A real Damiao motor
  // has none: the host feeds gravity in tau_ff.
  bool gravity_comp = false;
  CanEmuFaults faults;
};

struct CanEmuCounters {
  std::uint64_t host_frames = 0;      // frames the host sent (every one seen)
  std::uint64_t replies = 0;          // frames the motors sent
  std::uint64_t unknown_frames = 0;   // frames no motor took (another id, extended, remote)
  std::uint64_t error_frames_in = 0;  // error frames from the host side (ignored)
  std::uint64_t dropped_host_frames = 0;  // --fault-drop, host -> motor
  std::uint64_t dropped_replies = 0;      // --fault-drop, motor -> host
  std::uint64_t bus_off_bursts = 0;
  std::uint64_t bus_off_lost_frames = 0;  // host frames during a bus-off burst
  std::uint64_t silent_lost_frames = 0;   // frames for a silent joint
  std::uint64_t cycles = 0;               // MIT command cycles completed
  std::uint64_t full_cycles = 0;          // ... in which every motor got its command
  std::uint64_t cycle_frames = 0;         // host frames inside completed cycles
  std::uint64_t cycle_replies = 0;        // replies inside completed cycles
  std::uint64_t physics_ticks = 0;        // 1 ms arm ticks simulated
  std::uint64_t frozen_cycles = 0;        // cycles while waiting / ended (no physics)
  std::uint64_t start_deferred_cycles = 0;  // waiting: a cycle that could not start the episode
  std::uint64_t periods = 0;              // control periods (0.1 s) run in episodes
  std::uint64_t reflexes = 0;             // arm reflex latches
  std::uint64_t reflex_recoveries = 0;    // clear error while the arm was in a reflex (free mode)
  std::uint64_t stuck_trips = 0, overtemp_trips = 0;
  std::uint64_t sensor_frames = 0;
  std::uint64_t gripper_targets = 0;      // width targets from the gripper motor
};

using CanEpisode = BenchEpisode;

enum class BusEvent : std::uint8_t { kNone = 0, kBusOffStart, kBusOffEnd };

class CanEmulator {
 public:
  // nullptr and a named reason for an unknown task, one that is no Panda task, a bad
  // configuration.
  static std::unique_ptr<CanEmulator> create(const CanEmuConfig& config, std::string* error);

  // A frame the host sent, at wall time wall_us (the caller's clock, us). Replies are
  // appended to *replies (in order).
  void on_host_frame(const hal::can::CanFrame& frame, std::uint64_t wall_us, std::vector<hal::can::CanFrame>* replies);
  // The caller's clock moved on: wall-clock physics, fault times, the motors' timeouts.
  // Lockstep: only the wall clock's part (nothing moves without cycles).
  void advance_to(std::uint64_t wall_us);
  // A bus event since the last call (the transport signals it), kNone if none.
  BusEvent take_bus_event();
  bool bus_off() const { return bus_off_; }
  // Fault injection at run time (the fault study, sim_host/faults): a bus-off burst from now
  // for duration_s, as --fault-bus-off schedules one (ignored while a burst is on).
  void start_bus_off(double duration_s);

  // Receives every side-channel frame as it is built; the status reply as of now.
  void set_publisher(std::function<void(const std::uint8_t*, std::size_t)> publish) { publish_ = std::move(publish); }
  std::vector<std::uint8_t> status_frame();
  // Every frame seen ('R', from the host) and sent ('T', to the host) - --record.
  void set_recorder(std::function<void(const hal::can::CanFrame&, char)> record) { record_ = std::move(record); }

  int motors() const { return n_motors_; }
  const EmulatedMotor& motor(int i) const { return motor_[i]; }
  EmulatedMotor& motor(int i) { return motor_[i]; }
  PandaTask& task() { return *task_; }
  const CanEmuConfig& config() const { return cfg_; }
  const CanEmuCounters& counters() const { return counters_; }
  double time_s() const { return static_cast<double>(now_us_) / 1e6; }  // exact at whole us
  std::uint64_t time_us() const { return now_us_; }
  hal::posix::sensor_wire::EpisodeState state() const { return state_; }
  int episode() const { return episode_; }
  int step_in_episode() const { return step_; }
  bool finished() const { return finished_; }
  const std::vector<CanEpisode>& results() const { return results_; }
  // The episodes (the keys of dreamchunk eval --json) and every counter.
  std::string summary_json() const;
  std::string stats_json() const;

 private:
  CanEmulator(const CanEmuConfig& config, std::unique_ptr<PandaTask> task);
  void begin_episode(int index);
  void complete_cycle();
  void run_ticks(int n);
  void apply_drives();
  void update_feedback();
  void update_faults();
  void end_episode(const TaskStatus& s, bool timeout);
  void publish_frame();
  bool can_start() const;
  int motor_of_mit_id(std::uint32_t id) const;
  std::size_t build_frame(hal::posix::sensor_wire::Type type, std::uint8_t* out, std::size_t capacity, bool features);

  CanEmuConfig cfg_;
  std::unique_ptr<PandaTask> task_;
  int n_motors_ = 8;
  EmulatedMotor motor_[kCanEmuMaxMotors];
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};

  std::uint64_t now_us_ = 0;        // emulator time
  std::uint64_t wall_origin_ = 0;   // wall clock: the first wall_us seen
  bool have_wall_ = false;
  std::uint64_t tick_acc_us_ = 0;   // simulated time owed to the physics
  std::uint32_t cycle_mask_ = 0;    // motors with an MIT frame in the open cycle
  std::uint64_t open_frames_ = 0, open_replies_ = 0;

  bool bus_off_ = false;
  bool bus_off_done_ = false;
  BusEvent pending_event_ = BusEvent::kNone;
  BusEvent pending_event2_ = BusEvent::kNone;
  bool stuck_ = false, stuck_tripped_ = false, overtemp_ = false;
  double stuck_q_ = 0.0;
  double stuck_since_s_ = 0.0;
  bool was_reflex_ = false;
  double temp_rise_[kCanEmuMaxMotors] = {};  // K above ambient, first-order thermal model

  hal::posix::sensor_wire::EpisodeState state_ = hal::posix::sensor_wire::EpisodeState::kRunning;
  bool reported_ = false;
  bool finished_ = false;
  int episode_ = 0;
  std::uint64_t seed_now_ = 0;
  int step_ = 0;
  int period_ticks_ = 0;
  int period_steps_ = 100;
  std::uint32_t sequence_ = 0;
  std::vector<CanEpisode> results_;
  CanEmuCounters counters_;
  std::function<void(const std::uint8_t*, std::size_t)> publish_;
  std::function<void(const hal::can::CanFrame&, char)> record_;
};

// "J@S" or "J@S:D" (joint 1..8, seconds) -> a JointFault; false if malformed.
bool parse_joint_fault(const std::string& text, JointFault* out);
// "S" or "S:D" -> bus-off time and duration.
bool parse_time_duration(const std::string& text, double* at_s, double* duration_s);

}  // namespace sim
}  // namespace dc
