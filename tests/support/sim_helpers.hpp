// One episode of a simulated task with its scripted expert (closed loop or open-loop
// plans), for the task tests: each test file names its task and knobs, the wiring is here.
#pragma once

#include <doctest/doctest.h>

#include <cstdint>
#include <memory>

#include "run/episode.hpp"
#include "tasks/task.hpp"

namespace dc {
namespace test {

struct EpisodeKnobs {
  double sigma = 0.0;
  double perturbation = 1.0;
  double backlash_deg = 0.5;
  bool record = false;
  sim::PolicyKind policy = sim::PolicyKind::kExpert;
};

inline sim::EpisodeResult run_expert_episode(const char* task_name, std::uint64_t seed, const EpisodeKnobs& k) {
  std::unique_ptr<sim::SimTask> task = sim::make_task(task_name);
  std::unique_ptr<sim::Expert> expert = sim::make_expert(task_name);
  REQUIRE(static_cast<bool>(task));
  REQUIRE(static_cast<bool>(expert));
  sim::EpisodeConfig c;
  c.seed = seed;
  c.policy = k.policy;
  c.stochasticity.sigma = k.sigma;
  c.stochasticity.perturbation = k.perturbation;
  c.stochasticity.backlash_deg = k.backlash_deg;
  c.record = k.record;
  return sim::run_episode(*task, *expert, c);
}

}  // namespace test
}  // namespace dc
