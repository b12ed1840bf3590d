#include "quant/quantize.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <memory>
#include <type_traits>

#include "dreamchunk/capacity.hpp"
#include "dreamchunk/candidate_pool.hpp"
#include "dreamchunk/jepa_model.hpp"
#include "dreamchunk/latent_matcher.hpp"
#include "dreamchunk/quant/fixed_point.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"
#include "dreamchunk/quant/jepa_int8_model.hpp"
#include "dreamchunk/quant/rssm_int8_model.hpp"
#include "dreamchunk/rssm_model.hpp"
#include "policy/flow_policy.hpp"
#include "quant/quant_builder.hpp"

namespace dc {
namespace quant {
namespace {

using namespace detail;

// The float network in double, recording ranges when `stats` is set.
struct FloatJepa {
  FLayer enc0, enc1, proj0, proj1, act0, act1, pred0, pred1, pred2;
  const float *lln_g, *lln_b, *pln_g, *pln_b;
  double rms_eps, ln_eps;
  int obs, act, latent;

  explicit FloatJepa(const ModelView& v) {
    enc0.bind(v, TensorId::kEncW0, true);
    enc1.bind(v, TensorId::kEncW1, false);
    proj0.bind(v, TensorId::kProjW0, true);
    proj1.bind(v, TensorId::kProjW1, false);
    act0.bind(v, TensorId::kActW0, true);
    act1.bind(v, TensorId::kActW1, false);
    pred0.bind(v, TensorId::kPredW0, true);
    pred1.bind(v, TensorId::kPredW1, true);
    pred2.bind(v, TensorId::kPredW2, false);
    lln_g = v.tensor(TensorId::kLatentLnScale);
    lln_b = v.tensor(TensorId::kLatentLnBias);
    pln_g = v.tensor(TensorId::kPredLnScale);
    pln_b = v.tensor(TensorId::kPredLnBias);
    rms_eps = v.rms_eps;
    ln_eps = v.ln_eps;
    obs = static_cast<int>(v.dims[kDimObs]);
    act = static_cast<int>(v.dims[kDimAction]);
    latent = static_cast<int>(v.dims[kDimLatent]);
  }

  Vec hidden(const FLayer& l, const Vec& x, HiddenStats* s) const { return norm_silu(l.linear(x), l.g, rms_eps, s); }

  Vec layer_norm(const Vec& x, const float* g, const float* b) const { return detail::layer_norm(x, g, b, ln_eps); }
};

struct Calibration {
  Range obs, act, embed, latent_in, action_embed, pred_out, pred_ln_in, z;
  ElementRange obs_elements, act_elements;
  HiddenStats enc0, proj0, act0, pred0, pred1;
  // Every Linear's inputs (GPTQ rounding), when `inputs` is set.
  bool inputs = false;
  LayerInputs enc0_in, enc1_in, proj0_in, proj1_in, act0_in, act1_in, pred0_in, pred1_in, pred2_in;
};

Vec encode(const FloatJepa& m, const float* o, Calibration* c) {
  Vec x(o, o + m.obs);
  if (c != nullptr) {
    c->obs.see(x);
    c->obs_elements.see(x);
  }
  see_inputs(c, &Calibration::enc0_in, x);
  const Vec a0 = m.hidden(m.enc0, x, c ? &c->enc0 : nullptr);
  see_inputs(c, &Calibration::enc1_in, a0);
  const Vec e = m.enc1.linear(a0);
  if (c != nullptr) c->embed.see(e);
  see_inputs(c, &Calibration::proj0_in, e);
  const Vec a1 = m.hidden(m.proj0, e, c ? &c->proj0 : nullptr);
  see_inputs(c, &Calibration::proj1_in, a1);
  const Vec v = m.proj1.linear(a1);
  if (c != nullptr) c->latent_in.see(v);
  Vec z = m.layer_norm(v, m.lln_g, m.lln_b);
  if (c != nullptr) c->z.see(z);
  return z;
}

Vec predict(const FloatJepa& m, const Vec& z, const float* a, Calibration* c) {
  Vec x(a, a + m.act);
  if (c != nullptr) {
    c->act.see(x);
    c->act_elements.see(x);
  }
  see_inputs(c, &Calibration::act0_in, x);
  const Vec a0 = m.hidden(m.act0, x, c ? &c->act0 : nullptr);
  see_inputs(c, &Calibration::act1_in, a0);
  const Vec ea = m.act1.linear(a0);
  if (c != nullptr) c->action_embed.see(ea);
  Vec in = z;
  in.insert(in.end(), ea.begin(), ea.end());
  see_inputs(c, &Calibration::pred0_in, in);
  const Vec h0 = m.hidden(m.pred0, in, c ? &c->pred0 : nullptr);
  see_inputs(c, &Calibration::pred1_in, h0);
  const Vec h1 = m.hidden(m.pred1, h0, c ? &c->pred1 : nullptr);
  see_inputs(c, &Calibration::pred2_in, h1);
  const Vec p = m.pred2.linear(h1);
  if (c != nullptr) c->pred_out.see(p);
  Vec r(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) r[i] = p[i] + z[i];
  if (c != nullptr) c->pred_ln_in.see(r);
  Vec zn = m.layer_norm(r, m.pln_g, m.pln_b);
  if (c != nullptr) c->z.see(zn);
  return zn;
}


}  // namespace

bool quantize_jepa(const ModelView& fm, const sim::DemoSet& calib, const QuantizeOptions& opt,
                   const std::string& metadata_json, std::vector<std::uint8_t>* file, QuantizeReport* report,
                   std::string* error) {
  if (fm.kind != ModelKind::kJepa) {
    *error = "the float model is not a JEPA model (kind 1)";
    return false;
  }
  const FloatJepa m(fm);
  if (calib.obs_dim != m.obs || calib.action_dim != m.act) {
    *error = "calibration demonstrations do not match the model's observation / action sizes";
    return false;
  }
  Calibration c;
  c.inputs = opt.gptq();
  QuantizeReport rep;
  const auto steps = calib.observations.size() / static_cast<std::size_t>(m.obs);
  for (std::size_t t = 0; t < steps; ++t) {
    encode(m, calib.observations.data() + t * m.obs, &c);
    ++rep.encode_samples;
  }
  // Dreams along the demonstrated actions, as long as the pool's.
  for (const sim::DemoEpisode& ep : calib.episodes) {
    for (std::uint64_t s = 0; s + 1 < ep.length; s += static_cast<std::uint64_t>(opt.rollout_stride)) {
      Vec z = encode(m, calib.observations.data() + (ep.start + s) * m.obs, nullptr);
      for (std::uint64_t k = s; k < ep.length && k < s + static_cast<std::uint64_t>(opt.rollout_length); ++k) {
        z = predict(m, z, calib.actions.data() + (ep.start + k) * m.act, &c);
        ++rep.predict_samples;
      }
    }
  }
  if (rep.encode_samples == 0 || rep.predict_samples == 0) {
    *error = "no calibration samples in the demonstrations";
    return false;
  }

  Builder b;
  if (opt.activation_bits != 8 && opt.activation_bits != 16) {
    *error = "activation bits must be 8 or 16";
    return false;
  }
  b.activation_bits = opt.activation_bits;
  if (opt.weight_bits != 8 && opt.weight_bits != 16) {
    *error = "weight bits must be 8 or 16";
    return false;
  }
  b.weight_bits = opt.weight_bits;
  b.percentile = opt.calib_percentile;
  b.gptq = c.inputs;
  b.wide_input_layers = opt.weight_bits == 8 && (opt.wide_input_layers == QuantizeOptions::Choice::kOn ||
                                                 (opt.wide_input_layers == QuantizeOptions::Choice::kAuto &&
                                                  opt.latent_bits == 16));
  b.gptq_damp = opt.gptq_damp;
  b.qp[kQpActivationBits] = opt.activation_bits;
  b.qp[kQpLatentBits] = opt.latent_bits;
  const double s_obs = step_of(c.obs, 32767, 1.25), s_act = step_of(c.act, 32767, 1.25);
  if (opt.latent_bits != 8 && opt.latent_bits != 16) {
    *error = "latent bits must be 8 or 16";
    return false;
  }
  const int z_max = opt.latent_bits == 16 ? 32767 : 127;
  // The encoder's embedding follows the activations, the action embedding the latent
  // (it shares the predictor's input with z: one step scale).
  const double pc = opt.calib_percentile;
  const double s_e = step_of(c.embed, opt.activation_bits == 16 ? 32767 : 127, 1.0, pc);
  const double s_ea = step_of(c.action_embed, z_max, 1.0, pc);
  const double s_vl = step_of(c.latent_in, 32767, 1.25, pc), s_vp = step_of(c.pred_ln_in, 32767, 1.25, pc);
  const double s_z = step_of(c.z, z_max, opt.latent_headroom);
  const double q16 = std::ldexp(1.0, -kQInputFracBits);
  b.set_multiplier(kQpObsMultiplier, kQpObsShift, q16 / s_obs);
  b.set_multiplier(kQpActMultiplier, kQpActShift, q16 / s_act);
  double s_a = 0;
  Builder::FoldedLayer enc0_in, act0_in;
  const FLayer* enc0 = &m.enc0;
  const FLayer* act0 = &m.act0;
  double s_enc0_in = s_obs, s_act0_in = s_act;
  if (opt.element_inputs) {
    if (!b.element_inputs(m.enc0, c.obs_elements, TensorId::kQObsInOffset, TensorId::kQObsInRq, &enc0_in, error) ||
        !b.element_inputs(m.act0, c.act_elements, TensorId::kQActInOffset, TensorId::kQActInRq, &act0_in, error))
      return false;
    enc0 = &enc0_in.layer;
    act0 = &act0_in.layer;
    s_enc0_in = s_act0_in = 1.0;
  }
  b.hidden(*enc0, TensorId::kQEncRq0, TensorId::kQEncLut0, kQpEnc0Eps, s_enc0_in, c.enc0, m.rms_eps, &s_a, -1, 1.0,
           &c.enc0_in);
  b.linear(m.enc1, TensorId::kQEncRq1, s_a, s_e, -1, 1.0, &c.enc1_in);
  b.hidden(m.proj0, TensorId::kQProjRq0, TensorId::kQProjLut0, kQpProj0Eps, s_e, c.proj0, m.rms_eps, &s_a, -1, 1.0,
           &c.proj0_in);
  b.linear(m.proj1, TensorId::kQProjRq1, s_a, s_vl, -1, 1.0, &c.proj1_in);
  b.layer_norm(m.lln_g, m.lln_b, m.latent, TensorId::kLatentLnScale, kQpLatentLnEps, s_vl, m.ln_eps, s_z);
  b.hidden(*act0, TensorId::kQActRq0, TensorId::kQActLut0, kQpAct0Eps, s_act0_in, c.act0, m.rms_eps, &s_a, -1, 1.0,
           &c.act0_in);
  b.linear(m.act1, TensorId::kQActRq1, s_a, s_ea, -1, 1.0, &c.act1_in);
  b.hidden(m.pred0, TensorId::kQPredRq0, TensorId::kQPredLut0, kQpPred0Eps, s_z, c.pred0, m.rms_eps, &s_a, m.latent,
           s_ea / s_z, &c.pred0_in);
  b.hidden(m.pred1, TensorId::kQPredRq1, TensorId::kQPredLut1, kQpPred1Eps, s_a, c.pred1, m.rms_eps, &s_a, -1, 1.0,
           &c.pred1_in);
  // The residual: pred(.) (pred.w2's output) + z into the LayerNorm, in its int16 input
  // step s_vp, or (wide) pred(.) in its own int16 step and the sum in int32 at a quarter of it.
  // Wide only where the sum fits its int32 range (|r| < 2^18 steps of s_p / 4): a predictor
  // whose output is small against z (EB-JEPA) keeps the narrow residual.
  const double s_p_wide = step_of(c.pred_out, 32767, 1.25, pc);
  const bool wide_wanted = opt.wide_residual == QuantizeOptions::Choice::kOn ||
                           (opt.wide_residual == QuantizeOptions::Choice::kAuto && opt.latent_bits == 16);
  rep.wide_residual = wide_wanted && s_vp * 32767.0 / (s_p_wide / (1 << q::kWideResidualShift)) < q::kWideResidualMax;
  rep.wide_residual_refused = wide_wanted && !rep.wide_residual;
  const double s_p = rep.wide_residual ? s_p_wide : s_vp;
  const double s_r = rep.wide_residual ? s_p / (1 << q::kWideResidualShift) : s_vp;
  b.linear(m.pred2, TensorId::kQPredRq2, s_a, s_p, -1, 1.0, &c.pred2_in);
  b.layer_norm(m.pln_g, m.pln_b, m.latent, TensorId::kPredLnScale, kQpPredLnEps, s_r, m.ln_eps, s_z);
  b.set_multiplier(kQpResidualMultiplier, kQpResidualShift, s_z / s_r);
  const auto zf = static_cast<float>(s_z);
  std::uint32_t bits;
  std::memcpy(&bits, &zf, sizeof bits);
  b.qp[kQpLatentScaleBits] = static_cast<std::int32_t>(bits);

  const bool q15 = opt.norm_q15 == QuantizeOptions::Choice::kOn ||
                   (opt.norm_q15 == QuantizeOptions::Choice::kAuto && (opt.activation_bits == 16 || opt.latent_bits == 16));
  b.layout_flags = (opt.element_inputs ? kFlagElementInputs : 0u) | (q15 ? kFlagNormQ15 : 0u) |
                   (rep.wide_residual ? kFlagWideResidual : 0u);
  if (!write_quantized(ModelKind::kJepaInt8, fm, b, metadata_json, file, &rep, error)) return false;
  rep.gptq = b.gptq;
  rep.int16_input_layers = b.wide_input_layers;
  rep.latent_scale = s_z;
  *report = rep;
  return true;
}

namespace {
template <class L>
void round_to_grid(float* z, int dim, double step) {
  if (std::is_same<L, float>::value) return;
  const double qmax = sizeof(L) == 1 ? 127.0 : 32767.0;
  for (int i = 0; i < dim; ++i)
    z[i] = static_cast<float>(std::clamp(std::round(z[i] / step), -qmax, qmax) * step);
}
}  // namespace

using MeasureCaps = Capacity<32, 64, 16, 128, 512, 1024>;
double step_of_model(const JepaModel<MeasureCaps>&) { return 1.0; }
template <class L>
double step_of_model(const JepaQuantModel<MeasureCaps, L>& m) { return m.latent_scale(); }
double step_of_model(const RssmQuantModel<MeasureCaps>& m) { return m.latent_scale(); }

// FM: the float model (JepaModel, or RssmModel for the integer RSSM).
template <class QM, class FM = JepaModel<MeasureCaps>>
bool measure_impl(const ModelView& float_model, const ModelView& int8_model, const ModelView& policy_view,
                  const sim::DemoSet& demos, int candidates, std::uint64_t seed, AgreementReport* report,
                  std::string* error) {
  // Pools on the heap: host tool, paper-size capacities.
  using Caps = MeasureCaps;
  using L = typename ModelLatent<QM>::type;
  constexpr bool kFloat = std::is_same<L, float>::value;
  auto fm = std::make_unique<FM>();
  auto qm = std::make_unique<QM>();
  auto fpool = std::make_unique<CandidatePool<Caps, float>>();
  auto qpool = std::make_unique<CandidatePool<Caps, L>>();
  auto gpool = std::make_unique<CandidatePool<Caps, float>>();
  Error e = fm->bind(float_model);
  if (e == Error::kOk) e = qm->bind(int8_model);
  policy::FlowPolicy pol;
  if (e == Error::kOk) e = pol.bind(policy_view);
  if (e != Error::kOk) {
    *error = error_name(e);
    return false;
  }
  const int o_dim = fm->obs_dim(), a_dim = fm->action_dim(), dim = fm->latent_dim(), h = pol.chunk_length();
  if (pol.obs_dim() != o_dim || pol.action_dim() != a_dim) {
    *error = "the policy's observation / action sizes (" + std::to_string(pol.obs_dim()) + " / " +
             std::to_string(pol.action_dim()) + ") do not match the world model's (" + std::to_string(o_dim) + " / " +
             std::to_string(a_dim) + "): pass the policy of the model's task with --policy";
    return false;
  }
  if (demos.obs_dim != o_dim || candidates > Caps::kMaxCandidates || h > Caps::kMaxChunk || h < 2) {
    *error = "demonstrations, candidates or chunk length do not fit";
    return false;
  }
  const double s_z = step_of_model(*qm);
  AgreementReport r;
  Pcg32 rng(seed);
  std::vector<float> chunks(static_cast<std::size_t>(candidates) * h * a_dim);
  double enc_err = 0, dream_err = 0, first_err = 0, last_err = 0;
  std::size_t enc_n = 0, dream_n = 0, pools = 0;
  auto rel_err = [&](const float* zf, const L* zq) {
    double num = 0, den = 0;
    for (int i = 0; i < dim; ++i) {
      const double d = zq[i] * s_z - zf[i];
      num += d * d;
      den += static_cast<double>(zf[i]) * zf[i];
    }
    return std::sqrt(num / std::max(den, 1e-30));
  };
  float zf[Caps::kMaxLatent];
  L zq[Caps::kMaxLatent];
  for (const sim::DemoEpisode& ep : demos.episodes) {
    for (std::uint64_t c = 0; c + static_cast<std::uint64_t>(h) <= ep.length; c += static_cast<std::uint64_t>(h)) {
      const float* o_c = demos.observations.data() + (ep.start + c) * o_dim;
      pol.sample(o_c, candidates, rng, chunks.data());
      fpool->reset(1, 0);
      qpool->reset(1, 0);
      fm->encode(o_c, fpool->phase(0));
      qm->encode(o_c, qpool->phase(0));
      for (int n = 0; n < candidates; ++n) {
        if (n > 0) {
          std::memcpy(fpool->phase(0) + n * Caps::kMaxLatent, fpool->phase(0), sizeof(float) * dim);
          std::memcpy(qpool->phase(0) + n * Caps::kMaxLatent, qpool->phase(0), sizeof(L) * static_cast<std::size_t>(dim));
        }
        for (int k = 0; k < h; ++k) {
          std::memcpy(fpool->action(n, k), chunks.data() + (n * h + k) * a_dim, sizeof(float) * a_dim);
          std::memcpy(qpool->action(n, k), chunks.data() + (n * h + k) * a_dim, sizeof(float) * a_dim);
        }
      }
      fpool->columns_built = qpool->columns_built = 1;
      advance_rollout(*fpool, *fm, candidates, h, h, h);
      // The float model with its latents rounded to the int8 grid after every encode and
      // dream step: what an int8 latent alone costs, whatever the rest of the network.
      *gpool = *fpool;
      for (int n = 0; n < candidates; ++n) round_to_grid<L>(gpool->phase(0) + n * Caps::kMaxLatent, dim, s_z);
      for (int k = 0; k + 1 < h && !kFloat; ++k) {
        fm->predict(candidates, gpool->phase(k), Caps::kMaxLatent, gpool->action(0, k), Caps::kMaxChunk * Caps::kMaxAction,
                    gpool->phase(k + 1), Caps::kMaxLatent);
        for (int n = 0; n < candidates; ++n) round_to_grid<L>(gpool->phase(k + 1) + n * Caps::kMaxLatent, dim, s_z);
      }
      advance_rollout(*qpool, *qm, candidates, h, h, h);
      for (int k = 1; k < h; ++k)
        for (int n = 0; n < candidates; ++n) {
          const double err = rel_err(fpool->latent(n, k), qpool->latent(n, k));
          dream_err += err;
          ++dream_n;
          if (k == 1) first_err += err;
          if (k == h - 1) last_err += err;
        }
      ++pools;
      for (int k = 1; k < h; ++k) {
        const float* o = demos.observations.data() + (ep.start + c + static_cast<std::uint64_t>(k)) * o_dim;
        fm->encode(o, zf);
        qm->encode(o, zq);
        enc_err += rel_err(zf, zq);
        ++enc_n;
        const MatchResult mf = match_latent(zf, fpool->phase(k), Caps::kMaxLatent, candidates, dim, Selection::kNearestL2, rng);
        const MatchResult mq = match_latent(zq, qpool->phase(k), Caps::kMaxLatent, candidates, dim, Selection::kNearestL2, rng);
        float zg[Caps::kMaxLatent];
        std::memcpy(zg, zf, sizeof(float) * dim);
        round_to_grid<L>(zg, dim, s_z);
        if (!kFloat)
          r.grid_agreeing += mf.chosen == match_latent(zg, gpool->phase(k), Caps::kMaxLatent, candidates, dim,
                                                       Selection::kNearestL2, rng).chosen;
        double best = 1e300, second = 1e300;
        for (int n = 0; n < candidates; ++n) {
          const double d = std::sqrt(kernels::squared_distance(zf, fpool->latent(n, k), dim));
          if (d < best) {
            second = best;
            best = d;
          } else if (d < second) {
            second = d;
          }
        }
        ++r.ticks;
        r.agreeing += mf.chosen == mq.chosen;
        r.gap_rel.push_back(static_cast<float>((second - best) / std::max(best, 1e-30)));
        r.agree.push_back(mf.chosen == mq.chosen ? 1 : 0);
        if (second - best > s_z) {
          ++r.clear_ticks;
          r.clear_agreeing += mf.chosen == mq.chosen;
        }
      }
    }
  }
  r.encode_rel_error = enc_n > 0 ? enc_err / static_cast<double>(enc_n) : 0.0;
  r.dream_rel_error = dream_n > 0 ? dream_err / static_cast<double>(dream_n) : 0.0;
  const double per_phase = static_cast<double>(std::max<std::size_t>(pools, 1) * static_cast<std::size_t>(candidates));
  r.dream_rel_error_first = first_err / per_phase;
  r.dream_rel_error_last = last_err / per_phase;
  r.chunk = h;
  *report = r;
  return true;
}

bool measure_agreement(const ModelView& float_model, const ModelView& int8_model, const ModelView& policy_view,
                       const sim::DemoSet& demos, int candidates, std::uint64_t seed, AgreementReport* report,
                       std::string* error) {
  if (int8_model.kind == ModelKind::kRssmInt8)
    return measure_impl<RssmQuantModel<MeasureCaps>, RssmModel<MeasureCaps>>(float_model, int8_model, policy_view, demos,
                                                                            candidates, seed, report, error);
  if (int8_model.kind == ModelKind::kJepa)
    return measure_impl<JepaModel<MeasureCaps>>(float_model, int8_model, policy_view, demos, candidates, seed, report,
                                                error);
  const std::int32_t* qp = int8_model.tensor_i32(TensorId::kQParams);
  if (qp != nullptr && qp[kQpLatentBits] == 16)
    return measure_impl<JepaQuantModel<MeasureCaps, std::int16_t>>(float_model, int8_model, policy_view, demos,
                                                                   candidates, seed, report, error);
  return measure_impl<JepaQuantModel<MeasureCaps, std::int8_t>>(float_model, int8_model, policy_view, demos, candidates,
                                                                seed, report, error);
}

std::string gap_histogram(const AgreementReport& r) {
  static const double kEdges[] = {1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 1e-1, 1e300};
  std::size_t all[7] = {}, dis[7] = {};
  for (std::size_t t = 0; t < r.gap_rel.size(); ++t) {
    int b = 0;
    while (r.gap_rel[t] >= kEdges[b]) ++b;
    ++all[b];
    dis[b] += r.agree[t] == 0 ? 1 : 0;
  }
  std::string out = "float margin (d_2nd - d_best) / d_best: ticks, disagreeing\n";
  double lo = 0;
  char line[160];
  for (int b = 0; b < 7; ++b) {
    std::snprintf(line, sizeof line, "  [%g, %s): %zu, %zu\n", lo, b == 6 ? "inf" : std::to_string(kEdges[b]).c_str(),
                  all[b], dis[b]);
    out += line;
    lo = kEdges[b];
  }
  return out;
}

namespace {
const char* const kLinearNames[] = {"enc0", "enc1", "proj0", "proj1", "act0", "act1", "pred0", "pred1", "pred2"};
const TensorId kLinearIds[] = {TensorId::kEncW0, TensorId::kEncW1, TensorId::kProjW0, TensorId::kProjW1,
                               TensorId::kActW0, TensorId::kActW1, TensorId::kPredW0, TensorId::kPredW1,
                               TensorId::kPredW2};
struct RoundCtx {
  const ModelView* v;
  int bits;
  bool layer[9];
};
void round_fill(void* ctx, const TensorSpec& spec, float* dst) {
  const auto* c = static_cast<const RoundCtx*>(ctx);
  const float* src = c->v->tensor(spec.id);
  const std::size_t n = static_cast<std::size_t>(spec.rows) * spec.cols;
  std::memcpy(dst, src, n * sizeof(float));
  for (int l = 0; l < 9; ++l) {
    if (spec.id != kLinearIds[l] || !c->layer[l]) continue;
    const double qmax = c->bits == 16 ? 32767.0 : 127.0;
    for (std::uint32_t o = 0; o < spec.rows; ++o) {
      double mx = 0;
      for (std::uint32_t i = 0; i < spec.cols; ++i) mx = std::max(mx, std::fabs(static_cast<double>(src[o * spec.cols + i])));
      const double s = mx > 0 ? mx / qmax : 1.0;
      for (std::uint32_t i = 0; i < spec.cols; ++i)
        dst[o * spec.cols + i] = static_cast<float>(std::round(src[o * spec.cols + i] / s) * s);
    }
  }
}
}  // namespace

bool round_weights(const ModelView& fm, int bits, const std::string& layers, std::vector<std::uint8_t>* file,
                   std::string* error) {
  if (fm.kind != ModelKind::kJepa) {
    *error = "the float model is not a JEPA model (kind 1)";
    return false;
  }
  RoundCtx c{&fm, bits, {}};
  for (int l = 0; l < 9; ++l)
    c.layer[l] = layers == "all" || ("," + layers + ",").find(std::string(",") + kLinearNames[l] + ",") != std::string::npos;
  file->assign(model_file_size(ModelKind::kJepa, fm.dims) + 16, 0);
  std::size_t written = 0;
  const Error e = write_model(ModelKind::kJepa, fm.dims, fm.rms_eps, fm.ln_eps, round_fill, &c, file->data(),
                              file->size(), &written);
  if (e != Error::kOk) {
    *error = error_name(e);
    return false;
  }
  file->resize(written);
  return true;
}

}  // namespace quant
}  // namespace dc
