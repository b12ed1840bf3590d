// JEPA-family world model (LeWM and EB-JEPA share it; they differ only in the training
// regulariser), float inference exactly as SPEC section 2:
//   z  = LayerNorm(proj(enc(o)))                enc = MLP(obs -> 512 -> 256)
//   e_a = act(a)                                proj = MLP(256 -> 512 -> 256)
//   z' = LayerNorm(pred([z; e_a]) + z)          act = MLP(action -> 256 -> 256)
// with MLP = Linear -> RMSNorm -> SiLU -> Linear and pred = Linear(512) -> RMSNorm ->
// SiLU -> Linear(512) -> RMSNorm -> SiLU -> Linear(256).
#pragma once

#include <cstring>

#include "dreamchunk/layers.hpp"

namespace dc {

template <class Caps>
class JepaModel {
 public:
  static constexpr ModelKind kKind = ModelKind::kJepa;

  // Binds the weights in place; checks the file's sizes against Caps once.
  Error bind(const ModelView& v) {
    bound_ = false;  // a failed (re)bind leaves the model unbound, never half-bound
    if (v.kind != kKind) return Error::kWrongModelKind;
    const ModelDims& d = v.dims;
    obs_ = static_cast<int>(d[kDimObs]);
    act_ = static_cast<int>(d[kDimAction]);
    latent_ = static_cast<int>(d[kDimLatent]);
    const int ae = static_cast<int>(d[kDimActionEmbed]);
    int width = max_of(static_cast<int>(d[kDimHidden]), static_cast<int>(d[kDimEmbed]));
    width = max_of(width, max_of(latent_ + ae, static_cast<int>(d[kDimPredHidden])));
    width = max_of(width, static_cast<int>(d[kDimActionHidden]));
    if (obs_ > Caps::kMaxObs || act_ > Caps::kMaxAction || latent_ > Caps::kMaxLatent ||
        width > Caps::kMaxWidth)
      return Error::kOverCapacity;
    const bool ok = enc0_.bind(v, TensorId::kEncW0, true) && enc1_.bind(v, TensorId::kEncW1, false) &&
                    proj0_.bind(v, TensorId::kProjW0, true) && proj1_.bind(v, TensorId::kProjW1, false) &&
                    latent_ln_.bind(v, TensorId::kLatentLnScale) &&
                    act0_.bind(v, TensorId::kActW0, true) && act1_.bind(v, TensorId::kActW1, false) &&
                    pred0_.bind(v, TensorId::kPredW0, true) && pred1_.bind(v, TensorId::kPredW1, true) &&
                    pred2_.bind(v, TensorId::kPredW2, false) && pred_ln_.bind(v, TensorId::kPredLnScale);
    if (!ok) return Error::kBadLayerTable;
    rms_eps_ = v.rms_eps;
    ln_eps_ = v.ln_eps;
    bound_ = true;
    return Error::kOk;
  }

  bool bound() const { return bound_; }
  int obs_dim() const { return obs_; }
  int action_dim() const { return act_; }
  int latent_dim() const { return latent_; }

  // z = e(o): one observation to its latent (latent_dim floats).
  void encode(const float* obs, float* z) {
    enc0_.apply_norm_silu(obs, obs_, 1, a_, kW, rms_eps_);
    enc1_.apply(a_, kW, 1, b_, kW);
    proj0_.apply_norm_silu(b_, kW, 1, a_, kW, rms_eps_);
    proj1_.apply(a_, kW, 1, z, latent_);
    kernels::layer_norm(z, latent_, 1, latent_, latent_ln_.scale, latent_ln_.bias, ln_eps_);
  }

  // z_next[r] = f(z[r], a[r]) for r < n candidates (one dream step, batched).
  void predict(int n, const float* z, int ldz, const float* a, int lda, float* z_next, int ldn) {
    // [z; e_a] is assembled in b_: z copied in, the action embedding written after it.
    act0_.apply_norm_silu(a, lda, n, a_, kW, rms_eps_);
    act1_.apply(a_, kW, n, b_ + latent_, kW);
    for (int r = 0; r < n; ++r)
      std::memcpy(b_ + r * kW, z + static_cast<long>(r) * ldz, sizeof(float) * latent_);
    pred0_.apply_norm_silu(b_, kW, n, a_, kW, rms_eps_);
    pred1_.apply_norm_silu(a_, kW, n, b_, kW, rms_eps_);
    pred2_.apply(b_, kW, n, z_next, ldn);
    for (int r = 0; r < n; ++r) {
      float* out = z_next + static_cast<long>(r) * ldn;
      const float* in = z + static_cast<long>(r) * ldz;
      for (int i = 0; i < latent_; ++i) out[i] += in[i];  // residual: pred(.) + z
    }
    kernels::layer_norm(z_next, ldn, n, latent_, pred_ln_.scale, pred_ln_.bias, ln_eps_);
  }

 private:
  static constexpr int kW = Caps::kMaxWidth;
  static constexpr int kN = Caps::kMaxCandidates;

  DenseLayer enc0_, enc1_, proj0_, proj1_, act0_, act1_, pred0_, pred1_, pred2_;
  LayerNormParams latent_ln_, pred_ln_;
  float rms_eps_ = 0.0f;  // set by bind(); all-zero defaults keep static objects in .bss
  float ln_eps_ = 0.0f;
  int obs_ = 0, act_ = 0, latent_ = 0;
  bool bound_ = false;
  // Scratch activations for a batch of candidates, rows kW floats apart.
  alignas(64) float a_[kN * kW] = {};
  alignas(64) float b_[kN * kW] = {};
};

}  // namespace dc
