// The JEPA world model quantized to int8 (model kind 4, docs/quantization.md): the same
// network as JepaModel (SPEC section 2), integer-only inference. Weights int8 per output
// channel, biases int32, activations int8 or int16 as the file says (int16 before the
// norms and at the float inputs), RMSNorm / LayerNorm in fixed point, SiLU by table. The
// latent is int8 (JepaInt8Model) or int16 (JepaInt16LatentModel) with one step for every
// encode and every dream, so the matcher's integer L2 decides exactly.
//
// Interface of ExecutionCycle's models: bind / encode / predict / *_dim; Latent = int8
// or int16.
// Observations and actions arrive as floats (board and policy) and are converted to
// Q16.16 by their bit patterns (q::float_to_fixed): no float arithmetic past that point.
#pragma once

#include <cstdint>

#include "dreamchunk/layers.hpp"
#include "dreamchunk/model_format.hpp"
#include "dreamchunk/quant/fixed_point.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"

namespace dc {

struct Int8DenseLayer {
  const std::int8_t* w = nullptr;     // int8 weights, or
  const std::int16_t* w16 = nullptr;  // int16 weights (kFlagInt16Weights; requant rows of 3)
  const std::int32_t* b = nullptr;
  const std::int32_t* rq = nullptr;   // out x (multiplier, shift)
  const std::int16_t* norm = nullptr;  // RMSNorm gamma (int16) or null
  const std::int16_t* lut = nullptr;   // SiLU table or null
  q::NormParams np;
  int out = 0;
  int in = 0;

  bool bind(const ModelView& v, TensorId weight, TensorId requant, TensorId table) {
    const auto id = static_cast<int>(weight);
    w = v.tensor_i8(weight);
    w16 = v.tensor_i16(weight);
    b = v.tensor_i32(static_cast<TensorId>(id + 1));
    rq = v.tensor_i32(requant);
    const bool with_norm = table != TensorId::kTensorIdEnd;
    norm = with_norm ? v.tensor_i16(static_cast<TensorId>(id + 2)) : nullptr;
    lut = with_norm ? v.tensor_i16(table) : nullptr;
    const TensorSpec* s = v.spec(weight);
    if (s == nullptr) return false;
    out = static_cast<int>(s->rows);
    in = static_cast<int>(s->cols);
    return (w != nullptr || w16 != nullptr) && b != nullptr && rq != nullptr && (!with_norm || (norm != nullptr && lut != nullptr));
  }

  // Y = requant(W X + b), clamped to [lo, hi].
  void apply(const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy, std::int32_t lo,
             std::int32_t hi) const {
    apply_rows(0, out, X, ldx, n, Y, ldy, lo, hi);
  }
  // Output channels row0 .. row0 + rows - 1 only, into Y's first `rows` columns (the
  // RSSM's BlockLinear: block g is rows g x block of one weight).
  void apply_rows(int row0, int rows, const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy,
                  std::int32_t lo, std::int32_t hi) const {
    const long off = static_cast<long>(row0) * in;
    if (w16 != nullptr)
      q::linear(w16 + off, b + row0, rq + 3 * row0, rows, in, X, ldx, n, Y, ldy, lo, hi);
    else
      q::linear(w + off, b + row0, rq + 2 * row0, rows, in, X, ldx, n, Y, ldy, lo, hi);
  }

  // Y = SiLU(RMSNorm(W X + b)) in the activations' range.
  void apply_norm_silu(const std::int16_t* X, int ldx, int n, std::int16_t* Y, int ldy) const {
    apply(X, ldx, n, Y, ldy, -32767, 32767);
    q::rms_norm_silu(Y, ldy, n, out, norm, np, lut);
  }
};

// LatentT: std::int8_t (JepaInt8Model, the default) or std::int16_t
// (JepaInt16LatentModel); the file's latent bits must match (else wrong_model_kind).
template <class Caps, class LatentT>
class JepaQuantModel {
 public:
  static constexpr ModelKind kKind = ModelKind::kJepaInt8;
  static constexpr int kLatentBits = 8 * static_cast<int>(sizeof(LatentT));
  using Latent = LatentT;

  Error bind(const ModelView& v) {
    bound_ = false;
    if (v.kind != kKind) return Error::kWrongModelKind;
    const std::int32_t* qp = v.tensor_i32(TensorId::kQParams);
    if (qp == nullptr) return Error::kBadLayerTable;
    if (qp[kQpLatentBits] != kLatentBits) return Error::kWrongModelKind;
    const ModelDims& d = v.dims;
    obs_ = static_cast<int>(d[kDimObs]);
    act_ = static_cast<int>(d[kDimAction]);
    latent_ = static_cast<int>(d[kDimLatent]);
    const int ae = static_cast<int>(d[kDimActionEmbed]);
    int width = max_of(static_cast<int>(d[kDimHidden]), static_cast<int>(d[kDimEmbed]));
    width = max_of(width, max_of(latent_ + ae, static_cast<int>(d[kDimPredHidden])));
    width = max_of(width, max_of(static_cast<int>(d[kDimActionHidden]), max_of(obs_, act_)));
    if (obs_ > Caps::kMaxObs || act_ > Caps::kMaxAction || latent_ > Caps::kMaxLatent ||
        width > Caps::kMaxWidth)
      return Error::kOverCapacity;
    constexpr TensorId kNone = TensorId::kTensorIdEnd;
    bool ok = enc0_.bind(v, TensorId::kEncW0, TensorId::kQEncRq0, TensorId::kQEncLut0) &&
              enc1_.bind(v, TensorId::kEncW1, TensorId::kQEncRq1, kNone) &&
              proj0_.bind(v, TensorId::kProjW0, TensorId::kQProjRq0, TensorId::kQProjLut0) &&
              proj1_.bind(v, TensorId::kProjW1, TensorId::kQProjRq1, kNone) &&
              act0_.bind(v, TensorId::kActW0, TensorId::kQActRq0, TensorId::kQActLut0) &&
              act1_.bind(v, TensorId::kActW1, TensorId::kQActRq1, kNone) &&
              pred0_.bind(v, TensorId::kPredW0, TensorId::kQPredRq0, TensorId::kQPredLut0) &&
              pred1_.bind(v, TensorId::kPredW1, TensorId::kQPredRq1, TensorId::kQPredLut1) &&
              pred2_.bind(v, TensorId::kPredW2, TensorId::kQPredRq2, kNone);
    qp_ = v.tensor_i32(TensorId::kQParams);
    latent_ln_gamma_ = v.tensor_i16(TensorId::kLatentLnScale);
    latent_ln_beta_ = v.tensor_i32(TensorId::kLatentLnBias);
    pred_ln_gamma_ = v.tensor_i16(TensorId::kPredLnScale);
    pred_ln_beta_ = v.tensor_i32(TensorId::kPredLnBias);
    ok = ok && qp_ != nullptr && latent_ln_gamma_ != nullptr && latent_ln_beta_ != nullptr &&
         pred_ln_gamma_ != nullptr && pred_ln_beta_ != nullptr;
    // Per-element inputs (kFlagElementInputs): the four tables exist exactly then (the
    // parser checked the layout against the flag).
    obs_offset_ = v.tensor_i32(TensorId::kQObsInOffset);
    obs_rq_ = v.tensor_i32(TensorId::kQObsInRq);
    act_offset_ = v.tensor_i32(TensorId::kQActInOffset);
    act_rq_ = v.tensor_i32(TensorId::kQActInRq);
    const bool element_inputs = (v.flags & kFlagElementInputs) != 0;
    if (element_inputs != (obs_offset_ != nullptr && obs_rq_ != nullptr && act_offset_ != nullptr && act_rq_ != nullptr))
      return Error::kBadLayerTable;
    norm_frac_bits_ = (v.flags & kFlagNormQ15) != 0 ? q::kNormFracBitsFine : q::kNormFracBits;
    wide_residual_ = (v.flags & kFlagWideResidual) != 0;
    if (wide_residual_ && 2 * latent_ > kW) return Error::kOverCapacity;  // int32 rows in a_
    if (!ok) return Error::kBadLayerTable;
    enc0_.np = norm_params(kQpEnc0Eps);
    proj0_.np = norm_params(kQpProj0Eps);
    act0_.np = norm_params(kQpAct0Eps);
    pred0_.np = norm_params(kQpPred0Eps);
    pred1_.np = norm_params(kQpPred1Eps);
    latent_ln_ = norm_params(kQpLatentLnEps);
    pred_ln_ = norm_params(kQpPredLnEps);
    embed_max_ = qp_[kQpActivationBits] == 16 ? 32767 : 127;
    const auto bits = static_cast<std::uint32_t>(qp_[kQpLatentScaleBits]);
    std::memcpy(&latent_scale_, &bits, sizeof latent_scale_);
    bound_ = true;
    return Error::kOk;
  }

  bool bound() const { return bound_; }
  int obs_dim() const { return obs_; }
  int action_dim() const { return act_; }
  int latent_dim() const { return latent_; }
  // Real value of one latent step (for reporting distances; selection never uses it).
  float latent_scale() const { return latent_scale_; }
  // The predictor's widest hidden layer as bound (weights, requantization, norm and its
  // NormParams): the Cortex-M7 image times it alone.
  const Int8DenseLayer& pred1_layer() const { return pred1_; }

  // z = e(o): one observation to its integer latent.
  void encode(const float* obs, Latent* z) {
    to_input(obs, obs_, qp_[kQpObsMultiplier], qp_[kQpObsShift], obs_offset_, obs_rq_, a_.i16);
    enc0_.apply_norm_silu(a_.i16, kW, 1, b_, kW);
    enc1_.apply(b_, kW, 1, a_.i16, kW, -embed_max_, embed_max_);  // int16 with int16 activations
    proj0_.apply_norm_silu(a_.i16, kW, 1, b_, kW);
    proj1_.apply(b_, kW, 1, a_.i16, kW, -32767, 32767);
    q::layer_norm(a_.i16, kW, 1, latent_, latent_ln_gamma_, latent_ln_beta_, latent_ln_, z, latent_);
  }

  // z_next[r] = f(z[r], a[r]) for r < n candidates (one dream step, batched).
  void predict(int n, const Latent* z, int ldz, const float* a, int lda, Latent* z_next, int ldn) {
    for (int r = 0; r < n; ++r)
      to_input(a + static_cast<long>(r) * lda, act_, qp_[kQpActMultiplier], qp_[kQpActShift], act_offset_, act_rq_,
               a_.i16 + r * kW);
    act0_.apply_norm_silu(a_.i16, kW, n, b_, kW);
    // [z; e_a] in a_: the action embedding after z, in its own step (the predictor's
    // weight columns for it are quantized against that step, docs/quantization.md).
    // With an int16 latent the action embedding is int16 too (one step scale for [z; e_a]).
    constexpr std::int32_t kEmbedMax = kLatentBits == 16 ? 32767 : 127;
    act1_.apply(b_, kW, n, a_.i16 + latent_, kW, -kEmbedMax, kEmbedMax);
    for (int r = 0; r < n; ++r) {
      const Latent* zr = z + static_cast<long>(r) * ldz;
      std::int16_t* row = a_.i16 + r * kW;
      for (int i = 0; i < latent_; ++i) row[i] = zr[i];
    }
    pred0_.apply_norm_silu(a_.i16, kW, n, b_, kW);
    pred1_.apply_norm_silu(b_, kW, n, a_.i16, kW);
    pred2_.apply(a_.i16, kW, n, b_, kW, -32767, 32767);
    const std::int32_t rm = qp_[kQpResidualMultiplier], rs = qp_[kQpResidualShift];
    if (wide_residual_) {  // pred(.) + z in int32 rows (kW / 2 apart) over a_, now free
      for (int r = 0; r < n; ++r)
        q::add_residual_wide(b_ + r * kW, z + static_cast<long>(r) * ldz, latent_, rm, rs, a_.i32 + r * (kW / 2));
      q::layer_norm_wide(a_.i32, kW / 2, n, latent_, pred_ln_gamma_, pred_ln_beta_, pred_ln_, z_next, ldn);
      return;
    }
    for (int r = 0; r < n; ++r)  // pred(.) + z
      q::add_requantized(b_ + r * kW, z + static_cast<long>(r) * ldz, latent_, rm, rs);
    q::layer_norm(b_, kW, n, latent_, pred_ln_gamma_, pred_ln_beta_, pred_ln_, z_next, ldn);
  }

 private:
  static constexpr int kW = Caps::kMaxWidth;
  static constexpr int kN = Caps::kMaxCandidates;

  q::NormParams norm_params(int eps_slot) const {
    q::NormParams p;
    p.eps = qp_[eps_slot];
    p.gamma_multiplier = qp_[eps_slot + 1];
    p.gamma_shift = qp_[eps_slot + 2];
    const bool wide = qp_[kQpActivationBits] == 16;
    p.lut_frac_bits = wide ? 0 : 7;
    p.out_max = wide ? 32767 : 127;
    p.norm_frac_bits = norm_frac_bits_;
    return p;
  }

  // Float input -> fixed point (bit pattern) -> int16 step of the first layer. Per tensor:
  // Q16.16, one (m, shift) (q::quantize_input). Per element (offset and rq non-null): Q8.24
  // minus the element's offset (saturating), then the element's own (multiplier, shift).
  static void to_input(const float* x, int dim, std::int32_t m, std::int32_t shift, const std::int32_t* offset,
                       const std::int32_t* rq, std::int16_t* out) {
    if (offset == nullptr) {
      static_assert(kQInputFracBits == 16, "q::quantize_input reads Q16.16");
      q::quantize_input(x, dim, m, shift, out);
      return;
    }
    for (int i = 0; i < dim; ++i) {
      const std::int32_t fixed = q::float_to_fixed(x[i], kQElementInputFracBits);
      const std::int32_t d = q::saturate_i32(static_cast<std::int64_t>(fixed) - offset[i]);
      out[i] = static_cast<std::int16_t>(
          q::clamp_i32(q::multiply_by_quantized_multiplier(d, rq[2 * i], rq[2 * i + 1]), -32767, 32767));
    }
  }

  Int8DenseLayer enc0_, enc1_, proj0_, proj1_, act0_, act1_, pred0_, pred1_, pred2_;
  const std::int32_t* qp_ = nullptr;
  const std::int32_t* obs_offset_ = nullptr;  // kFlagElementInputs: Q8.24 offsets and
  const std::int32_t* obs_rq_ = nullptr;      // (multiplier, shift) per element
  const std::int32_t* act_offset_ = nullptr;
  const std::int32_t* act_rq_ = nullptr;
  std::int32_t norm_frac_bits_ = q::kNormFracBits;
  bool wide_residual_ = false;
  const std::int16_t* latent_ln_gamma_ = nullptr;
  const std::int32_t* latent_ln_beta_ = nullptr;
  const std::int16_t* pred_ln_gamma_ = nullptr;
  const std::int32_t* pred_ln_beta_ = nullptr;
  q::NormParams latent_ln_, pred_ln_;
  float latent_scale_ = 0.0f;
  std::int32_t embed_max_ = 127;
  int obs_ = 0, act_ = 0, latent_ = 0;
  bool bound_ = false;
  // Scratch activations for a batch of candidates, rows kW int16 apart.
  // a_ also holds the wide residual's int32 rows (the active member is the last written).
  union Scratch {
    std::int16_t i16[kN * kW];
    std::int32_t i32[kN * kW / 2];
  };
  alignas(16) Scratch a_ = {};
  alignas(16) std::int16_t b_[kN * kW] = {};
};

template <class Caps>
using JepaInt8Model = JepaQuantModel<Caps, std::int8_t>;
template <class Caps>
using JepaInt16LatentModel = JepaQuantModel<Caps, std::int16_t>;

}  // namespace dc
