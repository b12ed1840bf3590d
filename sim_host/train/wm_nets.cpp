#include "train/wm_nets.hpp"

#include <cmath>
#include <cstring>
#include <stdexcept>

namespace dc {
namespace train {
namespace {

TensorId next(TensorId id, int k) { return static_cast<TensorId>(static_cast<int>(id) + k); }
std::int64_t dim(const ModelDims& d, int slot) { return static_cast<std::int64_t>(d[slot]); }

// torch.nn.Linear's default: U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for weight and bias.
void add_linear(Params* p, TensorId w, std::int64_t out, std::int64_t in, bool with_norm) {
  const double bound = 1.0 / std::sqrt(static_cast<double>(in));
  p->add(w, (torch::rand({out, in}) * 2.0 - 1.0) * bound);
  p->add(next(w, 1), (torch::rand({out}) * 2.0 - 1.0) * bound);
  if (with_norm) p->add(next(w, 2), torch::ones({out}));
}

void add_layer_norm(Params* p, TensorId scale, std::int64_t n) {
  p->add(scale, torch::ones({n}));
  p->add(next(scale, 1), torch::zeros({n}));
}

torch::Tensor layer_norm(const torch::Tensor& x, const Params& p, TensorId scale, double eps) {
  return torch::layer_norm(x, {x.size(-1)}, p[scale], p[next(scale, 1)], eps);
}

}  // namespace

torch::Tensor& Params::add(TensorId id, torch::Tensor t) {
  t.set_requires_grad(true);
  list_.emplace_back(id, std::move(t));
  return list_.back().second;
}

void Params::freeze(TensorId id, torch::Tensor value) {
  for (auto& e : list_)
    if (e.first == id) {
      if (!value.sizes().equals(e.second.sizes()))
        throw std::runtime_error(std::string("shape mismatch freezing ") + tensor_name(id));
      e.second = value.detach().to(torch::kFloat).contiguous().clone();  // requires_grad off
      return;
    }
  throw std::out_of_range(std::string("no parameter ") + tensor_name(id));
}

const torch::Tensor& Params::operator[](TensorId id) const {
  for (const auto& e : list_)
    if (e.first == id) return e.second;
  throw std::out_of_range(std::string("no parameter ") + tensor_name(id));
}

std::vector<torch::Tensor> Params::all() const {
  std::vector<torch::Tensor> v;
  for (const auto& e : list_) v.push_back(e.second);
  return v;
}

std::vector<torch::Tensor> Params::trainable() const {
  std::vector<torch::Tensor> v;
  for (const auto& e : list_)
    if (e.second.requires_grad()) v.push_back(e.second);
  return v;
}

torch::Tensor rms_norm(const torch::Tensor& x, const torch::Tensor& scale, double eps) {
  return x * torch::rsqrt(x.pow(2).mean(-1, true) + eps) * scale;
}

torch::Tensor dense(const Params& p, TensorId w, const torch::Tensor& x) {
  return torch::nn::functional::linear(x, p[w], p[next(w, 1)]);
}

torch::Tensor dense_norm_silu(const Params& p, TensorId w, const torch::Tensor& x, double eps) {
  return torch::silu(rms_norm(dense(p, w, x), p[next(w, 2)], eps));
}

// ---------------------------------------------------------------------------------------
// JEPA

JepaNet::JepaNet(const ModelDims& d, float rms, float ln) : dims(d), rms_eps(rms), ln_eps(ln) {
  const auto obs = dim(d, kDimObs), act = dim(d, kDimAction), hid = dim(d, kDimHidden), emb = dim(d, kDimEmbed),
             lat = dim(d, kDimLatent), ah = dim(d, kDimActionHidden), ae = dim(d, kDimActionEmbed),
             ph = dim(d, kDimPredHidden);
  add_linear(&params, TensorId::kEncW0, hid, obs, true);
  add_linear(&params, TensorId::kEncW1, emb, hid, false);
  add_linear(&params, TensorId::kProjW0, hid, emb, true);
  add_linear(&params, TensorId::kProjW1, lat, hid, false);
  add_layer_norm(&params, TensorId::kLatentLnScale, lat);
  add_linear(&params, TensorId::kActW0, ah, act, true);
  add_linear(&params, TensorId::kActW1, ae, ah, false);
  add_linear(&params, TensorId::kPredW0, ph, lat + ae, true);
  add_linear(&params, TensorId::kPredW1, ph, ph, true);
  add_linear(&params, TensorId::kPredW2, lat, ph, false);
  add_layer_norm(&params, TensorId::kPredLnScale, lat);
}

torch::Tensor JepaNet::features(const torch::Tensor& obs_n) const {
  return dense(params, TensorId::kEncW1, dense_norm_silu(params, TensorId::kEncW0, obs_n, rms_eps));
}

torch::Tensor JepaNet::project(const torch::Tensor& feat) const {
  const Params& p = params;
  const torch::Tensor x = dense(p, TensorId::kProjW1, dense_norm_silu(p, TensorId::kProjW0, feat, rms_eps));
  return layer_norm(x, p, TensorId::kLatentLnScale, ln_eps);
}

torch::Tensor JepaNet::encode(const torch::Tensor& obs_n) const { return project(features(obs_n)); }

// ---------------------------------------------------------------------------------------
// Frozen policy encoder

bool read_policy_features(const ModelView& v, PolicyFeatures* out, std::string* error) {
  if (v.kind != ModelKind::kFlowPolicy) {
    *error = "--policy: not a flow-policy file (model kind 3)";
    return false;
  }
  const int obs = static_cast<int>(v.dims[kDimObs]), act = static_cast<int>(v.dims[kDimAction]);
  const int hid = static_cast<int>(v.dims[kDimHidden]), chunk = static_cast<int>(v.dims[kDimChunk]);
  const int tf = static_cast<int>(v.dims[kDimTimeFeatures]);
  const float* w0 = v.tensor(TensorId::kPolW0);
  const float* b0 = v.tensor(TensorId::kPolB0);
  const float* n0 = v.tensor(TensorId::kPolNorm0);
  const float* om = v.tensor(TensorId::kPolObsMean);
  const float* os = v.tensor(TensorId::kPolObsStd);
  if (w0 == nullptr || b0 == nullptr || n0 == nullptr || om == nullptr || os == nullptr || obs <= 0 || hid <= 0) {
    *error = "--policy: the file lacks the first layer or the observation statistics";
    return false;
  }
  const std::int64_t in = obs + static_cast<std::int64_t>(chunk) * act + tf;
  auto copy = [](const float* p, std::vector<std::int64_t> shape) {
    return torch::from_blob(const_cast<float*>(p), shape, torch::kFloat).clone();
  };
  const torch::Tensor w = copy(w0, {hid, in});
  // phi(0) = (sin 0, cos 0, ...) = (0, 1, 0, 1, ...), as FlowPolicy::time_features(0).
  torch::Tensor phi = torch::zeros({tf});
  for (int j = 0; j < tf / 2; ++j) phi[2 * j + 1] = 1.0;
  // The constant: W_x 0 + W_tau phi(0), summed in double.
  const torch::Tensor w_tau = w.narrow(1, obs + static_cast<std::int64_t>(chunk) * act, tf).to(torch::kDouble);
  out->w = w.narrow(1, 0, obs).contiguous().clone();
  out->b = (copy(b0, {hid}).to(torch::kDouble) + torch::mv(w_tau, phi.to(torch::kDouble))).to(torch::kFloat);
  out->norm = copy(n0, {hid});
  out->obs.mean = copy(om, {obs});
  out->obs.std = copy(os, {obs});
  if (!(out->obs.std.min().item<float>() > 0.0f)) {
    *error = "--policy: non-positive observation std";
    return false;
  }
  out->rms_eps = v.rms_eps;
  out->hidden = hid;
  out->chunk = chunk;
  out->time_features = tf;
  return true;
}

void freeze_policy_encoder(JepaNet* net, const PolicyFeatures& f) {
  const std::int64_t hid = f.hidden;
  net->params.freeze(TensorId::kEncW0, f.w);
  net->params.freeze(TensorId::kEncB0, f.b);
  net->params.freeze(TensorId::kEncNorm0, f.norm);
  net->params.freeze(TensorId::kEncW1, torch::eye(hid));
  net->params.freeze(TensorId::kEncB1, torch::zeros({hid}));
}

torch::Tensor JepaNet::predict(const torch::Tensor& z, const torch::Tensor& act_n) const {
  const Params& p = params;
  torch::Tensor e = dense(p, TensorId::kActW1, dense_norm_silu(p, TensorId::kActW0, act_n, rms_eps));
  torch::Tensor x = dense_norm_silu(p, TensorId::kPredW0, torch::cat({z, e}, -1), rms_eps);
  x = dense_norm_silu(p, TensorId::kPredW1, x, rms_eps);
  x = dense(p, TensorId::kPredW2, x);
  return layer_norm(x + z, p, TensorId::kPredLnScale, ln_eps);
}

// ---------------------------------------------------------------------------------------
// RSSM

RssmNet::RssmNet(const ModelDims& d, float rms, float ln) : dims(d), rms_eps(rms), ln_eps(ln) {
  const auto obs = dim(d, kDimObs), act = dim(d, kDimAction), hid = dim(d, kDimHidden), emb = dim(d, kDimEmbed),
             det = dim(d, kDimDeter), blocks = dim(d, kDimBlocks);
  const auto s = dim(d, kDimStochCats) * dim(d, kDimStochClasses);
  const auto bw = det / blocks;
  add_linear(&params, TensorId::kEncW0, hid, obs, true);
  add_linear(&params, TensorId::kEncW1, emb, hid, false);
  add_layer_norm(&params, TensorId::kEmbedLnScale, emb);
  add_linear(&params, TensorId::kInHW, hid, det, true);
  add_linear(&params, TensorId::kInZW, hid, s, true);
  add_linear(&params, TensorId::kInAW, hid, act, true);
  add_linear(&params, TensorId::kBlockW, det, 3 * hid + bw, true);
  add_linear(&params, TensorId::kGateW, 3 * det, bw, false);
  add_linear(&params, TensorId::kPriorW0, hid, det, true);
  add_linear(&params, TensorId::kPriorW1, hid, hid, true);
  add_linear(&params, TensorId::kPriorW2, s, hid, false);
  add_linear(&params, TensorId::kPostW0, hid, det + emb, true);
  add_linear(&params, TensorId::kPostW1, s, hid, false);
  const double bound = 1.0 / std::sqrt(static_cast<double>(det + s));
  barlow_proj_w = ((torch::rand({emb, det + s}) * 2.0 - 1.0) * bound).set_requires_grad(true);
  barlow_proj_b = torch::zeros({emb}).set_requires_grad(true);
}

torch::Tensor RssmNet::embed(const torch::Tensor& obs_n) const {
  torch::Tensor x = dense(params, TensorId::kEncW1, dense_norm_silu(params, TensorId::kEncW0, obs_n, rms_eps));
  return layer_norm(x, params, TensorId::kEmbedLnScale, ln_eps);
}

torch::Tensor RssmNet::post_logits(const torch::Tensor& h, const torch::Tensor& e) const {
  return dense(params, TensorId::kPostW1, dense_norm_silu(params, TensorId::kPostW0, torch::cat({h, e}, -1), rms_eps));
}

torch::Tensor RssmNet::prior_logits(const torch::Tensor& h) const {
  torch::Tensor x = dense_norm_silu(params, TensorId::kPriorW0, h, rms_eps);
  x = dense_norm_silu(params, TensorId::kPriorW1, x, rms_eps);
  return dense(params, TensorId::kPriorW2, x);
}

torch::Tensor RssmNet::gru(const torch::Tensor& h, const torch::Tensor& z, const torch::Tensor& act) const {
  const std::int64_t n = h.size(0), det = deter(), blocks = dim(dims, kDimBlocks), bw = det / blocks;
  const std::int64_t hid = dim(dims, kDimHidden);
  const torch::Tensor a = act / torch::clamp_min(act.abs(), 1.0);
  const torch::Tensor x = torch::cat({dense_norm_silu(params, TensorId::kInHW, h, rms_eps),
                                      dense_norm_silu(params, TensorId::kInZW, z, rms_eps),
                                      dense_norm_silu(params, TensorId::kInAW, a, rms_eps)},
                                     -1);
  // Block g's rows see [x; h_g]: the x columns are shared, the h_g columns block-diagonal.
  const torch::Tensor& w = params[TensorId::kBlockW];  // det x (3 hid + bw)
  const torch::Tensor wx = w.narrow(1, 0, 3 * hid);
  const torch::Tensor wh = w.narrow(1, 3 * hid, bw).reshape({blocks, bw, bw});
  torch::Tensor y = torch::nn::functional::linear(x, wx, params[TensorId::kBlockB]) +
                    torch::einsum("bgj,gij->bgi", {h.reshape({n, blocks, bw}), wh}).reshape({n, det});
  y = torch::silu(rms_norm(y, params[TensorId::kBlockNorm], rms_eps));
  const torch::Tensor wg = params[TensorId::kGateW].reshape({blocks, 3 * bw, bw});
  const torch::Tensor gates = torch::einsum("bgj,gij->bgi", {y.reshape({n, blocks, bw}), wg}) +
                              params[TensorId::kGateB].reshape({blocks, 3 * bw});
  const torch::Tensor r = torch::sigmoid(gates.narrow(2, 0, bw));
  const torch::Tensor c = torch::tanh(r * gates.narrow(2, bw, bw));
  const torch::Tensor u = torch::sigmoid(gates.narrow(2, 2 * bw, bw) - 1.0);
  return (u * c).reshape({n, det}) + (1.0 - u.reshape({n, det})) * h;
}

torch::Tensor RssmNet::mode(const torch::Tensor& logits) const {
  const torch::Tensor l = logits.reshape({logits.size(0), cats(), classes()});
  return torch::one_hot(l.argmax(-1), classes()).to(torch::kFloat).reshape({logits.size(0), stoch()});
}

torch::Tensor RssmNet::encode(const torch::Tensor& obs_n) const {
  const torch::Tensor h = torch::zeros({obs_n.size(0), deter()});
  return torch::cat({h, mode(post_logits(h, embed(obs_n)))}, -1);
}

torch::Tensor RssmNet::predict(const torch::Tensor& s, const torch::Tensor& act) const {
  const torch::Tensor h = gru(s.narrow(1, 0, deter()), s.narrow(1, deter(), stoch()), act);
  return torch::cat({h, mode(prior_logits(h))}, -1);
}

// ---------------------------------------------------------------------------------------
// Export

FillFn make_fill(const Params& p, const Normaliser* obs, TensorId obs_w, const Normaliser* act, TensorId act_w) {
  return [&p, obs, obs_w, act, act_w](const TensorSpec& spec, float* dst) {
    torch::Tensor t = p[spec.id].detach().to(torch::kDouble);
    // Folding: W (x - m) / s + b = (W / s) x + (b - (W / s) m), in double.
    auto fold = [&](const Normaliser& nz, TensorId w) {
      const torch::Tensor wf = p[w].detach().to(torch::kDouble) / nz.std.to(torch::kDouble).unsqueeze(0);
      if (spec.id == w) t = wf;
      if (spec.id == next(w, 1)) t = t - torch::mv(wf, nz.mean.to(torch::kDouble));
    };
    if (obs != nullptr) fold(*obs, obs_w);
    if (act != nullptr) fold(*act, act_w);
    const torch::Tensor f = t.to(torch::kFloat).contiguous();
    if (f.numel() != static_cast<std::int64_t>(spec.rows) * spec.cols)
      throw std::runtime_error(std::string("shape mismatch at ") + tensor_name(spec.id));
    std::memcpy(dst, f.data_ptr<float>(), sizeof(float) * static_cast<std::size_t>(f.numel()));
  };
}

}  // namespace train
}  // namespace dc
