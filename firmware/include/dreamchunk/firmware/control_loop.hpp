// The firmware's control tick (ARCHITECTURE.md, "one control tick"): read the board,
// ask the action source, write the board. The same code runs against the simulated
// boards of sim_host (lockstep) and against real buses; pacing (a hardware timer, an
// absolute-deadline sleep, or the simulator's clock) is the caller's.
#pragma once

#include <cmath>
#include <cstdint>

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
};

// Who is told when the scene was reset (a new episode, the operator moved the arm, a
// fault's hold ended): the control loop's safety filter restarts from the observation.
class SceneResetListener {
 public:
  virtual void scene_reset() = 0;

 protected:
  ~SceneResetListener() = default;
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

  hal::Status tick() {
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

  const float* observation() const { return obs_; }
  const float* action() const { return action_; }  // the source's action (before the filter)
  // What the board was sent this tick (the filtered action, or a braking command).
  const float* command() const { return safety_on_ ? command_ : action_; }
  bool acted() const { return acted_; }
  bool commanded() const { return commanded_; }  // the board got a command this tick
  bool safety_on() const { return safety_on_; }
  const Safety& safety() const { return safety_; }
  const LoopCounters& counters() const { return counters_; }

 private:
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
};

}  // namespace firmware
}  // namespace dc
