// The baselines of SPEC section 3 as the firmware's action source (`dreamchunk eval --method
// rtc | bid | bid-full | adaptive`, and naive when d >= s, which the core's cycle refuses):
// the naive asynchronous chunk queue, with each method's chunk producer and switching rule.
//
// Timing, the same as the execution cycle's with N = 1 (docs/execution-cycle.md): every s
// ticks the policy is sampled on that tick's observation; the chunk is usable d ticks later
// and from then on the tick executes its index (tick - tick of its observation), clamped at
// H - 1; before the first chunk the tick holds. With d >= s several requests are in flight
// and each is delivered in order (s = d = 1: every chunk is used once, at index 1).
//   naive     the chunk as sampled, replacing the queue on delivery;
//   rtc       guided sampling towards Y = the previous chunk shifted by s, W with start d and
//             end H - s, beta 5 (policy/flow_vjp.hpp); first chunk unguided;
//   bid       16 samples, the one with the least backward loss L_B against the same Y and W;
//   bid-full  the same plus the forward contrast against 16 samples of a weak policy;
//   adaptive  s = 1: a fresh chunk P every tick; on its delivery the queue Q is kept if
//             cos(Q at this tick, P_d) >= 0.97, else replaced by P (also when Q ran out).
#pragma once

#include <cstdint>
#include <deque>
#include <vector>

#include "dreamchunk/firmware/control_loop.hpp"
#include "dreamchunk/rng.hpp"
#include "policy/flow_policy.hpp"
#include "policy/flow_vjp.hpp"

namespace dc {
namespace sim {

enum class BaselineKind { kNaive, kRtc, kBid, kBidFull, kAdaptive };

struct BaselineCounters {
  long ticks = 0;
  long holds = 0;     // ticks without a chunk yet
  long requests = 0;  // policy samplings (one chunk for naive / rtc / adaptive, 16 (+16) for BID)
  long decisions = 0; // adaptive: deliveries against a queue
  long switches = 0;  // adaptive: deliveries that replaced the queue
  double policy_ms = 0.0;
};

class BaselineSource : public firmware::ActionSource {
 public:
  // pol and net bind the same policy file; weak (bid-full only) the early checkpoint.
  BaselineSource(policy::FlowPolicy* pol, policy::FlowNet* net, policy::FlowPolicy* weak)
      : pol_(pol), net_(net), weak_(weak) {}

  // horizon s >= 1, delay d >= 0 (any, d >= s included).
  void start(BaselineKind kind, int horizon, int delay, std::uint64_t policy_seed);
  bool act(const float* obs, int obs_dim, float* action, int action_dim) override;

  const BaselineCounters& counters() const { return counters_; }
  // The chunk executing now (null while holding) and the tick of its observation.
  const float* current_chunk() const { return has_current_ ? current_.data() : nullptr; }
  std::uint32_t current_origin() const { return current_origin_; }

 private:
  struct Pending {
    std::uint32_t origin = 0;
    std::vector<float> chunk;
  };
  void produce(const float* obs, std::vector<float>* chunk);
  // Y (previous chunk shifted by s) and W in normalised units; false on the first request.
  bool prefix_target(const float* obs);

  policy::FlowPolicy* pol_;
  policy::FlowNet* net_;
  policy::FlowPolicy* weak_;
  BaselineKind kind_ = BaselineKind::kNaive;
  int horizon_ = 1, delay_ = 0;
  Pcg32 rng_;
  std::deque<Pending> pending_;
  std::vector<float> current_, prev_, y_, w_, samples_, weak_samples_, norm_samples_, norm_weak_;
  std::uint32_t current_origin_ = 0, tick_ = 0;
  bool has_current_ = false, has_prev_ = false;
  BaselineCounters counters_;
};

}  // namespace sim
}  // namespace dc
