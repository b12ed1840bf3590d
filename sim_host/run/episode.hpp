// Episodes: the firmware's control tick against a simulated task, driven by the
// closed-loop expert or by the expert's open-loop plan (the baseline the
// stochasticity must hurt).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tasks/task.hpp"

namespace dc {
namespace sim {

enum class PolicyKind { kExpert, kExpertOpenLoop };
const char* policy_name(PolicyKind p);
bool parse_policy(const std::string& s, PolicyKind* out);

struct EpisodeConfig {
  PolicyKind policy = PolicyKind::kExpert;
  int horizon = 0;  // open loop: actions played between replans (0 = the task's s)
  Stochasticity stochasticity;
  std::uint64_t seed = 0;
  bool record = false;  // keep observations and actions (demonstrations)
  bool trace = false;   // keep the task's plot quantities every tick
};

struct EpisodeResult {
  std::uint64_t seed = 0;
  bool success = false;
  bool failed = false;
  std::string failure;
  int steps = 0;
  std::vector<float> observations;  // steps x obs_dim, when recorded
  std::vector<float> actions;       // steps x action_dim: the commands the policy chose
  std::vector<std::string> trace_names;
  std::vector<double> trace;        // steps x trace_names.size()
};

EpisodeResult run_episode(SimTask& task, Expert& expert, const EpisodeConfig& config);

// splitmix64 of (seed, index): independent, reproducible seeds for the episodes of a run
// (and for the streams within one), whatever the thread count.
std::uint64_t episode_seed(std::uint64_t seed, std::uint64_t index);

// Plays, open loop, the actions the expert would take over the next `horizon` ticks in
// a clean copy of the task (no action noise, no backlash), then plans again.
class OpenLoopExpert : public firmware::ActionSource {
 public:
  OpenLoopExpert(SimTask& task, const Expert& expert, int horizon);
  bool act(const float* obs, int obs_dim, float* action, int action_dim) override;
  int replans() const { return replans_; }

 private:
  void plan();
  SimTask& task_;
  std::unique_ptr<Expert> expert_;  // the expert's memory as of the end of the last plan
  int horizon_;
  std::vector<float> plan_;  // horizon x action_dim
  std::vector<bool> valid_;
  int next_ = 0;
  int replans_ = 0;
};

struct Interval {
  double low = 0.0;
  double high = 0.0;
};
// Wilson score interval, 95 % (z = 1.96).
Interval wilson95(int successes, int trials);

}  // namespace sim
}  // namespace dc
