// The 7-joint CAN arm board (docs/damiao.md, "The board and the interpolator"): what the
// firmware's ControlLoop talks to on a 7-DoF arm of Damiao motors in MIT mode, over
// hal::damiao::DamiaoArm (7 joints, plus the gripper as the 8th motor), with the Panda
// board's layout so the shipped Panda models apply unchanged:
//
//   observation = [q(7) rad; gripper width m; object features]
//   action      = [q(7) joint position targets rad; gripper width target m]
//
// Two rates. The task (ControlLoop::tick, 10 Hz) calls observe() and command(); command()
// clamps the action into the board's limits (counted) and hands it to the interpolator as
// the new target. Between ticks the firmware calls service() at the motors' rate
// (stream_period_us, 500 Hz: 50 sub-steps per tick): each call sends the next interpolated
// MIT command (q, dq, kp, kd, tau_ff) to every motor and collects their replies (one
// DamiaoArm cycle), because MIT-mode motors hold only their last command.
//
// Gravity feed-forward (Arm7CanConfig::gravity; on for the Panda instance, off for the
// OpenArm placeholder): a Damiao motor does not compensate gravity, so the board adds the
// arm model's holding torque (boards/arm7/panda_gravity.hpp) to tau_ff of joints 1..7,
// each clamped to the joint's tau_max (counted gravity_clamped). It is computed at the
// commanded q (the interpolator's setpoint; the hold's positions while holding), not at
// the measured one: at rest on target the two are the same; the torque then depends on the
// command alone (deterministic, never on a stale or missing reply) and adds no feedback
// through the measurement to the motor's PD loop; a tracking error e leaves a residue
// dG/dq e that kp (300 Nm/rad on joints 1-4) dominates. tau_ff = gravity(q_cmd) - damping
// (dq_measured - dq_des).
//
// Gripper. With 8 motors the 8th is the gripper, its position scaled linearly to the
// width: width = width_max (q - q_closed) / (q_open - q_closed) (GripperScale; the Panda
// instance: 0 rad closed, 1 rad open = 0.08 m, i.e. 0.08 m/rad). With 7 motors the width
// comes from an optional panda::PandaGripper (a separate device, as on the Panda), or,
// without one, the observation reports the last width target.
//
// Faults (named BoardFault, each counted) and the safe hold:
//   bus_off           the controller reported bus-off (an error frame), until a restart /
//                     back-to-active report or a cycle in which every motor answers;
//   bus_error         the bus refused a send or failed a receive;
//   silent_joint      a motor missed silent_after replies in a row (DamiaoArm's K);
//   motor_disabled    a motor answered "disabled" while it should drive (power cycled);
//   motor_fault       a motor reports a fault code (over-voltage, over-current,
//                     communication lost, overload, ...);
//   over_temperature  a motor reports MOS / rotor over-temperature: every motor is disabled.
// Hold: every motor is commanded to the position measured when the fault began (kp, kd of
// the hold gains, zero velocity, the gravity feed-forward of that pose as the only torque;
// damping only for a motor never heard from);
// over-temperature disables all motors instead. Recovery: motor faults are retried every
// retry_period_us (clear error, then enable); over-temperature is retried the same way
// from the disabled state (a hot motor keeps reporting its code, so the retry fails until
// it has cooled). The stream resumes after resume_after healthy cycles in a row, from the
// held positions at rest, towards the latest task target.
//
// Header-only, no heap, no exceptions: portable firmware code.
#pragma once

#include <cmath>
#include <cstdint>
#include <initializer_list>

#include "arm7/arm7_board.hpp"
#include "arm7/panda_gravity.hpp"
#include "dreamchunk/firmware/joint_interpolator.hpp"
#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/can/can_error.hpp"
#include "dreamchunk/hal/clock.hpp"
#include "dreamchunk/hal/damiao/damiao_arm.hpp"
#include "dreamchunk/hal/object_sensor.hpp"
#include "dreamchunk/hal/status.hpp"
#include "panda/panda_board.hpp"

namespace dc {
namespace boards {
namespace arm7 {

constexpr int kMaxMotors = damiao::kMaxArmJoints;  // 7 joints + the gripper
constexpr int kCanActionDim = panda::kActionDim;   // 8: q(7) + gripper width

// The gripper motor's position (joint frame, rad) <-> the gripper width (m), linear.
struct GripperScale {
  float q_closed = 0.0f;    // rad: width 0
  float q_open = 1.0f;      // rad: width_max
  float width_max = 0.08f;  // m (the Franka Hand's opening)
  float width(float q) const { return width_max * (q - q_closed) / (q_open - q_closed); }
  float position(float width_m) const { return q_closed + (q_open - q_closed) * (width_m / width_max); }
  bool valid() const {
    return std::isfinite(q_closed) && std::isfinite(q_open) && q_open != q_closed && width_max > 0.0f &&
           std::isfinite(width_max);
  }
};

// The dynamics model whose gravity torque the board feeds forward (none: tau_ff carries no
// gravity; the emulator's --gravity-comp aid is then the only compensation on the bench).
enum class GravityModel : std::uint8_t {
  kNone = 0,
  kPanda,  // the simulated Panda with its hand (panda_gravity.hpp)
};
constexpr const char* gravity_model_name(GravityModel g) {
  return g == GravityModel::kNone ? "none" : g == GravityModel::kPanda ? "panda" : "unknown";
}

struct Arm7CanConfig {
  damiao::ArmConfig arm;                    // 7 joints, or 8 with the gripper motor last
  float ddq_max[kMaxMotors] = {};           // rad/s^2 per motor (> 0)
  float hold_kp[kMaxMotors] = {};           // gains of the safe hold (Nm/rad, Nm s/rad)
  float hold_kd[kMaxMotors] = {};
  GripperScale gripper;
  float limit_margin = panda::kLimitMargin;  // rad inside each joint's range for the task's targets
  // The stream's velocity and acceleration limits are this share of each joint's dq_max and
  // ddq_max (0 < scale <= 1): 10 % under the reflex thresholds, as the Panda's own motion
  // generator runs in the simulation (MotionLimits::spec(0.9)), so the MIT loop's tracking
  // error does not carry a joint streamed at its limit over it.
  float motion_scale = 0.9f;
  std::uint32_t stream_period_us = 2000;     // motor rate (500 Hz)
  std::uint32_t task_period_us = 100000;     // task tick (10 Hz)
  int resume_after = 5;                      // healthy cycles in a row before a hold ends
  std::uint32_t retry_period_us = 100000;    // clear error + enable attempts while a motor faults
  // Extra damping the host closes through tau_ff while streaming (per motor, Nm s/rad, >= 0;
  // 0: none): tau_ff -= damping (dq_measured - dq_des), on the last reply's velocity. The MIT
  // frame's kd <= 5 leaves a heavy link underdamped (docs/can-emu.md); the firmware sets it.
  float damping[kMaxMotors] = {};
  // Gravity feed-forward on joints 1..7 while streaming and holding (see the top of this
  // file): panda_can_board() sets kPanda, openarm_can_board() leaves kNone (no model of it).
  GravityModel gravity = GravityModel::kNone;
};

// SPEC section 6: the Panda's acceleration limits.
constexpr float kPandaDdqMax[kJoints] = {15.0f, 7.5f, 10.0f, 12.5f, 15.0f, 20.0f, 20.0f};
// The Panda instance's gripper motor (8th, ids 0x08 / 0x18): a DM4310, 0 rad closed, 1 rad
// open (0.08 m), at most 1 rad/s (0.08 m/s, inside the Franka Hand's 0.1 m/s) and 10 rad/s^2;
// OpenArm's gripper gains.
constexpr damiao::MotorType kPandaGripperMotor = damiao::MotorType::kDM4310;
constexpr float kPandaGripperQOpen = 1.0f;
constexpr float kPandaGripperDqMax = 1.0f;
constexpr float kPandaGripperDdqMax = 10.0f;
constexpr float kPandaGripperKp = 10.0f;
constexpr float kPandaGripperKd = 0.3f;
// OpenArm: SPEC gives no acceleration limits; a conservative placeholder for every motor.
constexpr float kOpenArmDdqMax = 10.0f;

// The motor rate a bus allows: 500 Hz when one cycle's worst-case wire time (a command and a
// reply per motor, every stuff bit) fits 2 ms, else 400 Hz (2.5 ms). Classic 1 Mbit/s: 7
// motors 1.89 ms -> 500 Hz, 8 motors 2.16 ms -> 400 Hz; CAN FD 1/5 Mbit/s: 8 motors 0.91 ms.
inline std::uint32_t stream_period_for(const damiao::ArmTiming& t, int motors) {
  const std::uint32_t frame_ns = damiao::frame_time_ns(8, t.use_fd, t.nominal_bps, t.use_fd ? t.data_bps : t.nominal_bps);
  const std::uint64_t cycle_ns = static_cast<std::uint64_t>(2 * motors) * frame_ns;
  return cycle_ns <= 2000000u ? 2000u : 2500u;
}

inline void default_hold_gains(Arm7CanConfig* c) {
  for (int i = 0; i < c->arm.joints; ++i) {
    c->hold_kp[i] = c->arm.joint[i].kp;
    c->hold_kd[i] = c->arm.joint[i].kd;
  }
}

// The simulated Panda behind Damiao motors (panda_can_arm()), with the gripper motor as the
// 8th (gripper_motor) or without (7 motors; the width then comes from a PandaGripper).
inline Arm7CanConfig panda_can_board(damiao::ArmTiming timing = classic_1m(), bool gripper_motor = true) {
  Arm7CanConfig c;
  c.arm = panda_can_arm(timing);
  for (int i = 0; i < kJoints; ++i) c.ddq_max[i] = kPandaDdqMax[i];
  if (gripper_motor) {
    c.arm.joints = kJointsWithGripper;
    damiao::JointConfig& g = c.arm.joint[kJoints];
    g.motor = kPandaGripperMotor;
    g.send_id = static_cast<std::uint16_t>(kFirstSendId + kJoints);
    g.receive_id = static_cast<std::uint16_t>(kFirstReceiveId + kJoints);
    g.direction = 1;
    g.zero_offset = 0.0f;
    g.q_min = 0.0f;
    g.q_max = kPandaGripperQOpen;
    g.dq_max = kPandaGripperDqMax;
    g.tau_max = damiao::motor_limits(kPandaGripperMotor).t_max;
    g.kp = kPandaGripperKp;
    g.kd = kPandaGripperKd;
    c.ddq_max[kJoints] = kPandaGripperDdqMax;
  }
  c.gripper.q_closed = 0.0f;
  c.gripper.q_open = kPandaGripperQOpen;
  c.gripper.width_max = panda::kGripperMax;
  c.gravity = GravityModel::kPanda;  // the arm the emulator simulates: its model holds it
  default_hold_gains(&c);
  c.stream_period_us = stream_period_for(timing, c.arm.joints);
  // observe() at a tick reuses the stream's last replies instead of a refresh exchange.
  c.arm.state_max_age_us = 3 * c.stream_period_us;
  return c;
}

// OpenArm v10 (openarm_v10(): 7 joints + the gripper DM4310 on CAN FD). Its gripper's
// range (-1 .. 0 rad) and the width it spans are placeholders like its joint ranges:
// q_closed 0 rad, q_open -1 rad, 0.08 m.
inline Arm7CanConfig openarm_can_board(damiao::ArmTiming timing = can_fd_1m_5m()) {
  Arm7CanConfig c;
  c.arm = openarm_v10(timing);
  for (int i = 0; i < c.arm.joints; ++i) c.ddq_max[i] = kOpenArmDdqMax;
  c.gripper.q_closed = 0.0f;
  c.gripper.q_open = -1.0f;
  c.gripper.width_max = panda::kGripperMax;
  default_hold_gains(&c);
  c.stream_period_us = stream_period_for(timing, c.arm.joints);
  c.arm.state_max_age_us = 3 * c.stream_period_us;
  return c;
}

// ---- faults ---------------------------------------------------------------------------

enum class BoardFault : std::uint8_t {
  kNone = 0,
  kNotStarted,       // before start(), or after disable()
  kBusOff,
  kBusError,
  kSilentJoint,
  kMotorDisabled,
  kMotorFault,
  kOverTemperature,
};
constexpr int kBoardFaultCount = 8;
constexpr const char* board_fault_name(BoardFault f) {
  return f == BoardFault::kNone              ? "none"
         : f == BoardFault::kNotStarted      ? "not_started"
         : f == BoardFault::kBusOff          ? "bus_off"
         : f == BoardFault::kBusError        ? "bus_error"
         : f == BoardFault::kSilentJoint     ? "silent_joint"
         : f == BoardFault::kMotorDisabled   ? "motor_disabled"
         : f == BoardFault::kMotorFault      ? "motor_fault"
         : f == BoardFault::kOverTemperature ? "over_temperature"
                                             : "unknown";
}
// What observe() / command() / service() return while a fault holds the arm.
constexpr hal::Status board_fault_status(BoardFault f) {
  return f == BoardFault::kNone         ? hal::Status::kOk
         : f == BoardFault::kNotStarted ? hal::Status::kNotReady
         : f == BoardFault::kBusOff || f == BoardFault::kBusError ? hal::Status::kIoError
         : f == BoardFault::kSilentJoint ? hal::Status::kTimeout
                                         : hal::Status::kDeviceFault;
}

enum class BoardState : std::uint8_t {
  kIdle = 0,   // not started (or disabled): service() sends nothing
  kRunning,    // streaming the interpolated setpoints
  kHolding,    // safe hold at the measured positions, waiting for the cause to clear
  kDisabled,   // over-temperature: every motor disabled, retrying until it has cooled
};
constexpr const char* board_state_name(BoardState s) {
  return s == BoardState::kIdle ? "idle" : s == BoardState::kRunning ? "running" : s == BoardState::kHolding ? "holding" : "disabled";
}

// The bus as the board sees it: forwards every call and watches the controller's error
// reports (error frames pass through to DamiaoArm, which counts them) for bus-off.
struct BusWatchCounters {
  std::uint32_t error_frames = 0;
  std::uint32_t undecodable_error_frames = 0;
  std::uint32_t bus_off_events = 0;
  std::uint32_t restarts = 0;                 // restarted / back-to-active reports
  std::uint32_t bus_off_cleared_by_traffic = 0;  // every motor answered while bus-off was latched
  std::uint32_t error_passive_events = 0;
  std::uint32_t send_failures = 0;
  std::uint32_t receive_failures = 0;         // other than a timeout
};

class BusWatch final : public hal::can::CanBus {
 public:
  explicit BusWatch(hal::can::CanBus& bus) : bus_(bus) {}

  hal::Status send(const hal::can::CanFrame& frame) override {
    const hal::Status s = bus_.send(frame);
    if (s != hal::Status::kOk) ++counters_.send_failures;
    return s;
  }
  hal::Status receive(hal::can::CanFrame* frame, std::uint32_t timeout_us) override {
    const hal::Status s = bus_.receive(frame, timeout_us);
    if (s != hal::Status::kOk) {
      if (s != hal::Status::kTimeout) ++counters_.receive_failures;
      return s;
    }
    if ((frame->flags & hal::can::kErrorFrame) != 0) note_error_frame(*frame);
    return s;
  }
  hal::Status set_filters(const hal::can::CanFilter* filters, int n) override { return bus_.set_filters(filters, n); }
  bool fd() const override { return bus_.fd(); }
  const char* name() const override { return bus_.name(); }

  bool bus_off() const { return state_ == hal::can::CanErrorState::kBusOff; }
  hal::can::CanErrorState error_state() const { return state_; }
  // Error reports (bus, protocol, controller, error passive, bus-off) since the last cycle
  // every motor answered: while there are any, missing replies are the bus's, not a joint's.
  bool troubled() const { return troubles_ > 0; }
  // Traffic proves the bus is back (not every back end reports the restart).
  void note_healthy_cycle() {
    troubles_ = 0;
    if (state_ == hal::can::CanErrorState::kBusOff) {
      ++counters_.bus_off_cleared_by_traffic;
      state_ = hal::can::CanErrorState::kErrorActive;
    }
  }
  const BusWatchCounters& counters() const { return counters_; }

 private:
  void note_error_frame(const hal::can::CanFrame& f) {
    ++counters_.error_frames;
    hal::can::CanErrorEvent e;
    if (hal::can::decode_error_frame(f, &e) != hal::Status::kOk) {
      ++counters_.undecodable_error_frames;
      return;
    }
    const hal::can::CanErrorState before = state_;
    state_ = hal::can::next_error_state(state_, e);
    // Lost arbitration (normal on a busy bus), warnings, restarts and back-to-active are no
    // trouble; a failed transmission, a protocol / wiring / ACK error, error passive, an
    // overflow or bus-off are.
    using F = hal::can::CanErrorFlag;
    for (F t : {F::kTxTimeout, F::kRxOverflow, F::kTxOverflow, F::kRxPassive, F::kTxPassive, F::kProtocol,
                F::kTransceiver, F::kNoAck, F::kBusOff, F::kBusError}) {
      if (e.has(t)) {
        ++troubles_;
        break;
      }
    }
    if (e.has(hal::can::CanErrorFlag::kBusOff)) ++counters_.bus_off_events;
    if (e.has(hal::can::CanErrorFlag::kRestarted) || e.has(hal::can::CanErrorFlag::kBackToActive)) ++counters_.restarts;
    if (state_ == hal::can::CanErrorState::kErrorPassive && before != state_) ++counters_.error_passive_events;
  }

  hal::can::CanBus& bus_;
  hal::can::CanErrorState state_ = hal::can::CanErrorState::kErrorActive;
  std::uint32_t troubles_ = 0;
  BusWatchCounters counters_;
};

struct CanBoardCounters {
  std::uint32_t starts = 0;
  std::uint32_t observes = 0;
  std::uint32_t observe_errors = 0;       // read_state / the gripper / the sensor failed
  std::uint32_t commands = 0;
  std::uint32_t clamped_commands = 0;     // action values outside the board's limits (per value)
  std::uint32_t non_finite_commands = 0;  // per value (replaced by the last command / the reading)
  std::uint32_t faulted_commands = 0;     // commands while not streaming (kept as the target)
  std::uint32_t refused_targets = 0;      // the interpolator refused a target (cannot happen after clamping)
  std::uint32_t gripper_errors = 0;       // an external PandaGripper failed
  std::uint32_t service_calls = 0;
  std::uint32_t idle_calls = 0;           // service() before start()
  std::uint32_t stream_cycles = 0;        // interpolated MIT cycles sent
  std::uint32_t hold_cycles = 0;          // safe-hold cycles sent
  std::uint32_t missed_reply_cycles = 0;  // a cycle with a missing reply (not yet a silent joint)
  std::uint32_t cycle_errors = 0;         // DamiaoArm cycles that did not return kOk
  std::uint32_t faults = 0;               // entries into the safe hold / the disabled state
  std::uint32_t fault_counts[kBoardFaultCount] = {};  // per BoardFault (entries and changes of cause)
  std::uint32_t retries = 0;              // clear error + enable attempts
  std::uint32_t disables = 0;             // over-temperature disables
  std::uint32_t recoveries = 0;           // holds that ended with the stream resumed
  std::uint32_t holds = 0;                // hold() calls
  std::uint32_t overruns = 0;             // a service() longer than stream_period_us
  std::uint32_t last_cycle_us = 0;        // the last service()'s duration (clock)
  std::uint32_t max_cycle_us = 0;
  std::uint32_t gravity_cycles = 0;       // stream / hold cycles that carried the gravity feed-forward
  std::uint32_t gravity_clamped = 0;      // per joint and cycle: the model's torque beyond the joint's tau_max
  std::uint32_t gravity_errors = 0;       // the model refused the commanded q (non-finite): no gravity that cycle
  std::uint32_t fault_count(BoardFault f) const { return fault_counts[static_cast<int>(f)]; }
};

class Arm7CanBoard {
 public:
  using Interpolator = firmware::JointInterpolator<kMaxMotors>;

  Arm7CanBoard(hal::can::CanBus& bus, const hal::Clock& clock, const Arm7CanConfig& config,
               hal::ObjectSensor* sensor = nullptr, panda::PandaGripper* gripper = nullptr)
      : config_(config),
        clock_(clock),
        watch_(bus),
        arm_(watch_, clock, config.arm),
        interp_(interpolator_config(config)),
        sensor_(sensor),
        gripper_(gripper) {
    config_status_ = validate();
    for (int i = 0; i < kMaxMotors; ++i) target_[i] = interp_.setpoint(i).q;
    width_ = config_.gripper.width_max;
  }
  Arm7CanBoard(const Arm7CanBoard&) = delete;  // the arm driver refers to this board's bus watch
  Arm7CanBoard& operator=(const Arm7CanBoard&) = delete;

  // kOk, or kBadArgument: the arm's configuration (arm().config_error()), 7 or 8 motors,
  // the interpolator's limits (ddq_max > 0, dq_max > 0 per motor), the gripper scale, the
  // periods, resume_after >= 1.
  hal::Status config_status() const { return config_status_; }
  const Arm7CanConfig& config() const { return config_; }
  int motors() const { return config_.arm.joints; }
  bool gripper_on_bus() const { return config_.arm.joints == kJointsWithGripper; }
  int feature_count() const { return sensor_ != nullptr ? sensor_->feature_count() : 0; }
  int observation_dim() const { return kJoints + 1 + feature_count(); }
  int action_dim() const { return kCanActionDim; }
  int sub_steps_per_tick() const { return interp_.sub_steps_per_tick(); }

  // Enables every motor and starts the stream at the measured positions (at rest). On a
  // failure the board enters the safe hold for that fault and service() keeps retrying.
  hal::Status start() {
    if (config_status_ != hal::Status::kOk) return config_status_;
    ++counters_.starts;
    arm_.install_filters();  // optional: the driver ignores foreign frames anyway
    const hal::Status s = arm_.enable_all();
    int joint = -1;
    BoardFault f = classify(s, &joint);
    if (f == BoardFault::kNone && !all_answered_) {
      // Never stream to a motor whose position is unknown.
      f = BoardFault::kSilentJoint;
      joint = first_unanswered();
    }
    if (f != BoardFault::kNone) {
      enter_fault(f, joint);
      return board_fault_status(f);
    }
    resume_from_measured();
    return hal::Status::kOk;
  }

  // Torque off (shutdown): every motor disabled, the board idle until start().
  hal::Status disable() {
    if (config_status_ != hal::Status::kOk) return config_status_;
    const hal::Status s = arm_.disable_all();
    state_ = BoardState::kIdle;
    fault_ = BoardFault::kNotStarted;
    fault_joint_ = -1;
    return s;
  }

  // [q(7); width; features]. The joints come from the stream's last replies (DamiaoArm
  // reuses them while younger than state_max_age_us, else refreshes); on a failure the
  // last good values are kept and the status returned; while a fault holds the arm its
  // status (board_fault_status) is returned.
  hal::Status observe(float* obs) {
    ++counters_.observes;
    float q[kMaxMotors] = {}, dq[kMaxMotors] = {};
    hal::Status s = config_status_ != hal::Status::kOk ? config_status_ : arm_.read_state(q, dq, motors());
    if (s != hal::Status::kOk) ++counters_.observe_errors;
    for (int i = 0; i < kJoints; ++i) obs[i] = arm_.joint(i).q;
    if (gripper_on_bus()) {
      float w = config_.gripper.width(arm_.joint(kJoints).q);
      width_ = w < 0.0f ? 0.0f : w > config_.gripper.width_max ? config_.gripper.width_max : w;
    } else if (gripper_ != nullptr) {
      float w = width_;
      const hal::Status gs = gripper_->read_width(&w);
      if (gs == hal::Status::kOk) {
        width_ = w;
      } else {
        ++counters_.gripper_errors;
        ++counters_.observe_errors;
        if (s == hal::Status::kOk) s = gs;
      }
    } else if (have_command_) {
      width_ = last_[kJoints];  // no sensor: the last target
    }
    obs[kJoints] = width_;
    if (sensor_ != nullptr) {
      const hal::Status fs = sensor_->read(obs + kJoints + 1, sensor_->feature_count());
      if (fs != hal::Status::kOk) ++counters_.observe_errors;
      if (s == hal::Status::kOk) s = fs;
    }
    if (fault_ != BoardFault::kNone) return board_fault_status(fault_);
    return s;
  }

  // One task action: each joint target clamped into its range shrunk by limit_margin, the
  // width into 0 .. width_max (counted); a non-finite value is replaced by the last
  // command of that dimension (before one: the present reading) and counted. The targets
  // go to the interpolator; while a fault holds the arm they are kept (counted) and the
  // stream resumes towards the latest one.
  hal::Status command(const float* action) {
    if (config_status_ != hal::Status::kOk) return config_status_;
    ++counters_.commands;
    for (int i = 0; i < kJoints; ++i) {
      const damiao::JointConfig& j = config_.arm.joint[i];
      last_[i] = sanitize(action[i], j.q_min + config_.limit_margin, j.q_max - config_.limit_margin,
                          have_command_ ? last_[i] : arm_.joint(i).q);
      target_[i] = last_[i];
    }
    last_[kJoints] = sanitize(action[kJoints], 0.0f, config_.gripper.width_max, have_command_ ? last_[kJoints] : width_);
    have_command_ = true;
    hal::Status s = hal::Status::kOk;
    if (gripper_on_bus()) {
      target_[kJoints] = config_.gripper.position(last_[kJoints]);
    } else if (gripper_ != nullptr) {
      const hal::Status gs = gripper_->write_width_target(last_[kJoints]);
      if (gs != hal::Status::kOk) {
        ++counters_.gripper_errors;
        s = gs;
      }
    }
    have_target_ = true;
    if (state_ == BoardState::kRunning) {
      if (interp_.set_target(target_) != firmware::InterpolatorError::kOk) ++counters_.refused_targets;
    } else {
      ++counters_.faulted_commands;
      return board_fault_status(fault_);
    }
    return s;
  }

  // One motor-rate cycle (call every stream_period_us between the ticks): running, the
  // next interpolated setpoint to every motor; holding, the hold command (and the
  // recovery attempts); disabled, the recovery attempts only. Returns the cycle's status
  // (board_fault_status while a fault holds the arm).
  hal::Status service() {
    ++counters_.service_calls;
    if (config_status_ != hal::Status::kOk) return config_status_;
    if (state_ == BoardState::kIdle) {
      ++counters_.idle_calls;
      return hal::Status::kNotReady;
    }
    const std::uint64_t t0 = clock_.now_us();
    hal::Status result = hal::Status::kOk;
    if (state_ == BoardState::kRunning) {
      result = stream_cycle();
    } else if (state_ == BoardState::kHolding) {
      result = hold_cycle(t0);
    } else {
      result = disabled_cycle(t0);
    }
    const std::uint64_t dt = clock_.now_us() - t0;
    counters_.last_cycle_us = static_cast<std::uint32_t>(dt > 0xFFFFFFFFu ? 0xFFFFFFFFu : dt);
    if (counters_.last_cycle_us > counters_.max_cycle_us) counters_.max_cycle_us = counters_.last_cycle_us;
    if (dt > config_.stream_period_us) ++counters_.overruns;
    return result;
  }

  // The task pauses: brake as hard as ddq_max allows and stay there (until the next command).
  void hold() {
    ++counters_.holds;
    if (state_ == BoardState::kRunning) interp_.stop();
  }

  // A new episode: forgets the last command (counters keep counting).
  void reset() {
    have_command_ = false;
    have_target_ = false;
  }

  BoardState state() const { return state_; }
  BoardFault fault() const { return fault_; }
  const char* fault_name() const { return board_fault_name(fault_); }
  int fault_joint() const { return fault_joint_; }  // the motor that caused it, -1 for the bus
  const CanBoardCounters& counters() const { return counters_; }
  const float* last_command() const { return last_; }  // action layout, after clamping
  const damiao::DamiaoArm& arm() const { return arm_; }
  damiao::DamiaoArm& arm() { return arm_; }
  const BusWatch& bus_watch() const { return watch_; }
  const Interpolator& interpolator() const { return interp_; }
  float hold_position(int i) const { return hold_[i].q; }

  static Interpolator::Config interpolator_config(const Arm7CanConfig& c) {
    Interpolator::Config ic;
    ic.joints = c.arm.joints < 1 ? 1 : c.arm.joints > kMaxMotors ? kMaxMotors : c.arm.joints;
    ic.dt_s = static_cast<float>(c.stream_period_us) * 1e-6f;
    ic.task_period_s = static_cast<float>(c.task_period_us) * 1e-6f;
    for (int i = 0; i < ic.joints; ++i) {
      const damiao::JointConfig& j = c.arm.joint[i];
      firmware::InterpolatorJointLimits& l = ic.joint[i];
      l.q_min = j.q_min;
      l.q_max = j.q_max;
      if (i < kJoints) {
        l.q_min += c.limit_margin;
        l.q_max -= c.limit_margin;
      }
      l.dq_max = c.motion_scale * (j.dq_max > 0.0f ? j.dq_max : damiao::motor_limits(j.motor).v_max);
      l.ddq_max = c.motion_scale * c.ddq_max[i];
    }
    return ic;
  }

 private:
  hal::Status validate() const {
    if (arm_.config_error() != damiao::DamiaoError::kOk) return hal::Status::kBadArgument;
    if (config_.arm.joints != kJoints && config_.arm.joints != kJointsWithGripper) return hal::Status::kBadArgument;
    if (interp_.config_error() != firmware::InterpolatorError::kOk) return hal::Status::kBadArgument;
    if (!config_.gripper.valid() || config_.stream_period_us == 0 || config_.task_period_us < config_.stream_period_us ||
        config_.resume_after < 1 || !(config_.limit_margin >= 0.0f) || !(config_.motion_scale > 0.0f) ||
        !(config_.motion_scale <= 1.0f) ||
        (config_.gravity != GravityModel::kNone && config_.gravity != GravityModel::kPanda))
      return hal::Status::kBadArgument;
    for (int i = 0; i < config_.arm.joints; ++i)
      if (!(config_.hold_kp[i] >= 0.0f) || !(config_.hold_kd[i] >= 0.0f) || !(config_.damping[i] >= 0.0f) ||
          !std::isfinite(config_.damping[i]))
        return hal::Status::kBadArgument;
    return hal::Status::kOk;
  }

  float sanitize(float v, float lo, float hi, float fallback) {
    if (!std::isfinite(v)) {
      ++counters_.non_finite_commands;
      v = std::isfinite(fallback) ? fallback : 0.5f * (lo + hi);
    }
    if (v < lo || v > hi) {
      ++counters_.clamped_commands;
      v = v < lo ? lo : hi;
    }
    return v;
  }

  static bool over_temperature(std::uint8_t code) {
    return code == static_cast<std::uint8_t>(damiao::MotorCode::kMosOverTemperature) ||
           code == static_cast<std::uint8_t>(damiao::MotorCode::kRotorOverTemperature);
  }

  // The fault a finished exchange shows (kNone: every motor answered, enabled, no fault).
  // Only this exchange's replies count for the codes (a silent motor's code is stale).
  BoardFault classify(hal::Status s, int* joint) {
    *joint = -1;
    all_answered_ = first_unanswered() < 0;
    if (all_answered_ && (s == hal::Status::kOk || s == hal::Status::kDeviceFault)) watch_.note_healthy_cycle();
    for (int i = 0; i < motors(); ++i) {
      const damiao::JointStatus& j = arm_.joint(i);
      if (j.answered && over_temperature(j.code())) {
        *joint = i;
        return BoardFault::kOverTemperature;
      }
    }
    if (watch_.bus_off()) return BoardFault::kBusOff;
    if (s != hal::Status::kOk && s != hal::Status::kTimeout && s != hal::Status::kDeviceFault) return BoardFault::kBusError;
    // The bus reported errors and a reply is missing: the bus is the cause (an slcan
    // adapter cannot say bus-off; it refuses frames and reports bus error / error passive).
    if (!all_answered_ && watch_.troubled()) return BoardFault::kBusError;
    for (int i = 0; i < motors(); ++i) {
      if (arm_.joint(i).silent) {
        *joint = i;
        return BoardFault::kSilentJoint;
      }
    }
    for (int i = 0; i < motors(); ++i) {
      const damiao::JointStatus& j = arm_.joint(i);
      if (j.answered && damiao::motor_code_is_fault(j.code())) {
        *joint = i;
        return BoardFault::kMotorFault;
      }
    }
    for (int i = 0; i < motors(); ++i) {
      const damiao::JointStatus& j = arm_.joint(i);
      if (j.answered && j.code() == static_cast<std::uint8_t>(damiao::MotorCode::kDisabled)) {
        *joint = i;
        return BoardFault::kMotorDisabled;
      }
    }
    if (!all_answered_) ++counters_.missed_reply_cycles;
    return BoardFault::kNone;
  }
  int first_unanswered() const {
    for (int i = 0; i < motors(); ++i)
      if (!arm_.joint(i).answered) return i;
    return -1;
  }

  void enter_fault(BoardFault f, int joint) {
    const bool new_hold = state_ == BoardState::kRunning || state_ == BoardState::kIdle;
    if (new_hold) ++counters_.faults;
    if (new_hold || f != fault_) ++counters_.fault_counts[static_cast<int>(f)];
    fault_ = f;
    fault_joint_ = joint;
    healthy_ = 0;
    last_retry_us_ = clock_.now_us();
    // The target the stream was following is older than the fault: a resume holds where
    // the hold was until the task commands again (a command during the hold is kept).
    if (new_hold) have_target_ = false;
    if (f == BoardFault::kOverTemperature) {
      arm_.disable_all();
      ++counters_.disables;
      state_ = BoardState::kDisabled;
      return;
    }
    if (new_hold || state_ == BoardState::kDisabled) capture_hold();
    state_ = BoardState::kHolding;
  }

  // Hold at the measured positions (damping only for a motor never heard from).
  void capture_hold() {
    for (int i = 0; i < motors(); ++i) {
      const damiao::JointStatus& j = arm_.joint(i);
      const damiao::JointConfig& c = config_.arm.joint[i];
      damiao::JointCommand& h = hold_[i];
      h.dq = 0.0f;
      h.tau = 0.0f;
      h.kd = config_.hold_kd[i];
      if (j.valid) {
        h.q = j.q < c.q_min ? c.q_min : j.q > c.q_max ? c.q_max : j.q;
        h.kp = config_.hold_kp[i];
        hold_known_[i] = true;
      } else {
        h.q = interp_.setpoint(i).q;
        h.kp = 0.0f;
        hold_known_[i] = false;
      }
    }
  }

  hal::Status stream_cycle() {
    firmware::JointSetpoint sp[kMaxMotors];
    interp_.step(sp);
    damiao::JointCommand cmd[kMaxMotors];
    for (int i = 0; i < motors(); ++i) {
      cmd[i].q = sp[i].q;
      cmd[i].dq = sp[i].dq;
      cmd[i].kp = config_.arm.joint[i].kp;
      cmd[i].kd = config_.arm.joint[i].kd;
      cmd[i].tau = sp[i].tau_ff;
      const damiao::JointStatus& js = arm_.joint(i);
      if (config_.damping[i] > 0.0f && js.valid) cmd[i].tau -= config_.damping[i] * (js.dq - sp[i].dq);
    }
    add_gravity(cmd, nullptr);
    const hal::Status s = arm_.command(cmd, motors());
    ++counters_.stream_cycles;
    if (s != hal::Status::kOk) ++counters_.cycle_errors;
    int joint = -1;
    const BoardFault f = classify(s, &joint);
    if (f != BoardFault::kNone) {
      enter_fault(f, joint);
      return board_fault_status(f);
    }
    return s;
  }

  // Adds the gravity model's torque at the commanded positions cmd[0..6].q to cmd[i].tau,
  // clamped to the joint's tau_max (the motor's T_MAX where tau_max is 0); only to motors
  // with known[i] when known is given.
  void add_gravity(damiao::JointCommand* cmd, const bool* known) {
    if (config_.gravity == GravityModel::kNone) return;
    float q[kJoints], g[kJoints];
    for (int i = 0; i < kJoints; ++i) q[i] = cmd[i].q;
    if (panda_gravity_torque(q, g) != GravityError::kOk) {
      ++counters_.gravity_errors;
      return;
    }
    ++counters_.gravity_cycles;
    for (int i = 0; i < kJoints; ++i) {
      if (known != nullptr && !known[i]) continue;
      const damiao::JointConfig& j = config_.arm.joint[i];
      const float limit = j.tau_max > 0.0f ? j.tau_max : damiao::motor_limits(j.motor).t_max;
      float t = g[i];
      if (t > limit || t < -limit) {
        ++counters_.gravity_clamped;
        t = t > limit ? limit : -limit;
      }
      cmd[i].tau += t;
    }
  }

  bool retry_due(std::uint64_t now) const { return now - last_retry_us_ >= config_.retry_period_us; }

  hal::Status hold_cycle(std::uint64_t now) {
    hal::Status s;
    const bool motor_cause = fault_ == BoardFault::kMotorFault || fault_ == BoardFault::kMotorDisabled;
    if (motor_cause && retry_due(now)) {
      ++counters_.retries;
      last_retry_us_ = now;
      bool was_off[kMaxMotors] = {};
      for (int i = 0; i < motors(); ++i)
        was_off[i] = arm_.joint(i).code() != static_cast<std::uint8_t>(damiao::MotorCode::kEnabled);
      if (fault_ == BoardFault::kMotorFault) arm_.clear_errors();
      s = arm_.enable_all();
      // A motor that was not driving has moved since the hold began: hold it where it is
      // now rather than pull it back.
      for (int i = 0; i < motors(); ++i) {
        const damiao::JointStatus& j = arm_.joint(i);
        if (was_off[i] && j.answered && j.code() == static_cast<std::uint8_t>(damiao::MotorCode::kEnabled)) {
          const damiao::JointConfig& jc = config_.arm.joint[i];
          hold_[i].q = j.q < jc.q_min ? jc.q_min : j.q > jc.q_max ? jc.q_max : j.q;
          hold_[i].kp = config_.hold_kp[i];
          hold_known_[i] = true;
        }
      }
    } else {
      // The hold carries gravity on every motor whose position is known (a held arm must
      // not sag); a motor never heard from gets damping only.
      damiao::JointCommand cmd[kMaxMotors];
      for (int i = 0; i < motors(); ++i) cmd[i] = hold_[i];
      add_gravity(cmd, hold_known_);
      s = arm_.command(cmd, motors());
      ++counters_.hold_cycles;
    }
    if (s != hal::Status::kOk) ++counters_.cycle_errors;
    int joint = -1;
    const BoardFault f = classify(s, &joint);
    if (f == BoardFault::kNone && all_answered_) {
      if (++healthy_ >= config_.resume_after) {
        resume_from_hold();
        return hal::Status::kOk;
      }
      return board_fault_status(fault_);
    }
    healthy_ = 0;  // a missed reply (not yet a silent joint) or a fault: the count starts again
    if (f != BoardFault::kNone && f != fault_) enter_fault(f, joint);
    else if (f != BoardFault::kNone) fault_joint_ = joint;
    return board_fault_status(fault_);
  }

  hal::Status disabled_cycle(std::uint64_t now) {
    if (!retry_due(now)) return board_fault_status(fault_);
    ++counters_.retries;
    last_retry_us_ = now;
    hal::Status s = arm_.clear_errors();
    int joint = -1;
    BoardFault f = classify(s, &joint);
    // Still hot (or the bus is down): stay disabled and try again later.
    if (f == BoardFault::kOverTemperature || f == BoardFault::kBusOff || f == BoardFault::kBusError ||
        f == BoardFault::kSilentJoint) {
      fault_joint_ = joint;
      return board_fault_status(fault_);
    }
    s = arm_.enable_all();
    f = classify(s, &joint);
    if (f == BoardFault::kOverTemperature) return board_fault_status(fault_);
    // Cooled down: hold where the arm is now (fault_ stays over_temperature until the
    // healthy cycles of the hold end it), then resume as from any hold.
    capture_hold();
    state_ = BoardState::kHolding;
    healthy_ = 0;
    if (f != BoardFault::kNone) enter_fault(f, joint);
    return board_fault_status(fault_);
  }

  void resume_from_measured() {
    float q[kMaxMotors];
    for (int i = 0; i < motors(); ++i) q[i] = arm_.joint(i).valid ? arm_.joint(i).q : interp_.setpoint(i).q;
    restart_stream(q);
  }

  void resume_from_hold() {
    float q[kMaxMotors];
    for (int i = 0; i < motors(); ++i) q[i] = hold_known_[i] ? hold_[i].q : arm_.joint(i).q;
    ++counters_.recoveries;
    restart_stream(q);
  }

  void restart_stream(const float* q) {
    interp_.reset(q, nullptr);
    if (have_target_ && interp_.set_target(target_) != firmware::InterpolatorError::kOk) ++counters_.refused_targets;
    state_ = BoardState::kRunning;
    fault_ = BoardFault::kNone;
    fault_joint_ = -1;
    healthy_ = 0;
  }

  Arm7CanConfig config_;
  const hal::Clock& clock_;
  BusWatch watch_;
  damiao::DamiaoArm arm_;
  Interpolator interp_;
  hal::ObjectSensor* sensor_;
  panda::PandaGripper* gripper_;
  hal::Status config_status_ = hal::Status::kOk;
  CanBoardCounters counters_;
  BoardState state_ = BoardState::kIdle;
  BoardFault fault_ = BoardFault::kNotStarted;
  int fault_joint_ = -1;
  int healthy_ = 0;
  bool all_answered_ = false;
  std::uint64_t last_retry_us_ = 0;
  damiao::JointCommand hold_[kMaxMotors];
  bool hold_known_[kMaxMotors] = {};
  float target_[kMaxMotors] = {};  // the latest task target, motor layout (the gripper in rad)
  bool have_target_ = false;
  float last_[kCanActionDim] = {};  // the latest action after clamping, action layout
  bool have_command_ = false;
  float width_ = 0.0f;
};

}  // namespace arm7
}  // namespace boards
}  // namespace dc
