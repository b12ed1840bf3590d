// dreamchunk eval: episodes of a task driven through the firmware tick by the DREAM-Chunk
// execution cycle (core), with the flow-matching policy as the simulated VLA and a
// trained world model. One cycle, three methods (SPEC sections 1 and 3):
//   naive          N = 1: the chunk executed open loop, asynchronously (d ticks late);
//   random-switch  N candidates, a uniformly random one each tick (no world model);
//   dreamchunk     N candidates, the one whose dream is nearest to the encoded observation.
// And the baselines of SPEC section 3 (run/baseline_eval.hpp, docs/baselines.md): rtc, bid,
// bid-full, adaptive; naive with d >= s runs there too (the cycle requires d < s).
// The policy is sampled at phase 0 of every cycle on that tick's observation and its
// chunks are handed to the cycle d ticks later (the policy server's latency).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "run/episode.hpp"

namespace dc {
namespace sim {

enum class EvalMethod { kNaive, kDreamChunk, kRandomSwitch, kRtc, kBid, kBidFull, kAdaptive };
const char* eval_method_name(EvalMethod m);
bool parse_eval_method(const std::string& s, EvalMethod* out);

struct EvalConfig {
  EvalMethod method = EvalMethod::kDreamChunk;
  int candidates = 10;   // N (naive forces 1)
  int horizon = 0;       // s; 0 = the task's execution horizon
  int delay = 1;         // d, ticks
  Stochasticity stochasticity;
  int episodes = 20;
  std::uint64_t seed = 1;
  int jobs = 2;
  std::string policy_file;  // kind 3
  std::string weak_policy_file;  // kind 3, bid-full's weak policy (an early checkpoint of the same run)
  std::string wm_file;      // kind 1 (JEPA: LeWM / EB-JEPA), 2 (RSSM), 4 (int8 JEPA) or 5 (int8 RSSM)
  bool int8 = false;        // the world model must be an integer one, kind 4 or 5 (dreamchunk quantize)
  bool progress = true;
  // The firmware's safety filter between action and board (--safety-filter). Off by default
  // for now: every figure in the README was measured without it (issue 17).
  bool safety_filter = false;
};

// One episode's outcome, as the HIL emulators record theirs (servo_emu/bench_episodes.hpp),
// so a bench run and eval compare episode for episode.
struct EvalEpisode {
  int index = 0;
  std::uint64_t seed = 0;  // episode_seed(seed, index)
  bool success = false;
  std::string failure;     // "" on success, the task's failure name, or "timeout"
  int steps = 0;
};

struct EvalResult {
  std::vector<EvalEpisode> episode_results;  // in episode order
  int episodes = 0;
  int successes = 0;
  Interval ci;
  double mean_steps = 0.0;
  std::map<std::string, int> failures;
  // Failures with what they involved, "failure: detail" (the Panda: the body pairs in
  // contact at a reflex, e.g. "joint_reflex: can/left_finger, can/right_finger, can/table").
  std::map<std::string, int> failure_details;
  double nearest_dream_distance = 0.0;  // mean over matched ticks of min_n ||z - P[n][k]||
  double switch_rate = 0.0;             // candidate changes within a pool per matched tick
  double late_rate = 0.0;               // ticks without this cycle's batch after phase d
  double hold_rate = 0.0;               // ticks without any action (start, delay)
  // Per control tick, microseconds, measured in this process (wall clock, noisy machine):
  double encode_us = 0.0;          // begin_tick: the observation encoder
  double rollout_match_us = 0.0;   // end_tick: just-in-time dream rollout, swap, match
  double match_us = 0.0;           // one match over N dreams (measured alone)
  double predictor_steps = 0.0;    // candidate predictor evaluations per tick (counted)
  double policy_ms = 0.0;          // one N-chunk policy sample (the simulated VLA, off-robot)
  int rejected_batches = 0;       // policy batches the cycle refused (non-finite, ...)
  SafetyCounters safety;          // the safety filter's interventions, summed over the episodes
  int horizon = 0;
  int candidates = 0;
};

// False with *error (a named reason) for unknown tasks, unreadable or mismatched models.
bool run_eval(const std::string& task, const EvalConfig& config, EvalResult* result, std::string* error);

}  // namespace sim
}  // namespace dc
