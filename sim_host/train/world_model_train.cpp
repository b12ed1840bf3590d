#include "train/world_model_train.hpp"

#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>

#include "train/export.hpp"
#include "train/loss_curve.hpp"
#include "train/wm_nets.hpp"

namespace dc {
namespace train {
namespace {

using torch::Tensor;
using Index = std::int64_t;

constexpr double kUnimix = 0.01;
constexpr double kFreeBits = 1.0;
constexpr double kDynWeight = 1.0, kRepWeight = 0.1, kBarlowWeight = 1.0, kBarlowLambda = 5e-3;
constexpr double kVicStdWeight = 1.0, kVicCovWeight = 1.0;
constexpr int kSigregKnots = 17;
constexpr double kSigregTMax = 3.0;
// The frozen kind's default SIGReg weight (0: SPEC's plain prediction MSE; see
// docs/world-models.md for the measurement behind the choice).
constexpr double kFrozenRegWeight = 0.0;
constexpr int kCandidates = 8;            // dream-quality pick test: recorded + 7 offsets
constexpr double kCandidateOffset = 0.5;  // offset sigma in units of the action std

// The frozen policy encoder is a JEPA with a constant encoder (wm_nets.hpp).
bool is_jepa(const std::string& kind) { return kind == "lewm" || kind == "ebjepa" || kind == "frozen"; }
bool uses_sigreg(const std::string& kind) { return kind == "lewm" || kind == "frozen"; }

// The one random source of the data pipeline (episode split, batches, eval picks).
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : g_(seed) {}
  Index below(Index n) { return static_cast<Index>(g_() % static_cast<std::uint64_t>(n)); }
  template <class T>
  void shuffle(std::vector<T>* v) {  // Fisher-Yates, the same on every standard library
    for (std::size_t i = v->size(); i > 1; --i) std::swap((*v)[i - 1], (*v)[static_cast<std::size_t>(below(static_cast<Index>(i)))]);
  }

 private:
  std::mt19937_64 g_;
};

struct Data {
  Tensor obs_n;    // steps x obs, normalised
  Tensor act_raw;  // steps x action
  Tensor act_n;    // steps x action, normalised
  Tensor feat;     // frozen kind: the constant encoder's output enc(o) of every step
  Normaliser obs, act;
  std::vector<int> train_eps, val_eps;
  std::vector<Index> train_starts, val_starts;  // windows of `window` steps inside one episode
  std::vector<Index> val_dream_starts;          // windows of dream_steps + 1 steps
  std::vector<Index> val_steps;                 // every step of the validation episodes
  Index train_steps = 0;
};

std::vector<Index> window_starts(const sim::DemoSet& d, const std::vector<int>& eps, Index window) {
  std::vector<Index> s;
  for (int e : eps) {
    const auto& ep = d.episodes[static_cast<std::size_t>(e)];
    const auto start = static_cast<Index>(ep.start), len = static_cast<Index>(ep.length);
    for (Index t = start; t + window <= start + len; ++t) s.push_back(t);
  }
  return s;
}

// Mean and std per column over the given rows (double). A column with std < 1e-3 (a
// constant) is only centred (std 1): dividing by its tiny std would turn the folded
// weights into huge numbers for no information.
Normaliser stats(const std::vector<float>& x, int cols, const sim::DemoSet& d, const std::vector<int>& eps) {
  std::vector<double> sum(static_cast<std::size_t>(cols), 0.0), sq(static_cast<std::size_t>(cols), 0.0);
  double n = 0;
  for (int e : eps) {
    const auto& ep = d.episodes[static_cast<std::size_t>(e)];
    for (std::uint64_t t = ep.start; t < ep.start + ep.length; ++t) {
      for (int c = 0; c < cols; ++c) {
        const double v = x[t * static_cast<std::uint64_t>(cols) + static_cast<std::uint64_t>(c)];
        sum[static_cast<std::size_t>(c)] += v;
        sq[static_cast<std::size_t>(c)] += v * v;
      }
      n += 1;
    }
  }
  Normaliser nz;
  nz.mean = torch::zeros({cols});
  nz.std = torch::zeros({cols});
  for (int c = 0; c < cols; ++c) {
    const double m = sum[static_cast<std::size_t>(c)] / n;
    const double var = std::max(0.0, sq[static_cast<std::size_t>(c)] / n - m * m);
    nz.mean[c] = m;
    const double sd = std::sqrt(var);
    nz.std[c] = sd < 1e-3 ? 1.0 : sd;
  }
  return nz;
}

// obs_stats: if given, the observation normalisation to use (the frozen kind: the policy's).
bool prepare(const sim::DemoSet& d, const WmConfig& cfg, const Normaliser* obs_stats, Rng* rng, Data* out,
             std::string* error) {
  const int n = static_cast<int>(d.episodes.size());
  if (n == 0 || d.obs_dim <= 0 || d.action_dim <= 0) {
    *error = "the demonstration file has no episodes";
    return false;
  }
  std::vector<int> order(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) order[static_cast<std::size_t>(i)] = i;
  rng->shuffle(&order);
  int n_val = n >= 2 ? std::max(1, static_cast<int>(std::lround(cfg.val_fraction * n))) : 0;
  n_val = std::min(n_val, n - 1);
  out->val_eps.assign(order.begin(), order.begin() + n_val);
  out->train_eps.assign(order.begin() + n_val, order.end());
  std::sort(out->val_eps.begin(), out->val_eps.end());
  std::sort(out->train_eps.begin(), out->train_eps.end());
  if (out->val_eps.empty()) out->val_eps = out->train_eps;  // one episode: validate on it
  const Index steps = static_cast<Index>(d.observations.size()) / d.obs_dim;
  out->obs = obs_stats != nullptr ? *obs_stats : stats(d.observations, d.obs_dim, d, out->train_eps);
  out->act = stats(d.actions, d.action_dim, d, out->train_eps);
  const Tensor obs = torch::from_blob(const_cast<float*>(d.observations.data()), {steps, d.obs_dim}, torch::kFloat).clone();
  out->act_raw = torch::from_blob(const_cast<float*>(d.actions.data()), {steps, d.action_dim}, torch::kFloat).clone();
  out->obs_n = out->obs.apply(obs);
  out->act_n = out->act.apply(out->act_raw);
  const Index window = is_jepa(cfg.kind) ? 1 + cfg.rollout : cfg.seq_len;
  out->train_starts = window_starts(d, out->train_eps, window);
  out->val_starts = window_starts(d, out->val_eps, window);
  out->val_dream_starts = window_starts(d, out->val_eps, cfg.dream_steps + 1);
  out->val_steps = window_starts(d, out->val_eps, 1);
  for (int e : out->train_eps) out->train_steps += static_cast<Index>(d.episodes[static_cast<std::size_t>(e)].length);
  if (out->train_starts.empty() || out->val_starts.empty()) {
    *error = "episodes are shorter than the training window";
    return false;
  }
  return true;
}

Tensor pick(const std::vector<Index>& starts, Index count, Rng* rng) {
  std::vector<Index> v(static_cast<std::size_t>(count));
  for (auto& x : v) x = starts[static_cast<std::size_t>(rng->below(static_cast<Index>(starts.size())))];
  return torch::tensor(v, torch::kLong);
}

// A fixed evaluation subset: up to `count` of the starts, spread evenly.
Tensor spread(const std::vector<Index>& starts, Index count) {
  const Index n = static_cast<Index>(starts.size());
  const Index k = std::min(n, count);
  std::vector<Index> v;
  for (Index i = 0; i < k; ++i) v.push_back(starts[static_cast<std::size_t>(i * n / k)]);
  return torch::tensor(v, torch::kLong);
}

// Rows idx + 0 .. idx + len - 1, as B x len x cols.
Tensor windows(const Tensor& x, const Tensor& idx, Index len) {
  const Tensor rows = (idx.unsqueeze(1) + torch::arange(len, torch::kLong).unsqueeze(0)).reshape({-1});
  return x.index_select(0, rows).reshape({idx.size(0), len, x.size(1)});
}

// ---------------------------------------------------------------------------------------
// JEPA losses

// SIGReg (LeWM): Epps-Pulley statistic of the batch projected on fixed unit directions.
Tensor sigreg(const Tensor& z, const Tensor& dirs) {
  const Tensor t = torch::linspace(0.0, kSigregTMax, kSigregKnots);
  const double dt = kSigregTMax / (kSigregKnots - 1);
  Tensor w = torch::full({kSigregKnots}, 2.0 * dt);
  w[0] = dt;
  w[kSigregKnots - 1] = dt;
  const Tensor phi = torch::exp(-0.5 * t * t);  // the N(0, 1) characteristic function
  w = w * phi;
  const Tensor xt = torch::matmul(z, dirs).unsqueeze(-1) * t;  // N x M x K
  const Tensor ecf_cos = torch::cos(xt).mean(0), ecf_sin = torch::sin(xt).mean(0);
  const Tensor err = (ecf_cos - phi).pow(2) + ecf_sin.pow(2);  // M x K
  return ((err * w).sum(-1) * static_cast<double>(z.size(0))).mean();
}

// VICReg (EB-JEPA): variance hinge + mean squared off-diagonal covariance.
Tensor vicreg(const Tensor& z) {
  const double n = static_cast<double>(z.size(0)), dd = static_cast<double>(z.size(1));
  const Tensor zc = z - z.mean(0, true);
  const Tensor var = zc.pow(2).sum(0) / (n - 1.0);
  const Tensor std_term = torch::relu(1.0 - torch::sqrt(var + 1e-4)).mean();
  const Tensor cov = torch::matmul(zc.t(), zc) / (n - 1.0);
  const Tensor off = (cov.pow(2).sum() - torch::diagonal(cov).pow(2).sum()) / (dd * (dd - 1.0));
  return kVicStdWeight * std_term + kVicCovWeight * off;
}

struct JepaTerms {
  Tensor total, pred, reg;
};

JepaTerms jepa_loss(const JepaNet& net, const WmConfig& cfg, const Tensor& dirs, const Data& data,
                    const Tensor& idx) {
  // rollout = 1: SPEC's one-step loss on (o_t, a_t, o_t+1). rollout = K > 1 (an option):
  // the predictor is also fed its own output for K steps, each step against sg(e(o_t+k)).
  const Index b = idx.size(0), k_max = cfg.rollout;
  // Step-major: rows k * b .. k * b + b - 1 are o_t+k. The frozen kind starts from the
  // precomputed (constant) features: the same values as net.encode(obs_n).
  const bool frozen = cfg.kind == "frozen";
  const Tensor o = windows(frozen ? data.feat : data.obs_n, idx, k_max + 1).transpose(0, 1).reshape({(k_max + 1) * b, -1});
  const Tensor z = frozen ? net.project(o) : net.encode(o);
  const Tensor a = windows(data.act_n, idx, k_max);
  JepaTerms t;
  Tensor zk = z.narrow(0, 0, b);
  t.pred = torch::zeros({});
  for (Index k = 0; k < k_max; ++k) {
    zk = net.predict(zk, a.select(1, k));
    t.pred = t.pred + torch::mse_loss(zk, z.narrow(0, (k + 1) * b, b).detach()) / static_cast<double>(k_max);
  }
  const Tensor zr = z.narrow(0, 0, 2 * b);
  if (cfg.reg_weight == 0.0) {  // logged only (the frozen kind's plain MSE): no graph
    torch::NoGradGuard ng;
    t.reg = uses_sigreg(cfg.kind) ? sigreg(zr.detach(), dirs) : vicreg(zr.detach());
    t.total = t.pred;
  } else {
    t.reg = uses_sigreg(cfg.kind) ? sigreg(zr, dirs) : vicreg(zr);
    t.total = t.pred + cfg.reg_weight * t.reg;
  }
  return t;
}

// ---------------------------------------------------------------------------------------
// RSSM losses

Tensor unimix_probs(const RssmNet& net, const Tensor& logits) {
  const Tensor l = logits.reshape({logits.size(0), net.cats(), net.classes()});
  return (1.0 - kUnimix) * torch::softmax(l, -1) + kUnimix / net.classes();
}

Tensor kl(const Tensor& q, const Tensor& p) {  // per row, summed over categoricals
  return (q * (torch::log(q) - torch::log(p))).sum({-1, -2});
}

// Straight-through one-hot sample (Gumbel-max on the unimix probabilities).
Tensor st_sample(const RssmNet& net, const Tensor& q) {
  const Tensor u = torch::rand(q.sizes()).clamp(1e-10, 1.0 - 1e-7);
  const Tensor idx = (torch::log(q) - torch::log(-torch::log(u))).argmax(-1);
  const Tensor hard = torch::one_hot(idx, net.classes()).to(torch::kFloat);
  return (hard + q - q.detach()).reshape({q.size(0), net.stoch()});
}

struct RssmTerms {
  Tensor total, dyn, rep, barlow, kl;
};

RssmTerms rssm_loss(const RssmNet& net, const Data& data, const Tensor& idx, Index len, bool sample) {
  const Index b = idx.size(0);
  const Tensor obs = windows(data.obs_n, idx, len), act = windows(data.act_raw, idx, len);
  const Tensor e = net.embed(obs.reshape({b * len, -1})).reshape({b, len, -1});
  Tensor h = torch::zeros({b, net.deter()});
  Tensor z;
  std::vector<Tensor> feats, dyn, rep, raw;
  for (Index t = 0; t < len; ++t) {
    if (t > 0) h = net.gru(h, z, act.select(1, t - 1));
    const Tensor post = net.post_logits(h, e.select(1, t));
    const Tensor q = unimix_probs(net, post);
    if (t > 0) {
      const Tensor p = unimix_probs(net, net.prior_logits(h));
      dyn.push_back(torch::clamp_min(kl(q.detach(), p), kFreeBits));
      rep.push_back(torch::clamp_min(kl(q, p.detach()), kFreeBits));
      raw.push_back(kl(q, p).detach());
    }
    z = sample ? st_sample(net, q) : net.mode(post);
    feats.push_back(torch::cat({h, z}, -1));
  }
  RssmTerms r;
  r.dyn = torch::cat(dyn).mean();
  r.rep = torch::cat(rep).mean();
  r.kl = torch::cat(raw).mean();
  // Barlow Twins between the projected features and the stop-gradient embeddings.
  const Tensor f = torch::nn::functional::linear(torch::cat(feats, 0), net.barlow_proj_w, net.barlow_proj_b);
  const Tensor emb = e.transpose(0, 1).reshape({b * len, -1}).detach();  // same (t, b) order as feats
  auto standardise = [](const Tensor& x) {
    const Tensor xc = x - x.mean(0, true);
    return xc / torch::sqrt(xc.pow(2).mean(0, true) + 1e-5);
  };
  const Tensor c = torch::matmul(standardise(f).t(), standardise(emb)) / static_cast<double>(f.size(0));
  const Tensor diag = torch::diagonal(c);
  r.barlow = (diag - 1.0).pow(2).sum() + kBarlowLambda * (c.pow(2).sum() - diag.pow(2).sum());
  r.total = kDynWeight * r.dyn + kRepWeight * r.rep + kBarlowWeight * r.barlow;
  return r;
}

// ---------------------------------------------------------------------------------------
// Dream quality (the runtime's paths: encode, then predict with the recorded actions)

using EncodeFn = std::function<Tensor(const Tensor&)>;            // normalised obs -> latent
using PredictFn = std::function<Tensor(const Tensor&, const Tensor&)>;  // latent, raw action

// Distances over columns [from, end) of the latent (0: all; the RSSM's z part: deter).
void dream_quality(const Data& data, const WmConfig& cfg, const EncodeFn& encode, const PredictFn& predict,
                   Index from, Rng* rng, WmReport* rep) {
  torch::NoGradGuard ng;
  const Tensor idx = spread(data.val_dream_starts, 256);
  const Index s = idx.size(0), c = kCandidates;
  const Index a_dim = data.act_raw.size(1);
  // Candidate 0 replays the recorded actions; 1..7 add a constant offset per chunk.
  Tensor offset = torch::randn({s, c, a_dim}) * (kCandidateOffset * data.act.std);
  offset.select(1, 0).zero_();
  const Tensor z0 = encode(data.obs_n.index_select(0, idx));
  Tensor state = z0.unsqueeze(1).expand({s, c, z0.size(1)}).reshape({s * c, z0.size(1)}).contiguous();
  double sum = 0, sum_static = 0, picks = 0, sum_part = 0;
  for (Index k = 1; k <= cfg.dream_steps; ++k) {
    const Tensor a = (data.act_raw.index_select(0, idx + k - 1).unsqueeze(1) + offset).reshape({s * c, a_dim});
    state = predict(state, a);
    const Tensor target = encode(data.obs_n.index_select(0, idx + k));
    const Tensor d = (state.reshape({s, c, -1}) - target.unsqueeze(1)).norm(2, -1);  // s x c
    const double mean0 = d.select(1, 0).mean().item<double>();
    sum += mean0;
    const Index w = state.size(1) - from;
    sum_part += (state.reshape({s, c, -1}).select(1, 0).narrow(1, from, w) - target.narrow(1, from, w))
                    .norm(2, -1).mean().item<double>();
    if (k == 1) rep->dream1_dist = mean0;
    sum_static += (z0 - target).norm(2, -1).mean().item<double>();
    picks += (d.argmin(1) == 0).to(torch::kDouble).mean().item<double>();
  }
  rep->dream_dist = sum / cfg.dream_steps;
  rep->static_dist = sum_static / cfg.dream_steps;
  rep->dream_part_dist = sum_part / cfg.dream_steps;
  rep->pick_rate = picks / cfg.dream_steps;
  const Tensor i = pick(data.val_steps, 4096, rng), j = pick(data.val_steps, 4096, rng);
  rep->random_dist = (encode(data.obs_n.index_select(0, i)) - encode(data.obs_n.index_select(0, j)))
                         .norm(2, -1).mean().item<double>();
}

double to_d(const Tensor& t) { return t.item<double>(); }

nlohmann::json sizes_json(const WmConfig& c) {
  if (is_jepa(c.kind))
    return {{"hidden", c.hidden}, {"embed", c.embed}, {"latent", c.latent}, {"action_hidden", c.action_hidden},
            {"action_embed", c.action_embed}, {"pred_hidden", c.pred_hidden}};
  return {{"hidden", c.hidden}, {"embed", c.embed}, {"deter", c.deter}, {"stoch_cats", c.cats},
          {"stoch_classes", c.classes}, {"blocks", c.blocks}};
}

std::vector<double> to_vec(const Tensor& t) {
  std::vector<double> v;
  for (Index i = 0; i < t.numel(); ++i) v.push_back(t[i].item<double>());
  return v;
}

std::string base_name(const std::string& p) {
  const auto s = p.find_last_of('/');
  return s == std::string::npos ? p : p.substr(s + 1);
}

}  // namespace

bool train_world_model(const sim::DemoSet& demos, const std::string& demo_name, const WmConfig& cfg_in,
                       const std::string& out_path, WmReport* rep, std::string* error, TrainedWm* keep) {
  WmConfig cfg = cfg_in;
  const bool jepa = is_jepa(cfg.kind);
  if (!jepa && cfg.kind != "rssm") {
    *error = "unknown world-model kind '" + cfg.kind + "' (lewm, ebjepa, rssm, frozen)";
    return false;
  }
  const bool frozen = cfg.kind == "frozen";
  if (cfg.reg_weight < 0) cfg.reg_weight = frozen ? kFrozenRegWeight : 0.1;
  PolicyFeatures pf;
  if (frozen) {
    if (cfg.policy.empty()) {
      *error = "--kind frozen needs --policy POLICY.dcm";
      return false;
    }
    LoadedModel pol;
    if (!load_model_file(cfg.policy, &pol, error)) return false;
    if (!read_policy_features(pol.view, &pf, error)) return false;
    if (pol.view.dims[kDimObs] != static_cast<std::uint32_t>(demos.obs_dim)) {
      *error = "--policy: observation size " + std::to_string(pol.view.dims[kDimObs]) + ", the demos have " +
               std::to_string(demos.obs_dim);
      return false;
    }
    // The encoder's sizes are the policy's: enc.w0 is its first layer (hidden x obs),
    // enc.w1 the identity (embed = hidden); proj's hidden is the same file slot.
    cfg.hidden = cfg.embed = pf.hidden;
    cfg.rms_eps = pf.rms_eps;
  }
  if (cfg.batch <= 0) cfg.batch = jepa ? 256 : 16;
  if (cfg.lr <= 0) cfg.lr = jepa ? 1e-3 : 3e-4;
  if (cfg.steps <= 0 || cfg.log_every <= 0 || cfg.seq_len < 2 || cfg.threads <= 0 || cfg.rollout < 1) {
    *error = "steps, log-every, threads and rollout must be positive, seq-len at least 2";
    return false;
  }
  torch::set_num_threads(cfg.threads);
  torch::manual_seed(cfg.seed);
  Rng rng(cfg.seed);
  Data data;
  if (!prepare(demos, cfg, frozen ? &pf.obs : nullptr, &rng, &data, error)) return false;

  ModelDims dims;
  dims[kDimObs] = static_cast<std::uint32_t>(demos.obs_dim);
  dims[kDimAction] = static_cast<std::uint32_t>(demos.action_dim);
  dims[kDimHidden] = static_cast<std::uint32_t>(cfg.hidden);
  dims[kDimEmbed] = static_cast<std::uint32_t>(cfg.embed);
  if (jepa) {
    dims[kDimLatent] = static_cast<std::uint32_t>(cfg.latent);
    dims[kDimActionHidden] = static_cast<std::uint32_t>(cfg.action_hidden);
    dims[kDimActionEmbed] = static_cast<std::uint32_t>(cfg.action_embed);
    dims[kDimPredHidden] = static_cast<std::uint32_t>(cfg.pred_hidden);
  } else {
    dims[kDimDeter] = static_cast<std::uint32_t>(cfg.deter);
    dims[kDimStochCats] = static_cast<std::uint32_t>(cfg.cats);
    dims[kDimStochClasses] = static_cast<std::uint32_t>(cfg.classes);
    dims[kDimBlocks] = static_cast<std::uint32_t>(cfg.blocks);
    if (cfg.blocks <= 0 || cfg.deter % cfg.blocks != 0) {
      *error = "blocks must divide deter";
      return false;
    }
  }
  std::unique_ptr<JepaNet> jnet;
  std::unique_ptr<RssmNet> rnet;
  std::vector<Tensor> params;
  Tensor dirs;
  if (jepa) {
    jnet = std::make_unique<JepaNet>(dims, cfg.rms_eps, cfg.ln_eps);
    if (frozen) {
      freeze_policy_encoder(jnet.get(), pf);
      torch::NoGradGuard ng;
      data.feat = jnet->features(data.obs_n);
    }
    params = jnet->params.trainable();
    dirs = torch::randn({cfg.latent, cfg.sigreg_dirs});
    dirs = dirs / dirs.norm(2, 0, true);  // fixed unit directions
  } else {
    rnet = std::make_unique<RssmNet>(dims, cfg.rms_eps, cfg.ln_eps);
    params = rnet->params.all();
    params.push_back(rnet->barlow_proj_w);
    params.push_back(rnet->barlow_proj_b);
  }
  torch::optim::Adam opt(params, torch::optim::AdamOptions(cfg.lr));

  const std::vector<std::string> train_terms =
      jepa ? std::vector<std::string>{"loss", "pred", "reg"}
           : std::vector<std::string>{"loss", "dyn", "rep", "barlow", "kl"};
  std::vector<std::string> columns = train_terms;
  for (const auto& t : train_terms) columns.push_back("val_" + t);
  LossCurve curve(columns);
  const Tensor val_idx = spread(data.val_starts, jepa ? 1024 : 64);

  auto eval_terms = [&](const Tensor& idx, bool sample) {
    std::vector<double> v;
    if (jepa) {
      const JepaTerms t = jepa_loss(*jnet, cfg, dirs, data, idx);
      v = {to_d(t.total), to_d(t.pred), to_d(t.reg)};
    } else {
      const RssmTerms t = rssm_loss(*rnet, data, idx, cfg.seq_len, sample);
      v = {to_d(t.total), to_d(t.dyn), to_d(t.rep), to_d(t.barlow), to_d(t.kl)};
    }
    return v;
  };

  const std::string what = "train wm " + cfg.kind;
  std::vector<double> window(train_terms.size(), 0.0);
  int in_window = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (int step = 1; step <= cfg.steps; ++step) {
    const Tensor idx = pick(data.train_starts, cfg.batch, &rng);
    std::vector<double> v;
    Tensor loss;
    if (jepa) {
      const JepaTerms t = jepa_loss(*jnet, cfg, dirs, data, idx);
      loss = t.total;
      v = {to_d(t.total), to_d(t.pred), to_d(t.reg)};
    } else {
      const RssmTerms t = rssm_loss(*rnet, data, idx, cfg.seq_len, true);
      loss = t.total;
      v = {to_d(t.total), to_d(t.dyn), to_d(t.rep), to_d(t.barlow), to_d(t.kl)};
    }
    opt.zero_grad();
    loss.backward();
    if (cfg.grad_clip > 0) torch::nn::utils::clip_grad_norm_(params, cfg.grad_clip);
    opt.step();
    for (std::size_t i = 0; i < v.size(); ++i) window[i] += v[i];
    ++in_window;
    if (step % cfg.log_every == 0 || step == cfg.steps) {
      std::vector<double> row;
      for (double w : window) row.push_back(w / in_window);
      std::vector<double> val;
      {
        torch::NoGradGuard ng;
        val = eval_terms(val_idx, false);
      }
      row.insert(row.end(), val.begin(), val.end());
      curve.add(step, row);
      std::fill(window.begin(), window.end(), 0.0);
      in_window = 0;
      if (cfg.progress) {
        char tail[160];
        std::snprintf(tail, sizeof tail, "loss %.4f  %s %.4f  val %.4f", row[0], jepa ? "pred" : "kl",
                      jepa ? row[1] : row[4], val[0]);
        print_progress(what, step, cfg.steps, tail);
      }
    }
  }
  rep->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  rep->ms_per_1000 = 1e6 * rep->seconds / cfg.steps;
  rep->terms = columns;
  {
    torch::NoGradGuard ng;
    // The one-step prediction loss on fixed train / val sets of the same size (JEPA:
    // latent MSE; RSSM: KL(q || p) of the prior against the posterior, nats).
    const Tensor tr = spread(data.train_starts, jepa ? 2048 : 128), va = spread(data.val_starts, jepa ? 2048 : 128);
    rep->train_pred = eval_terms(tr, false)[jepa ? 1 : 4];
    rep->val_pred = eval_terms(va, false)[jepa ? 1 : 4];
  }
  const int rows = curve.rows();
  rep->first_logged_rows = rows;
  rep->head_loss = curve.head_mean(0, 10);
  rep->tail_loss = curve.tail_mean(0, 10);

  // Evaluation in the runtime's terms.
  if (jepa) {
    dream_quality(data, cfg, [&](const Tensor& o) { return jnet->encode(o); },
                  [&](const Tensor& z, const Tensor& a) { return jnet->predict(z, data.act.apply(a)); }, 0, &rng,
                  rep);
  } else {
    dream_quality(data, cfg, [&](const Tensor& o) { return rnet->encode(o); },
                  [&](const Tensor& s, const Tensor& a) { return rnet->predict(s, a); }, rnet->deter(), &rng, rep);
  }

  // Metadata: the full config, the data provenance, the final terms. No timings (the
  // file must be the same for the same seed and thread count).
  nlohmann::json final_terms = nlohmann::json::object();
  {
    torch::NoGradGuard ng;
    std::vector<double> last;
    // The last logged row (train window means and validation).
    last = std::vector<double>(columns.size(), 0.0);
    for (std::size_t c = 0; c < columns.size(); ++c) last[c] = curve.tail_mean(static_cast<int>(c), 1);
    rep->final_terms = last;
    for (std::size_t c = 0; c < columns.size(); ++c) final_terms[columns[c]] = last[c];
  }
  nlohmann::json loss;
  if (cfg.kind == "lewm")
    loss = {{"pred", "latent MSE, stop-gradient target"}, {"rollout", cfg.rollout}, {"regulariser", "sigreg"},
            {"reg_weight", cfg.reg_weight}, {"sigreg_dirs", cfg.sigreg_dirs}, {"sigreg_knots", kSigregKnots},
            {"sigreg_t_max", kSigregTMax}};
  else if (frozen)
    loss = {{"pred", "latent MSE, stop-gradient target"}, {"rollout", cfg.rollout},
            {"regulariser", cfg.reg_weight > 0 ? "sigreg" : "none (sigreg logged only)"},
            {"reg_weight", cfg.reg_weight}, {"sigreg_dirs", cfg.sigreg_dirs}, {"sigreg_knots", kSigregKnots},
            {"sigreg_t_max", kSigregTMax}};
  else if (cfg.kind == "ebjepa")
    loss = {{"pred", "latent MSE, stop-gradient target"}, {"rollout", cfg.rollout}, {"regulariser", "vicreg"},
            {"reg_weight", cfg.reg_weight}, {"std_weight", kVicStdWeight}, {"cov_weight", kVicCovWeight}};
  else
    loss = {{"prediction", 0.0}, {"dyn", kDynWeight}, {"rep", kRepWeight}, {"barlow", kBarlowWeight},
            {"barlow_lambda", kBarlowLambda}, {"free_bits", kFreeBits}, {"unimix", kUnimix},
            {"seq_len", cfg.seq_len}};
  nlohmann::json meta = {
      {"trainer", "dreamchunk train wm"},
      {"kind", cfg.kind},
      {"sizes", sizes_json(cfg)},
      {"steps", cfg.steps},
      {"batch", cfg.batch},
      {"lr", cfg.lr},
      {"optimizer", "adam"},
      {"grad_clip", cfg.grad_clip},
      {"seed", cfg.seed},
      {"threads", cfg.threads},
      {"loss", loss},
      {"normalisation",
       {{"obs", frozen ? "the policy's pol.obs_mean/pol.obs_std folded into enc.w0/enc.b0"
                       : "mean/std of the training episodes folded into enc.w0/enc.b0"},
        {"action", jepa ? "mean/std folded into act.w0/act.b0"
                        : "none: the GRU sees raw actions through a/max(|a|,1), as the runtime does"},
        {"obs_mean", to_vec(data.obs.mean)},
        {"obs_std", to_vec(data.obs.std)},
        {"act_mean", to_vec(data.act.mean)},
        {"act_std", to_vec(data.act.std)}}},
      {"demos",
       {{"file", base_name(demo_name)},
        {"task", demos.task},
        {"episodes", demos.episodes.size()},
        {"train_episodes", data.train_eps.size()},
        {"val_episodes", data.val_eps.size()},
        {"train_steps", data.train_steps},
        {"control_hz", demos.control_hz},
        {"sigma_exposure", demos.sigma_exposure}}},
      {"final", final_terms},
      {"eval",
       {{"train_pred", rep->train_pred},
        {"val_pred", rep->val_pred},
        {"dream_steps", cfg.dream_steps},
        {"dream_dist", rep->dream_dist},
        {"dream1_dist", rep->dream1_dist},
        {"static_dist", rep->static_dist},
        {"random_pair_dist", rep->random_dist},
        {"dream_ratio", rep->dream_dist / rep->random_dist},
        {"dream_dist_z", rep->dream_part_dist},
        {"pick_rate", rep->pick_rate},
        {"pick_offset_std", kCandidateOffset}}}};
  if (frozen)
    meta["frozen_encoder"] = {
        {"policy_file", base_name(cfg.policy)},
        {"features", "pol.w0 observation columns on the policy-normalised observation, bias pol.b0 + "
                     "(pol.w0 time columns) phi(0), RMSNorm pol.norm0, SiLU: the policy's first layer at x = 0, tau = 0"},
        {"frozen", "enc.w0 enc.b0 enc.norm0 (the policy's normalisation folded in); enc.w1 = identity, enc.b1 = 0"},
        {"trainable", "proj (MLP hidden -> hidden -> latent), latent LayerNorm, act, pred, pred LayerNorm"},
        {"policy_hidden", pf.hidden},
        {"policy_chunk", pf.chunk},
        {"policy_time_features", pf.time_features}};
  rep->metadata = meta.dump();

  if (!cfg.csv.empty() && !curve.write(cfg.csv, cfg.png, what, error)) return false;
  if (!out_path.empty()) {
    const Normaliser* act = jepa ? &data.act : nullptr;
    const Params& p = jepa ? jnet->params : rnet->params;
    if (!export_model_file(out_path, jepa ? ModelKind::kJepa : ModelKind::kRssm, dims, cfg.rms_eps, cfg.ln_eps,
                           make_fill(p, &data.obs, TensorId::kEncW0, act, TensorId::kActW0), rep->metadata, error))
      return false;
  }
  if (keep != nullptr) {
    keep->kind = cfg.kind;
    keep->jepa = std::move(jnet);
    keep->rssm = std::move(rnet);
    keep->obs = data.obs;
    keep->act = data.act;
    if (!jepa) {  // the RSSM sees raw actions
      keep->act.mean = torch::zeros({demos.action_dim});
      keep->act.std = torch::ones({demos.action_dim});
    }
  }
  return true;
}

void add_world_model_command(CLI::App* train) {
  auto cfg = std::make_shared<WmConfig>();
  auto demos_path = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  CLI::App* wm = train->add_subcommand("wm", "Train a world model (LeWM, EB-JEPA, RSSM or frozen policy encoder) on demonstrations");
  wm->add_option("--kind", cfg->kind, "lewm | ebjepa | rssm | frozen (ablation: the policy's features, --policy)")
      ->required()
      ->check(CLI::IsMember({"lewm", "ebjepa", "rssm", "frozen"}));
  wm->add_option("--policy", cfg->policy, "frozen: flow-policy file (kind 3) whose first layer is the encoder");
  wm->add_option("--demos", *demos_path, "Demonstration file (dreamchunk collect)")->required();
  wm->add_option("--out", *out, "Model file to write (.dcm)")->required();
  wm->add_option("--steps", cfg->steps, "Optimiser steps")->capture_default_str();
  wm->add_option("--batch", cfg->batch, "Batch: transitions (JEPA, 256) or sequences (RSSM, 16)");
  wm->add_option("--lr", cfg->lr, "Adam learning rate (1e-3 JEPA, 3e-4 RSSM)");
  wm->add_option("--seed", cfg->seed, "Seed (initialisation, split, batches)")->capture_default_str();
  wm->add_option("--threads", cfg->threads, "Torch threads")->capture_default_str();
  wm->add_option("--csv", cfg->csv, "Loss curves (every term, train and validation) as CSV");
  wm->add_option("--png", cfg->png, "Loss curves as PNG (gnuplot; needs --csv)");
  wm->add_option("--hidden", cfg->hidden, "Encoder / MLP hidden width")->capture_default_str();
  wm->add_option("--embed", cfg->embed, "Encoder output")->capture_default_str();
  wm->add_option("--latent", cfg->latent, "JEPA latent")->capture_default_str();
  wm->add_option("--action-hidden", cfg->action_hidden, "JEPA action encoder hidden")->capture_default_str();
  wm->add_option("--action-embed", cfg->action_embed, "JEPA action embedding")->capture_default_str();
  wm->add_option("--pred-hidden", cfg->pred_hidden, "JEPA predictor hidden")->capture_default_str();
  wm->add_option("--deter", cfg->deter, "RSSM deterministic state")->capture_default_str();
  wm->add_option("--cats", cfg->cats, "RSSM categoricals")->capture_default_str();
  wm->add_option("--classes", cfg->classes, "RSSM classes per categorical")->capture_default_str();
  wm->add_option("--blocks", cfg->blocks, "RSSM GRU blocks")->capture_default_str();
  wm->add_option("--seq-len", cfg->seq_len, "RSSM training sequence length")->capture_default_str();
  wm->add_option("--val-fraction", cfg->val_fraction, "Episodes held out for validation")->capture_default_str();
  wm->add_option("--reg-weight", cfg->reg_weight, "JEPA regulariser weight (default 0.1; frozen: 0, plain MSE)");
  wm->add_option("--sigreg-dirs", cfg->sigreg_dirs, "SIGReg projections")->capture_default_str();
  wm->add_option("--log-every", cfg->log_every, "Steps per CSV row")->capture_default_str();
  wm->add_option("--rollout", cfg->rollout, "JEPA: predictor steps in the loss (1 = SPEC's one-step loss)")
      ->capture_default_str();
  wm->callback([cfg, demos_path, out]() {
    sim::DemoSet demos;
    std::string error;
    if (!sim::read_demos(*demos_path, &demos, &error)) {
      std::fprintf(stderr, "error: %s\n", error.c_str());
      throw CLI::RuntimeError(1);
    }
    if (!cfg->png.empty() && cfg->csv.empty()) cfg->csv = cfg->png + ".csv";
    WmReport rep;
    if (!train_world_model(demos, *demos_path, *cfg, *out, &rep, &error)) {
      std::fprintf(stderr, "error: %s\n", error.c_str());
      throw CLI::RuntimeError(1);
    }
    std::printf("%s: %s world model, %d steps in %.1f s (%.1f s per 1000 steps, %d threads)\n", out->c_str(),
                cfg->kind.c_str(), cfg->steps, rep.seconds, rep.ms_per_1000 / 1000.0, cfg->threads);
    std::printf("%s prediction loss: train %.5f  val %.5f (%s)\n",
                cfg->kind != "rssm" && cfg->rollout > 1 ? "rollout" : "one-step", rep.train_pred, rep.val_pred,
                cfg->kind == "rssm"   ? "KL(q||p), nats"
                : cfg->rollout > 1 ? "latent MSE, mean over the rollout steps"
                                   : "latent MSE");
    std::printf("dream (%d steps, recorded actions) vs encoded observations: %.4f; step 1 %.4f; "
                "no-motion %.4f; random pairs %.4f; ratio %.3f; pick rate %.3f (chance %.3f)\n",
                cfg->dream_steps, rep.dream_dist, rep.dream1_dist, rep.static_dist, rep.random_dist,
                rep.dream_dist / rep.random_dist, rep.pick_rate, 1.0 / kCandidates);
    if (cfg->kind == "rssm")
      std::printf("z part only (the one-hot stochastic state): dream %.4f; ratio %.3f\n", rep.dream_part_dist,
                  rep.dream_part_dist / rep.random_dist);
    if (!cfg->csv.empty()) std::printf("curves: %s%s%s\n", cfg->csv.c_str(), cfg->png.empty() ? "" : ", ", cfg->png.c_str());
  });
}

}  // namespace train
}  // namespace dc
