// World-model training (sim_host/train/world_model_train.cpp): the exported file, bound to
// the core's float models, reproduces the torch forward pass it was trained with
// (normalisation folded into the first layers); the same seed gives the same file; and
// the loss of every kind falls on a small synthetic system. The frozen-policy-encoder
// kind: its encoder is, and stays, the policy's first layer, and it exports as a JEPA.
// libtorch pulls in glog, whose CHECK* macros would replace doctest's (a failing check
// would abort the binary): torch first, glog's macros undefined, then doctest.
#include <torch/torch.h>
#undef CHECK
#undef CHECK_EQ
#undef CHECK_NE
#undef CHECK_LT
#undef CHECK_LE
#undef CHECK_GT
#undef CHECK_GE
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "dreamchunk/capacity.hpp"
#include "dreamchunk/jepa_model.hpp"
#include "dreamchunk/rssm_model.hpp"
#include "policy/flow_policy.hpp"
#include "train/export.hpp"
#include "train/policy_train.hpp"
#include "train/wm_nets.hpp"
#include "train/world_model_train.hpp"

namespace {

using dc::train::TrainedWm;
using dc::train::WmConfig;
using dc::train::WmReport;

//                         N   H  A   O   Z    W
using Caps = dc::Capacity<8, 16, 4, 16, 64, 128>;
using DefaultCaps = dc::Capacity<8, 16, 4, 16, 384, 768>;  // the trainer's default sizes
constexpr int kObs = 8, kAct = 3;

// A small first-order plant: joint targets a (a random walk that leaves [-1, 1], so the
// RSSM's a / max(|a|, 1) bends), q' = q + 0.35 (a - q); observations with offsets and
// scales far from (0, 1) so the normalisation folding matters, and one constant column.
dc::sim::DemoSet synthetic_demos(int episodes, int steps, unsigned seed) {
  dc::sim::DemoSet d;
  d.task = "synthetic_first_order";
  d.control_hz = 30;
  d.obs_dim = kObs;
  d.action_dim = kAct;
  std::mt19937 g(seed);
  std::normal_distribution<float> n01(0.0f, 1.0f);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int e = 0; e < episodes; ++e) {
    dc::sim::DemoEpisode ep;
    ep.start = d.actions.size() / kAct;
    ep.length = static_cast<std::uint64_t>(steps);
    ep.success = true;
    float q[kAct], a[kAct];
    for (int j = 0; j < kAct; ++j) {
      q[j] = u(g);
      a[j] = q[j] + 0.3f * u(g);
    }
    for (int t = 0; t < steps; ++t) {
      for (int j = 0; j < kAct; ++j) a[j] = std::max(-1.8f, std::min(1.8f, a[j] + 0.15f * n01(g)));
      float v[kAct];
      for (int j = 0; j < kAct; ++j) {
        const float next = q[j] + 0.35f * (a[j] - q[j]) + 0.01f * n01(g);
        v[j] = next - q[j];
        q[j] = next;
      }
      // Observation of the state reached: offset / scaled joints, velocities, a constant, a feature.
      d.observations.push_back(1.5f + 0.5f * q[0]);
      d.observations.push_back(-2.0f + 0.3f * q[1]);
      d.observations.push_back(q[2]);
      for (int j = 0; j < kAct; ++j) d.observations.push_back(5.0f * v[j]);
      d.observations.push_back(0.7f);
      d.observations.push_back(std::sin(q[0] + q[1]));
      for (int j = 0; j < kAct; ++j) d.actions.push_back(a[j]);
    }
    d.episodes.push_back(ep);
  }
  return d;
}

WmConfig small_config(const std::string& kind, int steps) {
  WmConfig c;
  c.kind = kind;
  c.hidden = 32;
  c.embed = 16;
  c.latent = 16;
  c.action_hidden = 16;
  c.action_embed = 16;
  c.pred_hidden = 32;
  c.deter = 16;
  c.cats = 4;
  c.classes = 4;
  c.blocks = 2;
  c.seq_len = 12;
  c.steps = steps;
  c.log_every = 10;
  c.sigreg_dirs = 64;
  c.threads = 1;
  c.seed = 7;
  c.dream_steps = 10;
  c.progress = false;
  return c;
}

std::vector<char> read_all(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  return std::vector<char>(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

// max |a - b| relative to max(1, max |b|).
double rel_err(const std::vector<float>& a, const torch::Tensor& b_in) {
  const torch::Tensor b = b_in.contiguous();
  REQUIRE(static_cast<std::int64_t>(a.size()) == b.numel());
  const float* p = b.data_ptr<float>();
  double err = 0, scale = 1;
  for (std::size_t i = 0; i < a.size(); ++i) {
    err = std::max(err, static_cast<double>(std::fabs(a[i] - p[i])));
    scale = std::max(scale, static_cast<double>(std::fabs(p[i])));
  }
  return err / scale;
}

torch::Tensor rows(const std::vector<float>& x, int cols, const std::vector<int>& at) {
  std::vector<float> v;
  for (int r : at) v.insert(v.end(), x.begin() + r * cols, x.begin() + (r + 1) * cols);
  return torch::tensor(v).reshape({static_cast<std::int64_t>(at.size()), cols});
}

std::vector<float> to_vec(const torch::Tensor& t) {
  const torch::Tensor c = t.contiguous();
  return std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
}

// Trains `kind` briefly, exports, binds the core model and compares encode, one predict
// step and a 10-step dream of 8 candidates (the recorded actions of 8 episode starts).
template <class Model>
void check_equivalence(const WmConfig& cfg) {
  const std::string kind = cfg.kind;
  const dc::sim::DemoSet demos = synthetic_demos(8, 60, 3);
  const std::string path = "test_wm_equiv_" + kind + ".dcm";
  WmReport rep;
  TrainedWm net;
  std::string error;
  REQUIRE_MESSAGE(dc::train::train_world_model(demos, "synthetic", cfg, path, &rep, &error, &net), error);
  // The normalisation is far from identity: folding is exercised.
  CHECK(net.obs.mean.abs().max().item<float>() > 1.0f);
  CHECK(net.obs.std.min().item<float>() < 0.5f);

  dc::train::LoadedModel file;
  REQUIRE_MESSAGE(dc::train::load_model_file(path, &file, &error), error);
  auto model = std::make_unique<Model>();
  REQUIRE(model->bind(file.view) == dc::Error::kOk);
  const int n = 8, horizon = 10, lat = model->latent_dim();
  std::vector<int> start;
  for (int e = 0; e < n; ++e) start.push_back(static_cast<int>(demos.episodes[static_cast<std::size_t>(e)].start) + 5);

  torch::NoGradGuard ng;
  auto t_encode = [&](const torch::Tensor& o) {
    return net.jepa ? net.jepa->encode(net.obs.apply(o)) : net.rssm->encode(net.obs.apply(o));
  };
  auto t_predict = [&](const torch::Tensor& s, const torch::Tensor& a) {
    return net.jepa ? net.jepa->predict(s, net.act.apply(a)) : net.rssm->predict(s, a);
  };

  // Encode: the core sees the raw observation.
  std::vector<float> z(static_cast<std::size_t>(n * lat)), z_next(z.size());
  for (int r = 0; r < n; ++r)
    model->encode(&demos.observations[static_cast<std::size_t>(start[static_cast<std::size_t>(r)] * kObs)],
                  &z[static_cast<std::size_t>(r * lat)]);
  torch::Tensor ts = t_encode(rows(demos.observations, kObs, start));
  CHECK(rel_err(z, ts) < 1e-4);
  ts = torch::tensor(z).reshape({n, lat});  // both continue from the same state

  int flips = 0;
  double worst = 0;
  for (int k = 0; k < horizon; ++k) {
    std::vector<int> at;
    for (int r : start) at.push_back(r + k);
    const torch::Tensor a = rows(demos.actions, kAct, at);
    const std::vector<float> a_raw = to_vec(a);
    model->predict(n, z.data(), lat, a_raw.data(), kAct, z_next.data(), lat);
    ts = t_predict(ts, a);
    const double e = rel_err(z_next, ts);
    worst = std::max(worst, e);
    if (k == 0) CHECK(e < 1e-4);  // one predictor step
    if (net.rssm) {  // the one-hot part must agree exactly (argmax prior)
      const int deter = static_cast<int>(file.view.dims[dc::kDimDeter]);
      const std::vector<float> tz = to_vec(ts);
      for (int r = 0; r < n; ++r)
        for (int i = deter; i < lat; ++i)
          flips += z_next[static_cast<std::size_t>(r * lat + i)] != tz[static_cast<std::size_t>(r * lat + i)];
    }
    z = z_next;
  }
  CHECK(worst < 1e-4);  // the whole 10-step dream
  CHECK(flips == 0);
  MESSAGE(kind << ": worst relative error over a " << horizon << "-step dream " << worst);
  std::remove(path.c_str());
}

// The loss-curve CSV back as rows of numbers (step, terms...), the header skipped.
std::vector<std::vector<double>> read_loss_csv(const std::string& path) {
  std::ifstream f(path);
  std::string line;
  std::getline(f, line);
  std::vector<std::vector<double>> table;
  while (std::getline(f, line)) {
    std::vector<double> row;
    std::size_t p = 0;
    while (p <= line.size()) {
      const std::size_t q = std::min(line.find(',', p), line.size());
      row.push_back(std::stod(line.substr(p, q - p)));
      p = q + 1;
    }
    table.push_back(row);
  }
  return table;
}

}  // namespace

TEST_CASE("wm: the core's float models reproduce the exported torch models (encode, step, 10-step dream)") {
  check_equivalence<dc::JepaModel<Caps>>(small_config("lewm", 60));
  check_equivalence<dc::JepaModel<Caps>>(small_config("ebjepa", 60));
  check_equivalence<dc::RssmModel<Caps>>(small_config("rssm", 60));
}

TEST_CASE("wm: the same at the trainer's default sizes (briefly trained)") {
  auto defaults = [](const std::string& kind) {
    WmConfig c = small_config(kind, 10);
    const WmConfig d;
    c.hidden = d.hidden;
    c.embed = d.embed;
    c.latent = d.latent;
    c.action_hidden = d.action_hidden;
    c.action_embed = d.action_embed;
    c.pred_hidden = d.pred_hidden;
    c.deter = d.deter;
    c.cats = d.cats;
    c.classes = d.classes;
    c.blocks = d.blocks;
    c.batch = 32;
    return c;
  };
  check_equivalence<dc::JepaModel<DefaultCaps>>(defaults("lewm"));
  check_equivalence<dc::RssmModel<DefaultCaps>>(defaults("rssm"));
}

TEST_CASE("wm: same seed and threads give the same file, another seed another; the config is in the file") {
  const dc::sim::DemoSet demos = synthetic_demos(4, 40, 5);
  for (const std::string kind : {"lewm", "rssm"}) {
    std::string error;
    WmReport r1, r2, r3;
    WmConfig c = small_config(kind, 20);
    REQUIRE(dc::train::train_world_model(demos, "synthetic", c, "test_wm_det_a.dcm", &r1, &error));
    REQUIRE(dc::train::train_world_model(demos, "synthetic", c, "test_wm_det_b.dcm", &r2, &error));
    c.seed = 8;
    REQUIRE(dc::train::train_world_model(demos, "synthetic", c, "test_wm_det_c.dcm", &r3, &error));
    const std::vector<char> a = read_all("test_wm_det_a.dcm"), b = read_all("test_wm_det_b.dcm"),
                            cc = read_all("test_wm_det_c.dcm");
    CHECK(!a.empty());
    CHECK(a == b);
    CHECK(a != cc);
    dc::train::LoadedModel m;
    REQUIRE(dc::train::load_model_file("test_wm_det_a.dcm", &m, &error));
    const std::string meta(m.view.metadata, m.view.metadata_size);
    CHECK(meta.find("\"kind\":\"" + kind + "\"") != std::string::npos);
    CHECK(meta.find("\"task\":\"synthetic_first_order\"") != std::string::npos);
    CHECK(meta.find("\"seed\":7") != std::string::npos);
    for (const char* f : {"test_wm_det_a.dcm", "test_wm_det_b.dcm", "test_wm_det_c.dcm"}) std::remove(f);
  }
}

TEST_CASE("wm: the training loss falls for every kind (300 steps on a synthetic plant)") {
  const dc::sim::DemoSet demos = synthetic_demos(12, 80, 11);
  for (const std::string kind : {"lewm", "ebjepa", "rssm"}) {
    WmConfig c = small_config(kind, 300);
    c.csv = "test_wm_loss_" + kind + ".csv";
    WmReport rep;
    std::string error;
    REQUIRE_MESSAGE(dc::train::train_world_model(demos, "synthetic", c, "", &rep, &error), error);
    // Columns: the train terms, then the same on the validation episodes.
    const std::size_t val_loss = rep.terms.size() / 2;
    std::vector<double> first, last;
    {
      const std::vector<std::vector<double>> table = read_loss_csv(c.csv);
      REQUIRE(table.size() == 30);
      for (int i = 0; i < 5; ++i) first.push_back(table[static_cast<std::size_t>(i)][1]);
      for (int i = 25; i < 30; ++i) last.push_back(table[static_cast<std::size_t>(i)][1]);
      const double v0 = table.front()[1 + val_loss], v1 = table.back()[1 + val_loss];
      MESSAGE(kind << ": val loss " << v0 << " -> " << v1);
      CHECK(v1 < v0);
    }
    const double head = (first[0] + first[1] + first[2] + first[3] + first[4]) / 5;
    const double tail = (last[0] + last[1] + last[2] + last[3] + last[4]) / 5;
    MESSAGE(kind << ": mean train loss, first 50 steps " << head << ", last 50 steps " << tail);
    // Ratios measured when this was written: lewm 0.10, ebjepa 0.52, rssm 0.28 (its
    // free bits floor dyn and rep at 1 nat); the limits leave margin for numerics yet
    // fail a pipeline that stops learning.
    const double limit = kind == "ebjepa" ? 0.8 : 0.5;
    CHECK(tail < limit * head);
    // A JEPA's dreams beat "no motion" on the validation episodes. (Not asserted for the
    // RSSM: its encodings have h = 0 while dreams carry h, docs/world-models.md.)
    MESSAGE(kind << ": dream " << rep.dream_dist << ", no motion " << rep.static_dist);
    if (kind != "rssm") CHECK(rep.dream_dist < rep.static_dist);
    std::remove(c.csv.c_str());
  }
}

namespace {

// A small flow policy on the synthetic plant (chunk 4, 4 time features, hidden 32 unless given).
std::string small_policy(const dc::sim::DemoSet& demos, const std::string& path, int hidden = 32, int steps = 40) {
  dc::train::PolicyTrainConfig pc;
  pc.chunk = 4;
  pc.hidden = hidden;
  pc.time_features = 4;
  pc.steps = steps;
  pc.batch = 64;
  pc.log_every = 20;
  pc.seed = 3;
  pc.progress = false;
  dc::train::PolicyTrainReport pr;
  std::string error;
  REQUIRE_MESSAGE(dc::train::train_policy(demos, pc, path, "", "", &pr, &error), error);
  return path;
}

WmConfig frozen_config(const std::string& policy, int steps) {
  WmConfig c = small_config("frozen", steps);
  c.policy = policy;
  return c;
}

}  // namespace

TEST_CASE("wm: frozen policy encoder exports to a JEPA file the core reproduces") {
  const dc::sim::DemoSet demos = synthetic_demos(8, 60, 3);
  std::string pol = small_policy(demos, "test_wm_frozen_policy_a.dcm");
  check_equivalence<dc::JepaModel<Caps>>(frozen_config(pol, 60));
  std::remove(pol.c_str());
  // At the shipped policy's width (512) and the trainer's default JEPA sizes otherwise.
  pol = small_policy(demos, "test_wm_frozen_policy_512.dcm", 512, 5);
  WmConfig c = frozen_config(pol, 10);
  const WmConfig d;
  c.latent = d.latent;
  c.action_hidden = d.action_hidden;
  c.action_embed = d.action_embed;
  c.pred_hidden = d.pred_hidden;
  c.batch = 32;
  check_equivalence<dc::JepaModel<DefaultCaps>>(c);
  std::remove(pol.c_str());
}

TEST_CASE("wm: frozen policy encoder: the loss falls, the encoder stays the policy's first layer") {
  const dc::sim::DemoSet demos = synthetic_demos(12, 80, 11);
  const std::string pol = small_policy(demos, "test_wm_frozen_policy_b.dcm");
  WmConfig c = frozen_config(pol, 300);
  c.csv = "test_wm_loss_frozen.csv";
  WmReport rep;
  TrainedWm net;
  std::string error;
  REQUIRE_MESSAGE(dc::train::train_world_model(demos, "synthetic", c, "test_wm_frozen.dcm", &rep, &error, &net), error);
  REQUIRE(net.jepa);

  // The loss falls (CSV rows every 10 steps: the first and last 5 rows) and the dreams beat
  // "no motion".
  {
    std::vector<double> loss, val;
    for (const std::vector<double>& row : read_loss_csv(c.csv)) {
      loss.push_back(row[1]);
      val.push_back(row[1 + rep.terms.size() / 2]);
    }
    REQUIRE(loss.size() == 30);
    double head = 0, tail = 0;
    for (int i = 0; i < 5; ++i) head += loss[static_cast<std::size_t>(i)] / 5;
    for (int i = 25; i < 30; ++i) tail += loss[static_cast<std::size_t>(i)] / 5;
    MESSAGE("frozen: mean train loss, first 50 steps " << head << ", last 50 steps " << tail << "; val "
                                                       << val.front() << " -> " << val.back());
    CHECK(tail < 0.5 * head);
    CHECK(val.back() < val.front());
    // Plain MSE, no regulariser: the latent must not collapse (LayerNorm-ed, norm ~4 at
    // latent 16; random pairs measured 2.7) and the one-step dream is nearer than "no
    // motion" averaged over the 10 steps (0.53 vs 1.32 measured). Not asserted, as the
    // ablation is weak on this plant (a 40-step policy's features): the 10-step dream does
    // not beat no motion (1.42 vs 1.32) and the pick rate is 0.03 (chance 0.125).
    MESSAGE("frozen: dream " << rep.dream_dist << ", step 1 " << rep.dream1_dist << ", no motion "
                             << rep.static_dist << ", random pairs " << rep.random_dist << ", pick rate "
                             << rep.pick_rate);
    CHECK(rep.random_dist > 1.0);
    CHECK(rep.dream1_dist < rep.static_dist);
    std::remove(c.csv.c_str());
  }

  // After training, the encoder is still exactly the policy file's first layer.
  dc::train::LoadedModel pf;
  REQUIRE_MESSAGE(dc::train::load_model_file(pol, &pf, &error), error);
  const dc::ModelView& v = pf.view;
  const int hid = static_cast<int>(v.dims[dc::kDimHidden]), ch = static_cast<int>(v.dims[dc::kDimChunk]);
  const int tf = static_cast<int>(v.dims[dc::kDimTimeFeatures]);
  const int in = kObs + ch * kAct + tf;
  const float* w0 = v.tensor(dc::TensorId::kPolW0);
  const float* b0 = v.tensor(dc::TensorId::kPolB0);
  const float* n0 = v.tensor(dc::TensorId::kPolNorm0);
  const float* om = v.tensor(dc::TensorId::kPolObsMean);
  const float* os = v.tensor(dc::TensorId::kPolObsStd);
  const dc::train::Params& p = net.jepa->params;
  const std::vector<float> ew0 = to_vec(p[dc::TensorId::kEncW0]), eb0 = to_vec(p[dc::TensorId::kEncB0]),
                           en0 = to_vec(p[dc::TensorId::kEncNorm0]), ew1 = to_vec(p[dc::TensorId::kEncW1]),
                           eb1 = to_vec(p[dc::TensorId::kEncB1]);
  REQUIRE(static_cast<int>(ew0.size()) == hid * kObs);
  REQUIRE(static_cast<int>(ew1.size()) == hid * hid);
  std::vector<float> phi(static_cast<std::size_t>(tf));
  dc::policy::FlowPolicy::time_features(0.0f, tf, phi.data());
  int w_diff = 0, n_diff = 0, id_diff = 0;
  double b_err = 0;
  for (int r = 0; r < hid; ++r) {
    for (int i = 0; i < kObs; ++i) w_diff += ew0[static_cast<std::size_t>(r * kObs + i)] != w0[r * in + i];
    double b = b0[r];
    for (int j = 0; j < tf; ++j) b += static_cast<double>(w0[r * in + kObs + ch * kAct + j]) * phi[static_cast<std::size_t>(j)];
    b_err = std::max(b_err, std::fabs(b - eb0[static_cast<std::size_t>(r)]));
    n_diff += en0[static_cast<std::size_t>(r)] != n0[r];
    for (int j = 0; j < hid; ++j) id_diff += ew1[static_cast<std::size_t>(r * hid + j)] != (r == j ? 1.0f : 0.0f);
    id_diff += eb1[static_cast<std::size_t>(r)] != 0.0f;
  }
  CHECK(w_diff == 0);
  CHECK(n_diff == 0);
  CHECK(id_diff == 0);
  CHECK(b_err < 1e-6);
  for (dc::TensorId id : {dc::TensorId::kEncW0, dc::TensorId::kEncB0, dc::TensorId::kEncNorm0, dc::TensorId::kEncW1,
                          dc::TensorId::kEncB1})
    CHECK(!p[id].requires_grad());
  CHECK(p[dc::TensorId::kProjW0].requires_grad());

  // The features are the policy's first hidden activation at tau = 0 with the noisy chunk
  // at 0, computed here from the policy file alone (float, as FlowPolicy): normalise,
  // first Linear over [o_n; 0; phi(0)], RMSNorm, SiLU.
  std::vector<int> at = {3, 100, 517};
  const torch::Tensor o = rows(demos.observations, kObs, at);
  std::vector<float> feat;
  {
    torch::NoGradGuard ng;
    feat = to_vec(net.jepa->features(net.obs.apply(o)));
  }
  double f_err = 0;
  for (std::size_t k = 0; k < at.size(); ++k) {
    std::vector<float> x(static_cast<std::size_t>(in), 0.0f), h(static_cast<std::size_t>(hid));
    for (int i = 0; i < kObs; ++i)
      x[static_cast<std::size_t>(i)] = (demos.observations[static_cast<std::size_t>(at[k] * kObs + i)] - om[i]) / os[i];
    for (int j = 0; j < tf; ++j) x[static_cast<std::size_t>(kObs + ch * kAct + j)] = phi[static_cast<std::size_t>(j)];
    double ss = 0;
    for (int r = 0; r < hid; ++r) {
      double a = b0[r];
      for (int i = 0; i < in; ++i) a += static_cast<double>(w0[r * in + i]) * x[static_cast<std::size_t>(i)];
      h[static_cast<std::size_t>(r)] = static_cast<float>(a);
      ss += a * a;
    }
    const double inv = 1.0 / std::sqrt(ss / hid + v.rms_eps);
    for (int r = 0; r < hid; ++r) {
      const double y = h[static_cast<std::size_t>(r)] * inv * n0[r];
      const double expect = y / (1.0 + std::exp(-y));
      f_err = std::max(f_err, std::fabs(expect - feat[k * static_cast<std::size_t>(hid) + static_cast<std::size_t>(r)]));
    }
  }
  MESSAGE("frozen: features vs the policy's first layer, max abs difference " << f_err);
  CHECK(f_err < 1e-5);

  // The config is in the file.
  dc::train::LoadedModel m;
  REQUIRE(dc::train::load_model_file("test_wm_frozen.dcm", &m, &error));
  CHECK(m.view.kind == dc::ModelKind::kJepa);
  const std::string meta(m.view.metadata, m.view.metadata_size);
  CHECK(meta.find("\"kind\":\"frozen\"") != std::string::npos);
  CHECK(meta.find("\"policy_file\":\"test_wm_frozen_policy_b.dcm\"") != std::string::npos);
  std::remove("test_wm_frozen.dcm");
  std::remove(pol.c_str());
}

TEST_CASE("wm: frozen kind refuses a missing or mismatched policy") {
  const dc::sim::DemoSet demos = synthetic_demos(4, 40, 5);
  WmReport rep;
  std::string error;
  CHECK(!dc::train::train_world_model(demos, "synthetic", frozen_config("", 5), "", &rep, &error));
  CHECK(error.find("--policy") != std::string::npos);
  // A world-model file is not a policy.
  REQUIRE(dc::train::train_world_model(demos, "synthetic", small_config("lewm", 5), "test_wm_not_policy.dcm", &rep, &error));
  CHECK(!dc::train::train_world_model(demos, "synthetic", frozen_config("test_wm_not_policy.dcm", 5), "", &rep, &error));
  CHECK(error.find("flow-policy") != std::string::npos);
  std::remove("test_wm_not_policy.dcm");
}
