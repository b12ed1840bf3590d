// The RSSM world model quantized to integers (model kind 5, docs/quantization.md): the
// same network as RssmModel (SPEC section 2), integer-only inference. Weights int8 or
// int16 per output channel, biases int32, activations int8 or int16 as the file says
// (int16 before the norms and at the inputs), RMSNorm / LayerNorm in fixed point, SiLU,
// sigmoid and tanh by table, the GRU's gated update in Q15.
//
// The latent s = [h; z] is int16 with ONE step, 1 / 32767, for every encode and every
// dream: h stays in [-1, 1] (a convex mix of tanh and h), a one-hot z is 0 or 32767. So
// the int16 pools and the int64 squared-L2 matcher decide exactly, as for the JEPA's
// int16 latent.
//
// Interface of ExecutionCycle's models: bind / encode / predict / *_dim; Latent = int16.
// Observations and actions arrive as floats (board and policy) and are converted to
// Q16.16 by their bit patterns (q::float_to_fixed): no float arithmetic past that point.
// The action's a / max(|a|, 1) (DreamerV3) is a clamp to +-1: in Q16.16, to +-65536.
#pragma once

#include <cstdint>
#include <cstring>

#include "dreamchunk/layers.hpp"
#include "dreamchunk/model_format.hpp"
#include "dreamchunk/quant/fixed_point.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"
#include "dreamchunk/quant/jepa_int8_model.hpp"

namespace dc {

template <class Caps>
class RssmQuantModel {
 public:
  static constexpr ModelKind kKind = ModelKind::kRssmInt8;
  using Latent = std::int16_t;
  static constexpr std::int32_t kOne = 32767;  // the latent step is 1 / kOne
  static constexpr float kLatentStep = 1.0f / 32767.0f;  // a compile-time constant

  Error bind(const ModelView& v) {
    bound_ = false;
    if (v.kind != kKind) return Error::kWrongModelKind;
    const ModelDims& d = v.dims;
    obs_ = static_cast<int>(d[kDimObs]);
    act_ = static_cast<int>(d[kDimAction]);
    hidden_ = static_cast<int>(d[kDimHidden]);
    embed_ = static_cast<int>(d[kDimEmbed]);
    deter_ = static_cast<int>(d[kDimDeter]);
    cats_ = static_cast<int>(d[kDimStochCats]);
    classes_ = static_cast<int>(d[kDimStochClasses]);
    blocks_ = static_cast<int>(d[kDimBlocks]);
    stoch_ = cats_ * classes_;
    block_ = deter_ / blocks_;
    // a_ holds the BlockLinear input [x_h; x_z; x_a; h_g], c_ the gates (3 deter).
    int width = max_of(3 * hidden_ + block_, max_of(3 * deter_, max_of(deter_ + embed_, stoch_)));
    width = max_of(width, max_of(obs_, act_));
    if (obs_ > Caps::kMaxObs || act_ > Caps::kMaxAction || deter_ + stoch_ > Caps::kMaxLatent ||
        width > Caps::kMaxWidth)
      return Error::kOverCapacity;
    qp_ = v.tensor_i32(TensorId::kQParams);
    const std::int16_t* luts = v.tensor_i16(TensorId::kQRssmLuts);
    embed_gamma_ = v.tensor_i16(TensorId::kEmbedLnScale);
    embed_beta_ = v.tensor_i32(TensorId::kEmbedLnBias);
    if (qp_ == nullptr || luts == nullptr || embed_gamma_ == nullptr || embed_beta_ == nullptr)
      return Error::kBadLayerTable;
    const std::int32_t act_bits = qp_[kRqpActivationBits];
    const bool ok = hidden(v, &enc0_, TensorId::kEncW0, TensorId::kQEncRq0, luts, kLutEnc0, kRqpEnc0Eps, act_bits) &&
                    enc1_.bind(v, TensorId::kEncW1, TensorId::kQEncRq1, kNone) &&
                    hidden(v, &in_h_, TensorId::kInHW, TensorId::kQInHRq, luts, kLutInH, kRqpInHEps, act_bits) &&
                    hidden(v, &in_z_, TensorId::kInZW, TensorId::kQInZRq, luts, kLutInZ, kRqpInZEps, act_bits) &&
                    hidden(v, &in_a_, TensorId::kInAW, TensorId::kQInARq, luts, kLutInA, kRqpInAEps, act_bits) &&
                    hidden(v, &block_w_, TensorId::kBlockW, TensorId::kQBlockRq, luts, kLutBlock, kRqpBlockEps, act_bits) &&
                    gate_w_.bind(v, TensorId::kGateW, TensorId::kQGateRq, kNone) &&
                    hidden(v, &prior0_, TensorId::kPriorW0, TensorId::kQPriorRq0, luts, kLutPrior0, kRqpPrior0Eps, act_bits) &&
                    hidden(v, &prior1_, TensorId::kPriorW1, TensorId::kQPriorRq1, luts, kLutPrior1, kRqpPrior1Eps, act_bits) &&
                    prior2_.bind(v, TensorId::kPriorW2, TensorId::kQPriorRq2, kNone) &&
                    hidden(v, &post0_, TensorId::kPostW0, TensorId::kQPostRq0, luts, kLutPost0, kRqpPost0Eps, act_bits) &&
                    post1_.bind(v, TensorId::kPostW1, TensorId::kQPostRq1, kNone);
    if (!ok) return Error::kBadLayerTable;
    embed_ln_ = norm_params(kRqpEmbedLnEps, 16);
    gru_.reset = luts + kLutResetSigmoid * q::kSiluLutSize;
    gru_.candidate = luts + kLutCandidateTanh * q::kSiluLutSize;
    gru_.update = luts + kLutUpdateSigmoid * q::kSiluLutSize;
    gru_.reset_multiplier = qp_[kRqpResetMultiplier];
    gru_.reset_shift = qp_[kRqpResetShift];
    bound_ = true;
    return Error::kOk;
  }

  bool bound() const { return bound_; }
  int obs_dim() const { return obs_; }
  int action_dim() const { return act_; }
  int latent_dim() const { return deter_ + stoch_; }
  int deter_dim() const { return deter_; }
  int stoch_dim() const { return stoch_; }
  // Real value of one latent step (for reporting distances; selection never uses it).
  float latent_scale() const { return kLatentStep; }

  // [0; onehot(argmax posterior(h = 0, embed(o)))].
  void encode(const float* obs, Latent* s) {
    q::quantize_input(obs, obs_, qp_[kRqpObsMultiplier], qp_[kRqpObsShift], a_);
    enc0_.apply_norm_silu(a_, kW, 1, b_, kW);
    enc1_.apply(b_, kW, 1, a_, kW, -32767, 32767);
    // The posterior's input [h = 0; embed], both int16 (the embedding in its own step:
    // the quantizer folded the ratio into the weight columns).
    std::memset(b_, 0, sizeof(std::int16_t) * static_cast<std::size_t>(deter_));
    q::layer_norm(a_, kW, 1, embed_, embed_gamma_, embed_beta_, embed_ln_, b_ + deter_, kW);
    post0_.apply_norm_silu(b_, kW, 1, a_, kW);
    post1_.apply(a_, kW, 1, b_, kW, -32767, 32767);
    std::memset(s, 0, sizeof(Latent) * static_cast<std::size_t>(deter_));
    one_hot_mode(b_, s + deter_);
  }

  // s_next[r] = [h'; onehot(argmax prior(h'))] for r < n candidates.
  void predict(int n, const Latent* s, int lds, const float* a, int lda, Latent* s_next, int ldn) {
    // a / max(|a|, 1) = clamp(a, -1, 1): the Q16.16 action clamped to +-65536, then
    // requantized to the input step.
    for (int r = 0; r < n; ++r) {
      const float* ar = a + static_cast<long>(r) * lda;
      for (int i = 0; i < act_; ++i) {
        const std::int32_t fixed = q::clamp_i32(q::float_to_fixed(ar[i], kQInputFracBits), -65536, 65536);
        c_[r * kW + i] = static_cast<std::int16_t>(
            q::clamp_i32(q::multiply_by_quantized_multiplier(fixed, qp_[kRqpActMultiplier], qp_[kRqpActShift]), -32767, 32767));
      }
    }
    in_h_.apply_norm_silu(s, lds, n, a_, kW);
    in_z_.apply_norm_silu(s + deter_, lds, n, a_ + hidden_, kW);
    in_a_.apply_norm_silu(c_, kW, n, a_ + 2 * hidden_, kW);
    // Hidden BlockLinear: block g sees [x; h_g] (h_g copied after x) and writes its block_
    // outputs; the norm runs over all of them.
    for (int g = 0; g < blocks_; ++g) {
      for (int r = 0; r < n; ++r)
        std::memcpy(a_ + r * kW + 3 * hidden_, s + static_cast<long>(r) * lds + g * block_,
                    sizeof(std::int16_t) * static_cast<std::size_t>(block_));
      block_w_.apply_rows(g * block_, block_, a_, kW, n, b_ + g * block_, kW, -32767, 32767);
    }
    q::rms_norm_silu(b_, kW, n, deter_, block_w_.norm, block_w_.np, block_w_.lut);
    // Gate BlockLinear: block g maps its block_ features to (r, c, u), each gate in its
    // own step (per-channel requantization).
    for (int g = 0; g < blocks_; ++g)
      gate_w_.apply_rows(g * 3 * block_, 3 * block_, b_ + g * block_, kW, n, c_ + g * 3 * block_, kW, -32767, 32767);
    for (int r = 0; r < n; ++r)
      q::gru_update(c_ + r * kW, blocks_, block_, s + static_cast<long>(r) * lds, gru_,
                    s_next + static_cast<long>(r) * ldn);
    prior0_.apply_norm_silu(s_next, ldn, n, a_, kW);
    prior1_.apply_norm_silu(a_, kW, n, b_, kW);
    prior2_.apply(b_, kW, n, a_, kW, -32767, 32767);
    for (int r = 0; r < n; ++r) one_hot_mode(a_ + r * kW, s_next + static_cast<long>(r) * ldn + deter_);
  }

 private:
  static constexpr int kW = Caps::kMaxWidth;
  static constexpr int kN = Caps::kMaxCandidates;
  static constexpr TensorId kNone = TensorId::kTensorIdEnd;

  // One-hot argmax per categorical on the integer logits (one step for all of them);
  // ties go to the lowest class, as in the float model.
  void one_hot_mode(const std::int16_t* logits, Latent* z) const {
    for (int c = 0; c < cats_; ++c) {
      const std::int16_t* l = logits + c * classes_;
      int best = 0;
      for (int k = 1; k < classes_; ++k)
        if (l[k] > l[best]) best = k;
      for (int k = 0; k < classes_; ++k) z[c * classes_ + k] = static_cast<Latent>(k == best ? kOne : 0);
    }
  }

  q::NormParams norm_params(int eps_slot, std::int32_t act_bits) const {
    q::NormParams p;
    p.eps = qp_[eps_slot];
    p.gamma_multiplier = qp_[eps_slot + 1];
    p.gamma_shift = qp_[eps_slot + 2];
    p.lut_frac_bits = act_bits == 16 ? 0 : 7;
    p.out_max = act_bits == 16 ? 32767 : 127;
    return p;
  }

  // A Linear + RMSNorm + SiLU layer whose table is row `lut` of the file's table tensor.
  bool hidden(const ModelView& v, Int8DenseLayer* l, TensorId w, TensorId rq, const std::int16_t* luts, int lut,
              int eps_slot, std::int32_t act_bits) const {
    if (!l->bind(v, w, rq, kNone)) return false;
    l->norm = v.tensor_i16(static_cast<TensorId>(static_cast<int>(w) + 2));
    l->lut = luts + lut * q::kSiluLutSize;
    l->np = norm_params(eps_slot, act_bits);
    return l->norm != nullptr;
  }

  Int8DenseLayer enc0_, enc1_, in_h_, in_z_, in_a_, block_w_, gate_w_, prior0_, prior1_, prior2_, post0_, post1_;
  const std::int32_t* qp_ = nullptr;
  const std::int16_t* embed_gamma_ = nullptr;
  const std::int32_t* embed_beta_ = nullptr;
  q::NormParams embed_ln_;
  q::GruTables gru_;
  int obs_ = 0, act_ = 0, hidden_ = 0, embed_ = 0, deter_ = 0, cats_ = 0, classes_ = 0, blocks_ = 0;
  int stoch_ = 0, block_ = 0;
  bool bound_ = false;
  // Scratch activations for a batch of candidates, rows kW int16 apart.
  alignas(16) std::int16_t a_[kN * kW] = {};
  alignas(16) std::int16_t b_[kN * kW] = {};
  alignas(16) std::int16_t c_[kN * kW] = {};
};

template <class Caps>
using RssmInt8Model = RssmQuantModel<Caps>;

}  // namespace dc
