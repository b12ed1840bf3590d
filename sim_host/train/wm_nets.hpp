// The world models of SPEC section 2 in libtorch, written to reproduce the core's float
// inference (core/include/dreamchunk/jepa_model.hpp, rssm_model.hpp) exactly: the same
// parameters, in the model file's order and shapes (docs/model-format.md), the same
// RMSNorm / LayerNorm / SiLU placement and epsilons. Parameters live in one list keyed
// by the file's tensor ids, so the export is a lookup and nothing can be left out.
//
// The networks see normalised inputs ((x - mean) / std, statistics of the training
// demos); the export folds the normalisation into the first Linear layer that sees the
// raw input (W' = W / std, b' = b - W' mean), so the runtime feeds raw values.
#pragma once

#include <torch/torch.h>

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "dreamchunk/model_format.hpp"
#include "train/export.hpp"

namespace dc {
namespace train {

// Parameters in file order, keyed by tensor id. Vectors are stored 1-d.
class Params {
 public:
  torch::Tensor& add(TensorId id, torch::Tensor t);
  // Replaces a parameter by a constant (requires_grad off): trainable() leaves it out.
  void freeze(TensorId id, torch::Tensor value);
  const torch::Tensor& operator[](TensorId id) const;
  std::vector<torch::Tensor> all() const;
  std::vector<torch::Tensor> trainable() const;  // the ones the optimiser updates
  const std::vector<std::pair<TensorId, torch::Tensor>>& list() const { return list_; }

 private:
  std::vector<std::pair<TensorId, torch::Tensor>> list_;
};

// Per-dimension statistics; the networks see (x - mean) / std.
struct Normaliser {
  torch::Tensor mean;  // dim, float
  torch::Tensor std;   // dim, float, > 0
  torch::Tensor apply(const torch::Tensor& x) const { return (x - mean) / std; }
};

// x * scale / sqrt(mean(x^2) + eps) over the last dimension (kernels::rms_norm).
torch::Tensor rms_norm(const torch::Tensor& x, const torch::Tensor& scale, double eps);

// Linear layers by the id of their weight: bias is id + 1, RMSNorm scale id + 2.
torch::Tensor dense(const Params& p, TensorId w, const torch::Tensor& x);
torch::Tensor dense_norm_silu(const Params& p, TensorId w, const torch::Tensor& x, double eps);

// JEPA (LeWM / EB-JEPA): z = LN(proj(enc(o))), z' = LN(pred([z; act(a)]) + z).
class JepaNet {
 public:
  JepaNet(const ModelDims& dims, float rms_eps, float ln_eps);  // init from torch's global RNG
  torch::Tensor encode(const torch::Tensor& obs_n) const;        // B x obs -> B x latent
  // encode = project(features(o)): enc(o) (B x embed), then LN(proj(.)). The frozen
  // kind trains on precomputed features (its enc is constant).
  torch::Tensor features(const torch::Tensor& obs_n) const;
  torch::Tensor project(const torch::Tensor& feat) const;
  torch::Tensor predict(const torch::Tensor& z, const torch::Tensor& act_n) const;  // one step
  ModelDims dims;
  float rms_eps, ln_eps;
  Params params;
};

// Frozen policy encoder (SPEC section 2's ablation, docs/world-models.md): the flow
// policy's first layer (pol.w0 / pol.b0 / pol.norm0, kind 3) restricted to its
// observation columns, with the noisy-chunk input x at 0 and the flow time tau at 0, so
// the chunk and time columns add a constant to the bias:
//   f(o) = SiLU(RMSNorm(W_obs (o - m) / s + b0 + W_x 0 + W_tau phi(0)))
// = the policy's first hidden activation at its first Euler step with the noise at its
// mean. (m, s) are the policy's observation statistics.
struct PolicyFeatures {
  Normaliser obs;           // pol.obs_mean, pol.obs_std
  torch::Tensor w, b, norm;  // hidden x obs, hidden (b0 + W_tau phi(0)), hidden
  float rms_eps = 0;
  int hidden = 0, chunk = 0, time_features = 0;
};
bool read_policy_features(const ModelView& policy, PolicyFeatures* out, std::string* error);

// Makes a JepaNet (hidden = embed = the policy's hidden) the frozen kind: enc.w0/b0/norm0
// := the policy's features, enc.w1 := identity, enc.b1 := 0, all frozen; proj, the
// latent LayerNorm, act and pred stay trainable.
void freeze_policy_encoder(JepaNet* net, const PolicyFeatures& f);

// RSSM (R2-Dreamer style) with a block GRU; the state is [h; z], z flat one-hot.
class RssmNet {
 public:
  RssmNet(const ModelDims& dims, float rms_eps, float ln_eps);
  int deter() const { return static_cast<int>(dims[kDimDeter]); }
  int cats() const { return static_cast<int>(dims[kDimStochCats]); }
  int classes() const { return static_cast<int>(dims[kDimStochClasses]); }
  int stoch() const { return cats() * classes(); }
  torch::Tensor embed(const torch::Tensor& obs_n) const;  // LN(MLP(o)), B x embed
  torch::Tensor post_logits(const torch::Tensor& h, const torch::Tensor& e) const;  // B x S
  torch::Tensor prior_logits(const torch::Tensor& h) const;                        // B x S
  // h' from h, z (B x S) and the raw action (scaled by max(|a|, 1) inside).
  torch::Tensor gru(const torch::Tensor& h, const torch::Tensor& z, const torch::Tensor& act) const;
  torch::Tensor mode(const torch::Tensor& logits) const;  // one-hot argmax per categorical
  // The runtime's paths: encode = [0; mode(post(0, embed(o)))]; predict = [h'; mode(prior(h'))].
  torch::Tensor encode(const torch::Tensor& obs_n) const;
  torch::Tensor predict(const torch::Tensor& s, const torch::Tensor& act) const;
  ModelDims dims;
  float rms_eps, ln_eps;
  Params params;
  torch::Tensor barlow_proj_w, barlow_proj_b;  // training only: [h; z] -> embed (not exported)
};

// What train_world_model() hands back to tests: the networks and the normalisers the
// export folded (act is identity for the RSSM, which sees raw actions).
struct TrainedWm {
  std::string kind;
  std::unique_ptr<JepaNet> jepa;
  std::unique_ptr<RssmNet> rssm;
  Normaliser obs, act;
};

// Export callback: copies the parameters, folding `obs` into the Linear `obs_w` and, if
// given, `act` into `act_w` (both null-able).
FillFn make_fill(const Params& p, const Normaliser* obs, TensorId obs_w, const Normaliser* act, TensorId act_w);

}  // namespace train
}  // namespace dc
