#include "run/eval.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "dreamchunk/capacity.hpp"
#include "dreamchunk/error.hpp"
#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/jepa_model.hpp"
#include "dreamchunk/latent_matcher.hpp"
#include "dreamchunk/quant/jepa_int8_model.hpp"
#include "dreamchunk/quant/rssm_int8_model.hpp"
#include "dreamchunk/rssm_model.hpp"
#include "policy/flow_policy.hpp"
#include "run/baseline_eval.hpp"
#include "run/cycle_source.hpp"
#include "run/progress.hpp"
#include "train/export.hpp"

namespace dc {
namespace sim {
namespace {

using Clock = cycle_source_detail::Clock;
using cycle_source_detail::us_since;
using Totals = CycleTotals;

template <class Model>
bool run_all(const std::string& task_name, const EvalConfig& cfg, const ModelView& wm_view, const ModelView& pol_view,
             const CycleConfig& cycle_config, int latent_dim, Totals* totals, double* match_us, std::string* error) {
  std::atomic<int> next{0}, done{0}, successes{0};
  std::mutex mutex;
  std::string first_error;
  char what[96];
  std::snprintf(what, sizeof what, "eval %s %s N=%d", task_name.c_str(), eval_method_name(cfg.method), cycle_config.candidates);
  std::unique_ptr<Progress> progress = cfg.progress ? std::make_unique<Progress>(what, cfg.episodes) : nullptr;
  auto worker = [&](Totals* out) {
    auto model = std::make_unique<Model>();
    policy::FlowPolicy pol;
    std::unique_ptr<SimTask> task = make_task(task_name);
    if (task) task->set_safety_filter(cfg.safety_filter);
    Error e = model->bind(wm_view);
    if (e == Error::kOk) e = pol.bind(pol_view);
    if (e != Error::kOk || !task) {
      std::lock_guard<std::mutex> lock(mutex);
      first_error = std::string("cannot bind models: ") + error_name(e);
      return;
    }
    CycleSource<Model> source(model.get(), &pol);
    for (int i = next++; i < cfg.episodes; i = next++) {
      const std::uint64_t seed = episode_seed(cfg.seed, static_cast<std::uint64_t>(i));
      CycleConfig c = cycle_config;
      c.seed = episode_seed(seed, 1);  // the Random Switch generator
      const Error ce = source.start(c, episode_seed(seed, 2));
      if (ce != Error::kOk) {
        std::lock_guard<std::mutex> lock(mutex);
        first_error = std::string("cycle configuration: ") + error_name(ce);
        return;
      }
      task->reset(seed, cfg.stochasticity);
      const TaskSpec& spec = task->spec();
      int steps = 0;
      TaskStatus s;
      for (int t = 0; t < spec.episode_steps; ++t) {
        task->control_tick(source);
        task->advance();
        ++steps;
        s = task->status();
        if (s.success || s.failed) break;
      }
      source.finish_episode();
      source.totals_.steps += steps;
      source.totals_.add_safety(task->safety_counters());
      task->set_safety_filter(cfg.safety_filter);  // counters from zero for the next episode
      EvalEpisode ep;
      ep.index = i;
      ep.seed = seed;
      ep.success = s.success;
      ep.failure = s.success ? "" : (s.failed ? s.failure : "timeout");
      ep.steps = steps;
      source.totals_.episodes.push_back(ep);
      if (s.success) {
        ++source.totals_.successes;
        ++successes;
      } else {
        ++source.totals_.failures[s.failed ? s.failure : "timeout"];
        if (s.failed && !s.detail.empty()) ++source.totals_.failure_details[s.failure + ": " + s.detail];
      }
      const int d = ++done;
      if (progress) progress->update(d, "success " + std::to_string(successes.load()));
    }
    *out = source.totals_;
  };
  const int jobs = std::max(1, std::min(cfg.jobs, cfg.episodes));
  std::vector<Totals> parts(static_cast<std::size_t>(jobs));
  std::vector<std::thread> threads;
  for (int j = 0; j < jobs; ++j) threads.emplace_back(worker, &parts[static_cast<std::size_t>(j)]);
  for (std::thread& t : threads) t.join();
  if (!first_error.empty()) {
    *error = first_error;
    return false;
  }
  for (const Totals& p : parts) totals->add(p);
  // One match over the N dreams of a phase, alone: the matcher's share of end_tick.
  {
    const int n = cycle_config.candidates, dim = latent_dim;
    using Latent = typename ModelLatent<Model>::type;  // the int8 model matches int8 latents
    std::vector<Latent> z(static_cast<std::size_t>(dim), static_cast<Latent>(1)), col(static_cast<std::size_t>(n * dim));
    for (std::size_t i = 0; i < col.size(); ++i) col[i] = static_cast<Latent>(i % 17);
    Pcg32 rng(1);
    const int reps = 2000;
    volatile int sink = 0;  // keeps the loop
    const Clock::time_point t0 = Clock::now();
    for (int r = 0; r < reps; ++r) sink = sink + match_latent(z.data(), col.data(), dim, n, dim, cycle_config.selection, rng).chosen;
    *match_us = us_since(t0) / reps;
  }
  return true;
}

}  // namespace

const char* eval_method_name(EvalMethod m) {
  switch (m) {
    case EvalMethod::kNaive: return "naive";
    case EvalMethod::kDreamChunk: return "dreamchunk";
    case EvalMethod::kRandomSwitch: return "random-switch";
    case EvalMethod::kRtc: return "rtc";
    case EvalMethod::kBid: return "bid";
    case EvalMethod::kBidFull: return "bid-full";
    case EvalMethod::kAdaptive: return "adaptive";
  }
  return "?";
}

bool parse_eval_method(const std::string& s, EvalMethod* out) {
  if (s == "naive") *out = EvalMethod::kNaive;
  else if (s == "dreamchunk") *out = EvalMethod::kDreamChunk;
  else if (s == "random-switch") *out = EvalMethod::kRandomSwitch;
  else if (s == "rtc") *out = EvalMethod::kRtc;
  else if (s == "bid") *out = EvalMethod::kBid;
  else if (s == "bid-full") *out = EvalMethod::kBidFull;
  else if (s == "adaptive") *out = EvalMethod::kAdaptive;
  else return false;
  return true;
}

bool run_eval(const std::string& task_name, const EvalConfig& cfg, EvalResult* result, std::string* error) {
  std::unique_ptr<SimTask> probe = make_task(task_name);
  if (!probe) {
    *error = "unknown task " + task_name;
    return false;
  }
  const TaskSpec spec = probe->spec();
  // The baselines (and naive with d >= s) run the chunk queue, without a world model.
  if (runs_as_baseline(cfg, cfg.horizon > 0 ? cfg.horizon : spec.execution_horizon))
    return run_baseline_eval(task_name, cfg, result, error);
  train::LoadedModel wm, pol;
  if (!train::load_model_file(cfg.wm_file, &wm, error) || !train::load_model_file(cfg.policy_file, &pol, error)) return false;
  if (pol.view.kind != ModelKind::kFlowPolicy) {
    *error = cfg.policy_file + ": not a flow policy (wrong_model_kind)";
    return false;
  }
  const int pol_obs = static_cast<int>(pol.view.dims[kDimObs]), pol_act = static_cast<int>(pol.view.dims[kDimAction]);
  const int pol_chunk = static_cast<int>(pol.view.dims[kDimChunk]);
  if (pol_obs != spec.obs_dim || pol_act != spec.action_dim ||
      static_cast<int>(wm.view.dims[kDimObs]) != spec.obs_dim ||
      static_cast<int>(wm.view.dims[kDimAction]) != spec.action_dim) {
    *error = "model dimensions do not match task " + task_name + " (bad_dimensions)";
    return false;
  }
  CycleConfig c;
  c.candidates = cfg.method == EvalMethod::kNaive ? 1 : cfg.candidates;
  c.chunk_length = pol_chunk;
  c.execution_horizon = cfg.horizon > 0 ? cfg.horizon : std::min(spec.execution_horizon, pol_chunk);
  c.inference_delay = cfg.delay;
  c.selection = cfg.method == EvalMethod::kRandomSwitch ? Selection::kRandomSwitch : Selection::kNearestL2;
  Totals totals;
  double match_us = 0.0;
  bool ok = false;
  const ModelDims& wd = wm.view.dims;
  const bool rssm_kind = wm.view.kind == ModelKind::kRssm || wm.view.kind == ModelKind::kRssmInt8;
  const int latent = rssm_kind ? static_cast<int>(wd[kDimDeter] + wd[kDimStochCats] * wd[kDimStochClasses])
                               : static_cast<int>(wd[kDimLatent]);
  if (cfg.int8 != (wm.view.kind == ModelKind::kJepaInt8 || wm.view.kind == ModelKind::kRssmInt8))
    *error = cfg.wm_file + (cfg.int8 ? ": --int8 needs an int8 world model (dreamchunk quantize)" : ": an int8 world model needs --int8");
  else if (wm.view.kind == ModelKind::kRssmInt8)
    ok = run_all<RssmInt8Model<EvalCaps>>(task_name, cfg, wm.view, pol.view, c, latent, &totals, &match_us, error);
  else if (wm.view.kind == ModelKind::kJepaInt8 && wm.view.tensor_i32(TensorId::kQParams)[kQpLatentBits] == 16)
    ok = run_all<JepaInt16LatentModel<EvalCaps>>(task_name, cfg, wm.view, pol.view, c, latent, &totals, &match_us, error);
  else if (wm.view.kind == ModelKind::kJepaInt8)
    ok = run_all<JepaInt8Model<EvalCaps>>(task_name, cfg, wm.view, pol.view, c, latent, &totals, &match_us, error);
  else if (wm.view.kind == ModelKind::kJepa)
    ok = run_all<JepaModel<EvalCaps>>(task_name, cfg, wm.view, pol.view, c, latent, &totals, &match_us, error);
  else if (wm.view.kind == ModelKind::kRssm)
    ok = run_all<RssmModel<EvalCaps>>(task_name, cfg, wm.view, pol.view, c, latent, &totals, &match_us, error);
  else
    *error = cfg.wm_file + ": not a world model (wrong_model_kind)";
  if (!ok) return false;
  EvalResult& r = *result;
  r = EvalResult{};
  r.episodes = cfg.episodes;
  r.successes = totals.successes;
  r.ci = wilson95(totals.successes, cfg.episodes);
  r.mean_steps = static_cast<double>(totals.steps) / cfg.episodes;
  r.episode_results = totals.episodes;
  r.safety = totals.safety;
  std::sort(r.episode_results.begin(), r.episode_results.end(),
            [](const EvalEpisode& a, const EvalEpisode& b) { return a.index < b.index; });
  r.failures = totals.failures;
  r.failure_details = totals.failure_details;
  const double ticks = static_cast<double>(std::max<long>(1, totals.ticks));
  r.nearest_dream_distance = totals.coverage_ticks ? totals.coverage_sum / static_cast<double>(totals.coverage_ticks) : 0.0;
  r.switch_rate = totals.coverage_ticks ? static_cast<double>(totals.switches) / static_cast<double>(totals.coverage_ticks) : 0.0;
  r.late_rate = static_cast<double>(totals.late) / ticks;
  r.hold_rate = static_cast<double>(totals.holds) / ticks;
  r.encode_us = totals.encode_us / ticks;
  r.rollout_match_us = totals.end_us / ticks;
  r.match_us = match_us;
  r.predictor_steps = static_cast<double>(totals.predictor_steps) / ticks;
  r.policy_ms = totals.cycles ? totals.policy_ms / static_cast<double>(totals.cycles) : 0.0;
  r.rejected_batches = static_cast<int>(totals.rejected);
  r.horizon = c.execution_horizon;
  r.candidates = c.candidates;
  return true;
}

}  // namespace sim
}  // namespace dc
