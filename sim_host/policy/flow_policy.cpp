#include "policy/flow_policy.hpp"

#include <cmath>

namespace dc {
namespace policy {

float standard_normal(Pcg32& rng) {
  // u1 in (0, 1]: never log(0).
  const float u1 = 1.0f - rng.uniform();
  const float u2 = rng.uniform();
  return std::sqrt(-2.0f * std::log(u1)) * std::cos(6.28318530717958647692f * u2);
}

void FlowPolicy::time_features(float tau, int count, float* out) {
  for (int j = 0; j < count / 2; ++j) {
    const float w = 3.14159265358979323846f * static_cast<float>(1 << j);
    out[2 * j] = std::sin(w * tau);
    out[2 * j + 1] = std::cos(w * tau);
  }
}

Error FlowPolicy::bind(const ModelView& v) {
  if (v.kind != ModelKind::kFlowPolicy) return Error::kWrongModelKind;
  obs_ = static_cast<int>(v.dims[kDimObs]);
  act_ = static_cast<int>(v.dims[kDimAction]);
  chunk_ = static_cast<int>(v.dims[kDimChunk]);
  tf_ = static_cast<int>(v.dims[kDimTimeFeatures]);
  relative_ = static_cast<int>(v.dims[kDimRelative]);
  hidden_ = static_cast<int>(v.dims[kDimHidden]);
  rms_eps_ = v.rms_eps;
  obs_mean_ = v.tensor(TensorId::kPolObsMean);
  obs_std_ = v.tensor(TensorId::kPolObsStd);
  act_mean_ = v.tensor(TensorId::kPolActMean);
  act_std_ = v.tensor(TensorId::kPolActStd);
  const bool ok = obs_mean_ && obs_std_ && act_mean_ && act_std_ && l0_.bind(v, TensorId::kPolW0, true) &&
                  l1_.bind(v, TensorId::kPolW1, true) && l2_.bind(v, TensorId::kPolW2, true) &&
                  out_.bind(v, TensorId::kPolW3, false);
  if (!ok) return Error::kBadLayerTable;
  for (int i = 0; i < obs_; ++i)
    if (!(obs_std_[i] > 0.0f)) return Error::kBadDimensions;
  for (int i = 0; i < act_; ++i)
    if (!(act_std_[i] > 0.0f)) return Error::kBadDimensions;
  obs_norm_.resize(static_cast<std::size_t>(obs_));
  return Error::kOk;
}

void FlowPolicy::normalise_obs(const float* obs, float* out) const {
  for (int i = 0; i < obs_; ++i) out[i] = (obs[i] - obs_mean_[i]) / obs_std_[i];
}

void FlowPolicy::velocity(const float* obs_norm, const float* x, float tau, int n, float* v) {
  const int ca = chunk_ * act_;
  const int in = obs_ + ca + tf_;
  in_.resize(static_cast<std::size_t>(n * in));
  h0_.resize(static_cast<std::size_t>(n * hidden_));
  h1_.resize(static_cast<std::size_t>(n * hidden_));
  for (int r = 0; r < n; ++r) {
    float* row = in_.data() + r * in;
    for (int i = 0; i < obs_; ++i) row[i] = obs_norm[i];
    for (int i = 0; i < ca; ++i) row[obs_ + i] = x[r * ca + i];
    time_features(tau, tf_, row + obs_ + ca);
  }
  l0_.apply_norm_silu(in_.data(), in, n, h0_.data(), hidden_, rms_eps_);
  l1_.apply_norm_silu(h0_.data(), hidden_, n, h1_.data(), hidden_, rms_eps_);
  l2_.apply_norm_silu(h1_.data(), hidden_, n, h0_.data(), hidden_, rms_eps_);
  out_.apply(h0_.data(), hidden_, n, v, ca);
}

void FlowPolicy::sample(const float* obs, int n, Pcg32& rng, float* out) {
  const int ca = chunk_ * act_;
  normalise_obs(obs, obs_norm_.data());
  x_.resize(static_cast<std::size_t>(n * ca));
  v_.resize(static_cast<std::size_t>(n * ca));
  for (float& e : x_) e = standard_normal(rng);
  const float dt = 1.0f / kEulerSteps;
  for (int s = 0; s < kEulerSteps; ++s) {
    velocity(obs_norm_.data(), x_.data(), static_cast<float>(s) * dt, n, v_.data());
    for (std::size_t i = 0; i < x_.size(); ++i) x_[i] += dt * v_[i];
  }
  for (int r = 0; r < n; ++r)
    for (int k = 0; k < chunk_; ++k)
      for (int a = 0; a < act_; ++a) {
        const int i = (r * chunk_ + k) * act_ + a;
        out[i] = x_[static_cast<std::size_t>(i)] * act_std_[a] + act_mean_[a] + (a < relative_ ? obs[a] : 0.0f);
      }
}

}  // namespace policy
}  // namespace dc
