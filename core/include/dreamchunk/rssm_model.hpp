// RSSM world model (R2-Dreamer style), float inference as SPEC section 2.
//
// State s = [h; z]: h the deterministic state (deter floats), z the stochastic state
// as one-hot categoricals (cats x classes floats). Dreams use the prior's mode, so a
// rollout is deterministic; an observation is encoded as the posterior mode from a
// zero deterministic state, [0; onehot(argmax q(z | h = 0, embed(o)))], and matching
// compares the whole [h; z]. Unimix (1% uniform) never changes an argmax, so the mode
// needs no probabilities at all.
//
// Block GRU (DreamerV3 / R2-Dreamer):
//   x = [SiLU(RMSNorm(W_h h)); SiLU(RMSNorm(W_z z)); SiLU(RMSNorm(W_a a/max(|a|,1)))]
//   for block g: y_g = BlockLinear_g([x; h_g]);  y = SiLU(RMSNorm(y))  (norm over all of y)
//   for block g: (r, c, u)_g = GateLinear_g(y_g)  (3 x block width, split in this order)
//   r = sigmoid(r); c = tanh(r * c); u = sigmoid(u - 1); h' = u * c + (1 - u) * h
// then z' = onehot(argmax prior(h')), prior = 2 hidden layers + Linear to the logits.
#pragma once

#include <cmath>
#include <cstring>

#include "dreamchunk/layers.hpp"

namespace dc {

template <class Caps>
class RssmModel {
 public:
  static constexpr ModelKind kKind = ModelKind::kRssm;

  Error bind(const ModelView& v) {
    bound_ = false;  // a failed (re)bind leaves the model unbound, never half-bound
    if (v.kind != kKind) return Error::kWrongModelKind;
    const ModelDims& d = v.dims;
    obs_ = static_cast<int>(d[kDimObs]);
    act_ = static_cast<int>(d[kDimAction]);
    hidden_ = static_cast<int>(d[kDimHidden]);
    embed_ = static_cast<int>(d[kDimEmbed]);
    deter_ = static_cast<int>(d[kDimDeter]);
    cats_ = static_cast<int>(d[kDimStochCats]);
    classes_ = static_cast<int>(d[kDimStochClasses]);
    blocks_ = static_cast<int>(d[kDimBlocks]);
    stoch_ = cats_ * classes_;
    block_ = deter_ / blocks_;
    int width = max_of(3 * hidden_, max_of(3 * deter_, max_of(deter_ + embed_, stoch_)));
    width = max_of(width, act_);
    if (obs_ > Caps::kMaxObs || act_ > Caps::kMaxAction || deter_ + stoch_ > Caps::kMaxLatent ||
        width > Caps::kMaxWidth)
      return Error::kOverCapacity;
    const bool ok = enc0_.bind(v, TensorId::kEncW0, true) && enc1_.bind(v, TensorId::kEncW1, false) &&
                    embed_ln_.bind(v, TensorId::kEmbedLnScale) &&
                    in_h_.bind(v, TensorId::kInHW, true) && in_z_.bind(v, TensorId::kInZW, true) &&
                    in_a_.bind(v, TensorId::kInAW, true) && block_w_.bind(v, TensorId::kBlockW, true) &&
                    gate_w_.bind(v, TensorId::kGateW, false) &&
                    prior0_.bind(v, TensorId::kPriorW0, true) && prior1_.bind(v, TensorId::kPriorW1, true) &&
                    prior2_.bind(v, TensorId::kPriorW2, false) &&
                    post0_.bind(v, TensorId::kPostW0, true) && post1_.bind(v, TensorId::kPostW1, false);
    if (!ok) return Error::kBadLayerTable;
    rms_eps_ = v.rms_eps;
    ln_eps_ = v.ln_eps;
    bound_ = true;
    return Error::kOk;
  }

  bool bound() const { return bound_; }
  int obs_dim() const { return obs_; }
  int action_dim() const { return act_; }
  int latent_dim() const { return deter_ + stoch_; }
  int deter_dim() const { return deter_; }
  int stoch_dim() const { return stoch_; }

  // [0; onehot(argmax posterior(h = 0, embed(o)))].
  void encode(const float* obs, float* s) {
    enc0_.apply_norm_silu(obs, obs_, 1, a_, kW, rms_eps_);
    std::memset(b_, 0, sizeof(float) * deter_);
    enc1_.apply(a_, kW, 1, b_ + deter_, kW);
    kernels::layer_norm(b_ + deter_, kW, 1, embed_, embed_ln_.scale, embed_ln_.bias, ln_eps_);
    post0_.apply_norm_silu(b_, kW, 1, a_, kW, rms_eps_);
    post1_.apply(a_, kW, 1, b_, kW);
    std::memset(s, 0, sizeof(float) * deter_);
    one_hot_mode(b_, s + deter_);
  }

  // s_next[r] = [h'; onehot(argmax prior(h'))] for r < n candidates.
  void predict(int n, const float* s, int lds, const float* a, int lda, float* s_next, int ldn) {
    // Action scaled by max(|a|, 1) per component (DreamerV3), into c_.
    for (int r = 0; r < n; ++r) {
      for (int i = 0; i < act_; ++i) {
        const float x = a[static_cast<long>(r) * lda + i];
        const float m = std::fabs(x) > 1.0f ? std::fabs(x) : 1.0f;
        c_[r * kW + i] = x / m;
      }
    }
    in_h_.apply_norm_silu(s, lds, n, a_, kW, rms_eps_);
    in_z_.apply_norm_silu(s + deter_, lds, n, a_ + hidden_, kW, rms_eps_);
    in_a_.apply_norm_silu(c_, kW, n, a_ + 2 * hidden_, kW, rms_eps_);
    // Hidden BlockLinear: block g sees [x; h_g] and writes its block_ outputs.
    const int ld_block = 3 * hidden_ + block_;
    for (int g = 0; g < blocks_; ++g) {
      const float* w = block_w_.w + static_cast<long>(g) * block_ * ld_block;
      kernels::linear(w, block_w_.b + g * block_, block_, 3 * hidden_, ld_block, a_, kW, n,
                      b_ + g * block_, kW);
      kernels::linear_acc(w + 3 * hidden_, block_, block_, ld_block, s + g * block_, lds, n,
                          b_ + g * block_, kW);
    }
    kernels::rms_norm(b_, kW, n, deter_, block_w_.norm, rms_eps_);
    kernels::silu(b_, kW, n, deter_);
    // Gate BlockLinear: block g maps its block_ features to (r, c, u).
    for (int g = 0; g < blocks_; ++g) {
      kernels::linear(gate_w_.w + static_cast<long>(g) * 3 * block_ * block_, gate_w_.b + g * 3 * block_,
                      3 * block_, block_, block_, b_ + g * block_, kW, n, c_ + g * 3 * block_, kW);
    }
    for (int r = 0; r < n; ++r) {
      const float* h = s + static_cast<long>(r) * lds;
      float* h_next = s_next + static_cast<long>(r) * ldn;
      const float* gates = c_ + r * kW;
      for (int g = 0; g < blocks_; ++g) {
        for (int j = 0; j < block_; ++j) {
          const int i = g * block_ + j;
          const float reset = sigmoid(gates[g * 3 * block_ + j]);
          const float cand = std::tanh(reset * gates[g * 3 * block_ + block_ + j]);
          const float update = sigmoid(gates[g * 3 * block_ + 2 * block_ + j] - 1.0f);
          h_next[i] = update * cand + (1.0f - update) * h[i];
        }
      }
    }
    prior0_.apply_norm_silu(s_next, ldn, n, a_, kW, rms_eps_);
    prior1_.apply_norm_silu(a_, kW, n, b_, kW, rms_eps_);
    prior2_.apply(b_, kW, n, a_, kW);
    for (int r = 0; r < n; ++r) one_hot_mode(a_ + r * kW, s_next + static_cast<long>(r) * ldn + deter_);
  }

 private:
  static constexpr int kW = Caps::kMaxWidth;
  static constexpr int kN = Caps::kMaxCandidates;

  static float sigmoid(float x) { return 1.0f / (1.0f + std::exp(-x)); }

  // One-hot argmax per categorical; ties go to the lowest class.
  void one_hot_mode(const float* logits, float* z) const {
    for (int c = 0; c < cats_; ++c) {
      const float* l = logits + c * classes_;
      int best = 0;
      for (int k = 1; k < classes_; ++k)
        if (l[k] > l[best]) best = k;
      for (int k = 0; k < classes_; ++k) z[c * classes_ + k] = k == best ? 1.0f : 0.0f;
    }
  }

  DenseLayer enc0_, enc1_, in_h_, in_z_, in_a_, block_w_, gate_w_, prior0_, prior1_, prior2_, post0_, post1_;
  LayerNormParams embed_ln_;
  float rms_eps_ = 0.0f;  // set by bind(); all-zero defaults keep static objects in .bss
  float ln_eps_ = 0.0f;
  int obs_ = 0, act_ = 0, hidden_ = 0, embed_ = 0, deter_ = 0, cats_ = 0, classes_ = 0, blocks_ = 0;
  int stoch_ = 0, block_ = 0;
  bool bound_ = false;
  alignas(64) float a_[kN * kW] = {};
  alignas(64) float b_[kN * kW] = {};
  alignas(64) float c_[kN * kW] = {};
};

}  // namespace dc
