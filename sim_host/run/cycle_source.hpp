// The DREAM-Chunk action source of `dreamchunk eval` (run/eval.cpp): the execution cycle
// fed by the flow policy, sampled at phase 0 on that tick's observation and handed to the
// cycle d ticks later (the policy server's latency). Shared with the fault-injection
// study (sim_host/faults, `dreamchunk faults`), which puts a BatchFaults between the
// policy and the cycle; without one (eval) every batch is handed over exactly as before.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "dreamchunk/capacity.hpp"
#include "dreamchunk/error.hpp"
#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/firmware/control_loop.hpp"
#include "dreamchunk/rng.hpp"
#include "dreamchunk/safety_filter.hpp"
#include "policy/flow_policy.hpp"
#include "run/eval.hpp"

namespace dc {
namespace sim {

// Host capacities: every task (Panda 7 joints, obs <= 32) and the paper-size models.
using EvalCaps = Capacity<32, 32, 8, 32, 768, 2048>;

namespace cycle_source_detail {
using Clock = std::chrono::steady_clock;
inline double us_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
}
}  // namespace cycle_source_detail

// What happens to the policy's batches on their way to the cycle (fault injection; none in
// eval). link_up() false: the request is not answered this tick (it stays outstanding and
// is sampled at the first tick the link is up again). on_batch() sees every sampled batch
// and may change its values and add ticks to its delivery.
class BatchFaults {
 public:
  virtual bool link_up() = 0;
  virtual void on_batch(float* chunks, int count, int* extra_delay_ticks) = 0;

 protected:
  ~BatchFaults() = default;
};

struct CycleTotals {
  std::vector<EvalEpisode> episodes;
  SafetyCounters safety;
  void add_safety(const SafetyCounters& c) {
    safety.commands += c.commands;
    safety.non_finite_actions += c.non_finite_actions;
    safety.position_clamped += c.position_clamped;
    safety.velocity_limited += c.velocity_limited;
    safety.acceleration_limited += c.acceleration_limited;
    safety.not_reached += c.not_reached;
    safety.braking_ticks += c.braking_ticks;
  }
  int successes = 0, steps = 0;
  std::map<std::string, int> failures;
  std::map<std::string, int> failure_details;  // "failure: detail", when the task gives one
  double coverage_sum = 0.0;
  long coverage_ticks = 0, switches = 0, late = 0, holds = 0, ticks = 0, predictor_steps = 0, cycles = 0, rejected = 0;
  double encode_us = 0.0, end_us = 0.0, policy_ms = 0.0;
  void add(const CycleTotals& o) {
    episodes.insert(episodes.end(), o.episodes.begin(), o.episodes.end());
    add_safety(o.safety);
    successes += o.successes;
    steps += o.steps;
    for (const auto& f : o.failures) failures[f.first] += f.second;
    for (const auto& f : o.failure_details) failure_details[f.first] += f.second;
    coverage_sum += o.coverage_sum;
    coverage_ticks += o.coverage_ticks;
    switches += o.switches;
    late += o.late;
    holds += o.holds;
    ticks += o.ticks;
    predictor_steps += o.predictor_steps;
    cycles += o.cycles;
    rejected += o.rejected;
    encode_us += o.encode_us;
    end_us += o.end_us;
    policy_ms += o.policy_ms;
  }
};

// The firmware's action source on a robot running DREAM-Chunk: the execution cycle, fed
// by the policy with a delay of d ticks.
template <class Model>
class CycleSource : public firmware::ActionSource {
 public:
  using Cycle = ExecutionCycle<EvalCaps, Model>;
  CycleSource(Model* model, policy::FlowPolicy* pol) : model_(model), policy_(pol), cycle_(std::make_unique<Cycle>()) {}

  Error start(const CycleConfig& c, std::uint64_t policy_seed) {
    config_ = c;
    rng_.reseed(policy_seed);
    pending_ = false;
    tick_ = 0;
    chunks_.assign(static_cast<std::size_t>(c.candidates * c.chunk_length * model_->action_dim()), 0.0f);
    return cycle_->configure(c, model_);
  }
  void set_batch_faults(BatchFaults* f) { faults_ = f; }

  bool act(const float* obs, int, float* action, int action_dim) override {
    using namespace cycle_source_detail;
    Clock::time_point t0 = Clock::now();
    cycle_->begin_tick(obs);
    totals_.encode_us += us_since(t0);
    if (cycle_->request_pending() && !pending_ && (faults_ == nullptr || faults_->link_up())) {
      const Clock::time_point p0 = Clock::now();
      policy_->sample(cycle_->request().obs, config_.candidates, rng_, chunks_.data());
      totals_.policy_ms += us_since(p0) / 1000.0;
      ++totals_.cycles;
      pending_ = true;
      int extra = 0;
      if (faults_ != nullptr) faults_->on_batch(chunks_.data(), static_cast<int>(chunks_.size()), &extra);
      due_ = tick_ + static_cast<std::uint32_t>(config_.inference_delay + extra);
      pending_cycle_ = cycle_->request().cycle;
    }
    if (pending_ && tick_ >= due_) {
      // A refused batch (non-finite chunks, ...) is counted by the cycle, which holds.
      cycle_->submit(pending_cycle_, chunks_.data(), static_cast<int>(chunks_.size()));
      pending_ = false;
      ++submitted_;
    }
    t0 = Clock::now();
    const TickTelemetry& t = cycle_->end_tick();
    totals_.end_us += us_since(t0);
    totals_.predictor_steps += t.predictor_steps;
    ++totals_.ticks;
    ++tick_;
    const float* a = cycle_->action();
    if (a == nullptr) return false;
    for (int i = 0; i < action_dim; ++i) action[i] = a[i];
    return true;
  }

  // Folds this episode's cycle counters into the totals.
  void finish_episode() {
    const CycleCounters& c = cycle_->counters();
    totals_.coverage_sum += c.coverage_sum;
    totals_.coverage_ticks += c.coverage_ticks;
    totals_.switches += c.switches;
    totals_.late += c.late_ticks;
    totals_.holds += c.hold_ticks;
    totals_.rejected += c.rejected_batches;
  }

  const Cycle& cycle() const { return *cycle_; }
  std::uint32_t submitted() const { return submitted_; }  // batches handed to the cycle (all episodes)
  CycleTotals totals_;

 private:
  Model* model_;
  policy::FlowPolicy* policy_;
  std::unique_ptr<Cycle> cycle_;
  CycleConfig config_;
  Pcg32 rng_;
  std::vector<float> chunks_;
  BatchFaults* faults_ = nullptr;
  bool pending_ = false;
  std::uint32_t due_ = 0, pending_cycle_ = 0, tick_ = 0;
  std::uint32_t submitted_ = 0;
};

}  // namespace sim
}  // namespace dc
