// The firmware's control tick (ARCHITECTURE.md, "one control tick"): read the board,
// ask the action source, write the board. The same code runs against the simulated
// boards of sim_host (lockstep) and against real buses; pacing (a hardware timer, an
// absolute-deadline sleep, or the simulator's clock) is the caller's.
#pragma once

#include <cmath>
#include <cstdint>

#include "dreamchunk/firmware/supervisor.hpp"
#include "dreamchunk/hal/status.hpp"
#include "dreamchunk/safety_filter.hpp"

namespace dc {
namespace firmware {

// Where actions come from: the DREAM-Chunk execution cycle, a scripted expert, a
// replayed plan. Returns false to hold (no command this tick).
class ActionSource {
 public:
  virtual bool act(const float* obs, int obs_dim, float* action, int action_dim) = 0;

 protected:
  ~ActionSource() = default;
};

struct LoopCounters {
  std::uint32_t ticks = 0;
  std::uint32_t hold_ticks = 0;        // the source had no action
  std::uint32_t observe_errors = 0;
  std::uint32_t command_errors = 0;
  std::uint32_t non_finite_actions = 0;  // refused before reaching the board
  std::uint32_t braking_ticks = 0;       // ticks without an action whose command brakes the motion (safety filter)
  // With a supervisor (set_supervisor):
  std::uint32_t gated_actions = 0;       // the source's actions dropped because the state was not kRun
  std::uint32_t homing_ticks = 0;        // ticks that commanded the move to the home pose
  std::uint32_t source_skipped = 0;      // ticks the source did not run (startup, homing, fault)
};

// Who is told when the scene was reset (a new episode, the operator moved the arm): the
// control loop's safety filter restarts from the observation. resumed(): the task goes on
// after a hold, the arm where the hold left it (by default the same as a scene reset; the
// control loop may continue from its last command instead, set_resume_from_command).
class SceneResetListener {
 public:
  virtual void scene_reset() = 0;
  virtual void resumed() { scene_reset(); }

 protected:
  ~SceneResetListener() = default;
};

// Told after every supervisor step that changed something (before the source acts), so a
// firmware can print the transition, turn the torque off, or restart its source: a source
// that planned from observations before a hold should start again when kRun resumes
// (EpisodeGate: set_paused(true) then set_paused(false) restarts its cycle at its next act).
class SupervisorListener {
 public:
  virtual void supervisor_changed(const Supervisor& s) = 0;

 protected:
  ~SupervisorListener() = default;
};

// Board: observation_dim(), observe(float*), command(const float*) -> hal::Status.
//
// The safety filter (core/include/dreamchunk/safety_filter.hpp), on after enable_safety()
// with the board's limits: every command the board gets is then inside each joint's range,
// velocity, acceleration (and jerk) limits, whatever the source gives. The observation's
// first action_dim values are the joints' measured positions (both boards' layout): the
// filter starts there at the first tick and after every scene_reset(). A tick without an
// action brakes the commanded motion to rest within the limits (a command while it still
// moves, then holds: no command, the board keeps its last goal).
//
// The supervisor (firmware/supervisor.hpp, docs/supervisor.md), after set_supervisor(), in
// tick(evidence): observe -> step the supervisor -> the source acts (in kRun and kSafeHold)
// -> only kRun lets its action through; every other state brakes through the safety filter
// (when it is on) and then commands nothing. The loop adds to the caller's evidence what it
// sees itself: observe()'s status (kDeviceFault: device_error; any other error: a joint
// did not answer; a board whose observe() mixes in other devices' status wraps it) and
// whether the source had an action (the previous tick's: the step comes before act). In
// kHoming with a home pose (set_home) it drives the filter there and reports homed itself;
// without one homing passes when the caller says homed (boards with no notion of homing).
// Without a supervisor tick() is exactly what it was.
template <class Board, int kMaxObs, int kMaxAction>
class ControlLoop final : public SceneResetListener {
 public:
  using Safety = SafetyFilter<kMaxAction>;

  ControlLoop(Board& board, ActionSource& source, int action_dim)
      : board_(board), source_(source), action_dim_(action_dim) {}

  // kBadConfig unless the limits are usable and cover action_dim joints.
  Error enable_safety(const typename Safety::Config& c) {
    if (c.joints != action_dim_) return Error::kBadConfig;
    const Error e = safety_.configure(c);
    safety_on_ = e == Error::kOk;
    need_reset_ = true;
    return e;
  }
  void disable_safety() { safety_on_ = false; }
  void scene_reset() override { need_reset_ = true; }
  // After a hold or a fault (resumed(), and the supervisor's way back through homing): on a
  // board whose actuators keep holding the last goal through it (the SO-101's servos), the
  // filter continues from that goal, at rest after its braking, so the command sequence
  // stays within the limits; restarting from the measurement would step the goal by the
  // distance between the two (a gripper squeezing an object: 0.15 rad in one tick,
  // docs/faults.md). Off (the default), it restarts from the measured joints: boards that
  // restart their own stream from the measured pose (the CAN arm).
  void set_resume_from_command(bool on) { resume_from_command_ = on; }
  // Restarts the filter at rest at q: the goals the actuators hold, read back (a servo that
  // missed writes while it did not answer still drives to its old goal). For a supervisor
  // listener at the transition to homing. kNotConfigured without the safety filter.
  Error resume_at(const float* q) {
    if (!safety_on_) return Error::kNotConfigured;
    const Error e = safety_.reset(q);
    if (e == Error::kOk) need_reset_ = false;
    return e;
  }
  void resumed() override {
    if (!resume_from_command_) need_reset_ = true;
  }

  // The supervisor this loop steps in tick(evidence) (null: none); the listener is told of
  // every change. The supervisor must be configure()d by the caller.
  void set_supervisor(Supervisor* s, SupervisorListener* listener = nullptr) {
    supervisor_ = s;
    listener_ = listener;
    last_have_action_ = true;
  }
  // The start / home pose for kHoming (action_dim joint positions), reached within
  // tolerance_rad of the measurement. Needs the safety filter (the move is its braking-
  // limited profile): kBadConfig without it, or for a non-finite pose or tolerance.
  Error set_home(const float* q, float tolerance_rad) {
    if (!safety_on_ || q == nullptr || !(tolerance_rad > 0.0f) || !std::isfinite(tolerance_rad)) return Error::kBadConfig;
    for (int i = 0; i < action_dim_; ++i)
      if (!std::isfinite(q[i])) return Error::kBadConfig;
    for (int i = 0; i < action_dim_; ++i) home_[i] = q[i];
    home_tolerance_ = tolerance_rad;
    home_set_ = true;
    home_reached_ = false;
    return Error::kOk;
  }
  void clear_home() { home_set_ = false; }

  // Without a supervisor: the tick below. With one: tick(evidence) with started and homed.
  hal::Status tick() {
    if (supervisor_ != nullptr) {
      SupervisorInputs in;
      in.started = true;
      in.homed = true;
      return tick(in);
    }
    ++counters_.ticks;
    const hal::Status s = board_.observe(obs_);
    if (s != hal::Status::kOk) ++counters_.observe_errors;
    acted_ = source_.act(obs_, board_.observation_dim(), action_, action_dim_);
    if (acted_) {
      for (int i = 0; i < action_dim_; ++i) {
        if (!std::isfinite(action_[i])) {
          ++counters_.non_finite_actions;
          acted_ = false;
        }
      }
    }
    commanded_ = false;
    const float* out = action_;
    if (safety_on_) {
      // (Re)start where the arm is; a reading the filter refuses (non-finite) commands nothing.
      if (need_reset_ && safety_.reset(obs_) == Error::kOk) need_reset_ = false;
      if (need_reset_) acted_ = false;
      if (acted_) {
        safety_.filter(action_, command_);
        out = command_;
      } else if (!need_reset_ && safety_.brake(command_)) {
        out = command_;
        ++counters_.braking_ticks;
        const hal::Status c = board_.command(out);
        commanded_ = true;
        if (c != hal::Status::kOk) ++counters_.command_errors;
        ++counters_.hold_ticks;
        return s != hal::Status::kOk ? s : c;
      }
    }
    if (!acted_) {
      ++counters_.hold_ticks;  // the servos keep their last goal
      return s;
    }
    const hal::Status c = board_.command(out);
    commanded_ = true;
    if (c != hal::Status::kOk) ++counters_.command_errors;
    return s != hal::Status::kOk ? s : c;
  }

  // One supervised tick; evidence is the caller's part of the inputs (started, homed, the
  // link, late batches, overruns, bus-off and whatever it knows of joints and devices).
  hal::Status tick(const SupervisorInputs& evidence) {
    if (supervisor_ == nullptr) return tick();
    ++counters_.ticks;
    const hal::Status s = board_.observe(obs_);
    if (s != hal::Status::kOk) ++counters_.observe_errors;
    SupervisorInputs in = evidence;
    if (s == hal::Status::kDeviceFault) {
      in.device_error = true;
    } else if (s != hal::Status::kOk) {
      in.joints_ok = false;
    }
    in.have_action = last_have_action_;
    if (home_set_ && supervisor_->state() == SupervisorState::kHoming) in.homed = home_reached_ && near_home();
    const SupervisorState before = supervisor_->state();
    const SupervisorState state = supervisor_->step(in);
    if (state == SupervisorState::kHoming && before != SupervisorState::kHoming) {
      // The filter starts again where the arm is measured, or continues from the goal the
      // board held (set_resume_from_command).
      if (!resume_from_command_) need_reset_ = true;
      home_reached_ = false;
    }
    if (listener_ != nullptr && supervisor_->transitions() > 0) listener_->supervisor_changed(*supervisor_);
    acted_ = false;
    commanded_ = false;
    if (supervisor_->source_runs()) {
      bool a = source_.act(obs_, board_.observation_dim(), action_, action_dim_);
      if (a) {
        for (int i = 0; i < action_dim_; ++i) {
          if (!std::isfinite(action_[i])) {
            ++counters_.non_finite_actions;
            a = false;
          }
        }
      }
      last_have_action_ = a;
      acted_ = a && state == SupervisorState::kRun;
      if (a && !acted_) ++counters_.gated_actions;
    } else {
      ++counters_.source_skipped;
    }
    const float* out = action_;
    if (safety_on_) {
      if (need_reset_ && safety_.reset(obs_) == Error::kOk) need_reset_ = false;
      if (need_reset_) acted_ = false;
      if (!need_reset_ && state == SupervisorState::kHoming && home_set_) {
        safety_.filter(home_, command_);
        home_reached_ = true;
        for (int i = 0; i < action_dim_; ++i)
          if (command_[i] != home_[i]) home_reached_ = false;
        ++counters_.homing_ticks;
        return command_board(s, command_);
      }
      if (acted_) {
        safety_.filter(action_, command_);
        out = command_;
      } else if (!need_reset_ && safety_.brake(command_)) {
        ++counters_.braking_ticks;
        ++counters_.hold_ticks;
        return command_board(s, command_);
      }
    }
    if (!acted_) {
      ++counters_.hold_ticks;  // the board keeps its last goal
      return s;
    }
    return command_board(s, out);
  }

  const float* observation() const { return obs_; }
  const float* action() const { return action_; }  // the source's action (before the filter)
  // What the board was sent this tick (the filtered action, or a braking command).
  const float* command() const { return safety_on_ ? command_ : action_; }
  bool acted() const { return acted_; }
  bool commanded() const { return commanded_; }  // the board got a command this tick
  bool safety_on() const { return safety_on_; }
  const Safety& safety() const { return safety_; }
  const LoopCounters& counters() const { return counters_; }
  const Supervisor* supervisor() const { return supervisor_; }
  bool home_set() const { return home_set_; }

 private:
  hal::Status command_board(hal::Status observed, const float* out) {
    const hal::Status c = board_.command(out);
    commanded_ = true;
    if (c != hal::Status::kOk) ++counters_.command_errors;
    return observed != hal::Status::kOk ? observed : c;
  }
  bool near_home() const {
    for (int i = 0; i < action_dim_; ++i) {
      const float d = obs_[i] - home_[i];
      if (!(d <= home_tolerance_ && -d <= home_tolerance_)) return false;
    }
    return true;
  }

  Board& board_;
  ActionSource& source_;
  int action_dim_;
  LoopCounters counters_;
  float obs_[kMaxObs] = {};
  float action_[kMaxAction] = {};
  float command_[kMaxAction] = {};
  Safety safety_;
  bool acted_ = false;
  bool commanded_ = false;
  bool safety_on_ = false;
  bool need_reset_ = true;
  bool resume_from_command_ = false;
  Supervisor* supervisor_ = nullptr;
  SupervisorListener* listener_ = nullptr;
  bool last_have_action_ = true;
  float home_[kMaxAction] = {};
  float home_tolerance_ = 0.0f;
  bool home_set_ = false;
  bool home_reached_ = false;
};

}  // namespace firmware
}  // namespace dc
