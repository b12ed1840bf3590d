// `dreamchunk eval` for the baselines of SPEC section 3 (run/baseline_source.hpp): the same
// tasks, episode seeds, policy noise stream and firmware tick as the DREAM-Chunk methods
// (run/eval.cpp), with the chunk queue as the action source and no world model.
#include "run/baseline_eval.hpp"

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <memory>
#include <mutex>
#include <thread>

#include "dreamchunk/error.hpp"
#include "policy/flow_policy.hpp"
#include "policy/flow_vjp.hpp"
#include "run/baseline_source.hpp"
#include "run/progress.hpp"
#include "train/export.hpp"

namespace dc {
namespace sim {
namespace {

struct BaselineTotals {
  std::vector<EvalEpisode> episodes;
  SafetyCounters safety;
  BaselineCounters counters;
  int successes = 0;
  long steps = 0;
  std::map<std::string, int> failures, failure_details;
  void add_safety(const SafetyCounters& c) {
    safety.commands += c.commands;
    safety.non_finite_actions += c.non_finite_actions;
    safety.position_clamped += c.position_clamped;
    safety.velocity_limited += c.velocity_limited;
    safety.acceleration_limited += c.acceleration_limited;
    safety.not_reached += c.not_reached;
    safety.braking_ticks += c.braking_ticks;
  }
};

BaselineKind kind_of(EvalMethod m) {
  switch (m) {
    case EvalMethod::kRtc: return BaselineKind::kRtc;
    case EvalMethod::kBid: return BaselineKind::kBid;
    case EvalMethod::kBidFull: return BaselineKind::kBidFull;
    case EvalMethod::kAdaptive: return BaselineKind::kAdaptive;
    default: return BaselineKind::kNaive;
  }
}

}  // namespace

bool runs_as_baseline(const EvalConfig& cfg, int horizon) {
  switch (cfg.method) {
    case EvalMethod::kRtc:
    case EvalMethod::kBid:
    case EvalMethod::kBidFull:
    case EvalMethod::kAdaptive: return true;
    // Naive with d >= s (s = d = 1: high-frequency replanning one tick late): the core's
    // cycle requires d < s, the chunk queue runs the reference's timing.
    case EvalMethod::kNaive: return cfg.delay >= horizon;
    default: return false;
  }
}

bool run_baseline_eval(const std::string& task_name, const EvalConfig& cfg, EvalResult* result, std::string* error) {
  std::unique_ptr<SimTask> probe = make_task(task_name);
  if (!probe) {
    *error = "unknown task " + task_name;
    return false;
  }
  const TaskSpec spec = probe->spec();
  train::LoadedModel pol, weak;
  if (!train::load_model_file(cfg.policy_file, &pol, error)) return false;
  if (pol.view.kind != ModelKind::kFlowPolicy) {
    *error = cfg.policy_file + ": not a flow policy (wrong_model_kind)";
    return false;
  }
  const BaselineKind kind = kind_of(cfg.method);
  if (kind == BaselineKind::kBidFull) {
    std::FILE* f = std::fopen(cfg.weak_policy_file.c_str(), "rb");
    if (f == nullptr) {
      *error = "bid-full needs a weak policy (an early checkpoint of the policy's training run): " + cfg.weak_policy_file +
               " not found; write one with `dreamchunk train policy ... --early-steps K --early-out FILE` "
               "(docs/baselines.md) and give it with --weak-policy-file";
      return false;
    }
    std::fclose(f);
    if (!train::load_model_file(cfg.weak_policy_file, &weak, error)) return false;
    if (weak.view.kind != ModelKind::kFlowPolicy || weak.view.dims[kDimChunk] != pol.view.dims[kDimChunk] ||
        weak.view.dims[kDimAction] != pol.view.dims[kDimAction] || weak.view.dims[kDimObs] != pol.view.dims[kDimObs]) {
      *error = cfg.weak_policy_file + ": the weak policy's sizes differ from the policy's (bad_dimensions)";
      return false;
    }
  }
  const int chunk = static_cast<int>(pol.view.dims[kDimChunk]);
  if (static_cast<int>(pol.view.dims[kDimObs]) != spec.obs_dim || static_cast<int>(pol.view.dims[kDimAction]) != spec.action_dim) {
    *error = "model dimensions do not match task " + task_name + " (bad_dimensions)";
    return false;
  }
  int horizon = cfg.horizon > 0 ? cfg.horizon : std::min(spec.execution_horizon, chunk);
  if (kind == BaselineKind::kAdaptive) horizon = 1;
  if (horizon > chunk || cfg.delay < 0 || cfg.delay >= chunk) {
    *error = "execution horizon must be 1..H and the delay below H (bad_config)";
    return false;
  }
  if ((kind == BaselineKind::kRtc || kind == BaselineKind::kBid || kind == BaselineKind::kBidFull) && chunk - horizon <= 0)
    std::fprintf(stderr,
                 "dreamchunk eval: %s at s = H = %d: the previous chunk has nothing left to overlap the new one "
                 "(every prefix weight W_i is 0), so %s\n",
                 eval_method_name(cfg.method), chunk,
                 kind == BaselineKind::kRtc ? "rtc samples as naive does" : "the backward loss is 0 for every sample");

  std::atomic<int> next{0}, done{0}, successes{0};
  std::mutex mutex;
  std::string first_error;
  char what[96];
  std::snprintf(what, sizeof what, "eval %s %s s=%d", task_name.c_str(), eval_method_name(cfg.method), horizon);
  std::unique_ptr<Progress> progress = cfg.progress ? std::make_unique<Progress>(what, cfg.episodes) : nullptr;
  auto worker = [&](BaselineTotals* out) {
    policy::FlowPolicy strong_pol, weak_pol;
    policy::FlowNet net;
    std::unique_ptr<SimTask> task = make_task(task_name);
    if (task) task->set_safety_filter(cfg.safety_filter);
    Error e = strong_pol.bind(pol.view);
    if (e == Error::kOk) e = net.bind(pol.view);
    if (e == Error::kOk && kind == BaselineKind::kBidFull) e = weak_pol.bind(weak.view);
    if (e != Error::kOk || !task) {
      std::lock_guard<std::mutex> lock(mutex);
      first_error = std::string("cannot bind the policy: ") + error_name(e);
      return;
    }
    BaselineSource source(&strong_pol, &net, &weak_pol);
    for (int i = next++; i < cfg.episodes; i = next++) {
      const std::uint64_t seed = episode_seed(cfg.seed, static_cast<std::uint64_t>(i));
      source.start(kind, horizon, cfg.delay, episode_seed(seed, 2));  // eval's policy stream
      task->reset(seed, cfg.stochasticity);
      int steps = 0;
      TaskStatus s;
      for (int t = 0; t < task->spec().episode_steps; ++t) {
        task->control_tick(source);
        task->advance();
        ++steps;
        s = task->status();
        if (s.success || s.failed) break;
      }
      out->steps += steps;
      out->add_safety(task->safety_counters());
      task->set_safety_filter(cfg.safety_filter);
      EvalEpisode ep;
      ep.index = i;
      ep.seed = seed;
      ep.success = s.success;
      ep.failure = s.success ? "" : (s.failed ? s.failure : "timeout");
      ep.steps = steps;
      out->episodes.push_back(ep);
      if (s.success) {
        ++out->successes;
        ++successes;
      } else {
        ++out->failures[s.failed ? s.failure : "timeout"];
        if (s.failed && !s.detail.empty()) ++out->failure_details[s.failure + ": " + s.detail];
      }
      const int d = ++done;
      if (progress) progress->update(d, "success " + std::to_string(successes.load()));
    }
    out->counters = source.counters();
  };
  const int jobs = std::max(1, std::min(cfg.jobs, cfg.episodes));
  std::vector<BaselineTotals> parts(static_cast<std::size_t>(jobs));
  std::vector<std::thread> threads;
  for (int j = 0; j < jobs; ++j) threads.emplace_back(worker, &parts[static_cast<std::size_t>(j)]);
  for (std::thread& t : threads) t.join();
  if (!first_error.empty()) {
    *error = first_error;
    return false;
  }
  BaselineTotals tot;
  for (const BaselineTotals& p : parts) {
    tot.episodes.insert(tot.episodes.end(), p.episodes.begin(), p.episodes.end());
    tot.add_safety(p.safety);
    tot.successes += p.successes;
    tot.steps += p.steps;
    for (const auto& f : p.failures) tot.failures[f.first] += f.second;
    for (const auto& f : p.failure_details) tot.failure_details[f.first] += f.second;
    tot.counters.ticks += p.counters.ticks;
    tot.counters.holds += p.counters.holds;
    tot.counters.requests += p.counters.requests;
    tot.counters.decisions += p.counters.decisions;
    tot.counters.switches += p.counters.switches;
    tot.counters.policy_ms += p.counters.policy_ms;
  }
  EvalResult& r = *result;
  r = EvalResult{};
  r.episodes = cfg.episodes;
  r.successes = tot.successes;
  r.ci = wilson95(tot.successes, cfg.episodes);
  r.mean_steps = static_cast<double>(tot.steps) / cfg.episodes;
  r.episode_results = tot.episodes;
  std::sort(r.episode_results.begin(), r.episode_results.end(),
            [](const EvalEpisode& a, const EvalEpisode& b) { return a.index < b.index; });
  r.safety = tot.safety;
  r.failures = tot.failures;
  r.failure_details = tot.failure_details;
  const double ticks = static_cast<double>(std::max<long>(1, tot.counters.ticks));
  // No dreams: coverage and predictor steps stay 0. The switch rate is adaptive chunking's
  // share of deliveries that replaced the queue.
  r.switch_rate = tot.counters.decisions ? static_cast<double>(tot.counters.switches) / static_cast<double>(tot.counters.decisions) : 0.0;
  r.hold_rate = static_cast<double>(tot.counters.holds) / ticks;
  r.policy_ms = tot.counters.requests ? tot.counters.policy_ms / static_cast<double>(tot.counters.requests) : 0.0;
  r.horizon = horizon;
  r.candidates = kind == BaselineKind::kBid || kind == BaselineKind::kBidFull ? policy::kBidSamples : 1;
  return true;
}

}  // namespace sim
}  // namespace dc
