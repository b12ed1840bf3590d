// The supervisor: what the arm does when a bus, a link or a batch fails (issue 17 item 2,
// docs/supervisor.md). One state machine shared by every board (the SO-101 on its Feetech
// bus, the 7-joint CAN arm, the simulated boards of sim_host):
//
//   startup -> homing -> run <-> safe_hold
//                 ^        \        |
//                 |         v       v
//                 +------- fault <--+
//
// Each tick the firmware fills SupervisorInputs with the tick's evidence and calls step().
// A cause becomes active after its evidence has been present for its threshold of
// consecutive ticks (SupervisorConfig), and the state changes in the step that sees it.
// Two classes of cause, as libfranka separates a motion's reflexes from the robot's errors
// and ArduPilot its failsafes:
//   safe hold (policy-side: the arm itself is fine) - policy link lost, pool exhausted,
//     a run of late batches, tick overruns. The arm brakes to rest within the safety
//     filter's limits and holds there; the policy keeps running (its requests probe the
//     link) but nothing it plans reaches the arm. Resumes straight to run once the cause's
//     evidence has been absent, and no other cause active, for hold_clear_ticks.
//   fault (board-side: the arm cannot be trusted to follow) - bus-off, a latched device
//     error, joints that stopped answering. The arm holds (no new goals), or its torque
//     goes off where the config says so for the cause (fault_action()). Resumes through
//     homing (the filter re-synchronised from the measured pose, a move home where the
//     board has one) once the evidence has been absent for fault_clear_ticks; a latched
//     cause (a device error with latch_device_error) only after clear_latched(), the
//     operator's acknowledgement.
// Priority when several causes are active (the first is reported and decides the state):
//   bus_off > device_error > joint_timeout > policy_link_lost > pool_exhausted >
//   late_batches > tick_overrun
// (a bus that is off silences every joint; a lost link is why batches are late and the
// pool runs dry). A higher-priority cause arriving during a hold or fault replaces the
// cause (counted as an entry of that cause).
//
// Header-only, no heap, no exceptions, O(1) per step: portable firmware code.
#pragma once

#include <cstdint>

#include "dreamchunk/error.hpp"

namespace dc {
namespace firmware {

enum class SupervisorState : std::uint8_t { kStartup, kHoming, kRun, kSafeHold, kFault };
constexpr int kSupervisorStateCount = 5;

// The contract's order (sim_host/faults uses these names); the priority is rank() below.
enum class FaultCause : std::uint8_t {
  kNone,
  kPolicyLinkLost,
  kPoolExhausted,
  kLateBatches,
  kJointTimeout,
  kDeviceError,
  kBusOff,
  kTickOverrun,
  kCount
};
constexpr int kFaultCauseCount = static_cast<int>(FaultCause::kCount);

inline const char* supervisor_state_name(SupervisorState s) {
  switch (s) {
    case SupervisorState::kStartup: return "startup";
    case SupervisorState::kHoming: return "homing";
    case SupervisorState::kRun: return "run";
    case SupervisorState::kSafeHold: return "safe_hold";
    case SupervisorState::kFault: return "fault";
  }
  return "unknown";
}

inline const char* fault_cause_name(FaultCause c) {
  switch (c) {
    case FaultCause::kNone: return "none";
    case FaultCause::kPolicyLinkLost: return "policy_link_lost";
    case FaultCause::kPoolExhausted: return "pool_exhausted";
    case FaultCause::kLateBatches: return "late_batches";
    case FaultCause::kJointTimeout: return "joint_timeout";
    case FaultCause::kDeviceError: return "device_error";
    case FaultCause::kBusOff: return "bus_off";
    case FaultCause::kTickOverrun: return "tick_overrun";
    case FaultCause::kCount: break;
  }
  return "unknown";
}

// Which state a cause leads to.
constexpr bool is_fault_cause(FaultCause c) {
  return c == FaultCause::kJointTimeout || c == FaultCause::kDeviceError || c == FaultCause::kBusOff;
}
constexpr bool is_hold_cause(FaultCause c) {
  return c == FaultCause::kPolicyLinkLost || c == FaultCause::kPoolExhausted || c == FaultCause::kLateBatches ||
         c == FaultCause::kTickOverrun;
}

// What the arm does in kFault (the firmware carries it out).
enum class FaultAction : std::uint8_t {
  kNone,       // not in kFault
  kHold,       // no new goals: the servos / motors hold their last one (the board's own hold)
  kTorqueOff,  // every joint's torque off
};
inline const char* fault_action_name(FaultAction a) {
  return a == FaultAction::kHold ? "hold" : a == FaultAction::kTorqueOff ? "torque_off" : "none";
}

// One tick's evidence, filled by the firmware each tick (ControlLoop fills joints_ok,
// device_error from the board's observe() and have_action from the source).
struct SupervisorInputs {
  bool started = false;         // bring-up done (bus configured, torque on)
  bool homed = false;           // the arm is at its start / home pose
  bool joints_ok = true;        // every joint answered this tick
  bool device_error = false;    // a servo / motor reports an error bit
  bool bus_off = false;         // CAN bus-off / bus error
  bool policy_link_ok = true;   // a batch arrived within the link timeout
  bool have_action = true;      // the cycle had an action this tick (false: pool exhausted)
  bool batch_late = false;      // this tick's batch was late
  bool tick_overrun = false;    // the last tick missed its deadline
};

// Thresholds in ticks (all >= 1). The defaults are the SO-101's at 30 Hz; board presets
// below. "Enter after" = consecutive ticks with the evidence before the cause is active.
struct SupervisorConfig {
  std::uint16_t link_lost_ticks = 1;         // the link's own timeout is in policy_link_ok already
  std::uint16_t pool_exhausted_ticks = 15;   // 0.5 s; must exceed the ticks a (re)started cycle holds (d + latency)
  std::uint16_t late_batch_ticks = 10;       // 0.33 s of ticks whose batch is not in use
  std::uint16_t tick_overrun_ticks = 3;      // a single overrun is counted, not acted on (so101: 0.1 s, >= 3)
  std::uint16_t joint_timeout_ticks = 10;    // 0.33 s of missing joints (the old firmware's bus_lost)
  std::uint16_t device_error_ticks = 1;      // an error bit acts at once
  std::uint16_t bus_off_ticks = 1;           // bus-off acts at once
  std::uint16_t hold_clear_ticks = 15;       // safe hold -> run after 0.5 s clear
  std::uint16_t fault_clear_ticks = 30;      // fault -> homing after 1 s clear
  bool latch_device_error = true;            // a device error stays until clear_latched()
  // What kFault does per cause: torque off or hold.
  bool torque_off_on_bus_off = false;
  bool torque_off_on_device_error = true;
  bool torque_off_on_joint_timeout = false;
};

// The SO-101 at tick_hz (30 Hz by default): an STS3215 overload latches in the servo (its
// torque is already off until it is re-enabled), so a device error is latched here too and
// turns every servo's torque off: five joints holding while one hangs limp load it. A
// joint that stopped answering is held (its servo keeps its last goal; torque off would
// drop the arm).
inline SupervisorConfig so101_supervisor_config(float tick_hz = 30.0f) {
  auto ticks = [tick_hz](float s) -> std::uint16_t {
    const float t = s * tick_hz + 0.5f;
    return static_cast<std::uint16_t>(t < 1.0f ? 1.0f : t > 60000.0f ? 60000.0f : t);
  };
  SupervisorConfig c;
  c.pool_exhausted_ticks = ticks(0.5f);
  c.late_batch_ticks = ticks(1.0f / 3.0f);
  c.tick_overrun_ticks = ticks(0.1f) < 3 ? 3 : ticks(0.1f);  // 0.1 s of late ticks, at least 3
  c.joint_timeout_ticks = ticks(1.0f / 3.0f);
  c.hold_clear_ticks = ticks(0.5f);
  c.fault_clear_ticks = ticks(1.0f);
  return c;
}

// The 7-joint CAN arm at tick_hz (10 Hz): its board (boards/arm7/arm7_can_board.hpp)
// already debounces every fault at the motors' 500 Hz (silent_after missed replies, the
// bus watch) and holds the arm itself, so each board fault acts in the tick it is seen;
// nothing latches here because the board's own recovery clears motor errors (clear error,
// enable) and waits until a hot motor has cooled. The board holds (the motors keep the hold
// command; over-temperature disables them itself): the supervisor never turns torque off.
inline SupervisorConfig arm7_supervisor_config(float tick_hz = 10.0f) {
  auto ticks = [tick_hz](float s) -> std::uint16_t {
    const float t = s * tick_hz + 0.5f;
    return static_cast<std::uint16_t>(t < 1.0f ? 1.0f : t > 60000.0f ? 60000.0f : t);
  };
  SupervisorConfig c;
  c.pool_exhausted_ticks = ticks(0.5f);
  c.late_batch_ticks = ticks(0.5f);
  c.joint_timeout_ticks = 1;
  c.hold_clear_ticks = ticks(0.5f);
  c.fault_clear_ticks = ticks(0.2f);
  c.latch_device_error = false;
  c.torque_off_on_device_error = false;
  return c;
}

struct SupervisorCounters {
  std::uint32_t steps = 0;
  std::uint32_t transitions = 0;                       // state changes
  std::uint32_t entries[kFaultCauseCount] = {};        // holds / faults entered with each cause (and cause changes)
  std::uint32_t cause_ticks[kFaultCauseCount] = {};    // ticks spent held or faulted for each cause
  std::uint32_t state_ticks[kSupervisorStateCount] = {};  // ticks ending in each state
  std::uint32_t safe_holds = 0;                        // entries into kSafeHold
  std::uint32_t faults = 0;                            // entries into kFault
  std::uint32_t recoveries = 0;                        // returns to kRun after a hold or a fault
  std::uint32_t last_recovery_ticks = 0;               // ticks from leaving kRun to entering it again
  std::uint32_t max_recovery_ticks = 0;
  std::uint32_t latched_clears = 0;                    // clear_latched() that released a latch
  std::uint32_t evidence_ticks[kFaultCauseCount] = {}; // ticks whose evidence showed each cause (acted on or not)
};

// One change of the last step (a state change, or a new cause in the same state).
struct SupervisorTransition {
  SupervisorState from = SupervisorState::kStartup;
  SupervisorState to = SupervisorState::kStartup;
  FaultCause cause = FaultCause::kNone;  // the cause after the change
  std::uint32_t tick = 0;                // the step's index (counters().steps - 1)
};

class Supervisor {
 public:
  static constexpr int kMaxTransitionsPerStep = 4;

  Supervisor() { reset(); }

  // kBadConfig for a threshold of 0 (nothing changes then).
  Error configure(const SupervisorConfig& c) {
    const std::uint16_t t[] = {c.link_lost_ticks,     c.pool_exhausted_ticks, c.late_batch_ticks,
                               c.tick_overrun_ticks,  c.joint_timeout_ticks,  c.device_error_ticks,
                               c.bus_off_ticks,       c.hold_clear_ticks,     c.fault_clear_ticks};
    for (std::uint16_t v : t)
      if (v == 0) return Error::kBadConfig;
    config_ = c;
    return Error::kOk;
  }

  // Once per tick. Returns the state after the step (several transitions can follow from
  // one step: startup -> homing -> run when the arm is up and home, fault -> homing -> run).
  SupervisorState step(const SupervisorInputs& in) {
    const std::uint32_t tick = counters_.steps++;
    changed_ = false;
    transitions_ = 0;
    observe(in);
    const SupervisorState start = state_;
    for (int pass = 0; pass < kMaxTransitionsPerStep; ++pass) {
      if (!advance(in, tick)) break;
    }
    changed_ = state_ != start;
    ++counters_.state_ticks[static_cast<int>(state_)];
    if (cause_ != FaultCause::kNone) ++counters_.cause_ticks[static_cast<int>(cause_)];
    if (state_ == SupervisorState::kFault) ++fault_ticks_;
    return state_;
  }

  SupervisorState state() const { return state_; }
  FaultCause cause() const { return cause_; }  // why we are in kSafeHold / kFault (kNone otherwise)
  bool policy_may_act() const { return state_ == SupervisorState::kRun; }
  bool changed() const { return changed_; }  // the last step changed the state
  // The last step's changes (state changes and cause changes), oldest first.
  int transitions() const { return transitions_; }
  const SupervisorTransition& transition(int i) const { return log_[i]; }
  // What the arm does now: kNone outside kFault.
  FaultAction fault_action() const {
    if (state_ != SupervisorState::kFault) return FaultAction::kNone;
    const bool off = cause_ == FaultCause::kBusOff         ? config_.torque_off_on_bus_off
                     : cause_ == FaultCause::kDeviceError  ? config_.torque_off_on_device_error
                     : cause_ == FaultCause::kJointTimeout ? config_.torque_off_on_joint_timeout
                                                           : false;
    return off ? FaultAction::kTorqueOff : FaultAction::kHold;
  }
  // Whether the source should be ticked this tick: in kRun (its action goes out) and in
  // kSafeHold (its requests probe the link; its actions are dropped).
  bool source_runs() const { return state_ == SupervisorState::kRun || state_ == SupervisorState::kSafeHold; }
  bool latched() const { return latched_; }
  // Consecutive ticks in kFault (0 outside it): the firmware's --fault-exit-s counts these.
  std::uint32_t fault_ticks() const { return state_ == SupervisorState::kFault ? fault_ticks_ : 0; }
  // Consecutive clear ticks counted towards resuming (0 in startup, homing and run).
  std::uint32_t clear_ticks() const { return clear_run_; }
  // The firmwares' --fault-exit-s rule: in fault for at least exit_ticks (> 0) with its
  // cause still present. A cause that is clearing counts down to the resume instead, so a
  // servo that answers again after a 1 s silence does not end the firmware while its clear
  // dwell runs (docs/faults.md, finding 5); a latched error never clears.
  bool fault_persists(std::uint32_t exit_ticks) const {
    return exit_ticks > 0 && fault_ticks() >= exit_ticks && clear_run_ == 0;
  }
  const SupervisorConfig& config() const { return config_; }
  const SupervisorCounters& counters() const { return counters_; }

  // The operator's acknowledgement of a latched device error (libfranka's error recovery):
  // the fault may then clear once its evidence is gone. True if a latch was released.
  bool clear_latched() {
    if (!latched_) return false;
    latched_ = false;
    ++counters_.latched_clears;
    return true;
  }

  // Back to kStartup, the evidence forgotten; counters and config are kept.
  void reset() {
    state_ = SupervisorState::kStartup;
    cause_ = FaultCause::kNone;
    changed_ = false;
    latched_ = false;
    transitions_ = 0;
    clear_run_ = 0;
    fault_ticks_ = 0;
    have_left_run_ = false;
    left_run_tick_ = 0;
    for (std::uint32_t& r : run_) r = 0;
    for (bool& p : present_) p = false;
  }

 private:
  static int idx(FaultCause c) { return static_cast<int>(c); }

  std::uint16_t threshold(FaultCause c) const {
    switch (c) {
      case FaultCause::kPolicyLinkLost: return config_.link_lost_ticks;
      case FaultCause::kPoolExhausted: return config_.pool_exhausted_ticks;
      case FaultCause::kLateBatches: return config_.late_batch_ticks;
      case FaultCause::kTickOverrun: return config_.tick_overrun_ticks;
      case FaultCause::kJointTimeout: return config_.joint_timeout_ticks;
      case FaultCause::kDeviceError: return config_.device_error_ticks;
      case FaultCause::kBusOff: return config_.bus_off_ticks;
      default: return 1;
    }
  }

  // Run lengths of each cause's evidence. Board evidence counts from homing on; policy
  // evidence only while the source runs (in startup, homing and fault it does not tick).
  void observe(const SupervisorInputs& in) {
    const bool board = state_ != SupervisorState::kStartup;
    const bool policy = state_ == SupervisorState::kRun || state_ == SupervisorState::kSafeHold;
    note(FaultCause::kBusOff, board && in.bus_off);
    note(FaultCause::kDeviceError, board && in.device_error);
    note(FaultCause::kJointTimeout, board && !in.joints_ok);
    note(FaultCause::kPolicyLinkLost, policy && !in.policy_link_ok);
    note(FaultCause::kPoolExhausted, policy && !in.have_action);
    note(FaultCause::kLateBatches, policy && in.batch_late);
    note(FaultCause::kTickOverrun, policy && in.tick_overrun);
    if (config_.latch_device_error && active(FaultCause::kDeviceError)) latched_ = true;
  }
  void note(FaultCause c, bool present) {
    present_[idx(c)] = present;
    if (present) {
      ++counters_.evidence_ticks[idx(c)];
      if (run_[idx(c)] < 0xFFFFFFFFu) ++run_[idx(c)];
    } else {
      run_[idx(c)] = 0;
    }
  }
  bool active(FaultCause c) const {
    if (c == FaultCause::kDeviceError && latched_) return true;
    return run_[idx(c)] >= threshold(c);
  }
  // The active cause of the highest priority among faults / holds (kNone: none).
  FaultCause top_fault() const {
    const FaultCause order[] = {FaultCause::kBusOff, FaultCause::kDeviceError, FaultCause::kJointTimeout};
    for (FaultCause c : order)
      if (active(c)) return c;
    return FaultCause::kNone;
  }
  FaultCause top_hold() const {
    const FaultCause order[] = {FaultCause::kPolicyLinkLost, FaultCause::kPoolExhausted, FaultCause::kLateBatches,
                                FaultCause::kTickOverrun};
    for (FaultCause c : order)
      if (active(c)) return c;
    return FaultCause::kNone;
  }
  static int rank(FaultCause c) {  // smaller = higher priority
    switch (c) {
      case FaultCause::kBusOff: return 0;
      case FaultCause::kDeviceError: return 1;
      case FaultCause::kJointTimeout: return 2;
      case FaultCause::kPolicyLinkLost: return 3;
      case FaultCause::kPoolExhausted: return 4;
      case FaultCause::kLateBatches: return 5;
      case FaultCause::kTickOverrun: return 6;
      default: return 7;
    }
  }

  void record(SupervisorState from, SupervisorState to, FaultCause cause, std::uint32_t tick) {
    if (transitions_ < kMaxTransitionsPerStep) log_[transitions_++] = SupervisorTransition{from, to, cause, tick};
  }
  void go(SupervisorState to, FaultCause cause, std::uint32_t tick) {
    const SupervisorState from = state_;
    if (from == SupervisorState::kRun && to != SupervisorState::kRun) {
      have_left_run_ = true;
      left_run_tick_ = tick;
    }
    if (to == SupervisorState::kRun && have_left_run_) {
      have_left_run_ = false;
      ++counters_.recoveries;
      counters_.last_recovery_ticks = tick - left_run_tick_;
      if (counters_.last_recovery_ticks > counters_.max_recovery_ticks)
        counters_.max_recovery_ticks = counters_.last_recovery_ticks;
    }
    if (to == SupervisorState::kSafeHold) ++counters_.safe_holds;
    if (to == SupervisorState::kFault) {
      ++counters_.faults;
      fault_ticks_ = 0;
    }
    if (cause != FaultCause::kNone) ++counters_.entries[idx(cause)];
    if (to == SupervisorState::kRun) {
      // A fresh start of the source: its evidence from before does not count against it.
      run_[idx(FaultCause::kPolicyLinkLost)] = 0;
      run_[idx(FaultCause::kPoolExhausted)] = 0;
      run_[idx(FaultCause::kLateBatches)] = 0;
      run_[idx(FaultCause::kTickOverrun)] = 0;
    }
    state_ = to;
    cause_ = cause;
    clear_run_ = 0;
    ++counters_.transitions;
    record(from, to, cause, tick);
  }
  // In a hold or a fault: a more urgent cause replaces the present one; the present one
  // gone and another of the class active: that one.
  void update_cause(FaultCause top, std::uint32_t tick) {
    if (top == FaultCause::kNone || top == cause_) return;
    if (rank(top) < rank(cause_) || !present_[idx(cause_)]) {
      cause_ = top;
      clear_run_ = 0;
      ++counters_.entries[idx(top)];
      record(state_, state_, top, tick);
    }
  }

  // One transition, if the evidence calls for one; false when the state stays.
  bool advance(const SupervisorInputs& in, std::uint32_t tick) {
    switch (state_) {
      case SupervisorState::kStartup:
        if (!in.started) return false;
        go(SupervisorState::kHoming, FaultCause::kNone, tick);
        return true;
      case SupervisorState::kHoming: {
        const FaultCause f = top_fault();
        if (f != FaultCause::kNone) {
          go(SupervisorState::kFault, f, tick);
          return true;
        }
        if (!in.homed) return false;
        go(SupervisorState::kRun, FaultCause::kNone, tick);
        return true;
      }
      case SupervisorState::kRun: {
        const FaultCause f = top_fault();
        if (f != FaultCause::kNone) {
          go(SupervisorState::kFault, f, tick);
          return true;
        }
        const FaultCause h = top_hold();
        if (h == FaultCause::kNone) return false;
        go(SupervisorState::kSafeHold, h, tick);
        return true;
      }
      case SupervisorState::kSafeHold: {
        const FaultCause f = top_fault();
        if (f != FaultCause::kNone) {
          go(SupervisorState::kFault, f, tick);
          return true;
        }
        update_cause(top_hold(), tick);
        if (present_[idx(cause_)] || top_hold() != FaultCause::kNone) {
          clear_run_ = 0;
          return false;
        }
        if (++clear_run_ < config_.hold_clear_ticks) return false;
        go(SupervisorState::kRun, FaultCause::kNone, tick);
        return true;
      }
      case SupervisorState::kFault: {
        update_cause(top_fault(), tick);
        if (present_[idx(cause_)] || top_fault() != FaultCause::kNone) {
          clear_run_ = 0;
          return false;
        }
        if (++clear_run_ < config_.fault_clear_ticks) return false;
        go(SupervisorState::kHoming, FaultCause::kNone, tick);
        return true;
      }
    }
    return false;
  }

  SupervisorConfig config_;
  SupervisorCounters counters_;
  SupervisorState state_ = SupervisorState::kStartup;
  FaultCause cause_ = FaultCause::kNone;
  bool changed_ = false;
  bool latched_ = false;
  bool have_left_run_ = false;
  std::uint32_t left_run_tick_ = 0;
  std::uint32_t clear_run_ = 0;
  std::uint32_t fault_ticks_ = 0;
  std::uint32_t run_[kFaultCauseCount] = {};
  bool present_[kFaultCauseCount] = {};
  int transitions_ = 0;
  SupervisorTransition log_[kMaxTransitionsPerStep];
};

// policy_link_ok from the execution cycle's bookkeeping (the firmwares use it; any
// firmware with a request / batch hand-off can): the link is lost when the outstanding
// request is older than timeout_ticks, or when a batch came back failed (timeout,
// disconnected, refused) with no good batch since; a submitted batch restores it.
class PolicyLinkWatch {
 public:
  explicit PolicyLinkWatch(std::uint32_t timeout_ticks = 15) : timeout_ticks_(timeout_ticks) {}
  void set_timeout_ticks(std::uint32_t t) { timeout_ticks_ = t; }
  // Once per tick after the source acted: the request's age in ticks (0 when none is
  // outstanding) and the running totals of submitted and failed batches.
  bool update(std::uint32_t request_age_ticks, std::uint32_t batches_submitted, std::uint32_t batches_failed) {
    if (batches_failed != failed_seen_) {
      failed_seen_ = batches_failed;
      failed_ = true;
    }
    if (batches_submitted != submitted_seen_) {
      submitted_seen_ = batches_submitted;
      failed_ = false;
    }
    ok_ = !failed_ && request_age_ticks <= timeout_ticks_;
    return ok_;
  }
  bool ok() const { return ok_; }

 private:
  std::uint32_t timeout_ticks_;
  std::uint32_t submitted_seen_ = 0;
  std::uint32_t failed_seen_ = 0;
  bool failed_ = false;
  bool ok_ = true;
};

}  // namespace firmware
}  // namespace dc
