#include "can_emu/can_emulator.hpp"

#include <algorithm>
#include <cmath>
#include <map>

#include <nlohmann/json.hpp>

#include "arm7/arm7_board.hpp"
#include "run/episode.hpp"

namespace dc {
namespace sim {

namespace can = hal::can;
namespace sw = hal::posix::sensor_wire;
namespace arm7 = boards::arm7;
using EpisodeState = sw::EpisodeState;

namespace {

bool ended(EpisodeState s) {
  return s == EpisodeState::kSuccess || s == EpisodeState::kFailed || s == EpisodeState::kTimeout;
}

constexpr double kAmbientC = 30.0;
constexpr double kThermalTauS = 60.0;   // first-order time constant of the winding temperature
constexpr double kRiseAtRatedK = 40.0;  // rise at the joint's rated torque (SPEC tau_max)
constexpr double kOvertempC = 120.0;    // what an over-temperature fault reports

double rated_torque(int motor) {
  return motor < kCanEmuArmMotors ? static_cast<double>(arm7::kPandaTauMax[motor]) : 70.0 / kGripperRadPerMetre;
}

}  // namespace

bool parse_time_duration(const std::string& text, double* at_s, double* duration_s) {
  const std::size_t colon = text.find(':');
  try {
    std::size_t used = 0;
    const std::string a = text.substr(0, colon);
    *at_s = std::stod(a, &used);
    if (used != a.size()) return false;
    if (colon != std::string::npos) {
      const std::string b = text.substr(colon + 1);
      *duration_s = std::stod(b, &used);
      if (used != b.size()) return false;
    }
  } catch (...) {
    return false;
  }
  return *at_s >= 0.0 && *duration_s >= 0.0;
}

bool parse_joint_fault(const std::string& text, JointFault* out) {
  const std::size_t at = text.find('@');
  if (at == std::string::npos) return false;
  JointFault f;
  try {
    std::size_t used = 0;
    const std::string j = text.substr(0, at);
    f.joint = std::stoi(j, &used);
    if (used != j.size()) return false;
  } catch (...) {
    return false;
  }
  if (f.joint < 1 || f.joint > kCanEmuMaxMotors) return false;
  if (!parse_time_duration(text.substr(at + 1), &f.at_s, &f.duration_s)) return false;
  *out = f;
  return true;
}

std::unique_ptr<CanEmulator> CanEmulator::create(const CanEmuConfig& config, std::string* error) {
  if (config.episodes < 1) {
    *error = "--episodes must be at least 1";
    return nullptr;
  }
  if (config.cycle_us < 100 || config.cycle_us > 100000) {
    *error = "--cycle-us must be 100..100000";
    return nullptr;
  }
  if (config.faults.drop_probability < 0.0 || config.faults.drop_probability > 1.0) {
    *error = "--fault-drop must be 0..1";
    return nullptr;
  }
  const JointFault* jf[3] = {&config.faults.silent, &config.faults.stuck, &config.faults.overtemp};
  for (const JointFault* f : jf) {
    if (f->joint > (config.gripper ? kCanEmuMaxMotors : kCanEmuArmMotors)) {
      *error = "a joint fault names joint " + std::to_string(f->joint) + ", which has no motor";
      return nullptr;
    }
  }
  if (config.faults.stuck.joint == kCanEmuMaxMotors) {
    *error = "--fault-stuck: the gripper (8) cannot be stuck here; joints 1..7";
    return nullptr;
  }
  std::unique_ptr<SimTask> any = make_task(config.task);
  if (!any) {
    *error = "unknown task " + config.task + " (dreamchunk tasks lists them)";
    return nullptr;
  }
  // Host-only code (RTTI is available here): the Panda tasks are the ones on CAN.
  PandaTask* panda = dynamic_cast<PandaTask*>(any.get());
  if (panda == nullptr) {
    *error = config.task + " is not a Panda task: can-emu serves the 7-joint arm (servo-emu serves the SO-101)";
    return nullptr;
  }
  any.release();
  return std::unique_ptr<CanEmulator>(new CanEmulator(config, std::unique_ptr<PandaTask>(panda)));
}

CanEmulator::CanEmulator(const CanEmuConfig& config, std::unique_ptr<PandaTask> task)
    : cfg_(config), task_(std::move(task)), rng_(config.seed ^ 0xC0FFEE5EEDULL) {
  n_motors_ = cfg_.gripper ? kCanEmuMaxMotors : kCanEmuArmMotors;
  const hal::damiao::ArmConfig arm = arm7::panda_can_arm();
  for (int i = 0; i < kCanEmuArmMotors; ++i) {
    motor_[i] = EmulatedMotor(arm.joint[i].motor, arm.joint[i].send_id, arm.joint[i].receive_id, cfg_.motor_timeout_units);
  }
  motor_[kGripperMotor] =
      EmulatedMotor(hal::damiao::MotorType::kDM4310, kGripperSendId, kGripperMasterId, cfg_.motor_timeout_units);
  task_->arm().set_external_drive(true);
  period_steps_ = static_cast<int>(std::lround(1.0 / (task_->spec().control_hz * task_->model()->opt.timestep)));
  begin_episode(0);
}

void CanEmulator::begin_episode(int index) {
  episode_ = index;
  seed_now_ = episode_seed(cfg_.seed, static_cast<std::uint64_t>(index));
  task_->reset(seed_now_, cfg_.stochasticity);
  state_ = EpisodeState::kWaiting;
  reported_ = false;
  step_ = 0;
  period_ticks_ = 0;
  was_reflex_ = false;
  update_feedback();
}

int CanEmulator::motor_of_mit_id(std::uint32_t id) const {
  for (int i = 0; i < n_motors_; ++i)
    if (id == motor_[i].send_id()) return i;
  return -1;
}

BusEvent CanEmulator::take_bus_event() {
  const BusEvent e = pending_event_;
  pending_event_ = pending_event2_;
  pending_event2_ = BusEvent::kNone;
  return e;
}

void CanEmulator::advance_to(std::uint64_t wall_us) {
  if (!have_wall_) {
    wall_origin_ = wall_us;
    have_wall_ = true;
  }
  if (!cfg_.lockstep) {
    const std::uint64_t t = wall_us - wall_origin_;
    // The physics follows the clock in 1 ms ticks; the cycle bookkeeping (episodes, the
    // side channel) runs every cycle_us.
    while (now_us_ + cfg_.cycle_us <= t) {
      now_us_ += cfg_.cycle_us;
      tick_acc_us_ += cfg_.cycle_us;
      complete_cycle();
    }
  }
  update_faults();
}

void CanEmulator::start_bus_off(double duration_s) {
  if (bus_off_) return;
  cfg_.faults.bus_off_at_s = time_s();
  cfg_.faults.bus_off_duration_s = duration_s;
  bus_off_done_ = false;
  update_faults();
}

void CanEmulator::update_faults() {
  const double t = time_s();
  const CanEmuFaults& f = cfg_.faults;
  // Bus-off burst.
  if (f.bus_off_at_s >= 0.0 && !bus_off_done_) {
    if (!bus_off_ && t >= f.bus_off_at_s) {
      bus_off_ = true;
      ++counters_.bus_off_bursts;
      pending_event_ = BusEvent::kBusOffStart;
    }
    if (bus_off_ && t >= f.bus_off_at_s + f.bus_off_duration_s) {
      bus_off_ = false;
      bus_off_done_ = true;
      (pending_event_ == BusEvent::kNone ? pending_event_ : pending_event2_) = BusEvent::kBusOffEnd;
    }
  }
  // Stuck joint.
  const bool stuck_now = f.stuck.active(t);
  if (stuck_now && !stuck_) {
    const int j = f.stuck.joint - 1;
    stuck_q_ = task_->data()->qpos[task_->arm().qpos_adr(j)];
    stuck_since_s_ = t;
    stuck_tripped_ = false;
  }
  if (stuck_now && !stuck_tripped_ && t - stuck_since_s_ >= kStuckTripS) {
    stuck_tripped_ = true;
    ++counters_.stuck_trips;
    motor_[f.stuck.joint - 1].raise_fault(hal::damiao::MotorCode::kOverload, true);
  }
  if (!stuck_now && stuck_) motor_[f.stuck.joint - 1].set_cause_active(false);
  stuck_ = stuck_now;
  // Over-temperature.
  const bool hot = f.overtemp.active(t);
  if (hot && !overtemp_) {
    ++counters_.overtemp_trips;
    motor_[f.overtemp.joint - 1].raise_fault(hal::damiao::MotorCode::kMosOverTemperature, true);
  }
  if (!hot && overtemp_) motor_[f.overtemp.joint - 1].set_cause_active(false);
  overtemp_ = hot;
  for (int i = 0; i < n_motors_; ++i) motor_[i].tick(now_us_);
}

void CanEmulator::on_host_frame(const can::CanFrame& frame, std::uint64_t wall_us, std::vector<can::CanFrame>* replies) {
  advance_to(wall_us);
  if (record_) record_(frame, 'R');
  if ((frame.flags & can::kErrorFrame) != 0) {
    ++counters_.error_frames_in;
    return;
  }
  ++counters_.host_frames;
  ++open_frames_;
  // An MIT command (not a special frame FF x7 FB..FE on the same id) counts for the cycle.
  bool special = frame.len == 8 && frame.data[7] >= 0xFB && frame.data[7] <= 0xFE;
  for (int i = 0; i < 7 && special; ++i) special = frame.data[i] == 0xFF;
  const int mit_motor =
      (frame.flags & (can::kExtendedId | can::kRemote)) == 0 && frame.len == 8 && !special ? motor_of_mit_id(frame.id) : -1;
  const double t = time_s();
  bool delivered = true;
  if (bus_off_) {
    ++counters_.bus_off_lost_frames;
    delivered = false;
  } else if (cfg_.faults.drop_probability > 0.0 && uniform_(rng_) < cfg_.faults.drop_probability) {
    ++counters_.dropped_host_frames;
    delivered = false;
  }
  if (delivered) {
    bool taken = false;
    const bool reflex = task_->arm().in_reflex();
    for (int i = 0; i < n_motors_; ++i) {
      const bool silent = cfg_.faults.silent.joint == i + 1 && cfg_.faults.silent.active(t);
      can::CanFrame reply;
      bool has_reply = false;
      // A silent motor is off the bus: it neither receives nor answers.
      if (silent) {
        can::CanFrame probe = frame;
        hal::damiao::HostFrame h;
        if (hal::damiao::decode_host_frame(motor_[i].limits(), motor_[i].send_id(), probe, &h) !=
            hal::damiao::DamiaoError::kWrongId) {
          ++counters_.silent_lost_frames;
          taken = true;
        }
        continue;
      }
      if (!motor_[i].handle(frame, now_us_, &reply, &has_reply)) continue;
      taken = true;
      // Clear error while the arm is in a reflex: the robot's error recovery (free mode;
      // in an episode a reflex has ended it).
      if (reflex && !cfg_.task_mode && frame.len == 8 && frame.data[7] == 0xFB && frame.data[0] == 0xFF) {
        task_->arm().recover(task_->data());
        ++counters_.reflex_recoveries;
        was_reflex_ = false;
      }
      if (i == kGripperMotor) {
        const MotorDrive d = motor_[i].drive();
        if (d.torque_on && d.kp > 0.0) {
          task_->arm().set_gripper_width(d.q / kGripperRadPerMetre);
          ++counters_.gripper_targets;
        }
      }
      // A CAN FD request is answered in CAN FD (what a motor set up for FD does).
      if (has_reply) reply.flags = static_cast<std::uint8_t>(reply.flags | (frame.flags & (can::kFd | can::kBitRateSwitch)));
      if (has_reply) {
        if (cfg_.faults.drop_probability > 0.0 && uniform_(rng_) < cfg_.faults.drop_probability) {
          ++counters_.dropped_replies;
        } else {
          ++counters_.replies;
          ++open_replies_;
          if (record_) record_(reply, 'T');
          replies->push_back(reply);
        }
      }
    }
    if (!taken) ++counters_.unknown_frames;
  }
  if (mit_motor >= 0) {
    cycle_mask_ |= 1u << mit_motor;
    const std::uint32_t all = (1u << n_motors_) - 1u;
    if (cfg_.lockstep && (cycle_mask_ == all || mit_motor == n_motors_ - 1)) {
      if (cycle_mask_ == all) ++counters_.full_cycles;
      now_us_ += cfg_.cycle_us;
      tick_acc_us_ += cfg_.cycle_us;
      complete_cycle();
      update_faults();
    }
  }
}

bool CanEmulator::can_start() const {
  for (int i = 0; i < n_motors_; ++i) {
    const MotorDrive d = motor_[i].drive();
    if (!d.torque_on) return false;
    if (i < kCanEmuArmMotors && cfg_.start_tolerance > 0.0) {
      const double q = task_->data()->qpos[task_->arm().qpos_adr(i)];
      if (std::fabs(d.q - q) > cfg_.start_tolerance) return false;
    }
  }
  return true;
}

void CanEmulator::complete_cycle() {
  ++counters_.cycles;
  counters_.cycle_frames += open_frames_;
  counters_.cycle_replies += open_replies_;
  open_frames_ = open_replies_ = 0;
  cycle_mask_ = 0;
  const std::uint64_t owed = tick_acc_us_ / 1000u;
  tick_acc_us_ -= owed * 1000u;
  if (cfg_.task_mode && ended(state_) && reported_) {
    if (episode_ + 1 >= cfg_.episodes) {
      state_ = EpisodeState::kDoneAll;
    } else {
      begin_episode(episode_ + 1);
    }
  }
  // Also without --task: the scene stays frozen until the host drives every motor.
  if (state_ == EpisodeState::kWaiting) {
    if (can_start()) {
      state_ = EpisodeState::kRunning;
      step_ = 0;
      period_ticks_ = 0;
    } else {
      ++counters_.start_deferred_cycles;
    }
  }
  if (state_ == EpisodeState::kRunning) {
    run_ticks(static_cast<int>(owed));
  } else {
    ++counters_.frozen_cycles;
  }
  if (cfg_.task_mode) {
    publish_frame();
    if (ended(state_)) reported_ = true;
    if (state_ == EpisodeState::kDoneAll) finished_ = true;
  }
}

void CanEmulator::apply_drives() {
  PandaArm& arm = task_->arm();
  for (int i = 0; i < kCanEmuArmMotors; ++i) {
    const MotorDrive d = motor_[i].drive();
    MitJointCommand c;
    if (d.torque_on) {
      c.q = d.q;
      c.dq = d.dq;
      c.kp = d.kp;
      c.kd = d.kd;
      c.tau_ff = d.tau_ff;
      c.tau_limit = d.tau_limit;
      c.bias_feedforward = cfg_.gravity_comp;
    }
    arm.set_mit_command(i, c);
  }
}

void CanEmulator::run_ticks(int n) {
  mjData* d = task_->data();
  PandaArm& arm = task_->arm();
  for (int k = 0; k < n && state_ == EpisodeState::kRunning; ++k) {
    apply_drives();
    if (stuck_) {
      const int j = cfg_.faults.stuck.joint - 1;
      d->qpos[arm.qpos_adr(j)] = stuck_q_;
      d->qvel[arm.dof_adr(j)] = 0.0;
    }
    task_->step_ticks(1);
    if (stuck_) {
      const int j = cfg_.faults.stuck.joint - 1;
      d->qpos[arm.qpos_adr(j)] = stuck_q_;
      d->qvel[arm.dof_adr(j)] = 0.0;
    }
    ++counters_.physics_ticks;
    if (arm.in_reflex() && !was_reflex_) ++counters_.reflexes;
    was_reflex_ = arm.in_reflex();
    // Thermal model: the winding heats with the square of the torque.
    const double dt = task_->model()->opt.timestep;
    for (int i = 0; i < n_motors_; ++i) {
      const double tau = i < kCanEmuArmMotors ? arm.state().tau_cmd[static_cast<std::size_t>(i)] : 0.0;
      const double r = tau / rated_torque(i);
      temp_rise_[i] += (kRiseAtRatedK * r * r - temp_rise_[i]) * dt / kThermalTauS;
    }
    if (cfg_.task_mode && ++period_ticks_ >= period_steps_) {
      period_ticks_ = 0;
      ++step_;
      ++counters_.periods;
      const TaskStatus s = task_->status();
      if (s.success || s.failed) {
        end_episode(s, false);
      } else if (step_ >= task_->spec().episode_steps) {
        end_episode(s, true);
      }
    }
  }
  update_feedback();
}

void CanEmulator::update_feedback() {
  const mjData* d = task_->data();
  const mjModel* m = task_->model();
  const PandaArm& arm = task_->arm();
  for (int i = 0; i < kCanEmuArmMotors; ++i) {
    motor_[i].set_feedback(d->qpos[arm.qpos_adr(i)], d->qvel[arm.dof_adr(i)],
                           arm.state().tau_cmd[static_cast<std::size_t>(i)]);
  }
  if (cfg_.gripper) {
    const int f1 = mj_name2id(m, mjOBJ_JOINT, "finger_joint1");
    const int f2 = mj_name2id(m, mjOBJ_JOINT, "finger_joint2");
    double width = 0.0, speed = 0.0, force = 0.0;
    if (f1 >= 0 && f2 >= 0) {
      width = d->qpos[m->jnt_qposadr[f1]] + d->qpos[m->jnt_qposadr[f2]];
      speed = d->qvel[m->jnt_dofadr[f1]] + d->qvel[m->jnt_dofadr[f2]];
    }
    if (arm.gripper_actuator_id() >= 0) force = d->actuator_force[arm.gripper_actuator_id()];
    motor_[kGripperMotor].set_feedback(width * kGripperRadPerMetre, speed * kGripperRadPerMetre,
                                       force / kGripperRadPerMetre);
  }
  for (int i = 0; i < n_motors_; ++i) {
    const bool hot = cfg_.faults.overtemp.joint == i + 1 && overtemp_;
    const double rotor = kAmbientC + temp_rise_[i];
    const double mos = hot ? kOvertempC : kAmbientC + 0.6 * temp_rise_[i];
    motor_[i].set_temperatures(static_cast<std::uint8_t>(std::min(255.0, mos)),
                               static_cast<std::uint8_t>(std::min(255.0, rotor)));
  }
}

void CanEmulator::end_episode(const TaskStatus& s, bool timeout) {
  CanEpisode e;
  e.index = episode_;
  e.seed = seed_now_;
  e.success = s.success;
  e.failed = s.failed;
  e.failure = s.success ? "" : (s.failed ? s.failure : "timeout");
  e.steps = step_;
  results_.push_back(e);
  state_ = s.success ? EpisodeState::kSuccess : (timeout ? EpisodeState::kTimeout : EpisodeState::kFailed);
  reported_ = false;
}

void CanEmulator::publish_frame() {
  std::uint8_t buf[sw::kMaxFrameSize];
  const std::size_t n = build_frame(sw::Type::kFrame, buf, sizeof buf, true);
  ++counters_.sensor_frames;
  if (publish_ && n > 0) publish_(buf, n);
}

std::size_t CanEmulator::build_frame(sw::Type type, std::uint8_t* out, std::size_t capacity, bool features) {
  BenchEpisodeState st;
  st.state = state_;
  st.episode = episode_;
  st.episodes = cfg_.episodes;
  st.seed = seed_now_;
  st.step = step_;
  float all[PandaTask::kMaxObs] = {};
  if (features) task_->object_features(all);
  return encode_bench_frame(type, st, ++sequence_, results_, features ? all : nullptr, task_->feature_count(), out,
                            capacity);
}

std::vector<std::uint8_t> CanEmulator::status_frame() {
  std::uint8_t buf[sw::kMaxFrameSize];
  const std::size_t n = build_frame(sw::Type::kStatusReply, buf, sizeof buf, false);
  return std::vector<std::uint8_t>(buf, buf + n);
}

std::string CanEmulator::summary_json() const {
  nlohmann::json j;
  add_bench_summary(results_, &j);
  j["task"] = cfg_.task;
  j["mode"] = cfg_.lockstep ? "lockstep" : "wall_clock";
  j["cycle_us"] = cfg_.cycle_us;
  j["gravity_comp"] = cfg_.gravity_comp;
  j["episodes_requested"] = cfg_.episodes;
  j["seed"] = cfg_.seed;
  j["perturbation"] = cfg_.stochasticity.perturbation;
  j["cycles"] = counters_.cycles;
  j["periods"] = counters_.periods;
  return j.dump();
}

std::string CanEmulator::stats_json() const {
  nlohmann::json j;
  const CanEmuCounters& c = counters_;
  j["time_s"] = time_s();
  j["host_frames"] = c.host_frames;
  j["replies"] = c.replies;
  j["unknown_frames"] = c.unknown_frames;
  j["error_frames_in"] = c.error_frames_in;
  j["dropped_host_frames"] = c.dropped_host_frames;
  j["dropped_replies"] = c.dropped_replies;
  j["bus_off_bursts"] = c.bus_off_bursts;
  j["bus_off_lost_frames"] = c.bus_off_lost_frames;
  j["silent_lost_frames"] = c.silent_lost_frames;
  j["cycles"] = c.cycles;
  j["full_cycles"] = c.full_cycles;
  j["frames_per_cycle"] = c.cycles > 0 ? static_cast<double>(c.cycle_frames) / static_cast<double>(c.cycles) : 0.0;
  j["replies_per_cycle"] = c.cycles > 0 ? static_cast<double>(c.cycle_replies) / static_cast<double>(c.cycles) : 0.0;
  j["physics_ticks"] = c.physics_ticks;
  j["frozen_cycles"] = c.frozen_cycles;
  j["start_deferred_cycles"] = c.start_deferred_cycles;
  j["periods"] = c.periods;
  j["reflexes"] = c.reflexes;
  j["reflex"] = task_->arm().reflex().to_string();
  j["reflex_recoveries"] = c.reflex_recoveries;
  j["stuck_trips"] = c.stuck_trips;
  j["overtemp_trips"] = c.overtemp_trips;
  j["sensor_frames"] = c.sensor_frames;
  j["gripper_targets"] = c.gripper_targets;
  nlohmann::json motors = nlohmann::json::array();
  for (int i = 0; i < n_motors_; ++i) {
    const EmulatedMotor& m = motor_[i];
    const MotorCounters& k = m.counters();
    motors.push_back({{"joint", i + 1},
                      {"type", hal::damiao::motor_type_name(m.type())},
                      {"send_id", m.send_id()},
                      {"master_id", m.master_id()},
                      {"code", hal::damiao::motor_code_name(m.code())},
                      {"enabled", m.enabled()},
                      {"frames", k.frames},
                      {"mit_commands", k.mit_commands},
                      {"enables", k.enables},
                      {"disables", k.disables},
                      {"set_zeros", k.set_zeros},
                      {"clear_errors", k.clear_errors},
                      {"refreshes", k.refreshes},
                      {"param_reads", k.param_reads},
                      {"param_writes", k.param_writes},
                      {"param_saves", k.param_saves},
                      {"unknown_rid", k.unknown_rid},
                      {"bad_frames", k.bad_frames},
                      {"other_mode_commands", k.other_mode_commands},
                      {"refused_enables", k.refused_enables},
                      {"commands_while_disabled", k.commands_while_disabled},
                      {"replies", k.replies},
                      {"timeouts", k.timeouts},
                      {"faults", k.faults}});
  }
  j["motors"] = motors;
  return j.dump();
}

}  // namespace sim
}  // namespace dc
