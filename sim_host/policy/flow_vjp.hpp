// The policy side of the baselines of SPEC section 3 (`dreamchunk eval --method rtc | bid |
// bid-full | adaptive`), on the same exported network the core's FlowPolicy runs
// (core/include/dreamchunk/flow_policy.hpp, model kind 3):
//   FlowNet          v(o, x, tau) = Linear(SiLU(RMSNorm(Linear(...)))) x 3 + Linear, with its
//                    analytic vector-Jacobian product (dv/dx)^T u, the gradient RTC's guidance
//                    needs (no libtorch at run time; docs/baselines.md);
//   RTC              soft-masking prefix weights W_i (start d, end H - s) and the guided Euler
//                    sampler (5 steps, beta 5) towards Y = the previous chunk shifted by s;
//   BID              backward coherence L_B = sum_i W_i ||A_i - Y_i|| over 16 samples, argmin,
//                    and the full variant with the forward contrast against a weak policy;
//   AC               adaptive chunking's rule: keep the queue while cos(Q_d, P_d) >= 0.97.
// All distances and cosines are taken in the policy's normalised action units (the space the
// flow integrates in: (a - mean) / std per dimension), so no joint or gripper dominates.
// Host code: std::vector scratch, sized once at bind.
#pragma once

#include <vector>

#include "dreamchunk/error.hpp"
#include "dreamchunk/layers.hpp"
#include "dreamchunk/model_format.hpp"
#include "dreamchunk/rng.hpp"
#include "policy/flow_policy.hpp"

namespace dc {
namespace policy {

// The exported velocity network, one row at a time, keeping what the backward pass needs.
class FlowNet {
 public:
  // The tensors FlowPolicy binds (same file, same pointers): three hidden layers with their
  // RMSNorm gains, the output layer, the normalisation statistics.
  Error bind(const ModelView& v);
  bool bound() const { return bound_; }
  int obs_dim() const { return obs_; }
  int action_dim() const { return act_; }
  int chunk_length() const { return chunk_; }
  int chunk_values() const { return chunk_ * act_; }
  int relative_dims() const { return relative_; }

  // v = v(obs_norm, x, tau) for one chunk x (chunk x action, normalised units).
  void forward(const float* obs_norm, const float* x, float tau, float* v);
  // out = (dv/dx)^T u at the point of the last forward() (u and out: chunk x action).
  void vjp_x(const float* u, float* out);

  void normalise_obs(const float* obs, float* out) const;
  // Actions <-> normalised units; obs gives the joints of the relative dimensions.
  void normalise_chunk(const float* chunk, const float* obs, float* x) const;
  void denormalise_chunk(const float* x, const float* obs, float* chunk) const;

 private:
  struct Layer {
    DenseLayer dense;
    std::vector<float> pre;   // a = W x + b
    std::vector<float> norm;  // n = g * a / rms(a), the SiLU's input
    std::vector<float> out;   // h = SiLU(n)
    float inv_rms = 0.0f;
  };
  DenseLayer out_layer_;
  Layer hidden_[3];
  std::vector<float> in_, grad_h_, grad_a_;
  const float* obs_mean_ = nullptr;
  const float* obs_std_ = nullptr;
  const float* act_mean_ = nullptr;
  const float* act_std_ = nullptr;
  float rms_eps_ = 1e-6f;
  int obs_ = 0, act_ = 0, chunk_ = 0, tf_ = 0, hidden_width_ = 0, relative_ = 0;
  bool bound_ = false;
};

// ---- RTC (real-time chunking, soft masking) ----------------------------------------------

// W_i over a chunk of H: 1 for i < d, c_i (e^{c_i} - 1) / (e - 1) with c_i = (H-s-i)/(H-s-d+1)
// for d <= i < H-s, 0 for i >= H-s. The end takes precedence: if H - s < d the start is pushed
// down to H - s (s = H: every weight 0, nothing of the previous chunk is left to match).
void rtc_prefix_weights(int chunk, int delay, int horizon, float* w);
// min(beta, ((1 - tau) / tau) (tau^2 + (1 - tau)^2) / (1 - tau)^2); beta at tau = 0.
float rtc_guidance_weight(float tau, float beta);
// Y = prev shifted by s: Y_i = prev[min(i + s, H - 1)] (its tail is weighted 0).
void shift_chunk(const float* prev, int chunk, int action_dim, int horizon, float* y);

constexpr float kRtcBeta = 5.0f;

// One chunk by guided Euler sampling: x ~ N(0, I) from rng, then for tau = k / 5,
//   x1 = x + (1 - tau) v;  g = (d x1 / d x)^T [(Y - x1) * W];  v += w(tau) g;  x += v / 5,
// with y and w in normalised units (y: chunk x action, w: chunk). out in actions.
void rtc_sample(FlowNet& net, const float* obs, const float* y, const float* w, float beta, Pcg32& rng, float* out);

// ---- BID (bidirectional decoding) ----------------------------------------------------------

constexpr int kBidSamples = 16;

// sum_i w_i ||a_i - y_i||_2 over the chunk's steps (a, y: chunk x action).
float bid_backward_loss(const float* a, const float* y, const float* w, int chunk, int action_dim);
// Mean over steps of ||a_i - b_i||_2: the chunk distance of the forward contrast.
float chunk_distance(const float* a, const float* b, int chunk, int action_dim);
// The forward contrast of candidate n: mean distance to its k nearest other strong samples
// minus mean distance to its k nearest weak samples (k = n_samples / 3), as BID's
// positive / negative sets.
float bid_forward_loss(const float* strong, int n_strong, int n, const float* weak, int n_weak, int chunk, int action_dim);
// The index of the chosen sample among n (chunk x action each, normalised units):
// argmin L_B (first index on ties); with weak samples, argmin L_B / sum(w) + L_F (both are
// then mean per-step distances). losses (n) receives the minimised value when not null.
int bid_select(const float* samples, int n, const float* y, const float* w, int chunk, int action_dim,
               const float* weak, int n_weak, float* losses);

// ---- AC (adaptive chunking) ----------------------------------------------------------------

constexpr float kAcThreshold = 0.97f;
// cos(a, b); 1 when both are zero, 0 when only one is.
float cosine_similarity(const float* a, const float* b, int dim);
// Keep the queue when cos(q_d, p_d) >= threshold, else switch to the fresh chunk.
bool ac_keep_queue(const float* q_d, const float* p_d, int action_dim, float threshold = kAcThreshold);

}  // namespace policy
}  // namespace dc
