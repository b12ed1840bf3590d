// The policy trainer cannot rot: a small policy trained for a few hundred steps on
// freshly collected demonstrations lowers its flow-matching loss, and its exported file
// runs in the core's kernels with the velocity libtorch computes (checked inside
// train_policy on held-out rows; a disagreement is an error).
#include <doctest/doctest.h>

#include <cstdio>
#include <string>

#include "policy/flow_policy.hpp"
#include "run/episode.hpp"
#include "train/export.hpp"
#include "train/policy_train.hpp"

using namespace dc;

TEST_CASE("train policy: the loss falls and the exported policy matches libtorch") {
  const char* const kTask = "so101_pick_insert";
  sim::DemoSet d;
  d.task = kTask;
  std::unique_ptr<sim::SimTask> task = sim::make_task(kTask);
  std::unique_ptr<sim::Expert> expert = sim::make_expert(kTask);
  REQUIRE(task != nullptr);
  d.obs_dim = task->spec().obs_dim;
  d.action_dim = task->spec().action_dim;
  d.control_hz = task->spec().control_hz;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    sim::EpisodeConfig c;
    c.seed = seed;
    c.record = true;
    c.stochasticity.sigma = 0.1;
    const sim::EpisodeResult r = sim::run_episode(*task, *expert, c);
    sim::DemoEpisode e;
    e.seed = seed;
    e.start = d.observations.size() / static_cast<std::size_t>(d.obs_dim);
    e.length = static_cast<std::uint64_t>(r.steps);
    e.success = true;  // train on all four whatever their outcome: this tests the trainer
    d.episodes.push_back(e);
    d.observations.insert(d.observations.end(), r.observations.begin(), r.observations.end());
    d.actions.insert(d.actions.end(), r.actions.begin(), r.actions.end());
  }
  train::PolicyTrainConfig cfg;
  cfg.hidden = 64;
  cfg.steps = 300;
  cfg.batch = 64;
  cfg.lr = 1e-3;
  cfg.log_every = 25;
  cfg.val_fraction = 0.25;
  cfg.progress = false;
  const std::string out = "test_policy_train.dcm";
  train::PolicyTrainReport r;
  std::string error;
  REQUIRE_MESSAGE(train::train_policy(d, cfg, out, "", "", &r, &error), error);
  INFO("loss " << r.first_loss << " -> " << r.last_loss << ", val " << r.val_loss);
  // The flow-matching loss has a high floor (the noise it cannot predict): a fall by a
  // fifth in 300 small steps is learning (measured 1.59 -> 1.13 here).
  CHECK(r.last_loss < 0.8 * r.first_loss);
  CHECK(r.val_loss < r.first_loss);
  CHECK(r.export_max_abs_diff < 1e-4);
  // The file carries the config and binds to the runtime policy.
  train::LoadedModel m;
  REQUIRE_MESSAGE(train::load_model_file(out, &m, &error), error);
  REQUIRE(m.view.metadata != nullptr);
  const std::string meta(m.view.metadata, m.view.metadata_size);
  CHECK(meta.find("\"steps\":300") != std::string::npos);
  CHECK(meta.find(kTask) != std::string::npos);
  policy::FlowPolicy p;
  CHECK(p.bind(m.view) == Error::kOk);
  CHECK(p.chunk_length() == task->spec().chunk_length);
  std::remove(out.c_str());
}
