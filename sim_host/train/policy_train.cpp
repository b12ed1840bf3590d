#include "train/policy_train.hpp"

#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <random>

#include <nlohmann/json.hpp>

#include "dreamchunk/error.hpp"
#include "dreamchunk/model_format.hpp"
#include "policy/flow_policy.hpp"
#include "tasks/task.hpp"
#include "train/export.hpp"
#include "train/loss_curve.hpp"
#include "train/train_cli.hpp"

namespace dc {
namespace train {
namespace {

constexpr float kRmsEps = 1e-6f;
constexpr double kPi = 3.14159265358979323846;

// RMSNorm as the core computes it: scale * x / sqrt(mean(x^2) + eps).
struct RmsNormImpl : torch::nn::Module {
  explicit RmsNormImpl(int64_t dim) { scale = register_parameter("scale", torch::ones({dim})); }
  torch::Tensor forward(const torch::Tensor& x) {
    return x * torch::rsqrt(x.pow(2).mean(-1, true) + kRmsEps) * scale;
  }
  torch::Tensor scale;
};
TORCH_MODULE(RmsNorm);

// The velocity MLP of docs/model-format.md (kind 3): three Linear + RMSNorm + SiLU, Linear.
struct VelocityNetImpl : torch::nn::Module {
  VelocityNetImpl(int64_t in, int64_t hidden, int64_t out)
      : l0(register_module("l0", torch::nn::Linear(in, hidden))),
        l1(register_module("l1", torch::nn::Linear(hidden, hidden))),
        l2(register_module("l2", torch::nn::Linear(hidden, hidden))),
        l3(register_module("l3", torch::nn::Linear(hidden, out))),
        n0(register_module("n0", RmsNorm(hidden))),
        n1(register_module("n1", RmsNorm(hidden))),
        n2(register_module("n2", RmsNorm(hidden))) {
    // A small output layer: the initial velocity field is near zero.
    torch::NoGradGuard g;
    l3->weight.mul_(0.1);
    l3->bias.zero_();
  }
  torch::Tensor forward(const torch::Tensor& x) {
    torch::Tensor h = torch::silu(n0(l0(x)));
    h = torch::silu(n1(l1(h)));
    h = torch::silu(n2(l2(h)));
    return l3(h);
  }
  torch::nn::Linear l0, l1, l2, l3;
  RmsNorm n0, n1, n2;
};
TORCH_MODULE(VelocityNet);

// phi(tau) exactly as policy/flow_policy.cpp: sin(pi 2^j tau), cos(pi 2^j tau).
torch::Tensor time_features(const torch::Tensor& tau, int count) {
  std::vector<torch::Tensor> f;
  for (int j = 0; j < count / 2; ++j) {
    const double w = kPi * static_cast<double>(1 << j);
    f.push_back(torch::sin(tau * w));
    f.push_back(torch::cos(tau * w));
  }
  return torch::stack(f, 1);
}

struct Dataset {
  torch::Tensor obs;     // samples x O, normalised
  torch::Tensor chunks;  // samples x H*A, normalised
};

// Per-dimension mean and std over rows; a constant dimension gets std 1.
void stats(const std::vector<float>& data, int dim, std::vector<float>* mean, std::vector<float>* stdev) {
  const std::size_t rows = data.size() / static_cast<std::size_t>(dim);
  mean->assign(static_cast<std::size_t>(dim), 0.0f);
  stdev->assign(static_cast<std::size_t>(dim), 1.0f);
  for (int i = 0; i < dim; ++i) {
    double s = 0, s2 = 0;
    for (std::size_t r = 0; r < rows; ++r) {
      const double v = data[r * static_cast<std::size_t>(dim) + static_cast<std::size_t>(i)];
      s += v;
      s2 += v * v;
    }
    const double m = rows ? s / static_cast<double>(rows) : 0.0;
    const double var = rows ? s2 / static_cast<double>(rows) - m * m : 0.0;
    (*mean)[static_cast<std::size_t>(i)] = static_cast<float>(m);
    (*stdev)[static_cast<std::size_t>(i)] = var > 1e-10 ? static_cast<float>(std::sqrt(var)) : 1.0f;
  }
}

// The chunk target of action i at step t + k: the recorded action, minus the observation's
// entry i at t for the first `relative` actions (joint targets relative to the joints
// measured when the chunk is sampled). Past an episode's end the last action repeats.
float target(const sim::DemoSet& d, const sim::DemoEpisode& ep, int t, int k, int i, int relative) {
  const auto len = static_cast<int>(ep.length);
  const std::size_t r = ep.start + static_cast<std::size_t>(std::min(t + k, len - 1));
  const std::size_t row = ep.start + static_cast<std::size_t>(t);
  const float a = d.actions[r * static_cast<std::size_t>(d.action_dim) + static_cast<std::size_t>(i)];
  return i < relative ? a - d.observations[row * static_cast<std::size_t>(d.obs_dim) + static_cast<std::size_t>(i)] : a;
}

// Every chunk target of the episodes, rows of action_dim (for the normalisation).
std::vector<float> all_targets(const sim::DemoSet& d, const std::vector<int>& episodes, int chunk, int relative) {
  std::vector<float> out;
  for (int e : episodes) {
    const sim::DemoEpisode& ep = d.episodes[static_cast<std::size_t>(e)];
    for (int t = 0; t < static_cast<int>(ep.length); ++t)
      for (int k = 0; k < chunk; ++k)
        for (int i = 0; i < d.action_dim; ++i) out.push_back(target(d, ep, t, k, i, relative));
  }
  return out;
}

Dataset build(const sim::DemoSet& d, const std::vector<int>& episodes, int chunk, int relative, const std::vector<float>& om,
              const std::vector<float>& os, const std::vector<float>& am, const std::vector<float>& as) {
  const int O = d.obs_dim, A = d.action_dim;
  std::vector<float> obs, ch;
  for (int e : episodes) {
    const sim::DemoEpisode& ep = d.episodes[static_cast<std::size_t>(e)];
    const auto len = static_cast<int>(ep.length);
    for (int t = 0; t < len; ++t) {
      const std::size_t row = ep.start + static_cast<std::size_t>(t);
      for (int i = 0; i < O; ++i)
        obs.push_back((d.observations[row * static_cast<std::size_t>(O) + static_cast<std::size_t>(i)] - om[static_cast<std::size_t>(i)]) / os[static_cast<std::size_t>(i)]);
      for (int k = 0; k < chunk; ++k)
        for (int i = 0; i < A; ++i)
          ch.push_back((target(d, ep, t, k, i, relative) - am[static_cast<std::size_t>(i)]) / as[static_cast<std::size_t>(i)]);
    }
  }
  Dataset out;
  const auto n = static_cast<int64_t>(obs.size() / static_cast<std::size_t>(O));
  out.obs = torch::from_blob(obs.data(), {n, O}, torch::kFloat32).clone();
  out.chunks = torch::from_blob(ch.data(), {n, static_cast<int64_t>(chunk) * A}, torch::kFloat32).clone();
  return out;
}

// Flow-matching loss on rows idx of ds, with tau and eps from the global generator.
torch::Tensor fm_loss(VelocityNet& net, const Dataset& ds, const torch::Tensor& idx, int tf) {
  const torch::Tensor o = ds.obs.index_select(0, idx), a = ds.chunks.index_select(0, idx);
  const torch::Tensor tau = torch::rand({idx.size(0)});
  const torch::Tensor eps = torch::randn_like(a);
  const torch::Tensor x = (1 - tau.unsqueeze(1)) * eps + tau.unsqueeze(1) * a;
  const torch::Tensor v = net->forward(torch::cat({o, x, time_features(tau, tf)}, 1));
  return torch::mse_loss(v, a - eps);
}

void copy_tensor(const torch::Tensor& t, float* dst) {
  const torch::Tensor c = t.detach().contiguous().to(torch::kFloat32);
  std::memcpy(dst, c.data_ptr<float>(), static_cast<std::size_t>(c.numel()) * sizeof(float));
}

}  // namespace

bool train_policy(const sim::DemoSet& demos, const PolicyTrainConfig& cfg, const std::string& out_path,
                  const std::string& csv, const std::string& png, PolicyTrainReport* report, std::string* error) {
  const auto t0 = std::chrono::steady_clock::now();
  int chunk = cfg.chunk;
  if (chunk <= 0) {
    std::unique_ptr<sim::SimTask> task = sim::make_task(demos.task);
    chunk = task ? task->spec().chunk_length : 0;
  }
  if (chunk <= 0 || demos.obs_dim <= 0 || demos.action_dim <= 0 || cfg.time_features % 2 != 0 || cfg.hidden <= 0) {
    *error = "bad configuration (chunk length, dimensions or time features)";
    return false;
  }
  std::vector<int> episodes;
  for (std::size_t e = 0; e < demos.episodes.size(); ++e)
    if (!cfg.successful_only || demos.episodes[e].success) episodes.push_back(static_cast<int>(e));
  if (episodes.size() < 2) {
    *error = "need at least two (successful) demonstration episodes";
    return false;
  }
  const auto n_val = std::max<std::size_t>(1, static_cast<std::size_t>(cfg.val_fraction * static_cast<double>(episodes.size())));
  const std::vector<int> train_eps(episodes.begin(), episodes.end() - static_cast<std::ptrdiff_t>(n_val));
  const std::vector<int> val_eps(episodes.end() - static_cast<std::ptrdiff_t>(n_val), episodes.end());

  std::vector<float> om, os, am, as;
  stats(demos.observations, demos.obs_dim, &om, &os);
  const int relative = cfg.relative_dims < 0 ? demos.action_dim - 1 : cfg.relative_dims;
  if (relative < 0 || relative > demos.action_dim || relative > demos.obs_dim) {
    *error = "--relative-dims must be -1 or 0 .. min(action, observation size)";
    return false;
  }
  // Absolute actions: the statistics of the recorded actions; relative: of the targets.
  if (relative == 0) stats(demos.actions, demos.action_dim, &am, &as);
  else stats(all_targets(demos, episodes, chunk, relative), demos.action_dim, &am, &as);

  torch::manual_seed(cfg.seed);
  torch::set_num_threads(std::max(1, cfg.threads));
  const Dataset train = build(demos, train_eps, chunk, relative, om, os, am, as);
  const Dataset val = build(demos, val_eps, chunk, relative, om, os, am, as);
  const int O = demos.obs_dim, A = demos.action_dim, tf = cfg.time_features;
  VelocityNet net(O + chunk * A + tf, cfg.hidden, chunk * A);
  torch::optim::AdamW opt(net->parameters(), torch::optim::AdamWOptions(cfg.lr).weight_decay(cfg.weight_decay));

  std::mt19937_64 gen(cfg.seed);
  const int64_t n_train = train.obs.size(0), n_val_rows = val.obs.size(0);
  std::uniform_int_distribution<int64_t> pick(0, n_train - 1);
  // A fixed validation subset; its tau and eps are drawn anew at each estimate, so the
  // curve carries some sampling noise. (Normalisation statistics come from all episodes.)
  const int64_t val_rows = std::min<int64_t>(n_val_rows, 2048);
  const torch::Tensor val_idx = torch::arange(val_rows);
  LossCurve curve({"train_fm", "val_fm"});
  std::vector<int64_t> idx(static_cast<std::size_t>(cfg.batch));
  double running = 0.0;
  int running_n = 0;
  // Exponential moving average of the weights (what is exported when cfg.ema > 0): the
  // usual practice for diffusion and flow policies, whose samples the last optimiser
  // steps' noise otherwise moves about.
  std::vector<torch::Tensor> params = net->parameters(), ema;
  if (cfg.ema > 0.0) {
    torch::NoGradGuard ng;
    for (const torch::Tensor& p : params) ema.push_back(p.detach().clone());
  }
  if (cfg.early_steps > 0 && (cfg.early_out.empty() || cfg.early_steps > cfg.steps)) {
    *error = "--early-steps needs --early-out and at most --steps steps";
    return false;
  }
  if (cfg.early_only && cfg.early_steps <= 0) {
    *error = "--early-only needs --early-steps and --early-out";
    return false;
  }
  const int warmup = std::min(500, cfg.steps / 10);
  // The file's metadata: the run's config; `steps` the optimiser steps the weights have seen.
  auto meta = [&](int steps_done, const nlohmann::json& result) {
    nlohmann::json m;
    m["model"] = "flow_policy";
    m["task"] = demos.task;
    m["demos"] = {{"episodes", demos.episodes.size()}, {"used", episodes.size()}, {"sigma_exposure", demos.sigma_exposure},
                  {"backlash_deg", demos.backlash_deg}, {"seed", demos.seed}};
    m["config"] = {{"chunk", chunk}, {"hidden", cfg.hidden}, {"time_features", tf}, {"steps", steps_done},
                   {"batch", cfg.batch}, {"lr", cfg.lr}, {"lr_schedule", cfg.cosine ? "warmup+cosine" : "constant"}, {"relative_dims", relative}, {"ema", cfg.ema}, {"weight_decay", cfg.weight_decay}, {"seed", cfg.seed},
                   {"euler_steps", 5}, {"successful_only", cfg.successful_only}, {"val_fraction", cfg.val_fraction}};
    if (steps_done != cfg.steps) m["config"]["early_checkpoint_of_steps"] = cfg.steps;
    m["result"] = result;
    return m;
  };
  // Writes the network's present weights as a kind-3 file and checks that the core's kernels
  // run it as libtorch does.
  auto write_policy = [&](const std::string& path, const nlohmann::json& file_meta, double* max_diff_out, std::string* err) {
    ModelDims dims;
    dims[kDimObs] = static_cast<std::uint32_t>(O);
    dims[kDimAction] = static_cast<std::uint32_t>(A);
    dims[kDimHidden] = static_cast<std::uint32_t>(cfg.hidden);
    dims[kDimChunk] = static_cast<std::uint32_t>(chunk);
    dims[kDimTimeFeatures] = static_cast<std::uint32_t>(tf);
    dims[kDimRelative] = static_cast<std::uint32_t>(relative);
    std::map<TensorId, torch::Tensor> t = {
        {TensorId::kPolW0, net->l0->weight}, {TensorId::kPolB0, net->l0->bias}, {TensorId::kPolNorm0, net->n0->scale},
        {TensorId::kPolW1, net->l1->weight}, {TensorId::kPolB1, net->l1->bias}, {TensorId::kPolNorm1, net->n1->scale},
        {TensorId::kPolW2, net->l2->weight}, {TensorId::kPolB2, net->l2->bias}, {TensorId::kPolNorm2, net->n2->scale},
        {TensorId::kPolW3, net->l3->weight}, {TensorId::kPolB3, net->l3->bias},
    };
    const std::map<TensorId, const std::vector<float>*> s = {
        {TensorId::kPolObsMean, &om}, {TensorId::kPolObsStd, &os}, {TensorId::kPolActMean, &am}, {TensorId::kPolActStd, &as}};
    FillFn fill = [&](const TensorSpec& spec, float* dst) {
      auto it = t.find(spec.id);
      if (it != t.end()) {
        copy_tensor(it->second, dst);
        return;
      }
      const std::vector<float>& v = *s.at(spec.id);
      std::copy(v.begin(), v.end(), dst);
    };
    if (!export_model_file(path, ModelKind::kFlowPolicy, dims, kRmsEps, 1e-5f, fill, file_meta.dump(), err)) return false;

    // Training and runtime agree: the exported file, run by the core's kernels, gives the
    // velocity libtorch gives, on validation rows at a few flow times.
    LoadedModel loaded;
    if (!load_model_file(path, &loaded, err)) return false;
    policy::FlowPolicy pol;
    const Error be = pol.bind(loaded.view);
    if (be != Error::kOk) {
      *err = std::string("exported policy does not bind: ") + error_name(be);
      return false;
    }
    const int64_t rows = std::min<int64_t>(8, n_val_rows);
    const torch::Tensor o = val.obs.slice(0, 0, rows), x = val.chunks.slice(0, 0, rows);
    double max_diff = 0.0, max_v = 0.0;
    for (const float tau : {0.0f, 0.4f, 0.8f}) {
      torch::NoGradGuard ng;
      const torch::Tensor tt = torch::full({rows}, tau);
      const torch::Tensor v = net->forward(torch::cat({o, x, time_features(tt, tf)}, 1)).contiguous();
      std::vector<float> vc(static_cast<std::size_t>(rows * chunk * A));
      const torch::Tensor oc = o.contiguous(), xc = x.contiguous();
      for (int64_t r = 0; r < rows; ++r)
        pol.velocity(oc.data_ptr<float>() + r * O, xc.data_ptr<float>() + r * chunk * A, tau, 1,
                     vc.data() + static_cast<std::size_t>(r * chunk * A));
      const float* vt = v.data_ptr<float>();
      for (std::size_t i = 0; i < vc.size(); ++i) {
        max_diff = std::max(max_diff, static_cast<double>(std::fabs(vc[i] - vt[i])));
        max_v = std::max(max_v, static_cast<double>(std::fabs(vt[i])));
      }
    }
    *max_diff_out = max_diff;
    if (!(max_diff <= 1e-4 * std::max(1.0, max_v))) {
      *err = "exported policy disagrees with the trained one (max |dv| " + std::to_string(max_diff) + ")";
      return false;
    }
    return true;
  };
  for (int step = 1; step <= cfg.steps; ++step) {
    if (cfg.cosine) {
      // Linear warm-up, then cosine decay to 0 at the last step.
      const double lr = step <= warmup ? cfg.lr * step / std::max(1, warmup)
                                       : 0.5 * cfg.lr * (1.0 + std::cos(kPi * (step - warmup) / std::max(1, cfg.steps - warmup)));
      for (auto& g : opt.param_groups()) static_cast<torch::optim::AdamWOptions&>(g.options()).lr(lr);
    }
    for (auto& i : idx) i = pick(gen);
    const torch::Tensor bi = torch::from_blob(idx.data(), {cfg.batch}, torch::kInt64).clone();
    opt.zero_grad();
    torch::Tensor loss = fm_loss(net, train, bi, tf);
    loss.backward();
    opt.step();
    if (cfg.ema > 0.0) {
      torch::NoGradGuard ng;
      // The warm-up of the decay keeps the first steps' random weights from lingering.
      const double d = std::min(cfg.ema, (1.0 + step) / (10.0 + step));
      for (std::size_t i = 0; i < params.size(); ++i) ema[i].mul_(d).add_(params[i].detach(), 1.0 - d);
    }
    running += loss.item<double>();
    ++running_n;
    if (step % cfg.log_every == 0 || step == cfg.steps) {
      double vl;
      {
        torch::NoGradGuard ng;
        vl = fm_loss(net, val, val_idx, tf).item<double>();
      }
      curve.add(step, {running / running_n, vl});
      if (cfg.progress) {
        char tail[96];
        std::snprintf(tail, sizeof tail, "loss %.4f  val %.4f", running / running_n, vl);
        print_progress("train policy " + demos.task, step, cfg.steps, tail);
      }
      running = 0.0;
      running_n = 0;
    }
    if (step == cfg.early_steps) {
      // The weights that would be exported if the run stopped here; the validation estimate
      // draws from libtorch's generator, whose state is restored so the run continues
      // exactly as without the checkpoint.
      torch::NoGradGuard ng;
      std::vector<torch::Tensor> live;
      if (cfg.ema > 0.0)
        for (std::size_t i = 0; i < params.size(); ++i) {
          live.push_back(params[i].detach().clone());
          params[i].copy_(ema[i]);
        }
      at::Generator torch_gen = at::detail::getDefaultCPUGenerator();
      const at::Tensor state = torch_gen.get_state();
      double vl = 0.0;
      for (int r = 0; r < 5; ++r) vl += fm_loss(net, val, val_idx, tf).item<double>() / 5.0;
      torch_gen.set_state(state);
      report->early_val_loss = vl;
      report->early_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      double diff = 0.0;
      const nlohmann::json result = {{"val_loss", vl}, {"train_samples", n_train}, {"val_samples", n_val_rows}};
      if (!write_policy(cfg.early_out, meta(step, result), &diff, error)) return false;
      for (std::size_t i = 0; i < live.size(); ++i) params[i].copy_(live[i]);
      if (cfg.early_only) {
        report->export_max_abs_diff = diff;
        report->seconds = report->early_seconds;
        report->val_loss = vl;
        return true;
      }
    }
  }
  report->first_loss = curve.head_mean(0, 3);
  report->last_loss = curve.tail_mean(0, 3);
  report->val_loss = curve.tail_mean(1, 3);
  if (cfg.ema > 0.0) {
    // Export the averaged weights; the validation loss reported is theirs (mean of 5
    // estimates, each with fresh tau and noise).
    torch::NoGradGuard ng;
    for (std::size_t i = 0; i < params.size(); ++i) params[i].copy_(ema[i]);
    double vl = 0.0;
    for (int r = 0; r < 5; ++r) vl += fm_loss(net, val, val_idx, tf).item<double>() / 5.0;
    report->val_loss = vl;
  }
  report->train_samples = static_cast<int>(n_train);
  report->val_samples = static_cast<int>(n_val_rows);
  report->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  if (!csv.empty() && !curve.write(csv, png, "flow-matching policy: " + demos.task, error)) return false;

  nlohmann::json result = {{"train_loss", report->last_loss}, {"val_loss", report->val_loss}, {"train_samples", n_train},
                            {"val_samples", n_val_rows}};
  double max_diff = 0.0;
  if (!write_policy(out_path, meta(cfg.steps, result), &max_diff, error)) return false;
  report->export_max_abs_diff = max_diff;
  return true;
}

void add_train_policy_command(CLI::App* train) {
  CLI::App* c = train->add_subcommand("policy", "Train the flow-matching chunk policy on demonstrations");
  auto demos = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto csv = std::make_shared<std::string>();
  auto png = std::make_shared<std::string>();
  auto cfg = std::make_shared<PolicyTrainConfig>();
  c->add_option("--demos", *demos, "Demonstration file (dreamchunk collect)")->required();
  c->add_option("--out", *out, "Model file to write (kind 3)")->required();
  c->add_option("--steps", cfg->steps, "Optimiser steps")->capture_default_str()->check(CLI::PositiveNumber);
  c->add_option("--batch", cfg->batch, "Batch size")->capture_default_str()->check(CLI::PositiveNumber);
  c->add_option("--lr", cfg->lr, "AdamW learning rate (peak, with the cosine schedule)")->capture_default_str();
  c->add_option("--ema", cfg->ema, "Decay of the exported weights' moving average (0: the last weights)")->capture_default_str()->check(CLI::Range(0.0, 0.99999));
  c->add_option("--relative-dims", cfg->relative_dims,
                 "Actions that are offsets from the measured joints (0: absolute; -1: all but the last, the gripper)")
      ->capture_default_str();
  c->add_flag("!--constant-lr", cfg->cosine, "Constant learning rate instead of warm-up + cosine decay");
  c->add_option("--hidden", cfg->hidden, "MLP width")->capture_default_str()->check(CLI::PositiveNumber);
  c->add_option("--chunk", cfg->chunk, "Chunk length H (0: the task's)")->capture_default_str();
  c->add_option("--seed", cfg->seed, "Seed")->capture_default_str();
  c->add_option("--threads", cfg->threads, "libtorch threads")->capture_default_str();
  c->add_option("--early-steps", cfg->early_steps,
                 "Also write the weights after this many steps (an early checkpoint: BID's weak policy) to --early-out")
      ->check(CLI::NonNegativeNumber);
  c->add_option("--early-out", cfg->early_out, "Model file of the early checkpoint (kind 3)");
  c->add_flag("--early-only", cfg->early_only,
              "Stop after writing the early checkpoint (same file as a full run with the same options writes)");
  c->add_option("--csv", *csv, "Loss curve CSV (default: OUT.loss.csv)");
  c->add_option("--png", *png, "Loss curve PNG (default: OUT.loss.png)");
  c->callback([=]() {
    sim::DemoSet d;
    std::string error;
    if (!sim::read_demos(*demos, &d, &error)) {
      std::fprintf(stderr, "dreamchunk train policy: %s\n", error.c_str());
      throw CLI::RuntimeError(1);
    }
    const std::string c_csv = csv->empty() ? *out + ".loss.csv" : *csv;
    const std::string c_png = png->empty() ? *out + ".loss.png" : *png;
    PolicyTrainReport r;
    if (!train_policy(d, *cfg, *out, c_csv, c_png, &r, &error)) {
      std::fprintf(stderr, "dreamchunk train policy: %s\n", error.c_str());
      throw CLI::RuntimeError(1);
    }
    if (cfg->early_steps > 0)
      std::printf("%s: early checkpoint after %d steps (%.1f s), val %.4f; wrote %s\n", d.task.c_str(), cfg->early_steps,
                  r.early_seconds, r.early_val_loss, cfg->early_out.c_str());
    if (cfg->early_only) return;
    std::printf("%s: flow policy trained in %.1f s, loss %.4f -> %.4f (val %.4f), %d train / %d val samples; "
                "core kernels vs libtorch max |dv| %.2g; wrote %s, %s, %s\n",
                d.task.c_str(), r.seconds, r.first_loss, r.last_loss, r.val_loss, r.train_samples, r.val_samples,
                r.export_max_abs_diff, out->c_str(), c_csv.c_str(), c_png.c_str());
  });
}

}  // namespace train
}  // namespace dc
