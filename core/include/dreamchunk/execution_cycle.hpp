// The DREAM-Chunk execution cycle (paper Algorithm 1; SPEC section 1 convention).
//
// Convention (the reference implementation's): a replanning cycle lasts s ticks,
// phases 0 .. s-1. At phase 0 the tick encodes o_c, stores z_c = e(o_c) as P[.][0] of
// the back pool and publishes a BatchRequest. The N chunks for it may be submitted at
// any time; they are used from phase d on (d = inference delay): at the first tick with
// phase >= d whose back pool has its chunks and its dreams up to the current phase,
// back and front swap. Until then the front pool, the previous cycle's, keeps being
// used with its own phase continuing (index = tick - origin, clamped to H - 1). Every
// tick encodes the real observation and matches it only against the dreams of the
// front pool's current phase. With d = 0 and a batch submitted between begin_tick()
// and end_tick(), the first action of a cycle is A[0][0] (all P[n][0] are equal).
//
// Rollout cost is bounded per tick: dreams are advanced just in time, at most
// B = max_rollout_columns_per_tick phases of N predictor evaluations per tick
// (default max(d, 1): the d phases a batch needs when it arrives at phase d, then one
// per tick). A batch that cannot be caught up within B waits and is counted as late.
// Worst-case tick = encode + B * N predictor steps + N distance evaluations.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <type_traits>

#include "dreamchunk/candidate_pool.hpp"
#include "dreamchunk/error.hpp"
#include "dreamchunk/latent_matcher.hpp"
#include "dreamchunk/rng.hpp"

namespace dc {

struct CycleConfig {
  int candidates = 1;          // N (1 = naive asynchronous open-loop execution)
  int chunk_length = 8;        // H, actions per candidate chunk
  int execution_horizon = 8;   // s, ticks per replanning cycle, 1 <= s <= H
  int inference_delay = 0;     // d, 0 <= d < s
  int max_rollout_columns_per_tick = 0;  // B; 0 selects max(d, 1); B = H builds a pool at once
  Selection selection = Selection::kNearestL2;
  std::uint64_t seed = 0;      // Random Switch generator
};

// Per-tick telemetry (the hot path's only output besides the action).
struct TickTelemetry {
  std::uint32_t tick = 0;
  std::uint32_t cycle = 0;        // current replanning cycle
  std::uint16_t phase = 0;        // k in 0 .. s-1
  std::uint16_t pool_index = 0;   // phase index used in the front pool (tick - origin, clamped)
  std::int16_t chosen = -1;       // n*, -1 while holding (no pool yet)
  std::uint16_t predictor_steps = 0;  // candidate predictor evaluations this tick
  float nearest_distance = 0.0f;  // coverage: min_n ||z - P[n][k]||
  float chosen_distance = 0.0f;
  bool switched = false;  // n* changed within the same pool since the last tick
  bool swapped = false;   // the back pool became the front pool this tick
  bool late = false;      // phase >= d but this cycle's batch is not in use
  bool action_valid = false;
  Error status = Error::kOk;
};

struct CycleCounters {
  std::uint32_t ticks = 0;
  std::uint32_t cycles = 0;
  std::uint32_t swaps = 0;
  std::uint32_t switches = 0;
  std::uint32_t late_ticks = 0;
  std::uint32_t hold_ticks = 0;
  std::uint32_t dropped_batches = 0;   // submitted but replaced before use
  std::uint32_t expired_requests = 0;  // never answered within their cycle
  std::uint32_t rejected_batches = 0;  // stale, wrong shape or non-finite
  std::uint32_t non_finite_observations = 0;
  std::uint32_t max_predictor_steps = 0;
  double coverage_sum = 0.0;  // sum of nearest_distance over matched ticks
  std::uint32_t coverage_ticks = 0;
};

template <class Caps>
struct BatchRequest {
  std::uint32_t cycle = 0;
  std::uint32_t tick = 0;
  int obs_dim = 0;
  float obs[Caps::kMaxObs] = {};  // o_c, copied: valid until the next request
};

template <class Caps, class Model>
class ExecutionCycle {
 public:
  using Latent = typename ModelLatent<Model>::type;
  using Pool = CandidatePool<Caps, Latent>;

  Error configure(const CycleConfig& c, Model* model) {
    configured_ = false;
    if (model == nullptr || !model->bound()) return Error::kNotConfigured;
    const int b = c.max_rollout_columns_per_tick == 0
                      ? (c.inference_delay > 1 ? c.inference_delay : 1)
                      : c.max_rollout_columns_per_tick;
    const bool ok = c.candidates >= 1 && c.candidates <= Caps::kMaxCandidates &&
                    c.chunk_length >= 1 && c.chunk_length <= Caps::kMaxChunk &&
                    c.execution_horizon >= 1 && c.execution_horizon <= c.chunk_length &&
                    c.inference_delay >= 0 && c.inference_delay < c.execution_horizon &&
                    b >= c.inference_delay && b >= 1 && b <= c.chunk_length;
    if (!ok) return Error::kBadConfig;
    if (c.candidates * b > 0xFFFF) return Error::kBadConfig;
    config_ = c;
    config_.max_rollout_columns_per_tick = b;
    model_ = model;
    rng_.reseed(c.seed);
    pools_[0].reset(0, 0);
    pools_[1].reset(0, 0);
    front_ = 0;
    tick_ = 0;
    phase_ = 0;
    cycle_ = 0;
    last_chosen_ = -1;
    request_pending_ = false;
    obs_ok_ = false;
    counters_ = CycleCounters{};
    configured_ = true;
    return Error::kOk;
  }

  const CycleConfig& config() const { return config_; }
  const CycleCounters& counters() const { return counters_; }
  const Pool& front() const { return pools_[front_]; }
  const Pool& back() const { return pools_[front_ ^ 1]; }

  // Worst-case predictor evaluations in one tick: B * N.
  int worst_case_predictor_steps() const {
    return config_.max_rollout_columns_per_tick * config_.candidates;
  }

  // First half of a tick: encode the observation; at phase 0 start a cycle and publish
  // its request. A synchronous producer may submit() before end_tick().
  Error begin_tick(const float* obs) {
    if (!configured_) return Error::kNotConfigured;
    telemetry_ = TickTelemetry{};
    telemetry_.tick = tick_;
    telemetry_.phase = static_cast<std::uint16_t>(phase_);
    obs_ok_ = true;
    for (int i = 0; i < model_->obs_dim(); ++i) obs_ok_ = obs_ok_ && std::isfinite(obs[i]);
    if (obs_ok_) {
      model_->encode(obs, z_);
    } else {
      telemetry_.status = Error::kNonFiniteObservation;
      ++counters_.non_finite_observations;
    }
    if (phase_ == 0) start_cycle(obs);
    telemetry_.cycle = cycle_;
    return telemetry_.status;
  }

  bool request_pending() const { return request_pending_; }
  const BatchRequest<Caps>& request() const { return request_; }

  // Hands over the N chunks for `cycle`: candidates x chunk_length x action_dim floats,
  // dense, candidate-major. Rejects stale, mis-shaped and non-finite batches (counted);
  // a rejected batch leaves the pools untouched.
  Error submit(std::uint32_t cycle, const float* chunks, int count) {
    if (!configured_) return Error::kNotConfigured;
    const int n = config_.candidates, h = config_.chunk_length, a = model_->action_dim();
    Error e = Error::kOk;
    if (!request_pending_ || cycle != request_.cycle) {
      e = Error::kStaleBatch;
    } else if (chunks == nullptr || count != n * h * a) {
      e = Error::kBadBatchShape;
    } else {
      for (int i = 0; i < count; ++i)
        if (!std::isfinite(chunks[i])) e = Error::kNonFiniteAction;
    }
    if (e != Error::kOk) {
      ++counters_.rejected_batches;
      return e;
    }
    Pool& back = pools_[front_ ^ 1];
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < h; ++k)
        std::memcpy(back.action(j, k), chunks + (j * h + k) * a, sizeof(float) * a);
    back.has_chunks = true;
    request_pending_ = false;
    return Error::kOk;
  }

  // Second half of a tick: advance dreams within the budget, swap pools at the defined
  // phase, match, and select the action. action() is valid until the next tick.
  const TickTelemetry& end_tick() {
    if (!configured_) {
      telemetry_ = TickTelemetry{};
      telemetry_.status = Error::kNotConfigured;
      return telemetry_;
    }
    const int n = config_.candidates, h = config_.chunk_length;
    int budget = config_.max_rollout_columns_per_tick;
    int columns = 0;
    Pool* back = &pools_[front_ ^ 1];
    Pool* front = &pools_[front_];
    const bool back_due = back->has_chunks && back->cycle == cycle_ &&
                          phase_ >= config_.inference_delay && back->columns_built >= 1;
    const int back_need = phase_ + 1 - back->columns_built;
    if (back_due && back_need <= budget) {
      // The dreams up to this phase first, then look ahead with what is left of the
      // budget: with B = H the whole pool is built in the tick it is swapped in.
      columns += advance_rollout(*back, *model_, n, h, phase_ + 1, budget);
      columns += advance_rollout(*back, *model_, n, h, h, budget - columns);
      swap_pools();
      back = &pools_[front_ ^ 1];
      front = &pools_[front_];
      telemetry_.swapped = true;
    } else {
      // The front pool's current phase is owed to this tick; what is left goes to a
      // pending batch, so it is ready (or catches up) by its phase.
      if (front->active) columns += advance_rollout(*front, *model_, n, h, front_index() + 1, budget);
      if (back->has_chunks && back->cycle == cycle_)
        columns += advance_rollout(*back, *model_, n, h, h, budget - columns);
    }
    telemetry_.predictor_steps = static_cast<std::uint16_t>(columns * n);
    if (telemetry_.predictor_steps > counters_.max_predictor_steps)
      counters_.max_predictor_steps = telemetry_.predictor_steps;

    action_ = nullptr;
    if (front->active) {
      const int k = front_index();
      telemetry_.pool_index = static_cast<std::uint16_t>(k);
      int chosen = telemetry_.swapped || last_chosen_ < 0 ? 0 : last_chosen_;
      if (obs_ok_) {
        const MatchResult m = match_latent(z_, front->phase(k), Pool::kZ, n, model_->latent_dim(),
                                           config_.selection, rng_);
        chosen = m.chosen;
        telemetry_.nearest_distance = m.nearest_distance * distance_unit();
        telemetry_.chosen_distance = m.chosen_distance * distance_unit();
        counters_.coverage_sum += telemetry_.nearest_distance;
        ++counters_.coverage_ticks;
      }
      // A non-finite observation cannot be matched: keep the last choice (open loop).
      telemetry_.switched = !telemetry_.swapped && last_chosen_ >= 0 && chosen != last_chosen_;
      if (telemetry_.switched) ++counters_.switches;
      telemetry_.chosen = static_cast<std::int16_t>(chosen);
      telemetry_.action_valid = true;
      last_chosen_ = chosen;
      action_ = front->action(chosen, k);
    } else {
      ++counters_.hold_ticks;
    }
    telemetry_.late = phase_ >= config_.inference_delay && !(front->active && front->cycle == cycle_);
    if (telemetry_.late) ++counters_.late_ticks;

    ++counters_.ticks;
    ++tick_;
    if (++phase_ == config_.execution_horizon) phase_ = 0;
    return telemetry_;
  }

  const TickTelemetry& tick(const float* obs) {
    begin_tick(obs);
    return end_tick();
  }

  // The selected action (action_dim floats), or nullptr: hold position.
  const float* action() const { return action_; }
  const TickTelemetry& telemetry() const { return telemetry_; }
  // Latent of the last encoded observation.
  const Latent* observation_latent() const { return z_; }

 private:
  // Matching runs in the latent's own units; an int8 latent's distances are reported
  // (telemetry, coverage) in the model's real units.
  float distance_unit() const {
    if constexpr (std::is_same<Latent, float>::value) {
      return 1.0f;
    } else {
      return model_->latent_scale();
    }
  }

  void start_cycle(const float* obs) {
    ++cycle_;
    ++counters_.cycles;
    Pool& back = pools_[front_ ^ 1];
    if (back.has_chunks && !back.active) ++counters_.dropped_batches;
    if (request_pending_) ++counters_.expired_requests;
    back.reset(cycle_, tick_);
    request_pending_ = false;
    if (!obs_ok_) return;  // no request from an observation that cannot be trusted
    std::memcpy(back.phase(0), z_, sizeof(Latent) * model_->latent_dim());
    for (int j = 1; j < config_.candidates; ++j)
      std::memcpy(back.phase(0) + j * Pool::kZ, z_, sizeof(Latent) * model_->latent_dim());
    back.columns_built = 1;
    request_.cycle = cycle_;
    request_.tick = tick_;
    request_.obs_dim = model_->obs_dim();
    std::memcpy(request_.obs, obs, sizeof(float) * model_->obs_dim());
    request_pending_ = true;
  }

  void swap_pools() {
    front_ ^= 1;
    pools_[front_].active = true;
    ++counters_.swaps;
  }

  int front_index() const {
    const Pool& f = pools_[front_];
    const auto k = static_cast<int>(tick_ - f.origin_tick);
    return k < config_.chunk_length ? k : config_.chunk_length - 1;
  }

  Pool pools_[2];
  Model* model_ = nullptr;
  CycleConfig config_;
  CycleCounters counters_;
  TickTelemetry telemetry_;
  BatchRequest<Caps> request_;
  Pcg32 rng_;
  const float* action_ = nullptr;
  alignas(64) Latent z_[Caps::kMaxLatent] = {};
  std::uint32_t tick_ = 0;
  std::uint32_t cycle_ = 0;
  int front_ = 0;
  int phase_ = 0;
  int last_chosen_ = -1;
  bool request_pending_ = false;
  bool obs_ok_ = false;
  bool configured_ = false;
};

}  // namespace dc
