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
#include "policy/flow_policy.hpp"

namespace dc {
namespace quant {
namespace {

using Vec = std::vector<double>;

// A float Linear (+ RMSNorm) of the source file, in double.
struct FLayer {
  const float* w = nullptr;
  const float* b = nullptr;
  const float* g = nullptr;
  int out = 0, in = 0;
  TensorId id{};
  void bind(const ModelView& v, TensorId weight, bool norm) {
    id = weight;
    w = v.tensor(weight);
    b = v.tensor(static_cast<TensorId>(static_cast<int>(weight) + 1));
    g = norm ? v.tensor(static_cast<TensorId>(static_cast<int>(weight) + 2)) : nullptr;
    const TensorSpec* s = v.spec(weight);
    out = static_cast<int>(s->rows);
    in = static_cast<int>(s->cols);
  }
  Vec linear(const Vec& x) const {
    Vec y(static_cast<std::size_t>(out));
    for (int o = 0; o < out; ++o) {
      double acc = b[o];
      for (int i = 0; i < in; ++i) acc += static_cast<double>(w[o * in + i]) * x[static_cast<std::size_t>(i)];
      y[static_cast<std::size_t>(o)] = acc;
    }
    return y;
  }
};

double silu(double x) { return x / (1.0 + std::exp(-x)); }

// Largest |value| seen per quantization domain, and a histogram of |value| (64 bins per
// octave from 2^-40) for percentile calibration.
struct Range {
  static constexpr int kPerOctave = 64, kLowOctave = -40, kBins = 64 * 64;
  double max_abs = 0.0;
  std::vector<std::uint64_t> hist = std::vector<std::uint64_t>(kBins, 0);
  std::uint64_t count = 0;
  void see(const Vec& v) {
    for (double x : v) {
      const double a = std::fabs(x);
      max_abs = std::max(max_abs, a);
      const int bin = a > 0 ? static_cast<int>(std::floor((std::log2(a) - kLowOctave) * kPerOctave)) : 0;
      ++hist[static_cast<std::size_t>(std::clamp(bin, 0, kBins - 1))];
      ++count;
    }
  }
  // The upper edge of the bin holding the p-th percentile of |value| (p = 100: the max).
  double percentile(double p) const {
    if (p >= 100.0 || count == 0) return max_abs;
    const auto target = static_cast<std::uint64_t>(std::ceil(p / 100.0 * static_cast<double>(count)));
    std::uint64_t seen = 0;
    for (int b = 0; b < kBins; ++b) {
      seen += hist[static_cast<std::size_t>(b)];
      if (seen >= target) return std::min(max_abs, std::exp2(static_cast<double>(b + 1) / kPerOctave + kLowOctave));
    }
    return max_abs;
  }
};

struct HiddenStats {
  Range h, t, a;  // pre-norm, post-norm x gamma (SiLU input), SiLU output
};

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

  Vec hidden(const FLayer& l, const Vec& x, HiddenStats* s) const {
    Vec h = l.linear(x);
    double ss = 0;
    for (double e : h) ss += e * e;
    const double inv = 1.0 / std::sqrt(ss / static_cast<double>(h.size()) + rms_eps);
    Vec t(h.size()), a(h.size());
    for (std::size_t i = 0; i < h.size(); ++i) {
      t[i] = h[i] * inv * l.g[i];
      a[i] = silu(t[i]);
    }
    if (s != nullptr) {
      s->h.see(h);
      s->t.see(t);
      s->a.see(a);
    }
    return a;
  }

  Vec layer_norm(const Vec& x, const float* g, const float* b) const {
    double mean = 0;
    for (double e : x) mean += e;
    mean /= static_cast<double>(x.size());
    double var = 0;
    for (double e : x) var += (e - mean) * (e - mean);
    var /= static_cast<double>(x.size());
    const double inv = 1.0 / std::sqrt(var + ln_eps);
    Vec y(x.size());
    for (std::size_t i = 0; i < x.size(); ++i) y[i] = (x[i] - mean) * inv * g[i] + b[i];
    return y;
  }
};

// Per-element range of an input vector (for kFlagElementInputs).
struct ElementRange {
  Vec lo, hi;
  void see(const Vec& v) {
    if (lo.empty()) {
      lo = v;
      hi = v;
    }
    for (std::size_t i = 0; i < v.size(); ++i) {
      lo[i] = std::min(lo[i], v[i]);
      hi[i] = std::max(hi[i], v[i]);
    }
  }
};

struct Calibration {
  Range obs, act, embed, latent_in, action_embed, pred_out, pred_ln_in, z;
  ElementRange obs_elements, act_elements;
  HiddenStats enc0, proj0, act0, pred0, pred1;
};

Vec encode(const FloatJepa& m, const float* o, Calibration* c) {
  Vec x(o, o + m.obs);
  if (c != nullptr) {
    c->obs.see(x);
    c->obs_elements.see(x);
  }
  const Vec e = m.enc1.linear(m.hidden(m.enc0, x, c ? &c->enc0 : nullptr));
  if (c != nullptr) c->embed.see(e);
  const Vec v = m.proj1.linear(m.hidden(m.proj0, e, c ? &c->proj0 : nullptr));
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
  const Vec ea = m.act1.linear(m.hidden(m.act0, x, c ? &c->act0 : nullptr));
  if (c != nullptr) c->action_embed.see(ea);
  Vec in = z;
  in.insert(in.end(), ea.begin(), ea.end());
  const Vec p = m.pred2.linear(m.hidden(m.pred1, m.hidden(m.pred0, in, c ? &c->pred0 : nullptr), c ? &c->pred1 : nullptr));
  if (c != nullptr) c->pred_out.see(p);
  Vec r(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) r[i] = p[i] + z[i];
  if (c != nullptr) c->pred_ln_in.see(r);
  Vec zn = m.layer_norm(r, m.pln_g, m.pln_b);
  if (c != nullptr) c->z.see(zn);
  return zn;
}

// real ratio -> (M, shift) for q::multiply_by_quantized_multiplier.
std::pair<std::int32_t, std::int32_t> quantize_multiplier(double r, int* saturated) {
  if (!(r > 0.0)) r = std::ldexp(1.0, -40);
  int e = 0;
  const double f = std::frexp(r, &e);  // r = f 2^e, f in [0.5, 1)
  auto m = static_cast<std::int64_t>(std::llround(f * 2147483648.0));
  if (m == (std::int64_t{1} << 31)) {
    m >>= 1;
    ++e;
  }
  if (e < q::kMinShift || e > q::kMaxShift) {
    ++*saturated;
    e = std::clamp(e, q::kMinShift, q::kMaxShift);
  }
  return {static_cast<std::int32_t>(m), e};
}

template <class T>
std::vector<std::uint8_t> bytes_of(const std::vector<T>& v) {
  std::vector<std::uint8_t> b(v.size() * sizeof(T));
  if (!b.empty()) std::memcpy(b.data(), v.data(), b.size());
  return b;
}

std::int32_t round_i32(double x) {
  return static_cast<std::int32_t>(std::clamp(std::llround(x), static_cast<long long>(INT32_MIN) + 1,
                                              static_cast<long long>(INT32_MAX)));
}

// Step of an int8 or int16 domain from its calibrated range: its maximum, or the
// percentile given (activation domains only; values beyond it saturate).
double step_of(const Range& r, int qmax, double headroom, double percentile = 100.0) {
  return std::max(r.percentile(percentile), 1e-6) * headroom / qmax;
}

struct Builder {
  std::map<TensorId, std::vector<std::uint8_t>> tensors;
  std::vector<std::int32_t> qp = std::vector<std::int32_t>(kQParamCount, 0);
  int saturated = 0;
  int activation_bits = 8;
  int weight_bits = 8;
  int coarsened_channels = 0;
  double percentile = 100.0;

  void set_multiplier(int slot_m, int slot_shift, double r) {
    const auto ms = quantize_multiplier(r, &saturated);
    qp[static_cast<std::size_t>(slot_m)] = ms.first;
    qp[static_cast<std::size_t>(slot_shift)] = ms.second;
  }

  // Linear from input step s_in to output step s_out; columns >= split scaled by
  // column_ratio (the predictor's action-embedding columns, see docs/quantization.md).
  void linear(const FLayer& l, TensorId rq_id, double s_in, double s_out, int split = -1, double column_ratio = 1.0) {
    std::vector<std::int8_t> w(static_cast<std::size_t>(l.out) * l.in);
    std::vector<std::int32_t> b(static_cast<std::size_t>(l.out)), rq(static_cast<std::size_t>(l.out) * 2);
    const bool wide = weight_bits == 16;
    const int w_max = wide ? 32767 : 127;
    const std::size_t cols = wide ? 3 : 2;
    std::vector<std::int16_t> w16(wide ? w.size() : 0);
    rq.resize(static_cast<std::size_t>(l.out) * cols);
    for (int o = 0; o < l.out; ++o) {
      auto eff = [&](int i) {
        const double x = l.w[o * l.in + i];
        return split >= 0 && i >= split ? x * column_ratio : x;
      };
      double mx = 0;
      for (int i = 0; i < l.in; ++i) mx = std::max(mx, std::fabs(eff(i)));
      double s_w = mx > 0 ? mx / w_max : 1.0;
      // The bias is int32 in accumulator steps s_in s_w: a coarser weight step where a
      // fine one would overflow it (int16 weights only, in practice).
      const double b_limit = std::ldexp(1.0, 30);
      if (std::fabs(l.b[o]) / (s_in * s_w) > b_limit) {
        s_w = std::fabs(l.b[o]) / (s_in * b_limit);
        ++coarsened_channels;
      }
      double bound = 0;  // worst |accumulator| with every input at +-32767
      for (int i = 0; i < l.in; ++i) {
        const long qw = std::clamp<long>(std::lround(eff(i) / s_w), -w_max, w_max);
        if (wide)
          w16[static_cast<std::size_t>(o) * l.in + i] = static_cast<std::int16_t>(qw);
        else
          w[static_cast<std::size_t>(o) * l.in + i] = static_cast<std::int8_t>(qw);
        bound += 32767.0 * static_cast<double>(std::labs(qw));
      }
      b[static_cast<std::size_t>(o)] = round_i32(l.b[o] / (s_in * s_w));
      bound += std::fabs(static_cast<double>(b[static_cast<std::size_t>(o)]));
      int pre = 0;  // int16 weights: int64 accumulator / 2^pre fits int32
      while (wide && bound / std::ldexp(1.0, pre) >= 2147483647.0 - 1.0) ++pre;
      const auto ms = quantize_multiplier(s_in * s_w * std::ldexp(1.0, pre) / s_out, &saturated);
      rq[cols * static_cast<std::size_t>(o)] = ms.first;
      rq[cols * static_cast<std::size_t>(o) + 1] = ms.second;
      if (wide) rq[cols * static_cast<std::size_t>(o) + 2] = pre;
    }
    tensors[l.id] = wide ? bytes_of(w16) : bytes_of(w);
    tensors[static_cast<TensorId>(static_cast<int>(l.id) + 1)] = bytes_of(b);
    tensors[rq_id] = bytes_of(rq);
  }

  // Per-element input steps (kFlagElementInputs) of a first layer l: element i enters as
  // q_i = (x_i - c_i) / s_i, c_i the middle of its calibrated range on the Q8.24 grid, s_i
  // = headroom x half range / 32767. Writes the offset and requantization tables and
  // returns l with W[:, i] s_i as its columns and b + W c as its bias, so that the layer
  // is built with input step 1.
  struct FoldedLayer {
    FLayer layer;
    std::vector<float> w, b;
  };
  bool element_inputs(const FLayer& l, const ElementRange& r, TensorId offset_id, TensorId rq_id, FoldedLayer* out,
                      std::string* error) {
    constexpr double kHeadroom = 3.0, kMinHalfRange = 1.0 / 1024.0;
    const double q24 = std::ldexp(1.0, kQElementInputFracBits);
    std::vector<std::int32_t> offsets(static_cast<std::size_t>(l.in)), rq(2 * static_cast<std::size_t>(l.in));
    std::vector<double> c(static_cast<std::size_t>(l.in)), step(static_cast<std::size_t>(l.in));
    for (int i = 0; i < l.in; ++i) {
      const auto k = static_cast<std::size_t>(i);
      const double lo = r.lo.empty() ? 0.0 : r.lo[k], hi = r.hi.empty() ? 0.0 : r.hi[k];
      const double half = std::max((hi - lo) / 2.0, kMinHalfRange);
      if (std::max(std::fabs(lo), std::fabs(hi)) + (kHeadroom - 1.0) * half >= 128.0) {
        *error = std::string(tensor_name(l.id)) + " input " + std::to_string(i) +
                 ": calibrated values reach beyond the Q8.24 range of per-element inputs (|x| < 128)";
        return false;
      }
      offsets[k] = round_i32((lo + hi) / 2.0 * q24);
      c[k] = offsets[k] / q24;
      step[k] = kHeadroom * half / 32767.0;
      set_pair(rq.data() + 2 * k, 1.0 / (q24 * step[k]));
    }
    tensors[offset_id] = bytes_of(offsets);
    tensors[rq_id] = bytes_of(rq);
    out->w.resize(static_cast<std::size_t>(l.out) * l.in);
    out->b.resize(static_cast<std::size_t>(l.out));
    for (int o = 0; o < l.out; ++o) {
      double bias = l.b[o];
      for (int i = 0; i < l.in; ++i) {
        const std::size_t j = static_cast<std::size_t>(o) * l.in + i;
        out->w[j] = static_cast<float>(l.w[j] * step[static_cast<std::size_t>(i)]);
        bias += static_cast<double>(l.w[j]) * c[static_cast<std::size_t>(i)];
      }
      out->b[static_cast<std::size_t>(o)] = static_cast<float>(bias);
    }
    out->layer = l;
    out->layer.w = out->w.data();
    out->layer.b = out->b.data();
    return true;
  }

  void set_pair(std::int32_t* dst, double r) {
    const auto ms = quantize_multiplier(r, &saturated);
    dst[0] = ms.first;
    dst[1] = ms.second;
  }

  // gamma (int16, per-tensor step) and the norm's constants: eps in the squared input
  // domain (times dim^2 for LayerNorm), gamma multiplier Q11 x gamma -> output step.
  double gamma(const float* g, int dim, TensorId id) {
    double mx = 0;
    for (int i = 0; i < dim; ++i) mx = std::max(mx, std::fabs(static_cast<double>(g[i])));
    const double s_g = mx > 0 ? mx / 32767.0 : 1.0;
    std::vector<std::int16_t> gq(static_cast<std::size_t>(dim));
    for (int i = 0; i < dim; ++i) gq[static_cast<std::size_t>(i)] = static_cast<std::int16_t>(std::lround(g[i] / s_g));
    tensors[id] = bytes_of(gq);
    return s_g;
  }

  void hidden(const FLayer& l, TensorId rq_id, TensorId lut_id, int eps_slot, double s_in, const HiddenStats& st,
              double rms_eps, double* s_a_out, int split = -1, double column_ratio = 1.0) {
    const bool wide = activation_bits == 16;
    const double s_h = step_of(st.h, 32767, 1.25, percentile), s_t = step_of(st.t, 32767, 1.1, percentile),
                 s_a = step_of(st.a, wide ? 32767 : 127, 1.0, percentile);
    linear(l, rq_id, s_in, s_h, split, column_ratio);
    const double s_g = gamma(l.g, l.out, static_cast<TensorId>(static_cast<int>(l.id) + 2));
    qp[static_cast<std::size_t>(eps_slot)] = round_i32(rms_eps / (s_h * s_h));
    set_multiplier(eps_slot + 1, eps_slot + 2, s_g / (2048.0 * s_t));
    std::vector<std::int16_t> lut(q::kSiluLutSize);
    for (int j = 0; j < q::kSiluLutSize; ++j) {
      const double t = (256.0 * j - 32768.0) * s_t;
      const long limit = wide ? 32767 : 127 * 128;
      lut[static_cast<std::size_t>(j)] =
          static_cast<std::int16_t>(std::clamp<long>(std::lround((wide ? 1.0 : 128.0) * silu(t) / s_a), -limit, limit));
    }
    tensors[lut_id] = bytes_of(lut);
    *s_a_out = s_a;
  }

  void layer_norm(const float* g, const float* b, int dim, TensorId g_id, int eps_slot, double s_v, double ln_eps,
                  double s_z) {
    const double s_g = gamma(g, dim, g_id);
    std::vector<std::int32_t> bq(static_cast<std::size_t>(dim));
    for (int i = 0; i < dim; ++i) bq[static_cast<std::size_t>(i)] = round_i32(b[i] / s_z);
    tensors[static_cast<TensorId>(static_cast<int>(g_id) + 1)] = bytes_of(bq);
    qp[static_cast<std::size_t>(eps_slot)] = round_i32(ln_eps / (s_v * s_v) * dim * static_cast<double>(dim));
    set_multiplier(eps_slot + 1, eps_slot + 2, s_g / (2048.0 * s_z));
  }
};

void fill_from(void* ctx, const TensorSpec& spec, void* dst) {
  auto* b = static_cast<Builder*>(ctx);
  const std::vector<std::uint8_t>& src = spec.id == TensorId::kQParams ? bytes_of(b->qp) : b->tensors[spec.id];
  const std::size_t n = static_cast<std::size_t>(spec.rows) * spec.cols * dtype_size(spec.dtype);
  if (src.size() == n) std::memcpy(dst, src.data(), n);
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
  b.hidden(*enc0, TensorId::kQEncRq0, TensorId::kQEncLut0, kQpEnc0Eps, s_enc0_in, c.enc0, m.rms_eps, &s_a);
  b.linear(m.enc1, TensorId::kQEncRq1, s_a, s_e);
  b.hidden(m.proj0, TensorId::kQProjRq0, TensorId::kQProjLut0, kQpProj0Eps, s_e, c.proj0, m.rms_eps, &s_a);
  b.linear(m.proj1, TensorId::kQProjRq1, s_a, s_vl);
  b.layer_norm(m.lln_g, m.lln_b, m.latent, TensorId::kLatentLnScale, kQpLatentLnEps, s_vl, m.ln_eps, s_z);
  b.hidden(*act0, TensorId::kQActRq0, TensorId::kQActLut0, kQpAct0Eps, s_act0_in, c.act0, m.rms_eps, &s_a);
  b.linear(m.act1, TensorId::kQActRq1, s_a, s_ea);
  b.hidden(m.pred0, TensorId::kQPredRq0, TensorId::kQPredLut0, kQpPred0Eps, s_z, c.pred0, m.rms_eps, &s_a, m.latent,
           s_ea / s_z);
  b.hidden(m.pred1, TensorId::kQPredRq1, TensorId::kQPredLut1, kQpPred1Eps, s_a, c.pred1, m.rms_eps, &s_a);
  // The residual: pred(.) (pred.w2's output) + z into the LayerNorm, in its int16 input
  // step s_vp, or (wide) pred(.) in its own int16 step and the sum in int32 at a quarter of it.
  // Wide only where the sum fits its int32 range (|r| < 2^18 steps of s_p / 4): a predictor
  // whose output is small against z (EB-JEPA) keeps the narrow residual.
  const double s_p_wide = step_of(c.pred_out, 32767, 1.25, pc);
  rep.wide_residual = opt.wide_residual && s_vp * 32767.0 / (s_p_wide / (1 << q::kWideResidualShift)) < q::kWideResidualMax;
  const double s_p = rep.wide_residual ? s_p_wide : s_vp;
  const double s_r = rep.wide_residual ? s_p / (1 << q::kWideResidualShift) : s_vp;
  b.linear(m.pred2, TensorId::kQPredRq2, s_a, s_p);
  b.layer_norm(m.pln_g, m.pln_b, m.latent, TensorId::kPredLnScale, kQpPredLnEps, s_r, m.ln_eps, s_z);
  b.set_multiplier(kQpResidualMultiplier, kQpResidualShift, s_z / s_r);
  const auto zf = static_cast<float>(s_z);
  std::uint32_t bits;
  std::memcpy(&bits, &zf, sizeof bits);
  b.qp[kQpLatentScaleBits] = static_cast<std::int32_t>(bits);

  const std::uint32_t layout = (opt.weight_bits == 16 ? kFlagInt16Weights : 0u) |
                                (opt.element_inputs ? kFlagElementInputs : 0u) | (opt.norm_q15 ? kFlagNormQ15 : 0u) |
                                (rep.wide_residual ? kFlagWideResidual : 0u);
  const std::size_t size = model_file_size(ModelKind::kJepaInt8, fm.dims, metadata_json.size(), layout);
  file->assign(size + 16, 0);
  std::size_t written = 0;
  const Error e = write_model_raw(ModelKind::kJepaInt8, fm.dims, fm.rms_eps, fm.ln_eps, fill_from, &b, file->data(),
                                  file->size(), &written, metadata_json.empty() ? nullptr : metadata_json.data(),
                                  metadata_json.size(), layout);
  if (e != Error::kOk) {
    *error = error_name(e);
    return false;
  }
  file->resize(written);
  rep.latent_scale = s_z;
  rep.saturated_multipliers = b.saturated;
  rep.coarsened_channels = b.coarsened_channels;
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

template <class QM>
bool measure_impl(const ModelView& float_model, const ModelView& int8_model, const ModelView& policy_view,
                  const sim::DemoSet& demos, int candidates, std::uint64_t seed, AgreementReport* report,
                  std::string* error) {
  // Pools on the heap: host tool, paper-size capacities.
  using Caps = MeasureCaps;
  using L = typename ModelLatent<QM>::type;
  constexpr bool kFloat = std::is_same<L, float>::value;
  auto fm = std::make_unique<JepaModel<Caps>>();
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
