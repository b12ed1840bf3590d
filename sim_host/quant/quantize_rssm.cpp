// Post-training quantization of the float RSSM (kind 2) into the integer RSSM (kind 5,
// docs/quantization.md), calibrated on demonstrations like quantize_jepa: the float
// model runs in double on every observation (encoder and posterior ranges) and dreams
// along the demonstrated actions (GRU, gates and prior ranges).
#include <algorithm>
#include <cmath>
#include <cstring>

#include "quant/quant_builder.hpp"
#include "quant/quantize.hpp"

namespace dc {
namespace quant {
namespace {

using namespace detail;

struct RssmCalibration {
  Range obs, embed_in, embed, post_logits, gates, reset_cand, prior_logits;
  HiddenStats enc0, post0, in_h, in_z, in_a, block, prior0, prior1;
  // Every Linear's inputs (GPTQ rounding), when `inputs` is set; the block-diagonal
  // BlockLinear and gates per block.
  bool inputs = false;
  LayerInputs enc0_in, enc1_in, post0_in, post1_in, in_h_in, in_z_in, in_a_in, prior0_in, prior1_in, prior2_in;
  std::vector<LayerInputs> block_in, gate_in;
};

double sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }

// The float RSSM (RssmModel, SPEC section 2) in double, recording ranges when `c` is set.
struct FloatRssm {
  FLayer enc0, enc1, in_h, in_z, in_a, block, gate, prior0, prior1, prior2, post0, post1;
  const float *eln_g, *eln_b;
  double rms_eps, ln_eps;
  int obs, act, hidden, embed, deter, cats, classes, blocks, stoch, bw;

  explicit FloatRssm(const ModelView& v) {
    enc0.bind(v, TensorId::kEncW0, true);
    enc1.bind(v, TensorId::kEncW1, false);
    in_h.bind(v, TensorId::kInHW, true);
    in_z.bind(v, TensorId::kInZW, true);
    in_a.bind(v, TensorId::kInAW, true);
    block.bind(v, TensorId::kBlockW, true);
    gate.bind(v, TensorId::kGateW, false);
    prior0.bind(v, TensorId::kPriorW0, true);
    prior1.bind(v, TensorId::kPriorW1, true);
    prior2.bind(v, TensorId::kPriorW2, false);
    post0.bind(v, TensorId::kPostW0, true);
    post1.bind(v, TensorId::kPostW1, false);
    eln_g = v.tensor(TensorId::kEmbedLnScale);
    eln_b = v.tensor(TensorId::kEmbedLnBias);
    rms_eps = v.rms_eps;
    ln_eps = v.ln_eps;
    const ModelDims& d = v.dims;
    obs = static_cast<int>(d[kDimObs]);
    act = static_cast<int>(d[kDimAction]);
    hidden = static_cast<int>(d[kDimHidden]);
    embed = static_cast<int>(d[kDimEmbed]);
    deter = static_cast<int>(d[kDimDeter]);
    cats = static_cast<int>(d[kDimStochCats]);
    classes = static_cast<int>(d[kDimStochClasses]);
    blocks = static_cast<int>(d[kDimBlocks]);
    stoch = cats * classes;
    bw = deter / blocks;
  }

  Vec dense(const FLayer& l, const Vec& x, HiddenStats* s) const { return norm_silu(l.linear(x), l.g, rms_eps, s); }

  Vec one_hot(const Vec& logits) const {
    Vec z(static_cast<std::size_t>(stoch), 0.0);
    for (int c = 0; c < cats; ++c) {
      int best = 0;
      for (int k = 1; k < classes; ++k)
        if (logits[static_cast<std::size_t>(c * classes + k)] > logits[static_cast<std::size_t>(c * classes + best)]) best = k;
      z[static_cast<std::size_t>(c * classes + best)] = 1.0;
    }
    return z;
  }

  // s = [0; onehot(argmax posterior(h = 0, embed(o)))].
  Vec encode(const float* o, RssmCalibration* c) const {
    Vec x(o, o + obs);
    if (c != nullptr) c->obs.see(x);
    see_inputs(c, &RssmCalibration::enc0_in, x);
    const Vec a0 = dense(enc0, x, c ? &c->enc0 : nullptr);
    see_inputs(c, &RssmCalibration::enc1_in, a0);
    const Vec e_in = enc1.linear(a0);
    if (c != nullptr) c->embed_in.see(e_in);
    const Vec e = layer_norm(e_in, eln_g, eln_b, ln_eps);
    if (c != nullptr) c->embed.see(e);
    Vec in(static_cast<std::size_t>(deter), 0.0);
    in.insert(in.end(), e.begin(), e.end());
    see_inputs(c, &RssmCalibration::post0_in, in);
    const Vec p0 = dense(post0, in, c ? &c->post0 : nullptr);
    see_inputs(c, &RssmCalibration::post1_in, p0);
    const Vec logits = post1.linear(p0);
    if (c != nullptr) c->post_logits.see(logits);
    Vec s(static_cast<std::size_t>(deter), 0.0);
    const Vec z = one_hot(logits);
    s.insert(s.end(), z.begin(), z.end());
    return s;
  }

  Vec predict(const Vec& s, const float* a, RssmCalibration* c) const {
    const Vec h(s.begin(), s.begin() + deter), z(s.begin() + deter, s.end());
    Vec ac(static_cast<std::size_t>(act));
    for (int i = 0; i < act; ++i) ac[static_cast<std::size_t>(i)] = std::clamp(static_cast<double>(a[i]), -1.0, 1.0);
    see_inputs(c, &RssmCalibration::in_h_in, h);
    see_inputs(c, &RssmCalibration::in_z_in, z);
    see_inputs(c, &RssmCalibration::in_a_in, ac);
    Vec x = dense(in_h, h, c ? &c->in_h : nullptr);
    const Vec xz = dense(in_z, z, c ? &c->in_z : nullptr), xa = dense(in_a, ac, c ? &c->in_a : nullptr);
    x.insert(x.end(), xz.begin(), xz.end());
    x.insert(x.end(), xa.begin(), xa.end());
    const int ld = 3 * hidden + bw;
    if (c != nullptr && c->inputs) {
      c->block_in.resize(static_cast<std::size_t>(blocks));
      c->gate_in.resize(static_cast<std::size_t>(blocks));
      for (int g = 0; g < blocks; ++g) {  // block g sees [x; h_g]
        Vec xg = x;
        xg.insert(xg.end(), h.begin() + g * bw, h.begin() + (g + 1) * bw);
        c->block_in[static_cast<std::size_t>(g)].see(xg);
      }
    }
    Vec y(static_cast<std::size_t>(deter));
    for (int g = 0; g < blocks; ++g)
      for (int j = 0; j < bw; ++j) {
        const int o = g * bw + j;
        double acc = block.b[o];
        for (int i = 0; i < 3 * hidden; ++i) acc += static_cast<double>(block.w[o * ld + i]) * x[static_cast<std::size_t>(i)];
        for (int i = 0; i < bw; ++i)
          acc += static_cast<double>(block.w[o * ld + 3 * hidden + i]) * h[static_cast<std::size_t>(g * bw + i)];
        y[static_cast<std::size_t>(o)] = acc;
      }
    y = norm_silu(y, block.g, rms_eps, c ? &c->block : nullptr);
    for (int g = 0; c != nullptr && c->inputs && g < blocks; ++g)  // the gates of block g see y_g
      c->gate_in[static_cast<std::size_t>(g)].see(Vec(y.begin() + g * bw, y.begin() + (g + 1) * bw));
    Vec next(s.size());
    Vec gates(static_cast<std::size_t>(3 * deter));
    for (int g = 0; g < blocks; ++g)
      for (int o = 0; o < 3 * bw; ++o) {
        const int row = g * 3 * bw + o;
        double acc = gate.b[row];
        for (int i = 0; i < bw; ++i) acc += static_cast<double>(gate.w[row * bw + i]) * y[static_cast<std::size_t>(g * bw + i)];
        gates[static_cast<std::size_t>(row)] = o >= 2 * bw ? acc - 1.0 : acc;  // u - 1, as the kernel's bias
      }
    if (c != nullptr) c->gates.see(gates);
    Vec rc(static_cast<std::size_t>(deter));
    for (int g = 0; g < blocks; ++g)
      for (int j = 0; j < bw; ++j) {
        const auto i = static_cast<std::size_t>(g * bw + j);
        const double* gr = gates.data() + 3 * bw * g;
        const double r = sigmoid(gr[j]);
        rc[i] = r * gr[bw + j];
        const double cand = std::tanh(rc[i]), u = sigmoid(gr[2 * bw + j]);
        next[i] = u * cand + (1.0 - u) * h[i];
      }
    if (c != nullptr) c->reset_cand.see(rc);
    const Vec hn(next.begin(), next.begin() + deter);
    see_inputs(c, &RssmCalibration::prior0_in, hn);
    const Vec q0 = dense(prior0, hn, c ? &c->prior0 : nullptr);
    see_inputs(c, &RssmCalibration::prior1_in, q0);
    const Vec q1 = dense(prior1, q0, c ? &c->prior1 : nullptr);
    see_inputs(c, &RssmCalibration::prior2_in, q1);
    const Vec logits = prior2.linear(q1);
    if (c != nullptr) c->prior_logits.see(logits);
    const Vec zn = one_hot(logits);
    std::copy(zn.begin(), zn.end(), next.begin() + deter);
    return next;
  }
};

// One activation range for several layers (the GRU's three input layers share a step,
// so the BlockLinear sees one step over [x_h; x_z; x_a]).
Range merged(const Range& a, const Range& b, const Range& c) {
  Range m = a;
  m.max_abs = std::max(a.max_abs, std::max(b.max_abs, c.max_abs));
  for (std::size_t i = 0; i < m.hist.size(); ++i) m.hist[i] += b.hist[i] + c.hist[i];
  m.count += b.count + c.count;
  return m;
}

// 257-entry table of f over the int16 input range in steps s_in: round(scale f(x)).
std::vector<std::int16_t> gate_table(double (*f)(double), double s_in, double scale, long lo, long hi) {
  std::vector<std::int16_t> lut(q::kSiluLutSize);
  for (int j = 0; j < q::kSiluLutSize; ++j)
    lut[static_cast<std::size_t>(j)] =
        static_cast<std::int16_t>(std::clamp<long>(std::lround(scale * f((256.0 * j - 32768.0) * s_in)), lo, hi));
  return lut;
}

double tanh_d(double x) { return std::tanh(x); }

}  // namespace

bool quantize_rssm(const ModelView& fm, const sim::DemoSet& calib, const QuantizeOptions& opt,
                   const std::string& metadata_json, std::vector<std::uint8_t>* file, QuantizeReport* report,
                   std::string* error) {
  if (fm.kind != ModelKind::kRssm) {
    *error = "the float model is not an RSSM (kind 2)";
    return false;
  }
  if (opt.activation_bits != 8 && opt.activation_bits != 16) {
    *error = "activation bits must be 8 or 16";
    return false;
  }
  if (opt.weight_bits != 8 && opt.weight_bits != 16) {
    *error = "weight bits must be 8 or 16";
    return false;
  }
  const FloatRssm m(fm);
  if (calib.obs_dim != m.obs || calib.action_dim != m.act) {
    *error = "calibration demonstrations do not match the model's observation / action sizes";
    return false;
  }
  RssmCalibration c;
  c.inputs = opt.gptq();
  QuantizeReport rep;
  const auto steps = calib.observations.size() / static_cast<std::size_t>(m.obs);
  for (std::size_t t = 0; t < steps; ++t) {
    m.encode(calib.observations.data() + t * m.obs, &c);
    ++rep.encode_samples;
  }
  for (const sim::DemoEpisode& ep : calib.episodes) {
    for (std::uint64_t s = 0; s + 1 < ep.length; s += static_cast<std::uint64_t>(opt.rollout_stride)) {
      Vec st = m.encode(calib.observations.data() + (ep.start + s) * m.obs, nullptr);
      for (std::uint64_t k = s; k < ep.length && k < s + static_cast<std::uint64_t>(opt.rollout_length); ++k) {
        st = m.predict(st, calib.actions.data() + (ep.start + k) * m.act, &c);
        ++rep.predict_samples;
      }
    }
  }
  if (rep.encode_samples == 0 || rep.predict_samples == 0) {
    *error = "no calibration samples in the demonstrations";
    return false;
  }

  Builder b;
  b.activation_bits = opt.activation_bits;
  b.weight_bits = opt.weight_bits;
  b.percentile = opt.calib_percentile;
  b.gptq = c.inputs;
  b.gptq_damp = opt.gptq_damp;
  // The latent is always int16: auto takes the int16 input layers with int8 weights.
  b.wide_input_layers = opt.weight_bits == 8 && opt.wide_input_layers != QuantizeOptions::Choice::kOff;
  b.qp.assign(kRqpCount, 0);
  b.qp[kRqpActivationBits] = opt.activation_bits;
  const double pc = opt.calib_percentile;
  constexpr TensorId kNoTable = TensorId::kTensorIdEnd;  // the tables go into one tensor
  std::vector<std::int16_t> luts;
  auto table = [&](const std::vector<std::int16_t>& t) { luts.insert(luts.end(), t.begin(), t.end()); };
  // Fixed steps: the latent [h; z] and the clamped action, 1 / 32767.
  const double s_s = 1.0 / 32767.0;
  const double s_obs = step_of(c.obs, 32767, 1.25);
  const double q16 = std::ldexp(1.0, -kQInputFracBits);
  b.set_multiplier(kRqpObsMultiplier, kRqpObsShift, q16 / s_obs);
  b.set_multiplier(kRqpActMultiplier, kRqpActShift, q16 / s_s);
  double s_a = 0;
  // Encoder and posterior.
  b.hidden(m.enc0, TensorId::kQEncRq0, kNoTable, kRqpEnc0Eps, s_obs, c.enc0, m.rms_eps, &s_a, -1, 1.0, &c.enc0_in);
  table(b.last_lut);
  const double s_v = step_of(c.embed_in, 32767, 1.25, pc), s_e = step_of(c.embed, 32767, 1.1, pc);
  b.linear(m.enc1, TensorId::kQEncRq1, s_a, s_v, -1, 1.0, &c.enc1_in);
  b.layer_norm(m.eln_g, m.eln_b, m.embed, TensorId::kEmbedLnScale, kRqpEmbedLnEps, s_v, m.ln_eps, s_e);
  // GRU inputs: h, z and the action all in the latent step; the three SiLU outputs share a step.
  const Range x_range = merged(c.in_h.a, c.in_z.a, c.in_a.a);
  HiddenStats st_h = c.in_h, st_z = c.in_z, st_a = c.in_a;
  st_h.a = st_z.a = st_a.a = x_range;
  double s_x = 0;
  b.hidden(m.in_h, TensorId::kQInHRq, kNoTable, kRqpInHEps, s_s, st_h, m.rms_eps, &s_x, -1, 1.0, &c.in_h_in);
  const std::vector<std::int16_t> lut_h = b.last_lut;
  b.hidden(m.in_z, TensorId::kQInZRq, kNoTable, kRqpInZEps, s_s, st_z, m.rms_eps, &s_x, -1, 1.0, &c.in_z_in);
  const std::vector<std::int16_t> lut_z = b.last_lut;
  b.hidden(m.in_a, TensorId::kQInARq, kNoTable, kRqpInAEps, s_s, st_a, m.rms_eps, &s_x, -1, 1.0, &c.in_a_in);
  const std::vector<std::int16_t> lut_a = b.last_lut;
  // BlockLinear on [x; h_g]: the h_g columns scaled by s_s / s_x (one accumulator step).
  double s_y = 0;
  b.hidden(m.block, TensorId::kQBlockRq, kNoTable, kRqpBlockEps, s_x, c.block, m.rms_eps, &s_y, 3 * m.hidden, s_s / s_x,
           c.block_in.empty() ? nullptr : c.block_in.data(), m.blocks);
  const std::vector<std::int16_t> lut_block = b.last_lut;
  // Gates: one step for (r, c, u - 1); the "- 1" of the update gate folded into its bias.
  std::vector<float> gate_bias(m.gate.b, m.gate.b + m.gate.out);
  for (int g = 0; g < m.blocks; ++g)
    for (int j = 0; j < m.bw; ++j) gate_bias[static_cast<std::size_t>(g * 3 * m.bw + 2 * m.bw + j)] -= 1.0f;
  FLayer gate = m.gate;
  gate.b = gate_bias.data();
  const double s_g = step_of(c.gates, 32767, 1.1, pc), s_rc = step_of(c.reset_cand, 32767, 1.1, pc);
  b.linear(gate, TensorId::kQGateRq, s_y, s_g, -1, 1.0, c.gate_in.empty() ? nullptr : c.gate_in.data(), m.blocks);
  // r (Q15) x g_c (s_g) -> the tanh table's input step.
  b.set_multiplier(kRqpResetMultiplier, kRqpResetShift, s_g / (32768.0 * s_rc));
  // Prior on h' (latent step).
  b.hidden(m.prior0, TensorId::kQPriorRq0, kNoTable, kRqpPrior0Eps, s_s, c.prior0, m.rms_eps, &s_a, -1, 1.0,
           &c.prior0_in);
  const std::vector<std::int16_t> lut_p0 = b.last_lut;
  b.hidden(m.prior1, TensorId::kQPriorRq1, kNoTable, kRqpPrior1Eps, s_a, c.prior1, m.rms_eps, &s_a, -1, 1.0,
           &c.prior1_in);
  const std::vector<std::int16_t> lut_p1 = b.last_lut;
  b.linear(m.prior2, TensorId::kQPriorRq2, s_a, step_of(c.prior_logits, 32767, 1.1), -1, 1.0, &c.prior2_in);
  // Posterior on [h = 0; embed]: the embedding's columns scaled by s_e / s_s.
  b.hidden(m.post0, TensorId::kQPostRq0, kNoTable, kRqpPost0Eps, s_s, c.post0, m.rms_eps, &s_a, m.deter, s_e / s_s,
           &c.post0_in);
  const std::vector<std::int16_t> lut_post = b.last_lut;
  b.linear(m.post1, TensorId::kQPostRq1, s_a, step_of(c.post_logits, 32767, 1.1), -1, 1.0, &c.post1_in);
  // Table rows in RssmLut order.
  for (const auto* t : {&lut_h, &lut_z, &lut_a, &lut_block, &lut_p0, &lut_p1, &lut_post}) table(*t);
  table(gate_table(sigmoid, s_g, 32768.0, 0, 32767));
  table(gate_table(tanh_d, s_rc, 32767.0, -32767, 32767));
  table(gate_table(sigmoid, s_g, 32768.0, 0, 32767));
  b.tensors[TensorId::kQRssmLuts] = bytes_of(luts);

  if (model_file_size(ModelKind::kRssmInt8, fm.dims) == 0) {
    *error = "the model's dimensions do not fit the integer RSSM (bad_dimensions)";
    return false;
  }
  if (!write_quantized(ModelKind::kRssmInt8, fm, b, metadata_json, file, &rep, error)) return false;
  rep.latent_scale = s_s;
  rep.gptq = b.gptq;
  rep.int16_input_layers = b.wide_input_layers;
  *report = rep;
  return true;
}

}  // namespace quant
}  // namespace dc
