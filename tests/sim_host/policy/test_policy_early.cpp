// The trainer's early checkpoint (BID's weak policy): a second model file with the weights
// after K steps that does not disturb the run (the final file is the same byte for byte as
// without it), that --early-only reproduces exactly, and that eval's bid-full uses; the
// baselines run through eval end to end, and bid-full refuses clearly without the file.
#include <doctest/doctest.h>

#include <cstdio>
#include <fstream>
#include <iterator>
#include <string>

#include "policy/flow_policy.hpp"
#include "run/episode.hpp"
#include "run/eval.hpp"
#include "train/export.hpp"
#include "train/policy_train.hpp"

using namespace dc;

namespace {

const char* const kTask = "so101_pick_insert";

std::string bytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

sim::DemoSet demos() {
  sim::DemoSet d;
  d.task = kTask;
  std::unique_ptr<sim::SimTask> task = sim::make_task(kTask);
  std::unique_ptr<sim::Expert> expert = sim::make_expert(kTask);
  d.obs_dim = task->spec().obs_dim;
  d.action_dim = task->spec().action_dim;
  d.control_hz = task->spec().control_hz;
  for (std::uint64_t seed = 1; seed <= 3; ++seed) {
    sim::EpisodeConfig c;
    c.seed = seed;
    c.record = true;
    const sim::EpisodeResult r = sim::run_episode(*task, *expert, c);
    sim::DemoEpisode e;
    e.seed = seed;
    e.start = d.observations.size() / static_cast<std::size_t>(d.obs_dim);
    e.length = static_cast<std::uint64_t>(r.steps);
    e.success = true;
    d.episodes.push_back(e);
    d.observations.insert(d.observations.end(), r.observations.begin(), r.observations.end());
    d.actions.insert(d.actions.end(), r.actions.begin(), r.actions.end());
  }
  return d;
}

}  // namespace

TEST_CASE("train policy --early-steps: a second file of the weights after K steps, the run undisturbed") {
  const sim::DemoSet d = demos();
  train::PolicyTrainConfig cfg;
  cfg.hidden = 32;
  cfg.steps = 60;
  cfg.batch = 32;
  cfg.log_every = 20;
  cfg.val_fraction = 0.34;
  cfg.progress = false;
  std::string error;
  train::PolicyTrainReport r;
  REQUIRE_MESSAGE(train::train_policy(d, cfg, "test_early_plain.dcm", "", "", &r, &error), error);
  cfg.early_steps = 20;
  cfg.early_out = "test_early_weak.dcm";
  REQUIRE_MESSAGE(train::train_policy(d, cfg, "test_early_full.dcm", "", "", &r, &error), error);
  CHECK(r.early_val_loss > 0.0);
  // The checkpoint neither moves the optimiser nor the random streams.
  CHECK(bytes("test_early_plain.dcm") == bytes("test_early_full.dcm"));
  const std::string weak = bytes("test_early_weak.dcm");
  CHECK(weak != bytes("test_early_full.dcm"));
  train::LoadedModel m;
  REQUIRE_MESSAGE(train::load_model_file("test_early_weak.dcm", &m, &error), error);
  const std::string meta(m.view.metadata, m.view.metadata_size);
  CHECK(meta.find("\"steps\":20") != std::string::npos);
  CHECK(meta.find("\"early_checkpoint_of_steps\":60") != std::string::npos);
  policy::FlowPolicy p;
  CHECK(p.bind(m.view) == Error::kOk);
  // --early-only writes the same file and stops.
  cfg.early_only = true;
  cfg.early_out = "test_early_only.dcm";
  REQUIRE_MESSAGE(train::train_policy(d, cfg, "test_early_unused.dcm", "", "", &r, &error), error);
  CHECK(bytes("test_early_only.dcm") == weak);
  CHECK(bytes("test_early_unused.dcm").empty());
  // Refusals.
  cfg.early_only = false;
  cfg.early_steps = 61;
  CHECK_FALSE(train::train_policy(d, cfg, "test_early_unused.dcm", "", "", &r, &error));
  CHECK(error.find("--early-steps") != std::string::npos);

  // The baselines end to end through eval (one short episode each).
  sim::EvalConfig ec;
  ec.episodes = 1;
  ec.jobs = 1;
  ec.progress = false;
  ec.policy_file = "test_early_full.dcm";
  ec.weak_policy_file = "test_early_weak.dcm";
  ec.horizon = 15;
  for (const sim::EvalMethod mth : {sim::EvalMethod::kRtc, sim::EvalMethod::kBid, sim::EvalMethod::kBidFull, sim::EvalMethod::kAdaptive}) {
    CAPTURE(sim::eval_method_name(mth));
    ec.method = mth;
    sim::EvalResult res;
    REQUIRE_MESSAGE(sim::run_eval(kTask, ec, &res, &error), error);
    CHECK(res.episodes == 1);
    CHECK(res.mean_steps > 0.0);
    CHECK(res.hold_rate > 0.0);  // the first d ticks
    CHECK(res.horizon == (mth == sim::EvalMethod::kAdaptive ? 1 : 15));
    CHECK(res.candidates == (mth == sim::EvalMethod::kBid || mth == sim::EvalMethod::kBidFull ? 16 : 1));
  }
  ec.method = sim::EvalMethod::kBidFull;
  ec.weak_policy_file = "test_early_missing.dcm";
  sim::EvalResult res;
  CHECK_FALSE(sim::run_eval(kTask, ec, &res, &error));
  CHECK(error.find("bid-full needs a weak policy") != std::string::npos);
  for (const char* f : {"test_early_plain.dcm", "test_early_full.dcm", "test_early_weak.dcm", "test_early_only.dcm"}) std::remove(f);
}
