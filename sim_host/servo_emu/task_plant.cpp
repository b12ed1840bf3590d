#include "servo_emu/task_plant.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

#include <nlohmann/json.hpp>

#include "run/episode.hpp"

namespace dc {
namespace sim {

namespace sw = hal::posix::sensor_wire;
namespace so101 = boards::so101;

namespace {

constexpr int kJ = So101Task::kJoints;

bool same_servo_setup(const Sts3215Config& a, const Sts3215Config& b) {
  return a.p_gain == b.p_gain && a.d_gain == b.d_gain && a.i_gain == b.i_gain && a.acceleration == b.acceleration &&
         a.goal_speed == b.goal_speed && a.torque_limit == b.torque_limit;
}

bool ended(EpisodeState s) {
  return s == EpisodeState::kSuccess || s == EpisodeState::kFailed || s == EpisodeState::kTimeout;
}

}  // namespace

std::unique_ptr<TaskPlant> TaskPlant::create(const TaskPlantConfig& config, std::string* error) {
  if (config.episodes < 1) {
    *error = "--episodes must be at least 1";
    return nullptr;
  }
  std::unique_ptr<SimTask> any = make_task(config.task);
  if (!any) {
    *error = "unknown task " + config.task + " (dreamchunk tasks lists them)";
    return nullptr;
  }
  // Host-only code (RTTI is available here): the SO-101 tasks are the ones on the bus.
  So101Task* so101 = dynamic_cast<So101Task*>(any.get());
  if (so101 == nullptr) {
    *error = config.task + " is not an SO-101 task: its arm is not on a Feetech bus, servo-emu cannot serve it";
    return nullptr;
  }
  any.release();
  return std::unique_ptr<TaskPlant>(new TaskPlant(config, std::unique_ptr<So101Task>(so101)));
}

TaskPlant::TaskPlant(const TaskPlantConfig& config, std::unique_ptr<So101Task> task)
    : cfg_(config), task_(std::move(task)), sim_cal_(task_->board_calibration()) {
  for (int i = 0; i < kJ; ++i) config_[i] = So101Plant::servo_config();
  begin_episode(0);
}

void TaskPlant::begin_episode(int index) {
  episode_ = index;
  seed_now_ = episode_seed(cfg_.seed, static_cast<std::uint64_t>(index));
  task_->reset(seed_now_, cfg_.stochasticity);
  state_ = EpisodeState::kWaiting;
  reported_ = false;
  tick_open_ = false;
  step_ = 0;
  clock_s_ = 0.0;
}

void TaskPlant::place(int, double) {}  // the task owns the pose

void TaskPlant::rebuild(int index, const Sts3215Config& config, bool torque, int) {
  if (index < 0 || index >= kJ) return;
  // The task's servo keeps its own model and goal; the registers are remembered to be
  // compared at the next episode start.
  config_[index] = config;
  set_torque(index, torque);
}

void TaskPlant::set_goal(int index, std::uint16_t counts) {
  if (index < 0 || index >= kJ || state_ != EpisodeState::kRunning) return;
  // Register frame -> the task's frame, then the simulated board's clamp and the
  // simulated bus (action noise), as in dreamchunk eval.
  int goal = counts + offset_[index];
  const so101::JointCalibration& j = sim_cal_.joint[index];
  if (goal < j.range_min || goal > j.range_max) ++counters_.task_clamped_goals;
  goal = std::max<int>(j.range_min, std::min<int>(j.range_max, goal));
  const std::uint8_t id = static_cast<std::uint8_t>(index + 1);
  const std::uint16_t g = static_cast<std::uint16_t>(goal);
  task_->servo_bus().write_goal_positions(&id, 1, &g);
}

void TaskPlant::set_torque(int index, bool on) {
  if (index < 0 || index >= kJ) return;
  torque_[index] = on;
  if (state_ == EpisodeState::kRunning) task_->plant().servo(index).set_torque_enable(on);
}

void TaskPlant::shift_frame(int index, int delta) {
  if (index >= 0 && index < kJ) offset_[index] += delta;
}

ServoReadout TaskPlant::readout(int index) const {
  ServoReadout r;
  if (index < 0 || index >= kJ) return r;
  const Sts3215Servo& s = task_->plant().servo(index);
  r.position = static_cast<std::uint16_t>(((s.present_position() - offset_[index]) % 4096 + 4096) % 4096);
  r.speed = s.present_speed();
  r.load = s.present_load();
  r.moving = s.moving();
  return r;
}

void TaskPlant::step(double dt) {
  if (cfg_.lockstep || state_ != EpisodeState::kRunning) return;
  const double period = 1.0 / task_->spec().control_hz;
  clock_s_ += dt;
  while (clock_s_ >= period && state_ == EpisodeState::kRunning) {
    clock_s_ -= period;
    run_period();
  }
}

void TaskPlant::goals_synced() {
  if (state_ != EpisodeState::kRunning) {
    ++counters_.frozen_goal_syncs;
    return;
  }
  if (!cfg_.lockstep) return;
  if (!tick_open_) {
    ++counters_.extra_goal_syncs;  // a second write in one tick: its goals act in the next period
    return;
  }
  tick_open_ = false;
  run_period();
}

void TaskPlant::synced_without_goals() {
  // A tick without an action: the servos keep their goals (no new goal, no action noise
  // drawn), as dreamchunk eval's board writes nothing, and the period runs.
  if (state_ != EpisodeState::kRunning || !cfg_.lockstep) return;
  if (!tick_open_) {
    ++counters_.extra_goal_syncs;
    return;
  }
  tick_open_ = false;
  ++counters_.hold_syncs;
  run_period();
}

void TaskPlant::run_period() {
  task_->advance();
  ++step_;
  ++counters_.periods;
  const TaskStatus s = task_->status();
  if (s.success || s.failed) {
    end_episode(s, false);
  } else if (step_ >= task_->spec().episode_steps) {
    end_episode(s, true);
  }
}

void TaskPlant::end_episode(const TaskStatus& s, bool timeout) {
  HilEpisode e;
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

void TaskPlant::presents_requested(bool new_tick) {
  if (!new_tick) {
    // A driver's retry of the servos that did not answer: the same state, a new frame.
    ++counters_.retried_reads;
    publish_frame();
    return;
  }
  // Lockstep: a tick that no sync write ended simulates nothing (dreamchunk-so101 ends every
  // tick with one: its goals, or on a tick without an action the EEPROM lock).
  if (cfg_.lockstep && state_ == EpisodeState::kRunning && tick_open_) ++counters_.ticks_without_goals;
  tick_open_ = false;
  if (ended(state_) && reported_) {
    if (episode_ + 1 >= cfg_.episodes) {
      state_ = EpisodeState::kDoneAll;
    } else {
      begin_episode(episode_ + 1);
    }
  }
  if (state_ == EpisodeState::kWaiting && std::all_of(torque_, torque_ + kJ, [](bool t) { return t; })) {
    const Sts3215Config task_setup = So101Plant::servo_config();
    for (int i = 0; i < kJ; ++i)
      if (!same_servo_setup(config_[i], task_setup)) ++counters_.config_mismatches;
    state_ = EpisodeState::kRunning;
    step_ = 0;
    clock_s_ = 0.0;
  }
  tick_open_ = state_ == EpisodeState::kRunning;
  publish_frame();
  if (ended(state_)) reported_ = true;
  if (state_ == EpisodeState::kDoneAll) finished_ = true;
}

void TaskPlant::publish_frame() {
  std::uint8_t buf[sw::kMaxFrameSize];
  const std::size_t n = build_frame(sw::Type::kFrame, buf, sizeof buf, true);
  last_frame_.assign(buf, buf + n);
  ++counters_.frames;
  if (publish_ && n > 0) publish_(buf, n);
}

std::size_t TaskPlant::build_frame(sw::Type type, std::uint8_t* out, std::size_t capacity, bool features) {
  BenchEpisodeState st;
  st.state = state_;
  st.episode = episode_;
  st.episodes = cfg_.episodes;
  st.seed = seed_now_;
  st.step = step_;
  float all[So101Task::kMaxObs] = {};
  if (features) task_->features(all);
  return encode_bench_frame(type, st, ++sequence_, results_, features ? all : nullptr, task_->feature_count(), out,
                            capacity);
}

std::vector<std::uint8_t> TaskPlant::status_frame() {
  std::uint8_t buf[sw::kMaxFrameSize];
  const std::size_t n = build_frame(sw::Type::kStatusReply, buf, sizeof buf, false);
  return std::vector<std::uint8_t>(buf, buf + n);
}

std::string TaskPlant::summary_json() const {
  nlohmann::json j;
  add_bench_summary(results_, &j);
  j["task"] = cfg_.task;
  j["mode"] = cfg_.lockstep ? "lockstep" : "realtime";
  j["episodes_requested"] = cfg_.episodes;
  j["seed"] = cfg_.seed;
  j["sigma"] = cfg_.stochasticity.sigma;
  j["backlash_deg"] = cfg_.stochasticity.backlash_deg;
  j["perturbation"] = cfg_.stochasticity.perturbation;
  j["periods"] = counters_.periods;
  j["frames"] = counters_.frames;
  j["frozen_goal_syncs"] = counters_.frozen_goal_syncs;
  j["hold_syncs"] = counters_.hold_syncs;
  j["ticks_without_goals"] = counters_.ticks_without_goals;
  j["retried_reads"] = counters_.retried_reads;
  j["extra_goal_syncs"] = counters_.extra_goal_syncs;
  j["task_clamped_goals"] = counters_.task_clamped_goals;
  j["config_mismatches"] = counters_.config_mismatches;
  return j.dump();
}

so101::LerobotCalibration hil_lerobot_calibration(const so101::Calibration& sim) {
  so101::LerobotCalibration c;
  for (int i = 0; i < so101::kServos; ++i) {
    const so101::JointCalibration& j = sim.joint[i];
    so101::LerobotMotor& m = c.motor[i];
    m.id = sim.ids[i];
    m.drive_mode = 0;
    m.homing_offset = 0;
    // Symmetric about 2048 (the board's zero is the range middle): the wider side mirrored.
    const int half = std::max(2048 - static_cast<int>(j.range_min), static_cast<int>(j.range_max) - 2048);
    const int lo = 2048 - half, hi = 2048 + half;
    // to_board_calibration's zero is (min + max + 1) / 2: [2048 - h, 2048 + h] gives 2048,
    // as does the simulation's own [2048 - h - 1, 2048 + h] of a floor-quantised symmetric range.
    if ((static_cast<int>(j.range_min) + static_cast<int>(j.range_max) + 1) / 2 == 2048) {
      m.range_min = j.range_min;
      m.range_max = j.range_max;
    } else {
      m.range_min = std::max(0, lo);
      m.range_max = std::min(4095, hi);
    }
    m.present = true;
  }
  return c;
}

std::string lerobot_calibration_json(const so101::LerobotCalibration& cal) {
  // The layout lerobot-calibrate writes (4-space indent, motors in joint order).
  std::string s = "{\n";
  for (int i = 0; i < so101::kServos; ++i) {
    const so101::LerobotMotor& m = cal.motor[i];
    char b[256];
    std::snprintf(b, sizeof b,
                  "    \"%s\": {\n        \"id\": %d,\n        \"drive_mode\": %d,\n        \"homing_offset\": %d,\n"
                  "        \"range_min\": %d,\n        \"range_max\": %d\n    }%s\n",
                  so101::kLerobotMotorNames[i], m.id, m.drive_mode, m.homing_offset, m.range_min, m.range_max,
                  i + 1 < so101::kServos ? "," : "");
    s += b;
  }
  s += "}\n";
  return s;
}

}  // namespace sim
}  // namespace dc
