// Building blocks of the post-training quantizers (quantize.cpp: JEPA, kind 4;
// quantize_rssm.cpp: RSSM, kind 5): float layers read in double, calibrated ranges, the
// multiplier and step choices and the tensor builder. Host only.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "dreamchunk/model_format.hpp"
#include "dreamchunk/quant/fixed_point.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"
#include "quant/gptq.hpp"
#include "quant/quantize.hpp"

namespace dc {
namespace quant {
namespace detail {

using Vec = std::vector<double>;

// A float Linear (+ RMSNorm) of the source file, in double.
struct FLayer {
  const float* w = nullptr;
  const float* b = nullptr;
  const float* g = nullptr;
  int out = 0, in = 0;
  TensorId id{};
  // The layer's inputs are (x_i - in_offset[i]) / in_step[i] of the float file's x (a
  // layer with per-element inputs folded in); null: x itself.
  const double* in_offset = nullptr;
  const double* in_step = nullptr;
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

inline double silu(double x) { return x / (1.0 + std::exp(-x)); }

// A Linear's input x into the calibration's `layer` moments (GPTQ), when c records them
// (C: quantize.cpp's or quantize_rssm.cpp's calibration, with a bool `inputs`).
template <class C>
void see_inputs(C* c, LayerInputs C::*layer, const Vec& x) {
  if (c != nullptr && c->inputs) (c->*layer).see(x);
}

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

struct HiddenStats {
  Range h, t, a;  // pre-norm, post-norm x gamma (SiLU input), SiLU output
};

// SiLU(RMSNorm(h) x gamma) in double, recording the three ranges when `s` is set.
inline Vec norm_silu(const Vec& h, const float* gamma, double rms_eps, HiddenStats* s) {
  double ss = 0;
  for (double e : h) ss += e * e;
  const double inv = 1.0 / std::sqrt(ss / static_cast<double>(h.size()) + rms_eps);
  Vec t(h.size()), a(h.size());
  for (std::size_t i = 0; i < h.size(); ++i) {
    t[i] = h[i] * inv * gamma[i];
    a[i] = silu(t[i]);
  }
  if (s != nullptr) {
    s->h.see(h);
    s->t.see(t);
    s->a.see(a);
  }
  return a;
}

inline Vec layer_norm(const Vec& x, const float* g, const float* b, double ln_eps) {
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

// real ratio -> (M, shift) for q::multiply_by_quantized_multiplier.
inline std::pair<std::int32_t, std::int32_t> quantize_multiplier(double r, int* saturated) {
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

inline std::int32_t round_i32(double x) {
  return static_cast<std::int32_t>(std::clamp(std::llround(x), static_cast<long long>(INT32_MIN) + 1,
                                              static_cast<long long>(INT32_MAX)));
}

// Step of an int8 or int16 domain from its calibrated range: its maximum, or the
// percentile given (activation domains only; values beyond it saturate).
inline double step_of(const Range& r, int qmax, double headroom, double percentile = 100.0) {
  return std::max(r.percentile(percentile), 1e-6) * headroom / qmax;
}

// write_model_raw's fill: the builder's tensors (q.params from qp).
inline void fill_from(void* ctx, const TensorSpec& spec, void* dst);

struct Builder {
  std::map<TensorId, std::vector<std::uint8_t>> tensors;
  std::vector<std::int32_t> qp = std::vector<std::int32_t>(kQParamCount, 0);
  int saturated = 0;
  int activation_bits = 8;
  int weight_bits = 8;
  int coarsened_channels = 0;
  bool wide_input_layers = false;  // kFlagInt16InputLayers: the input layers int16 (is_input_layer)
  bool gptq = false;         // linear(): GPTQ rounding where the layer's inputs are given
  double gptq_damp = 0.01;   // GPTQ's dampening, x the input covariance's mean diagonal
  int gptq_refused = 0;      // layer blocks whose covariance GPTQ could not use (nearest rounding)
  std::uint32_t layout_flags = 0;  // kind 4's layout flags beyond the weight width
  double percentile = 100.0;
  std::vector<std::int16_t> last_lut;  // the SiLU table hidden() made last (kind 5 packs them)

  // A ratio's (multiplier, shift) into *m and *shift (saturations counted).
  void store_multiplier(std::int32_t* m, std::int32_t* shift, double r) {
    const auto ms = quantize_multiplier(r, &saturated);
    *m = ms.first;
    *shift = ms.second;
  }
  void set_multiplier(int slot_m, int slot_shift, double r) {
    store_multiplier(&qp[static_cast<std::size_t>(slot_m)], &qp[static_cast<std::size_t>(slot_shift)], r);
  }

  // Linear from input step s_in to output step s_out; columns >= split scaled by
  // column_ratio (the predictor's action-embedding columns, see docs/quantization.md).
  // With `inputs` (the layer's calibrated inputs) and gptq set, the weights are rounded
  // by GPTQ with bias correction (quant/gptq.hpp), else each to its nearest step.
  // groups > 1: a block-diagonal layer whose consecutive out / groups rows see their own
  // inputs, inputs[g] (the RSSM's BlockLinear and gates).
  void linear(const FLayer& l, TensorId rq_id, double s_in, double s_out, int split = -1, double column_ratio = 1.0,
              const LayerInputs* inputs = nullptr, int groups = 1) {
    const auto n_w = static_cast<std::size_t>(l.out) * static_cast<std::size_t>(l.in);
    std::vector<std::int32_t> b(static_cast<std::size_t>(l.out)), rq;
    const bool wide = weight_bits == 16 || (wide_input_layers && is_input_layer(l.id));
    const int w_max = wide ? 32767 : 127;
    const std::size_t cols = wide ? 3 : 2;
    rq.resize(static_cast<std::size_t>(l.out) * cols);
    // The weights the integers stand for (the action-embedding columns scaled), their
    // per-channel steps and the float biases.
    std::vector<double> eff(n_w), s_w(static_cast<std::size_t>(l.out)), bias(static_cast<std::size_t>(l.out));
    for (int o = 0; o < l.out; ++o) {
      double mx = 0;
      for (int i = 0; i < l.in; ++i) {
        const double x = l.w[o * l.in + i];
        const double e = split >= 0 && i >= split ? x * column_ratio : x;
        eff[static_cast<std::size_t>(o) * l.in + i] = e;
        mx = std::max(mx, std::fabs(e));
      }
      double s = mx > 0 ? mx / w_max : 1.0;
      // The bias is int32 in accumulator steps s_in s_w: a coarser weight step where a
      // fine one would overflow it (int16 weights only, in practice).
      const double b_limit = std::ldexp(1.0, 30);
      if (std::fabs(l.b[o]) / (s_in * s) > b_limit) {
        s = std::fabs(l.b[o]) / (s_in * b_limit);
        ++coarsened_channels;
      }
      s_w[static_cast<std::size_t>(o)] = s;
      bias[static_cast<std::size_t>(o)] = l.b[o];
    }
    std::vector<long> qw(n_w);
    for (std::size_t j = 0; j < n_w; ++j)
      qw[j] = std::clamp<long>(std::lround(eff[j] / s_w[j / static_cast<std::size_t>(l.in)]), -w_max, w_max);
    const int rows = l.out / std::max(groups, 1);
    for (int g = 0; gptq && inputs != nullptr && g < groups; ++g) {
      const LayerInputs& in_g = inputs[g];
      if (in_g.n == 0) continue;  // never seen: nearest rounding
      // The inputs the integers multiply: x_i / column_ratio on the scaled columns,
      // (x_i - offset_i) / step_i on folded per-element ones.
      std::vector<double> div(static_cast<std::size_t>(l.in), 1.0), mean(static_cast<std::size_t>(l.in));
      for (int i = 0; i < l.in; ++i) {
        const auto k = static_cast<std::size_t>(i);
        if (split >= 0 && i >= split) div[k] = column_ratio;
        if (l.in_step != nullptr) div[k] = l.in_step[k];
        mean[k] = (in_g.mean(i) - (l.in_offset != nullptr ? l.in_offset[k] : 0.0)) / div[k];
      }
      std::vector<double> cov(static_cast<std::size_t>(l.in) * static_cast<std::size_t>(l.in));
      for (int i = 0; i < l.in; ++i)
        for (int j = 0; j < l.in; ++j)
          cov[static_cast<std::size_t>(i) * l.in + j] =
              in_g.covariance(i, j) / (div[static_cast<std::size_t>(i)] * div[static_cast<std::size_t>(j)]);
      const std::size_t first = static_cast<std::size_t>(g) * rows * l.in;
      const std::vector<double> w_g(eff.begin() + static_cast<long>(first),
                                    eff.begin() + static_cast<long>(first + static_cast<std::size_t>(rows) * l.in));
      const std::vector<double> s_g(s_w.begin() + g * rows, s_w.begin() + (g + 1) * rows);
      std::vector<long> q_g;
      if (!gptq_round(w_g, rows, l.in, s_g, w_max, cov, gptq_damp, &q_g)) ++gptq_refused;  // nearest, then
      std::copy(q_g.begin(), q_g.end(), qw.begin() + static_cast<long>(first));
      // Bias correction: the rounding's error at the mean input moves into the bias.
      for (int o = g * rows; o < (g + 1) * rows; ++o)
        for (int i = 0; i < l.in; ++i) {
          const std::size_t j = static_cast<std::size_t>(o) * l.in + i;
          bias[static_cast<std::size_t>(o)] +=
              (eff[j] - static_cast<double>(qw[j]) * s_w[static_cast<std::size_t>(o)]) * mean[static_cast<std::size_t>(i)];
        }
    }
    std::vector<std::int8_t> w(wide ? 0 : n_w);
    std::vector<std::int16_t> w16(wide ? n_w : 0);
    for (int o = 0; o < l.out; ++o) {
      double bound = 0;  // worst |accumulator| with every input at +-32767
      for (int i = 0; i < l.in; ++i) {
        const std::size_t j = static_cast<std::size_t>(o) * l.in + i;
        if (wide)
          w16[j] = static_cast<std::int16_t>(qw[j]);
        else
          w[j] = static_cast<std::int8_t>(qw[j]);
        bound += 32767.0 * static_cast<double>(std::labs(qw[j]));
      }
      const double s = s_w[static_cast<std::size_t>(o)];
      b[static_cast<std::size_t>(o)] = round_i32(bias[static_cast<std::size_t>(o)] / (s_in * s));
      bound += std::fabs(static_cast<double>(b[static_cast<std::size_t>(o)]));
      int pre = 0;  // int16 weights: int64 accumulator / 2^pre fits int32
      while (wide && bound / std::ldexp(1.0, pre) >= 2147483647.0 - 1.0) ++pre;
      std::int32_t* rq_o = rq.data() + cols * static_cast<std::size_t>(o);
      store_multiplier(rq_o, rq_o + 1, s_in * s * std::ldexp(1.0, pre) / s_out);
      if (wide) rq_o[2] = pre;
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
    std::vector<double> offset, step;  // c_i and s_i, in_offset / in_step of layer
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
                 ": calibrated values reach beyond the Q8.24 range of per-element inputs (|x| < 128): "
                 "quantize with --input-steps tensor";
        return false;
      }
      offsets[k] = round_i32((lo + hi) / 2.0 * q24);
      c[k] = offsets[k] / q24;
      step[k] = kHeadroom * half / 32767.0;
      store_multiplier(rq.data() + 2 * k, rq.data() + 2 * k + 1, 1.0 / (q24 * step[k]));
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
    out->offset = c;
    out->step = step;
    out->layer = l;
    out->layer.w = out->w.data();
    out->layer.b = out->b.data();
    out->layer.in_offset = out->offset.data();
    out->layer.in_step = out->step.data();
    return true;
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
              double rms_eps, double* s_a_out, int split = -1, double column_ratio = 1.0,
              const LayerInputs* inputs = nullptr, int groups = 1) {
    const bool wide = activation_bits == 16;
    const double s_h = step_of(st.h, 32767, 1.25, percentile), s_t = step_of(st.t, 32767, 1.1, percentile),
                 s_a = step_of(st.a, wide ? 32767 : 127, 1.0, percentile);
    linear(l, rq_id, s_in, s_h, split, column_ratio, inputs, groups);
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
    last_lut = lut;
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

inline void fill_from(void* ctx, const TensorSpec& spec, void* dst) {
  auto* b = static_cast<Builder*>(ctx);
  const std::vector<std::uint8_t>& src = spec.id == TensorId::kQParams ? bytes_of(b->qp) : b->tensors[spec.id];
  const std::size_t n = static_cast<std::size_t>(spec.rows) * spec.cols * dtype_size(spec.dtype);
  if (src.size() == n) std::memcpy(dst, src.data(), n);
}

// The quantized file of `kind` from the builder's tensors (kFlagInt16Weights with int16
// weights), and the report's builder figures.
inline bool write_quantized(ModelKind kind, const ModelView& fm, Builder& b, const std::string& metadata_json,
                            std::vector<std::uint8_t>* file, QuantizeReport* rep, std::string* error) {
  const std::uint32_t layout = (b.weight_bits == 16 ? kFlagInt16Weights : 0u) |
                               (b.wide_input_layers && b.weight_bits != 16 ? kFlagInt16InputLayers : 0u) |
                               b.layout_flags;
  const std::size_t size = model_file_size(kind, fm.dims, metadata_json.size(), layout);
  file->assign(size + 16, 0);
  std::size_t written = 0;
  const Error e = write_model_raw(kind, fm.dims, fm.rms_eps, fm.ln_eps, fill_from, &b, file->data(), file->size(),
                                  &written, metadata_json.empty() ? nullptr : metadata_json.data(),
                                  metadata_json.size(), layout);
  if (e != Error::kOk) {
    *error = error_name(e);
    return false;
  }
  file->resize(written);
  rep->saturated_multipliers = b.saturated;
  rep->coarsened_channels = b.coarsened_channels;
  rep->gptq_refused = b.gptq_refused;
  return true;
}


}  // namespace detail
}  // namespace quant
}  // namespace dc
