#include "policy/flow_vjp.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace dc {
namespace policy {

Error FlowNet::bind(const ModelView& v) {
  bound_ = false;
  if (v.kind != ModelKind::kFlowPolicy) return Error::kWrongModelKind;
  obs_ = static_cast<int>(v.dims[kDimObs]);
  act_ = static_cast<int>(v.dims[kDimAction]);
  chunk_ = static_cast<int>(v.dims[kDimChunk]);
  tf_ = static_cast<int>(v.dims[kDimTimeFeatures]);
  relative_ = static_cast<int>(v.dims[kDimRelative]);
  hidden_width_ = static_cast<int>(v.dims[kDimHidden]);
  rms_eps_ = v.rms_eps;
  obs_mean_ = v.tensor(TensorId::kPolObsMean);
  obs_std_ = v.tensor(TensorId::kPolObsStd);
  act_mean_ = v.tensor(TensorId::kPolActMean);
  act_std_ = v.tensor(TensorId::kPolActStd);
  const bool ok = obs_mean_ && obs_std_ && act_mean_ && act_std_ && hidden_[0].dense.bind(v, TensorId::kPolW0, true) &&
                  hidden_[1].dense.bind(v, TensorId::kPolW1, true) && hidden_[2].dense.bind(v, TensorId::kPolW2, true) &&
                  out_layer_.bind(v, TensorId::kPolW3, false);
  if (!ok) return Error::kBadLayerTable;
  const int in = obs_ + chunk_ * act_ + tf_;
  if (hidden_[0].dense.in != in || out_layer_.out != chunk_ * act_) return Error::kBadDimensions;
  for (Layer& l : hidden_) {
    l.pre.assign(static_cast<std::size_t>(l.dense.out), 0.0f);
    l.norm.assign(static_cast<std::size_t>(l.dense.out), 0.0f);
    l.out.assign(static_cast<std::size_t>(l.dense.out), 0.0f);
  }
  in_.assign(static_cast<std::size_t>(in), 0.0f);
  grad_h_.assign(static_cast<std::size_t>(std::max(in, hidden_width_)), 0.0f);
  grad_a_.assign(static_cast<std::size_t>(std::max(in, hidden_width_)), 0.0f);
  bound_ = true;
  return Error::kOk;
}

namespace {

// y = W x + b, W out x in row-major.
void matvec(const DenseLayer& l, const float* x, float* y) {
  for (int o = 0; o < l.out; ++o) {
    const float* w = l.w + static_cast<long>(o) * l.in;
    float acc = 0.0f;
    for (int i = 0; i < l.in; ++i) acc += w[i] * x[i];
    y[o] = acc + l.b[o];
  }
}

// x = W^T u.
void matvec_t(const DenseLayer& l, const float* u, float* x) {
  std::fill(x, x + l.in, 0.0f);
  for (int o = 0; o < l.out; ++o) {
    const float* w = l.w + static_cast<long>(o) * l.in;
    const float uo = u[o];
    for (int i = 0; i < l.in; ++i) x[i] += w[i] * uo;
  }
}

}  // namespace

void FlowNet::forward(const float* obs_norm, const float* x, float tau, float* v) {
  const int ca = chunk_ * act_;
  std::copy(obs_norm, obs_norm + obs_, in_.begin());
  std::copy(x, x + ca, in_.begin() + obs_);
  flow_time_features(tau, tf_, in_.data() + obs_ + ca);
  const float* h = in_.data();
  for (Layer& l : hidden_) {
    const int n = l.dense.out;
    matvec(l.dense, h, l.pre.data());
    float ss = 0.0f;
    for (int i = 0; i < n; ++i) ss += l.pre[static_cast<std::size_t>(i)] * l.pre[static_cast<std::size_t>(i)];
    l.inv_rms = 1.0f / std::sqrt(ss / static_cast<float>(n) + rms_eps_);
    for (int i = 0; i < n; ++i) {
      const auto k = static_cast<std::size_t>(i);
      l.norm[k] = l.pre[k] * l.inv_rms * l.dense.norm[i];
      l.out[k] = l.norm[k] / (1.0f + std::exp(-l.norm[k]));
    }
    h = l.out.data();
  }
  matvec(out_layer_, h, v);
}

// Backward through out = W3 h3, h = SiLU(n), n = g * a r, r = (mean(a^2) + eps)^-1/2, a = W x + b:
//   dn = dh * s (1 + n (1 - s)), s = sigmoid(n);   da^ = dn * g   (a^ = a r);
//   da = r da^ - (r^3 / D) (da^ . a) a;             dx = W^T da.
void FlowNet::vjp_x(const float* u, float* out) {
  float* gh = grad_h_.data();
  float* ga = grad_a_.data();
  matvec_t(out_layer_, u, gh);
  for (int layer = 2; layer >= 0; --layer) {
    Layer& l = hidden_[layer];
    const int n = l.dense.out;
    float dot = 0.0f;
    for (int i = 0; i < n; ++i) {
      const auto k = static_cast<std::size_t>(i);
      const float s = 1.0f / (1.0f + std::exp(-l.norm[k]));
      const float dn = gh[i] * s * (1.0f + l.norm[k] * (1.0f - s));
      ga[i] = dn * l.dense.norm[i];  // d a^
      dot += ga[i] * l.pre[k];
    }
    const float r = l.inv_rms;
    const float c = r * r * r * dot / static_cast<float>(n);
    for (int i = 0; i < n; ++i) ga[i] = r * ga[i] - c * l.pre[static_cast<std::size_t>(i)];
    matvec_t(l.dense, ga, gh);  // layer 0: gh is the gradient of the whole input row
  }
  std::copy(gh + obs_, gh + obs_ + chunk_ * act_, out);
}

void FlowNet::normalise_obs(const float* obs, float* out) const {
  for (int i = 0; i < obs_; ++i) out[i] = (obs[i] - obs_mean_[i]) / obs_std_[i];
}

void FlowNet::normalise_chunk(const float* chunk, const float* obs, float* x) const {
  for (int k = 0; k < chunk_; ++k)
    for (int a = 0; a < act_; ++a) {
      const int i = k * act_ + a;
      x[i] = (chunk[i] - (a < relative_ ? obs[a] : 0.0f) - act_mean_[a]) / act_std_[a];
    }
}

void FlowNet::denormalise_chunk(const float* x, const float* obs, float* chunk) const {
  // The order of FlowPolicy::sample's de-normalisation, so an unguided chunk is the same.
  for (int k = 0; k < chunk_; ++k)
    for (int a = 0; a < act_; ++a) {
      const int i = k * act_ + a;
      chunk[i] = x[i] * act_std_[a] + act_mean_[a] + (a < relative_ ? obs[a] : 0.0f);
    }
}

void rtc_prefix_weights(int chunk, int delay, int horizon, float* w) {
  const int end = chunk - horizon;
  const int start = std::min(delay, end);
  const float e1 = std::exp(1.0f) - 1.0f;
  for (int i = 0; i < chunk; ++i) {
    if (i >= end) {
      w[i] = 0.0f;
    } else if (i < start) {
      w[i] = 1.0f;
    } else {
      const float c = static_cast<float>(end - i) / static_cast<float>(end - start + 1);
      w[i] = c * std::expm1(c) / e1;
    }
  }
}

float rtc_guidance_weight(float tau, float beta) {
  if (tau <= 0.0f) return beta;
  const float one = 1.0f - tau;
  if (one <= 0.0f) return 0.0f;
  const float w = (one / tau) * (tau * tau + one * one) / (one * one);
  return std::min(beta, w);
}

void shift_chunk(const float* prev, int chunk, int action_dim, int horizon, float* y) {
  for (int i = 0; i < chunk; ++i) {
    const int src = std::min(i + horizon, chunk - 1);
    for (int a = 0; a < action_dim; ++a) y[i * action_dim + a] = prev[src * action_dim + a];
  }
}

void rtc_sample(FlowNet& net, const float* obs, const float* y, const float* w, float beta, Pcg32& rng, float* out) {
  const int ca = net.chunk_values(), act = net.action_dim(), chunk = net.chunk_length();
  std::vector<float> obs_norm(static_cast<std::size_t>(net.obs_dim())), x(static_cast<std::size_t>(ca)),
      v(static_cast<std::size_t>(ca)), e(static_cast<std::size_t>(ca)), g(static_cast<std::size_t>(ca));
  net.normalise_obs(obs, obs_norm.data());
  for (int i = 0; i < ca; ++i) x[static_cast<std::size_t>(i)] = standard_normal(rng);
  constexpr int kSteps = FlowPolicy::kEulerSteps;
  const float dt = 1.0f / kSteps;
  for (int s = 0; s < kSteps; ++s) {
    const float tau = static_cast<float>(s) * dt;
    net.forward(obs_norm.data(), x.data(), tau, v.data());
    // e = (Y - x1_hat) * W, x1_hat = x + (1 - tau) v: the denoised estimate's prefix error.
    for (int k = 0; k < chunk; ++k)
      for (int a = 0; a < act; ++a) {
        const auto i = static_cast<std::size_t>(k * act + a);
        e[i] = (y[i] - (x[i] + (1.0f - tau) * v[i])) * w[k];
      }
    // g = (d x1_hat / d x)^T e = e + (1 - tau) (dv/dx)^T e.
    net.vjp_x(e.data(), g.data());
    const float gw = rtc_guidance_weight(tau, beta);
    for (std::size_t i = 0; i < x.size(); ++i) {
      const float guided = v[i] + gw * (e[i] + (1.0f - tau) * g[i]);
      x[i] += dt * guided;
    }
  }
  net.denormalise_chunk(x.data(), obs, out);
}

float bid_backward_loss(const float* a, const float* y, const float* w, int chunk, int action_dim) {
  float loss = 0.0f;
  for (int i = 0; i < chunk; ++i) {
    if (w[i] == 0.0f) continue;
    float ss = 0.0f;
    for (int k = 0; k < action_dim; ++k) {
      const float d = a[i * action_dim + k] - y[i * action_dim + k];
      ss += d * d;
    }
    loss += w[i] * std::sqrt(ss);
  }
  return loss;
}

float chunk_distance(const float* a, const float* b, int chunk, int action_dim) {
  float sum = 0.0f;
  for (int i = 0; i < chunk; ++i) {
    float ss = 0.0f;
    for (int k = 0; k < action_dim; ++k) {
      const float d = a[i * action_dim + k] - b[i * action_dim + k];
      ss += d * d;
    }
    sum += std::sqrt(ss);
  }
  return sum / static_cast<float>(chunk);
}

namespace {

// Mean of the k smallest values.
float mean_smallest(std::vector<float>* d, int k) {
  k = std::min<int>(k, static_cast<int>(d->size()));
  if (k <= 0) return 0.0f;
  std::partial_sort(d->begin(), d->begin() + k, d->end());
  float s = 0.0f;
  for (int i = 0; i < k; ++i) s += (*d)[static_cast<std::size_t>(i)];
  return s / static_cast<float>(k);
}

}  // namespace

float bid_forward_loss(const float* strong, int n_strong, int n, const float* weak, int n_weak, int chunk, int action_dim) {
  const int cv = chunk * action_dim;
  const float* a = strong + static_cast<long>(n) * cv;
  std::vector<float> pos, neg;
  for (int m = 0; m < n_strong; ++m)
    if (m != n) pos.push_back(chunk_distance(a, strong + static_cast<long>(m) * cv, chunk, action_dim));
  for (int m = 0; m < n_weak; ++m) neg.push_back(chunk_distance(a, weak + static_cast<long>(m) * cv, chunk, action_dim));
  return mean_smallest(&pos, n_strong / 3) - mean_smallest(&neg, n_strong / 3);
}

int bid_select(const float* samples, int n, const float* y, const float* w, int chunk, int action_dim,
               const float* weak, int n_weak, float* losses) {
  const int cv = chunk * action_dim;
  float wsum = 0.0f;
  for (int i = 0; i < chunk; ++i) wsum += w[i];
  int best = 0;
  float best_loss = std::numeric_limits<float>::infinity();
  for (int c = 0; c < n; ++c) {
    float l = bid_backward_loss(samples + static_cast<long>(c) * cv, y, w, chunk, action_dim);
    if (weak != nullptr && n_weak > 0) {
      if (wsum > 0.0f) l /= wsum;
      l += bid_forward_loss(samples, n, c, weak, n_weak, chunk, action_dim);
    }
    if (losses != nullptr) losses[c] = l;
    if (l < best_loss) {
      best_loss = l;
      best = c;
    }
  }
  return best;
}

float cosine_similarity(const float* a, const float* b, int dim) {
  double ab = 0.0, aa = 0.0, bb = 0.0;
  for (int i = 0; i < dim; ++i) {
    ab += static_cast<double>(a[i]) * b[i];
    aa += static_cast<double>(a[i]) * a[i];
    bb += static_cast<double>(b[i]) * b[i];
  }
  if (aa == 0.0 && bb == 0.0) return 1.0f;
  if (aa == 0.0 || bb == 0.0) return 0.0f;
  return static_cast<float>(ab / std::sqrt(aa * bb));
}

bool ac_keep_queue(const float* q_d, const float* p_d, int action_dim, float threshold) {
  return cosine_similarity(q_d, p_d, action_dim) >= threshold;
}

}  // namespace policy
}  // namespace dc
