// The fault study's two rigs (docs/faults.md), as templates over the world model type:
// one cell = one scenario on one task for K episodes, the firmware's tick path in process.
#pragma once

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "arm7/arm7_can_board.hpp"
#include "dreamchunk/firmware/control_loop.hpp"
#include "dreamchunk/firmware/supervisor.hpp"
#include "dreamchunk/hal/damiao/damiao_protocol.hpp"
#include "dreamchunk/hal/feetech/feetech_bus.hpp"
#include "dreamchunk/rng.hpp"
#include "faults/fault_study.hpp"
#include "faults/injectors.hpp"
#include "faults/rig_parts.hpp"
#include "panda/panda_board.hpp"
#include "run/cycle_source.hpp"
#include "so101/so101_board.hpp"

namespace dc {
namespace sim {

namespace sw = hal::posix::sensor_wire;

// The models of one cell: a world model of type Model and the flow policy, bound to views
// that outlive the cell.
struct CellModels {
  const ModelView* wm = nullptr;
  const ModelView* policy = nullptr;
  CycleConfig cycle;  // N, H, s, d, selection (the episode's seed is set per episode)
};

// The firmware's episode gate around eval's cycle source: a new episode index on the side
// channel restarts the cycle with the episode's seeds (as eval seeds them) and tells the
// control loop (safety filter restart); paused (the board holds after a fault) it gives no
// action, and the cycle restarts from the arm's pose when the pause ends
// (firmware/include/dreamchunk/firmware/linux/policy_thread.hpp EpisodeGate does the same
// over the policy channel).
template <class Model>
class RigGate final : public firmware::ActionSource {
 public:
  RigGate(CycleSource<Model>& source, const CycleConfig& c, const FrameSensor& feed)
      : source_(source), config_(c), feed_(feed) {}
  void set_listener(firmware::SceneResetListener* l) { listener_ = l; }
  bool act(const float* obs, int obs_dim, float* action, int action_dim) override {
    if (feed_.have() && (!seen_ || feed_.frame().episode != episode_)) {
      seen_ = true;
      episode_ = feed_.frame().episode;
      seed_ = feed_.frame().seed;
      restart();
      ++resets_;
      stale_ = false;
      if (listener_ != nullptr) listener_->scene_reset();
    }
    if (paused_) return false;
    if (stale_) {
      restart();
      ++resumes_;
      stale_ = false;
      if (listener_ != nullptr) listener_->resumed();  // the arm is where the hold left it
    }
    return source_.act(obs, obs_dim, action, action_dim);
  }
  void set_paused(bool p) {
    if (p && !paused_) stale_ = true;
    paused_ = p;
  }
  std::uint32_t resets() const { return resets_; }
  std::uint32_t resumes() const { return resumes_; }

 private:
  void restart() {
    if (started_) source_.finish_episode();
    started_ = true;
    CycleConfig c = config_;
    c.seed = episode_seed(seed_, 1);  // as dreamchunk eval: Random Switch, then the policy's noise
    source_.start(c, episode_seed(seed_, 2));
  }
  CycleSource<Model>& source_;
  CycleConfig config_;
  const FrameSensor& feed_;
  firmware::SceneResetListener* listener_ = nullptr;
  bool seen_ = false, paused_ = false, stale_ = false, started_ = false;
  std::uint64_t seed_ = 0;
  std::uint32_t episode_ = 0, resets_ = 0, resumes_ = 0;
};

// The policy side of a cell: the world model and the flow policy bound to the cell's views,
// eval's cycle source with the scenario's batch faults, and the episode gate.
template <class Model>
struct PolicySide {
  PolicySide(const FaultScenario& sc, const CellModels& models, const FrameSensor& sensor)
      : model(std::make_unique<Model>()), source(model.get(), &policy), faults(sc.kind, models.cycle.inference_delay),
        gate(source, models.cycle, sensor) {
    bind_error = model->bind(*models.wm);
    if (bind_error == Error::kOk) bind_error = policy.bind(*models.policy);
    source.set_batch_faults(&faults);
  }
  bool ok(std::string* error) const {
    if (bind_error == Error::kOk) return true;
    *error = std::string("cannot bind models: ") + error_name(bind_error);
    return false;
  }
  policy::FlowPolicy policy;
  std::unique_ptr<Model> model;
  CycleSource<Model> source;
  PolicyFaults faults;
  RigGate<Model> gate;
  Error bind_error = Error::kOk;
};

// Recovery after a transient fault: the first tick at or after the fault's end that starts
// three good ticks in a row.
class RecoveryTracker {
 public:
  RecoveryTracker(const FaultScenario& s, double hz)
      : on_(s.transient()), start_(static_cast<int>(std::lround(s.start_s * hz))),
        end_(static_cast<int>(std::lround((s.start_s + s.duration_s) * hz))) {}
  void episode_start() {
    if (hit_ && !done_) ++lost_;
    hit_ = done_ = false;
    run_ = 0;
  }
  void tick(int step, bool good) {
    if (!on_) return;
    if (step >= start_) hit_ = true;
    if (!hit_ || done_ || step < end_) return;
    if (!good) {
      run_ = 0;
      return;
    }
    if (run_++ == 0) first_good_ = step;
    if (run_ >= 3) {
      done_ = true;
      const int r = first_good_ - end_;
      ++recovered_;
      sum_ += r;
      max_ = std::max(max_, r);
    }
  }
  void finish(FaultCell* c) {
    episode_start();
    c->fault_hit = recovered_ + lost_;
    c->recovered = recovered_;
    c->recovery_ticks_sum = sum_;
    c->recovery_ticks_max = max_;
  }

 private:
  bool on_;
  int start_, end_;
  bool hit_ = false, done_ = false;
  int run_ = 0, first_good_ = 0;
  int recovered_ = 0, lost_ = 0, max_ = 0;
  long sum_ = 0;
};

inline double cell_clock_s(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The supervisor as the firmwares drive it (firmware/so101_linux/main.cpp,
// firmware/arm7_linux/main.cpp): each transition counted as "from>to:cause", the task
// restarted from the arm's pose when run resumes; the SO-101 turns the torque off where the
// supervisor says so and back on at homing.
template <class Gate>
class RigSupervisorListener final : public firmware::SupervisorListener {
 public:
  RigSupervisorListener(Gate& gate, std::map<std::string, std::uint64_t>* transitions)
      : gate_(gate), transitions_(transitions) {}
  std::function<void(bool on)> torque;  // null: the board holds by itself (arm7)
  std::function<void()> resume;         // back from a fault: restart the filter at the held goals (SO-101)
  void supervisor_changed(const firmware::Supervisor& s) override {
    for (int i = 0; i < s.transitions(); ++i) {
      const firmware::SupervisorTransition& t = s.transition(i);
      ++(*transitions_)[std::string(firmware::supervisor_state_name(t.from)) + ">" +
                        firmware::supervisor_state_name(t.to) + ":" + firmware::fault_cause_name(t.cause)];
      if (t.to == firmware::SupervisorState::kHoming && torque_off_ && torque) {
        torque(true);
        torque_off_ = false;
      }
      if (t.to == firmware::SupervisorState::kHoming && t.from == firmware::SupervisorState::kFault && resume) resume();
      if (t.to == firmware::SupervisorState::kRun) {
        if (ran_) {
          gate_.set_paused(true);  // a pause of no ticks: the cycle restarts at its next act
          gate_.set_paused(false);
        }
        ran_ = true;
      }
    }
    if (s.fault_action() == firmware::FaultAction::kTorqueOff && !torque_off_ && torque) {
      torque(false);
      torque_off_ = true;
    }
  }

 private:
  Gate& gate_;
  std::map<std::string, std::uint64_t>* transitions_;
  bool ran_ = false, torque_off_ = false;
};

// The policy link's evidence as the firmwares take it: the outstanding request's age in
// ticks against 0.5 s, and the batches handed over.
template <class Source>
bool policy_link_evidence(const Source& source, firmware::PolicyLinkWatch* watch) {
  const auto& cycle = source.cycle();
  const std::uint32_t age = cycle.request_pending() ? cycle.telemetry().tick - cycle.request().tick : 0;
  return watch->update(age, source.submitted(), 0);
}

inline void supervisor_summary(const firmware::Supervisor& sup, std::uint32_t fault_exit_ticks,
                               std::uint64_t fault_exits, FaultCell* out) {
  const firmware::SupervisorCounters& c = sup.counters();
  out->firmware["sup_safe_holds"] = c.safe_holds;
  out->firmware["sup_faults"] = c.faults;
  out->firmware["sup_recoveries"] = c.recoveries;
  out->firmware["sup_max_recovery_ticks"] = c.max_recovery_ticks;
  out->firmware["fault_exits"] = fault_exits;  // ticks at which the firmware would exit (--fault-exit-s)
  (void)fault_exit_ticks;
}

// The bus as dreamchunk-so101's TimedBus sees it: the last read's status, the joints' evidence.
class StatusBus final : public hal::ServoBus {
 public:
  explicit StatusBus(hal::ServoBus& bus) : bus_(bus) {}
  hal::Status read_positions(const std::uint8_t* ids, int n, std::uint16_t* counts) override {
    last_read = bus_.read_positions(ids, n, counts);
    return last_read;
  }
  hal::Status write_goal_positions(const std::uint8_t* ids, int n, const std::uint16_t* counts) override {
    return bus_.write_goal_positions(ids, n, counts);
  }
  hal::Status read_goal_positions(const std::uint8_t* ids, int n, std::uint16_t* counts) override {
    return bus_.read_goal_positions(ids, n, counts);
  }
  hal::Status last_read = hal::Status::kOk;

 private:
  hal::ServoBus& bus_;
};

// dreamchunk-so101's JointStatusBoard: observe()'s status is the bus read's, not the sensor's.
struct JointStatusBoard {
  boards::so101::So101Board& board;
  const StatusBus& bus;
  int observation_dim() const { return board.observation_dim(); }
  hal::Status observe(float* obs) {
    board.observe(obs);
    return bus.last_read;
  }
  hal::Status command(const float* q) { return board.command(q); }
};

// dreamchunk-arm7's FaultStatusBoard: observe()'s status is the board's debounced fault.
struct FaultStatusBoard {
  boards::arm7::Arm7CanBoard& board;
  int observation_dim() const { return board.observation_dim(); }
  hal::Status observe(float* obs) {
    board.observe(obs);
    return boards::arm7::board_fault_status(board.fault());
  }
  hal::Status command(const float* a) { return board.command(a); }
};

// The emulator's episode results into the cell: success, failures, the Wilson interval.
inline void tally_episodes(const std::vector<BenchEpisode>& results, FaultCell* out) {
  for (const BenchEpisode& ep : results) {
    ++out->episodes;
    if (ep.success) ++out->successes;
    else ++out->failures[ep.failure];
  }
  out->ci = wilson95(out->successes, std::max(1, out->episodes));
}

// ---- SO-101: TaskPlant + ServoEmulator + FaultUart + FeetechBus + So101Board

template <class Model>
bool run_so101_cell(const std::string& task, const FaultScenario& sc, const FaultStudyConfig& cfg,
                    const CellModels& models, const std::function<void()>& episode_done, FaultCell* out,
                    std::string* error) {
  namespace fe = hal::feetech;
  namespace so101 = boards::so101;
  const auto t_start = std::chrono::steady_clock::now();
  TaskPlantConfig pc;
  pc.task = task;
  pc.episodes = cfg.episodes;
  pc.seed = cfg.seed;
  std::unique_ptr<TaskPlant> plant = TaskPlant::create(pc, error);
  if (!plant) return false;
  const so101::Calibration cal = plant->task().board_calibration();  // the arm's own ranges
  FrameSensor sensor(plant->task().feature_count());
  plant->set_publisher([&](const std::uint8_t* d, std::size_t n) { sensor.take(d, n); });
  const double hz = plant->task().spec().control_hz;
  const float dt = static_cast<float>(1.0 / hz);
  const std::uint32_t period_us = static_cast<std::uint32_t>(std::lround(1e6 / hz));

  RigPhysics phys(*plant, cal, nullptr);
  EmuConfig ec;
  ec.pace = true;
  ec.seed = split_seed(cfg.seed, 0xFA17);
  if (sc.kind == FaultKind::kReplyLoss) ec.faults.drop_probability = sc.probability;
  ServoEmulator emu(ec, &phys);
  FakeClock clock;
  ByteCorrupter corrupter(sc.kind == FaultKind::kCorruptBytes ? sc.probability : 0.0, split_seed(cfg.seed, 0xC0DE));
  FaultUart uart(emu, clock, &corrupter, ec.baud);
  fe::FeetechBus bus(uart, clock);  // dreamchunk-so101's defaults: 2 retries, 3 ms reply margin
  StatusBus status_bus(bus);
  so101::So101Board board(status_bus, &sensor, cal);
  // The checker: the calibrated range, the board's speed and acceleration, per period.
  const SafetyFilter<so101::kServos>::Config limits = board.safety_config(dt);
  LimitCheckConfig lc;
  lc.name = "so101 goals";
  lc.dt_s = dt;
  lc.quantum = 2.0 * 3.14159265358979323846 / 4096.0;  // one count
  for (int i = 0; i < so101::kServos; ++i) {
    const SafetyJointLimits& l = limits.joint[i];
    lc.joints.push_back(CheckedJoint{l.q_min, l.q_max, l.dq_max, l.ddq_max, 0.0});
  }
  LimitChecker checker(lc);

  phys.set_checker(&checker);

  PolicySide<Model> ps(sc, models, sensor);
  if (!ps.ok(error)) return false;
  CycleSource<Model>& source = ps.source;
  PolicyFaults& pf = ps.faults;
  RigGate<Model>& gate = ps.gate;
  JointStatusBoard joint_board{board, status_bus};
  firmware::ControlLoop<JointStatusBoard, so101::kMaxObservation, so101::kServos> loop(joint_board, gate, so101::kServos);
  if (loop.enable_safety(board.safety_config(dt)) != Error::kOk) {
    *error = "safety filter: bad_config";
    return false;
  }
  gate.set_listener(&loop);
  loop.set_resume_from_command(true);  // the servos hold their goal through a hold (as dreamchunk-so101)
  firmware::Supervisor supervisor;
  supervisor.configure(firmware::so101_supervisor_config(static_cast<float>(hz)));
  RigSupervisorListener<RigGate<Model>> sup_listener(gate, &out->transitions);
  sup_listener.torque = [&](bool on) { bus.torque_enable(cal.ids, so101::kServos, on); };
  // As dreamchunk-so101: back from a fault, the filter restarts at the goals the servos hold.
  sup_listener.resume = [&]() {
    float held[so101::kServos];
    if (board.read_goals(held) == hal::Status::kOk) loop.resume_at(held);
  };
  loop.set_supervisor(&supervisor, &sup_listener);
  firmware::PolicyLinkWatch link_watch(static_cast<std::uint32_t>(0.5 * hz + 0.5));
  const std::uint32_t fault_exit_ticks = static_cast<std::uint32_t>(1.0 * hz + 0.5);  // --fault-exit-s 1
  std::uint64_t fault_exits = 0;
  bool exit_due = false;
  bool overran = false;

  // Bring-up as dreamchunk-so101: configure, read, goals at the present positions, torque on.
  for (int i = 0; i < so101::kServos; ++i) {
    fe::ServoSettings s;
    s.min_angle_limit = cal.joint[i].range_min;
    s.max_angle_limit = cal.joint[i].range_max;
    s.set_homing_offset = true;
    s.homing_offset = 0;
    if (bus.configure(cal.ids[i], s) != hal::Status::kOk) {
      *error = "bring-up: configure failed";
      return false;
    }
  }
  std::uint16_t start[so101::kServos];
  if (bus.read_positions(cal.ids, so101::kServos, start) != hal::Status::kOk ||
      bus.write_goal_positions(cal.ids, so101::kServos, start) != hal::Status::kOk ||
      bus.torque_enable(cal.ids, so101::kServos, true) != hal::Status::kOk) {
    *error = "bring-up: read / hold / torque failed";
    return false;
  }

  RecoveryTracker rec(sc, hz);
  const int max_ticks = cfg.episodes * (plant->task().spec().episode_steps + 20) + 100;
  std::uint32_t resets_seen = 0;
  std::size_t results_seen = 0;
  std::uint64_t vanish_ticks = 0;
  float last_cmd[so101::kServos] = {};
  bool have_cmd = false;
  for (int t = 0; t < max_ticks && !plant->finished(); ++t) {
    const bool running = plant->state() == EpisodeState::kRunning;
    const int step = plant->step_in_episode();
    const bool active = running && sc.active(step / hz);
    if (sc.kind == FaultKind::kServoVanish) {
      emu.set_vanished(sc.servo_id, active);
      vanish_ticks += active;
    }
    pf.set_active(active);
    phys.begin_tick();
    const std::uint64_t t0 = clock.t;
    firmware::SupervisorInputs evidence;
    evidence.started = true;
    evidence.homed = true;
    evidence.policy_link_ok = policy_link_evidence(source, &link_watch);
    evidence.batch_late = source.cycle().telemetry().late;
    evidence.tick_overrun = overran;
    hal::Status s = loop.tick(evidence);
    // Where the firmware would exit (--fault-exit-s): the first tick the rule holds.
    const bool persists = supervisor.fault_persists(fault_exit_ticks);
    if (persists && !exit_due) ++fault_exits;
    exit_due = persists;
    if (gate.resets() != resets_seen) {
      resets_seen = gate.resets();
      board.forget_command();
      rec.episode_start();
      have_cmd = false;
    }
    if (!loop.commanded()) {
      // dreamchunk-so101 --lockstep: a tick without a command ends with the EEPROM lock.
      static const std::uint8_t kLocked[so101::kServos] = {1, 1, 1, 1, 1, 1};
      const hal::Status h = bus.sync_write(fe::reg::kLock, 1, cal.ids, so101::kServos, kLocked);
      if (s == hal::Status::kOk) s = h;
    }
    phys.end_tick(loop.commanded());
    const std::uint64_t tick_us = clock.t - t0;
    ++out->ticks;
    out->max_tick_us = std::max<std::uint32_t>(out->max_tick_us, static_cast<std::uint32_t>(tick_us));
    overran = tick_us > period_us;
    if (overran && running && plant->state() == EpisodeState::kRunning) ++out->missed_ticks;
    // Good tick: a policy action reached the servos, the bus read and wrote, the arm follows.
    const TickTelemetry& tel = source.cycle().telemetry();
    bool good = running && loop.acted() && !tel.late && loop.commanded() && s == hal::Status::kOk && have_cmd;
    for (int j = 0; good && j < so101::kServos; ++j)
      good = std::fabs(loop.observation()[j] - last_cmd[j]) <= 2.0f * limits.joint[j].dq_max * dt;
    if (running) rec.tick(step, good);
    if (loop.commanded()) {
      for (int j = 0; j < so101::kServos; ++j) last_cmd[j] = loop.command()[j];
      have_cmd = true;
    }
    clock.t = std::max(clock.t, t0 + period_us);
    emu.advance(clock.t);
    if (plant->results().size() != results_seen) {
      results_seen = plant->results().size();
      if (episode_done) episode_done();
    }
  }
  emu.set_vanished(sc.servo_id, false);
  source.finish_episode();
  rec.finish(out);
  tally_episodes(plant->results(), out);
  out->limits = checker.counts();
  out->first_violations = checker.first_violations();
  out->period_us = period_us;
  const EmuCounters& c = emu.counters();
  if (sc.kind == FaultKind::kReplyLoss) out->injected["dropped_replies"] = c.dropped_replies;
  if (sc.kind == FaultKind::kCorruptBytes) out->injected["flipped_bytes"] = corrupter.flipped();
  if (sc.kind == FaultKind::kServoVanish) {
    out->injected["vanished_ticks"] = vanish_ticks;
    out->injected["unanswered_requests"] = c.vanished_requests;
  }
  const PolicyFaultCounters& p = pf.counters();
  if (p.refused_ticks) out->injected["link_down_ticks"] = p.refused_ticks;
  if (p.faulted_batches) out->injected["faulted_batches"] = p.faulted_batches;
  const fe::FeetechCounters& bc = bus.counters();
  out->firmware["bus_retries"] = bc.retries;
  out->firmware["bus_failed"] = bc.failed;
  out->firmware["bus_timeouts"] = bc.timeouts;
  out->firmware["bus_bad_checksums"] = bc.bad_checksums;
  out->firmware["observe_errors"] = loop.counters().observe_errors;
  out->firmware["command_errors"] = loop.counters().command_errors;
  out->firmware["hold_ticks"] = loop.counters().hold_ticks;
  out->firmware["non_finite_actions"] = loop.counters().non_finite_actions;
  out->firmware["safety_position_clamped"] = loop.safety().counters().position_clamped;
  out->firmware["rejected_batches"] = static_cast<std::uint64_t>(source.totals_.rejected);
  supervisor_summary(supervisor, fault_exit_ticks, fault_exits, out);
  out->firmware["forced_periods"] = phys.forced_periods();
  out->firmware["ticks_without_goals"] = plant->counters().ticks_without_goals;
  out->wall_s = cell_clock_s(t_start);
  return true;
}

// ---- Panda: CanEmulator + FakeCanBus + DamiaoArm + Arm7CanBoard

template <class Model>
bool run_panda_cell(const std::string& task, const FaultScenario& sc, const FaultStudyConfig& cfg,
                    const CellModels& models, const std::function<void()>& episode_done, FaultCell* out,
                    std::string* error) {
  namespace arm7 = boards::arm7;
  namespace panda = boards::panda;
  namespace damiao = hal::damiao;
  const auto t_start = std::chrono::steady_clock::now();
  CanEmuConfig cc;
  cc.task = task;
  cc.task_mode = true;
  cc.episodes = cfg.episodes;
  cc.seed = cfg.seed;
  std::unique_ptr<CanEmulator> emu = CanEmulator::create(cc, error);
  if (!emu) return false;
  FrameSensor sensor(6);
  emu->set_publisher([&](const std::uint8_t* d, std::size_t n) { sensor.take(d, n); });
  const double hz = emu->task().spec().control_hz;
  const float dt = static_cast<float>(1.0 / hz);

  // dreamchunk-arm7 --board panda's configuration: classic CAN at 1 Mbit/s, the gripper
  // motor, the board's damping and its gravity model.
  const damiao::ArmTiming timing = arm7::classic_1m();
  arm7::Arm7CanConfig rc = arm7::panda_can_board(timing);
  rc.task_period_us = static_cast<std::uint32_t>(std::lround(1e6 / hz));
  for (int i = 0; i < arm7::kJoints; ++i) rc.damping[i] = i < 4 ? 25.0f : 2.0f;
  FakeClock clock;
  FakeCanBus bus(*emu, clock, damiao::frame_time_ns(8, false, timing.nominal_bps, timing.nominal_bps));
  auto board = std::make_unique<arm7::Arm7CanBoard>(bus, clock, rc, &sensor);
  if (board->config_status() != hal::Status::kOk) {
    *error = "arm7 board: bad configuration";
    return false;
  }
  const std::uint32_t stream_us = rc.stream_period_us;
  const std::uint32_t period_us = rc.task_period_us;
  const int motors = board->motors();

  // The checkers on the motors' MIT position targets (joint frame): SPEC's range, velocity,
  // acceleration and jerk at the task rate; range and velocity at the motor rate (there an
  // acceleration bound, 15 rad/s^2 x (2.5 ms)^2 = 0.09 mrad, is below the frame's 0.38 mrad
  // position step and cannot be checked).
  const double quantum = 2.0 * 12.5 / 65535.0;
  LimitCheckConfig fast, slow;
  fast.name = "panda MIT targets, motor rate";
  fast.dt_s = stream_us * 1e-6;
  slow.name = "panda MIT targets, task rate";
  slow.dt_s = dt;
  fast.quantum = slow.quantum = quantum;
  for (int i = 0; i < motors; ++i) {
    CheckedJoint j;
    if (i < arm7::kJoints) {
      j = CheckedJoint{panda::kQMin[i], panda::kQMax[i], panda::kDqMax[i], panda::kDdqMax[i], panda::kDddqMax[i]};
    } else {  // the hand's motor: 0 .. 1 rad (0 .. 0.08 m), the board's motor limits
      j = CheckedJoint{0.0, arm7::kPandaGripperQOpen, arm7::kPandaGripperDqMax, arm7::kPandaGripperDdqMax, 0.0};
    }
    slow.joints.push_back(j);
    j.ddq_max = j.dddq_max = 0.0;
    fast.joints.push_back(j);
  }
  LimitChecker fast_check(fast), slow_check(slow);

  PolicySide<Model> ps(sc, models, sensor);
  if (!ps.ok(error)) return false;
  CycleSource<Model>& source = ps.source;
  PolicyFaults& pf = ps.faults;
  RigGate<Model>& gate = ps.gate;
  FaultStatusBoard fault_board{*board};
  firmware::ControlLoop<FaultStatusBoard, 32, arm7::kCanActionDim> loop(fault_board, gate, arm7::kCanActionDim);
  if (loop.enable_safety(panda::safety_config(dt)) != Error::kOk) {
    *error = "safety filter: bad_config";
    return false;
  }
  gate.set_listener(&loop);
  firmware::Supervisor supervisor;
  supervisor.configure(firmware::arm7_supervisor_config(static_cast<float>(hz)));
  RigSupervisorListener<RigGate<Model>> sup_listener(gate, &out->transitions);
  loop.set_supervisor(&supervisor, &sup_listener);
  firmware::PolicyLinkWatch link_watch(static_cast<std::uint32_t>(0.5 * hz + 0.5));
  const std::uint32_t fault_exit_ticks = static_cast<std::uint32_t>(10.0 * hz + 0.5);  // --fault-exit-s 10
  std::uint64_t fault_exits = 0;
  bool exit_due = false;
  bool overran = false;
  std::uint32_t faults_seen[arm7::kBoardFaultCount] = {};
  board->start();

  RecoveryTracker rec(sc, hz);
  const int max_ticks = cfg.episodes * (emu->task().spec().episode_steps + 40) + 100;
  const int sub_steps = board->sub_steps_per_tick();
  std::uint32_t resets_seen = 0;
  std::size_t results_seen = 0;
  int bursts_started = 0, last_episode = -1, burst_episode = -1;
  bool was_running = false;
  std::uint64_t cycle_overruns = 0, restart_overruns = 0;
  std::map<std::string, std::uint64_t> board_faults;
  arm7::BoardFault last_fault = board->fault();
  double q[arm7::kMaxMotors];
  bool lost_cycle[arm7::kMaxMotors] = {}, lost_tick[arm7::kMaxMotors] = {}, valid[arm7::kMaxMotors] = {};
  std::uint32_t mit_seen[arm7::kMaxMotors] = {};
  auto sample = [&](LimitChecker& c, const bool* lost) {
    if (emu->episode() != last_episode) {
      // A new episode (it may begin within a tick's motor cycles): the scene was reset.
      last_episode = emu->episode();
      fast_check.restart();
      slow_check.restart();
    }
    for (int i = 0; i < motors; ++i) {
      const EmulatedMotor& m = emu->motor(i);
      q[i] = m.last_mit().position + m.zero();
      // A motor that does not drive (disabled, faulted: torque off, or no command since it
      // was enabled) follows no target: it is not sampled, its next target starts a new
      // history.
      valid[i] = m.has_command() && m.enabled() && !m.faulted();
      if (!valid[i]) c.restart_joint(i);
    }
    c.push(q, lost, valid);
  };
  for (int t = 0; t < max_ticks && !emu->finished() && static_cast<int>(emu->results().size()) < cfg.episodes; ++t) {
    const bool running = emu->state() == sw::EpisodeState::kRunning;
    const int step = emu->step_in_episode();
    if (running && (!was_running || emu->episode() != burst_episode)) {
      burst_episode = emu->episode();
      bursts_started = 0;
    }
    was_running = running;
    const bool active = running && sc.active(step / hz);
    pf.set_active(active);
    if (sc.kind == FaultKind::kBusOff && running && bursts_started < sc.bursts &&
        step >= std::lround((sc.start_s + bursts_started * (sc.burst_s + sc.burst_gap_s)) * hz)) {
      emu->start_bus_off(sc.burst_s);
      ++bursts_started;
    }
    // As dreamchunk-arm7: the board's faults (now, or begun within the last tick) are the
    // supervisor's evidence, with the link, late batches and the last tick's overrun.
    const std::uint64_t t0 = clock.t;
    firmware::SupervisorInputs evidence;
    evidence.started = board->state() != arm7::BoardState::kIdle;
    evidence.homed = true;
    {
      bool began[arm7::kBoardFaultCount] = {};
      for (int f = 0; f < arm7::kBoardFaultCount; ++f) {
        began[f] = board->counters().fault_counts[f] != faults_seen[f];
        faults_seen[f] = board->counters().fault_counts[f];
      }
      auto seen = [&](arm7::BoardFault f) { return board->fault() == f || began[static_cast<int>(f)]; };
      evidence.bus_off = seen(arm7::BoardFault::kBusOff) || seen(arm7::BoardFault::kBusError);
      evidence.joints_ok = !seen(arm7::BoardFault::kSilentJoint);
      evidence.device_error = seen(arm7::BoardFault::kMotorFault) || seen(arm7::BoardFault::kMotorDisabled) ||
                              seen(arm7::BoardFault::kOverTemperature);
    }
    evidence.policy_link_ok = policy_link_evidence(source, &link_watch);
    evidence.batch_late = source.cycle().telemetry().late;
    evidence.tick_overrun = overran;
    const hal::Status s = loop.tick(evidence);
    // Where the firmware would exit (--fault-exit-s): the first tick the rule holds.
    const bool persists = supervisor.fault_persists(fault_exit_ticks);
    if (persists && !exit_due) ++fault_exits;
    exit_due = persists;
    if (!loop.commanded()) board->hold();
    const bool restart_tick = gate.resets() != resets_seen;
    if (gate.resets() != resets_seen) {
      resets_seen = gate.resets();
      rec.episode_start();
      if (t > 0) {
        board->reset();
        board->start();
        if (loop.commanded()) board->command(loop.command());
      }
    }
    hal::Status cs = hal::Status::kOk;
    overran = false;
    for (int i = 0; i < motors; ++i) lost_tick[i] = false;
    for (int k = 0; k < sub_steps; ++k) {
      const std::uint64_t c0 = clock.t;
      const bool streaming = board->state() == arm7::BoardState::kRunning || board->state() == arm7::BoardState::kHolding;
      const hal::Status r = board->service();
      // A motor the board sent an MIT command that did not get it (bus-off) holds the older one.
      for (int i = 0; i < motors; ++i) {
        const std::uint32_t n = emu->motor(i).counters().mit_commands;
        lost_cycle[i] = streaming && n == mit_seen[i];
        lost_tick[i] = lost_tick[i] || lost_cycle[i];
        mit_seen[i] = n;
      }
      if (r != hal::Status::kOk) cs = r;
      if (board->fault() != last_fault) {
        if (board->fault() != arm7::BoardFault::kNone) ++board_faults[board->fault_name()];
        last_fault = board->fault();
      }
      if (clock.t - c0 > stream_us) {
        ++cycle_overruns;
        overran = true;  // dreamchunk-arm7: a motor-rate cycle of this tick missed its deadline
      }
      clock.t = std::max(clock.t, c0 + stream_us);
      emu->advance_to(clock.t);
      if (emu->state() == sw::EpisodeState::kRunning && running) sample(fast_check, lost_cycle);
    }
    if (emu->state() == sw::EpisodeState::kRunning && running) sample(slow_check, lost_tick);
    const std::uint64_t tick_us = clock.t - t0;
    ++out->ticks;
    out->max_tick_us = std::max<std::uint32_t>(out->max_tick_us, static_cast<std::uint32_t>(tick_us));
    if (tick_us > period_us && running && emu->state() == sw::EpisodeState::kRunning) {
      // A tick that restarted the board for a new episode (dreamchunk-arm7: reset, start:
      // the enable exchange) is counted apart: the first episode's, at tick 1, runs already.
      if (restart_tick) ++restart_overruns;
      else ++out->missed_ticks;
    }
    const TickTelemetry& tel = source.cycle().telemetry();
    bool good = running && loop.acted() && !tel.late && loop.commanded() && s == hal::Status::kOk &&
                cs == hal::Status::kOk && board->state() == arm7::BoardState::kRunning;
    if (running) rec.tick(step, good);
    if (emu->results().size() != results_seen) {
      results_seen = emu->results().size();
      if (episode_done) episode_done();
    }
  }
  source.finish_episode();
  rec.finish(out);
  tally_episodes(emu->results(), out);
  out->limits = fast_check.counts();
  out->limits.add(slow_check.counts());
  out->first_violations = fast_check.first_violations();
  for (const std::string& v : slow_check.first_violations()) out->first_violations.push_back("task rate: " + v);
  out->period_us = period_us;
  const CanEmuCounters& c = emu->counters();
  if (sc.kind == FaultKind::kBusOff) {
    out->injected["bus_off_bursts"] = c.bus_off_bursts;
    out->injected["bus_off_lost_frames"] = c.bus_off_lost_frames;
  }
  const PolicyFaultCounters& p = pf.counters();
  if (p.refused_ticks) out->injected["link_down_ticks"] = p.refused_ticks;
  if (p.faulted_batches) out->injected["faulted_batches"] = p.faulted_batches;
  out->firmware["observe_errors"] = loop.counters().observe_errors;
  out->firmware["command_errors"] = loop.counters().command_errors;
  out->firmware["hold_ticks"] = loop.counters().hold_ticks;
  out->firmware["non_finite_actions"] = loop.counters().non_finite_actions;
  out->firmware["safety_position_clamped"] = loop.safety().counters().position_clamped;
  out->firmware["rejected_batches"] = static_cast<std::uint64_t>(source.totals_.rejected);
  out->firmware["cycle_overruns"] = cycle_overruns;
  out->firmware["task_resumes"] = gate.resumes();
  supervisor_summary(supervisor, fault_exit_ticks, fault_exits, out);
  out->firmware["error_frames"] = bus.error_frames();
  out->firmware["sends_refused_bus_off"] = bus.refused();
  out->firmware["restart_tick_overruns"] = restart_overruns;
  for (const auto& f : board_faults) out->firmware["board_fault_" + f.first] = f.second;
  out->wall_s = cell_clock_s(t_start);
  return true;
}

}  // namespace sim
}  // namespace dc
