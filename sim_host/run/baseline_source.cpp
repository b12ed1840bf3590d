#include "run/baseline_source.hpp"

#include <algorithm>
#include <chrono>

namespace dc {
namespace sim {

void BaselineSource::start(BaselineKind kind, int horizon, int delay, std::uint64_t policy_seed) {
  kind_ = kind;
  horizon_ = kind == BaselineKind::kAdaptive ? 1 : std::max(1, horizon);
  delay_ = std::max(0, delay);
  rng_.reseed(policy_seed);
  pending_.clear();
  has_current_ = has_prev_ = false;
  tick_ = 0;
  current_origin_ = 0;
  const auto cv = static_cast<std::size_t>(net_->chunk_values());
  current_.assign(cv, 0.0f);
  prev_.assign(cv, 0.0f);
  y_.assign(cv, 0.0f);
  w_.assign(static_cast<std::size_t>(net_->chunk_length()), 0.0f);
}

bool BaselineSource::prefix_target(const float* obs) {
  if (!has_prev_) return false;
  const int h = net_->chunk_length(), a = net_->action_dim();
  policy::rtc_prefix_weights(h, delay_, horizon_, w_.data());
  float sum = 0.0f;
  for (float x : w_) sum += x;
  if (sum == 0.0f) return false;
  std::vector<float> shifted(prev_.size());
  policy::shift_chunk(prev_.data(), h, a, horizon_, shifted.data());
  net_->normalise_chunk(shifted.data(), obs, y_.data());
  return true;
}

void BaselineSource::produce(const float* obs, std::vector<float>* chunk) {
  const int cv = net_->chunk_values(), h = net_->chunk_length(), a = net_->action_dim();
  switch (kind_) {
    case BaselineKind::kNaive:
    case BaselineKind::kAdaptive:
      pol_->sample(obs, 1, rng_, chunk->data());
      break;
    case BaselineKind::kRtc:
      // Without an overlap (first chunk, or s = H: every W_i = 0) the guidance is zero: the
      // plain sampler, so the chunk is naive's to the bit.
      if (prefix_target(obs)) policy::rtc_sample(*net_, obs, y_.data(), w_.data(), policy::kRtcBeta, rng_, chunk->data());
      else pol_->sample(obs, 1, rng_, chunk->data());
      break;
    case BaselineKind::kBid:
    case BaselineKind::kBidFull: {
      const int n = policy::kBidSamples;
      samples_.resize(static_cast<std::size_t>(n * cv));
      norm_samples_.resize(samples_.size());
      pol_->sample(obs, n, rng_, samples_.data());
      for (int c = 0; c < n; ++c) net_->normalise_chunk(samples_.data() + c * cv, obs, norm_samples_.data() + c * cv);
      if (!prefix_target(obs)) {
        std::fill(w_.begin(), w_.end(), 0.0f);  // L_B = 0 for all: the first sample, or the contrast alone
        std::fill(y_.begin(), y_.end(), 0.0f);
      }
      const float* weak = nullptr;
      if (kind_ == BaselineKind::kBidFull) {
        weak_samples_.resize(samples_.size());
        norm_weak_.resize(samples_.size());
        weak_->sample(obs, n, rng_, weak_samples_.data());
        for (int c = 0; c < n; ++c) net_->normalise_chunk(weak_samples_.data() + c * cv, obs, norm_weak_.data() + c * cv);
        weak = norm_weak_.data();
      }
      const int pick = policy::bid_select(norm_samples_.data(), n, y_.data(), w_.data(), h, a, weak, weak ? n : 0, nullptr);
      std::copy(samples_.begin() + pick * cv, samples_.begin() + (pick + 1) * cv, chunk->begin());
      break;
    }
  }
  prev_ = *chunk;
  has_prev_ = true;
}

bool BaselineSource::act(const float* obs, int, float* action, int action_dim) {
  const int h = net_->chunk_length(), a = net_->action_dim();
  if (tick_ % static_cast<std::uint32_t>(horizon_) == 0) {
    const auto t0 = std::chrono::steady_clock::now();
    Pending p;
    p.origin = tick_;
    p.chunk.assign(static_cast<std::size_t>(net_->chunk_values()), 0.0f);
    produce(obs, &p.chunk);
    counters_.policy_ms += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    ++counters_.requests;
    pending_.push_back(std::move(p));
  }
  while (!pending_.empty() && pending_.front().origin + static_cast<std::uint32_t>(delay_) <= tick_) {
    Pending& p = pending_.front();
    bool replace = true;
    if (kind_ == BaselineKind::kAdaptive && has_current_) {
      // Q's action at this tick against P's (P_d: this tick is d after P's observation).
      const std::uint32_t age = tick_ - current_origin_;
      if (age < static_cast<std::uint32_t>(h)) {
        std::vector<float> q(static_cast<std::size_t>(h * a)), pn(q.size());
        net_->normalise_chunk(current_.data(), obs, q.data());
        net_->normalise_chunk(p.chunk.data(), obs, pn.data());
        const int pd = std::min(delay_, h - 1);
        replace = !policy::ac_keep_queue(q.data() + age * static_cast<std::uint32_t>(a), pn.data() + pd * a, a);
      }
      ++counters_.decisions;
      if (replace) ++counters_.switches;
    }
    if (replace) {
      current_.swap(p.chunk);
      current_origin_ = p.origin;
      has_current_ = true;
    }
    pending_.pop_front();
  }
  ++counters_.ticks;
  const std::uint32_t t = tick_++;
  if (!has_current_) {
    ++counters_.holds;
    return false;
  }
  const int k = static_cast<int>(std::min<std::uint32_t>(t - current_origin_, static_cast<std::uint32_t>(h - 1)));
  for (int i = 0; i < action_dim && i < a; ++i) action[i] = current_[static_cast<std::size_t>(k * a + i)];
  return true;
}

}  // namespace sim
}  // namespace dc
