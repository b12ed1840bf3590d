// The simulated "VLA": a flow-matching chunk policy (SPEC section 4) run through the
// project's own float kernels from a model file of kind 3 (docs/model-format.md).
// Sampling: x ~ N(0, I) in normalised action units, 5 Euler steps of the learned
// velocity from tau = 0 to 1, then de-normalised (plus the measured joints for the
// relative dimensions, kDimRelative). Batched over the N candidates.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "dreamchunk/layers.hpp"
#include "dreamchunk/model_format.hpp"
#include "dreamchunk/rng.hpp"

namespace dc {
namespace policy {

class FlowPolicy {
 public:
  static constexpr int kEulerSteps = 5;

  // Binds the tensors of a parsed kind-3 file (the view must outlive the policy).
  Error bind(const ModelView& v);
  int obs_dim() const { return obs_; }
  int action_dim() const { return act_; }
  int chunk_length() const { return chunk_; }
  int time_features() const { return tf_; }
  // The first R actions of a chunk are offsets from the observation's first R entries
  // (joint targets relative to the measured joints); 0: absolute.
  int relative_dims() const { return relative_; }

  // n chunks for one observation: out is n x chunk x action, candidate-major. The noise
  // comes from rng (same generator state, same chunks).
  void sample(const float* obs, int n, Pcg32& rng, float* out);
  // The velocity v(o, x, tau) for n rows of normalised chunks x (n x chunk*action):
  // exposed for the equivalence test against the trainer.
  void velocity(const float* obs_norm, const float* x, float tau, int n, float* v);
  void normalise_obs(const float* obs, float* out) const;

  // Flow-time features phi(tau): sin(pi 2^j tau), cos(pi 2^j tau) for j < T/2.
  static void time_features(float tau, int count, float* out);

 private:
  const float* obs_mean_ = nullptr;
  const float* obs_std_ = nullptr;
  const float* act_mean_ = nullptr;
  const float* act_std_ = nullptr;
  DenseLayer l0_, l1_, l2_, out_;
  float rms_eps_ = 1e-6f;
  int obs_ = 0, act_ = 0, chunk_ = 0, tf_ = 0, hidden_ = 0, relative_ = 0;
  std::vector<float> in_, h0_, h1_, v_, x_, obs_norm_;
};

// Standard normal from two uniforms (Box-Muller), deterministic per generator.
float standard_normal(Pcg32& rng);

}  // namespace policy
}  // namespace dc
