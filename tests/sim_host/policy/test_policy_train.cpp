// The policy trainer cannot rot: a small policy trained for a few hundred steps on
// freshly collected demonstrations lowers its flow-matching loss, and its exported file
// runs in the core's kernels with the velocity libtorch computes (checked inside
// train_policy on held-out rows; a disagreement is an error).
#include <doctest/doctest.h>

#include <cstdio>
#include <string>

#include "policy/flow_policy.hpp"
#include "dreamchunk/rng.hpp"
#include "run/episode.hpp"
#include "run/eval.hpp"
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

TEST_CASE("eval: the firmware tick with a trained policy and a world model is reproducible and counts its dreams") {
  // A small trained policy (as above) and a seeded JEPA world model of the task's sizes.
  const char* const kTask = "so101_pick_insert";
  std::unique_ptr<sim::SimTask> task = sim::make_task(kTask);
  std::unique_ptr<sim::Expert> expert = sim::make_expert(kTask);
  REQUIRE(task != nullptr);
  sim::DemoSet d;
  d.task = kTask;
  d.obs_dim = task->spec().obs_dim;
  d.action_dim = task->spec().action_dim;
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    sim::EpisodeConfig c;
    c.seed = seed;
    c.record = true;
    const sim::EpisodeResult r = sim::run_episode(*task, *expert, c);
    d.episodes.push_back({seed, d.observations.size() / static_cast<std::size_t>(d.obs_dim),
                          static_cast<std::uint64_t>(r.steps), true});
    d.observations.insert(d.observations.end(), r.observations.begin(), r.observations.end());
    d.actions.insert(d.actions.end(), r.actions.begin(), r.actions.end());
  }
  train::PolicyTrainConfig cfg;
  cfg.hidden = 32;
  cfg.steps = 60;
  cfg.batch = 32;
  cfg.log_every = 20;
  cfg.val_fraction = 0.34;
  cfg.progress = false;
  train::PolicyTrainReport pr;
  std::string error;
  REQUIRE_MESSAGE(train::train_policy(d, cfg, "test_eval_policy.dcm", "", "", &pr, &error), error);
  ModelDims wd;
  wd[kDimObs] = static_cast<std::uint32_t>(d.obs_dim);
  wd[kDimAction] = static_cast<std::uint32_t>(d.action_dim);
  wd[kDimHidden] = 32;
  wd[kDimEmbed] = 16;
  wd[kDimLatent] = 16;
  wd[kDimActionHidden] = 16;
  wd[kDimActionEmbed] = 16;
  wd[kDimPredHidden] = 32;
  Pcg32 rng(2);
  REQUIRE(train::export_model_file("test_eval_wm.dcm", ModelKind::kJepa, wd, 1e-6f, 1e-5f,
                                   [&](const TensorSpec& spec, float* dst) {
                                     const std::size_t n = static_cast<std::size_t>(spec.rows) * spec.cols;
                                     for (std::size_t i = 0; i < n; ++i)
                                       dst[i] = spec.cols > 1 ? 0.3f * (2.0f * rng.uniform() - 1.0f) : 1.0f;
                                   },
                                   "{}", &error));
  sim::EvalConfig ec;
  ec.policy_file = "test_eval_policy.dcm";
  ec.wm_file = "test_eval_wm.dcm";
  ec.episodes = 2;
  ec.candidates = 4;
  ec.delay = 1;
  ec.stochasticity.sigma = 0.2;
  ec.progress = false;
  ec.jobs = 2;
  sim::EvalResult a, b, naive;
  REQUIRE_MESSAGE(sim::run_eval(kTask, ec, &a, &error), error);
  ec.jobs = 1;
  REQUIRE_MESSAGE(sim::run_eval(kTask, ec, &b, &error), error);
  CHECK(a.successes == b.successes);
  CHECK(a.mean_steps == b.mean_steps);
  CHECK(a.nearest_dream_distance == b.nearest_dream_distance);
  CHECK(a.switch_rate == b.switch_rate);
  CHECK(a.nearest_dream_distance > 0.0);
  CHECK(a.predictor_steps > 0.0);
  CHECK(a.predictor_steps <= 4.0 * 1.0 + 1e-9);  // the budget B = max(d, 1) columns of N
  CHECK(a.rejected_batches == 0);
  CHECK(a.late_rate == 0.0);
  ec.method = sim::EvalMethod::kNaive;
  REQUIRE_MESSAGE(sim::run_eval(kTask, ec, &naive, &error), error);
  CHECK(naive.candidates == 1);
  CHECK(naive.switch_rate == 0.0);
  // A world model of the wrong sizes is a named error.
  wd[kDimObs] = 5;
  REQUIRE(train::export_model_file("test_eval_wm.dcm", ModelKind::kJepa, wd, 1e-6f, 1e-5f,
                                   [](const TensorSpec& spec, float* dst) {
                                     for (std::size_t i = 0; i < static_cast<std::size_t>(spec.rows) * spec.cols; ++i) dst[i] = 0.1f;
                                   },
                                   "{}", &error));
  sim::EvalResult bad;
  CHECK_FALSE(sim::run_eval(kTask, ec, &bad, &error));
  CHECK(error.find("bad_dimensions") != std::string::npos);
  std::remove("test_eval_policy.dcm");
  std::remove("test_eval_wm.dcm");
}
