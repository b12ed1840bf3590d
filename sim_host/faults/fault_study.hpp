// `dreamchunk faults` (docs/faults.md): a fault-injection study over the four tasks. Each
// (task, scenario) cell runs K episodes of the real firmware tick path in process - the
// SO-101 tasks over ServoEmulator + FeetechBus + So101Board, the Panda task over
// CanEmulator + DamiaoArm + Arm7CanBoard, ControlLoop with the board's safety filter, and
// the DREAM-Chunk execution cycle fed by the trained policy as `dreamchunk eval` runs it -
// with one fault injected, and measures success, limit violations (an independent checker
// on what the emulators receive), missed ticks on the simulated clock and recovery.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "faults/limit_checker.hpp"
#include "run/episode.hpp"

namespace dc {
namespace sim {

struct FaultStudyConfig {
  std::vector<std::string> tasks;      // empty: all four
  std::vector<std::string> scenarios;  // empty: every scenario (fault_scenarios())
  int episodes = 20;
  std::uint64_t seed = 1;
  int jobs = 2;
  int candidates = 10;
  int delay = 1;
  std::string wm = "lewm";
  std::string models_dir;  // MODELS/TASK/{policy,WM}.dcm
  bool progress = true;
};

struct FaultCell {
  std::string task, scenario;
  bool transient = false;
  int episodes = 0, successes = 0;
  Interval ci;
  std::map<std::string, int> failures;
  // The independent checker (all its rates summed) and its first findings.
  LimitCheckCounts limits;
  std::vector<std::string> first_violations;
  // Simulated time: ticks whose bus work on the fake clock exceeded the period.
  std::uint64_t ticks = 0, missed_ticks = 0;
  std::uint32_t period_us = 0, max_tick_us = 0;
  // Recovery (transient faults): ticks from the fault's end until three ticks in a row ran a
  // policy action with the bus reading and writing and the arm within two ticks of full-speed
  // travel of its command.
  int fault_hit = 0, recovered = 0;
  long recovery_ticks_sum = 0;
  int recovery_ticks_max = 0;
  // What was injected and what the firmware saw.
  std::map<std::string, std::uint64_t> injected;
  std::map<std::string, std::uint64_t> firmware;
  // Supervisor transitions "from->to (cause)" (empty until the supervisor is in the rigs).
  std::map<std::string, std::uint64_t> transitions;
  double wall_s = 0.0;
  double recovery_ms_mean() const;
  double recovery_ms_max() const;
};

struct FaultStudyResult {
  std::vector<FaultCell> cells;
  double wall_s = 0.0;
  std::uint64_t violations() const;
  std::uint64_t missed_ticks() const;
};

const std::vector<std::string>& fault_study_tasks();
// False with *error for an unknown task or scenario, unreadable or mismatched models.
bool run_fault_study(const FaultStudyConfig& config, FaultStudyResult* result, std::string* error);
std::string fault_table_markdown(const FaultStudyResult& r);
bool write_fault_csv(const std::string& path, const FaultStudyResult& r, std::string* error);
// DIR/faults.csv, DIR/faults.gp, DIR/faults.png (success with its interval per cell, and
// recovery time) via gnuplot.
bool write_fault_plot(const std::string& dir, const FaultStudyResult& r, std::vector<std::string>* files,
                      std::string* error);

}  // namespace sim
}  // namespace dc
