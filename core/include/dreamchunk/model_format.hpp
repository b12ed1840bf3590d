// The dreamchunk model file, version 1 (docs/model-format.md).
//
// One little-endian file: a 96-byte header, a table of 16-byte tensor entries (the
// "layer table"), float32 tensors at 16-byte aligned offsets, and a CRC-32 of every
// byte before it in the last four bytes. parse_model() validates a const byte span
// in place and hands out pointers into it: weights stay where they are (flash on a
// microcontroller), nothing is copied or allocated.
#pragma once

#include <cstddef>
#include <cstdint>

#include "dreamchunk/error.hpp"
#include "dreamchunk/span.hpp"

namespace dc {

constexpr std::uint32_t kModelMagic = 0x4B484344u;  // bytes "DCHK"
constexpr std::uint16_t kModelVersion = 1;
constexpr std::size_t kModelHeaderSize = 96;
constexpr std::size_t kTensorEntrySize = 16;
constexpr std::size_t kTensorAlign = 16;
constexpr int kMaxTensors = 48;
// Header flags. Bit 0: a metadata block follows the last tensor (docs/model-format.md):
// its bytes (UTF-8 JSON by convention: the training config), then a u32 length, then the
// CRC. Bit 1 (kinds 4 and 5 only): every Linear weight is int16 per output channel and its
// requantization row is (multiplier, shift, pre-shift): the int64 accumulator is first
// divided by 2^pre-shift (docs/quantization.md). Bit 2 (kind 4 only): per-element
// input steps: every observation and action element has its own offset and step
// (tensors q.obs_in.* and q.act_in.*, Q8.24 inputs) instead of the one per-tensor step.
// Bit 3 (kind 4 only): the norms keep the normalised value in Q15 and multiply it by
// gamma in 64 bits (else Q11 in 32 bits). Bit 4 (kind 4 only): the predictor's output
// keeps its own int16 step and the residual pred(.) + z is summed in int32 at a 4x finer
// step into the LayerNorm (q::add_residual_wide; latent <= 256). Bit 5 (kinds 4 and 5):
// the input layers, those fed by the observation or the action (is_input_layer: enc.w0
// and act.w0, the RSSM's enc.w0 and gru.in_a.w), have int16 weights (requantization
// rows of 3) while the others stay int8 (few columns, so their int8 rounding cannot
// average out; 1.4 % of the SO-101 LeWM's weights). Any other bit is refused.
constexpr std::uint32_t kFlagMetadata = 1u;
constexpr std::uint32_t kFlagInt16Weights = 2u;
constexpr std::uint32_t kFlagElementInputs = 4u;
constexpr std::uint32_t kFlagNormQ15 = 8u;
constexpr std::uint32_t kFlagWideResidual = 16u;
constexpr std::uint32_t kFlagInt16InputLayers = 32u;
// The layout flags of kind 4 (everything but the metadata bit).
constexpr std::uint32_t kInt8LayoutFlags =
    kFlagInt16Weights | kFlagElementInputs | kFlagNormQ15 | kFlagWideResidual | kFlagInt16InputLayers;

enum class ModelKind : std::uint16_t {
  kJepa = 1,  // LeWM / EB-JEPA: deterministic latent, SPEC section 2
  kRssm = 2,  // R2-Dreamer style RSSM, argmax prior in dreams
  kFlowPolicy = 3,  // flow-matching chunk policy (SPEC section 4), the simulated VLA
  kJepaInt8 = 4,  // the JEPA model quantized to int8 (docs/quantization.md)
  kRssmInt8 = 5,  // the RSSM quantized to integers, int16 latent [h; z] (docs/quantization.md)
};

enum class DType : std::uint16_t { kF32 = 1, kI8 = 2, kI16 = 3, kI32 = 4 };
std::size_t dtype_size(DType t);

// Header dimension slots. A kind uses the slots it needs; the others must be zero.
enum Dim : int {
  kDimObs = 0,
  kDimAction,
  kDimHidden,        // MLP hidden width (encoder, projector, RSSM heads): 512
  kDimEmbed,         // encoder output: 256
  kDimLatent,        // JEPA latent z: 256
  kDimActionHidden,  // JEPA action encoder hidden: 256
  kDimActionEmbed,   // JEPA action embedding: 256
  kDimPredHidden,    // JEPA predictor hidden: 512
  kDimDeter,         // RSSM deterministic state h: 256
  kDimStochCats,     // RSSM categoricals: 32
  kDimStochClasses,  // RSSM classes per categorical: 16
  kDimBlocks,        // RSSM GRU blocks: 8
  kDimChunk,         // flow policy: chunk length H
  kDimTimeFeatures,  // flow policy: sin/cos features of the flow time tau (even)
  kDimRelative,      // flow policy: the first R actions are offsets from the first R observations (0: absolute)
  kDimCount = 16,
};

struct ModelDims {
  std::uint32_t v[kDimCount] = {};
  std::uint32_t operator[](int i) const { return v[i]; }
  std::uint32_t& operator[](int i) { return v[i]; }
};

// Tensor identities, in the order they are stored. Names: tensor_name().
enum class TensorId : std::uint16_t {
  // Observation encoder MLP(obs -> hidden -> embed), both kinds.
  kEncW0 = 1, kEncB0, kEncNorm0, kEncW1, kEncB1,
  // JEPA projector MLP(embed -> hidden -> latent) and the latent LayerNorm.
  kProjW0, kProjB0, kProjNorm0, kProjW1, kProjB1, kLatentLnScale, kLatentLnBias,
  // JEPA action encoder MLP(action -> action_hidden -> action_embed).
  kActW0, kActB0, kActNorm0, kActW1, kActB1,
  // JEPA residual predictor on [z; e_a] and its output LayerNorm.
  kPredW0, kPredB0, kPredNorm0, kPredW1, kPredB1, kPredNorm1, kPredW2, kPredB2,
  kPredLnScale, kPredLnBias,
  // RSSM: embedding LayerNorm, GRU input layers for h, z, a.
  kEmbedLnScale, kEmbedLnBias,
  kInHW, kInHB, kInHNorm, kInZW, kInZB, kInZNorm, kInAW, kInAB, kInANorm,
  // RSSM block GRU: hidden BlockLinear (+RMSNorm) and the gate BlockLinear.
  kBlockW, kBlockB, kBlockNorm, kGateW, kGateB,
  // RSSM prior head on h (two hidden layers) and posterior head on [h; embed].
  kPriorW0, kPriorB0, kPriorNorm0, kPriorW1, kPriorB1, kPriorNorm1, kPriorW2, kPriorB2,
  kPostW0, kPostB0, kPostNorm0, kPostW1, kPostB1,
  // Flow policy: observation and action normalisation (x_norm = (x - mean) / std), then
  // the velocity MLP on [obs_norm; x_tau (H x A); time features]: three hidden layers
  // (Linear + RMSNorm + SiLU) and the output Linear to H x A.
  kPolObsMean, kPolObsStd, kPolActMean, kPolActStd,
  kPolW0, kPolB0, kPolNorm0, kPolW1, kPolB1, kPolNorm1, kPolW2, kPolB2, kPolNorm2, kPolW3, kPolB3,
  // int8 JEPA (kind 4): the per-tensor constants (QParam slots), then per Linear its
  // per-channel requantization (out x 2: multiplier, shift) and per hidden layer the
  // SiLU table. Weights, biases and norms reuse the float ids with integer dtypes.
  kQParams, kQEncRq0, kQEncLut0, kQEncRq1, kQProjRq0, kQProjLut0, kQProjRq1,
  kQActRq0, kQActLut0, kQActRq1, kQPredRq0, kQPredLut0, kQPredRq1, kQPredLut1, kQPredRq2,
  // int8 JEPA with kFlagElementInputs: per observation / action element the offset
  // (int32, Q8.24) and the requantization (multiplier, shift) to its int16 input step.
  kQObsInOffset, kQObsInRq, kQActInOffset, kQActInRq,
  // int8 RSSM (kind 5): kQParams (RssmQParam slots), then its tables in one tensor
  // (RssmLut rows), and per Linear its requantization; enc.rq0 / enc.rq1 are shared
  // with kind 4.
  kQRssmLuts, kQInHRq, kQInZRq, kQInARq, kQBlockRq, kQGateRq, kQPriorRq0, kQPriorRq1, kQPriorRq2,
  kQPostRq0, kQPostRq1,
  kTensorIdEnd
};

// The Linear layers kFlagInt16InputLayers widens.
constexpr bool is_input_layer(TensorId weight) {
  return weight == TensorId::kEncW0 || weight == TensorId::kActW0 || weight == TensorId::kInAW;
}

const char* tensor_name(TensorId id);

struct TensorSpec {
  TensorId id;
  std::uint32_t rows;  // vectors are rows x 1
  std::uint32_t cols;
  DType dtype = DType::kF32;
};

// Slots of the int8 JEPA's kQParams tensor (int32 each; docs/quantization.md). The
// norm triples are (epsilon in the squared input domain, gamma multiplier, gamma shift).
enum QParam : int {
  kQpObsMultiplier = 0, kQpObsShift,  // Q16.16 observation -> int16 input
  kQpActMultiplier, kQpActShift,      // Q16.16 action -> int16 input
  kQpEnc0Eps, kQpEnc0GammaM, kQpEnc0GammaShift,
  kQpProj0Eps, kQpProj0GammaM, kQpProj0GammaShift,
  kQpAct0Eps, kQpAct0GammaM, kQpAct0GammaShift,
  kQpPred0Eps, kQpPred0GammaM, kQpPred0GammaShift,
  kQpPred1Eps, kQpPred1GammaM, kQpPred1GammaShift,
  kQpLatentLnEps, kQpLatentLnGammaM, kQpLatentLnGammaShift,
  kQpPredLnEps, kQpPredLnGammaM, kQpPredLnGammaShift,
  kQpResidualMultiplier, kQpResidualShift,  // z (latent step) -> predictor LayerNorm input
  kQpLatentScaleBits,  // f32 bits of the latent step: telemetry distances only
  kQpActivationBits,   // 8 or 16: the SiLU outputs (hidden activations)
  kQpLatentBits,       // 8 or 16: the latent (pools, matcher); JepaInt8Model / JepaInt16LatentModel
  kQParamCount
};
constexpr int kQInputFracBits = 16;  // float inputs enter as Q16.16
constexpr int kQElementInputFracBits = 24;  // with kFlagElementInputs: Q8.24 (|x| < 128)

// Slots of the int8 RSSM's kQParams tensor (kind 5, docs/quantization.md). Norm triples
// as in QParam. The latent [h; z] has the fixed step 1 / 32767 and is not stored.
enum RssmQParam : int {
  kRqpObsMultiplier = 0, kRqpObsShift,  // Q16.16 observation -> int16 input
  kRqpActMultiplier, kRqpActShift,      // Q16.16 action, clamped to +-1 (a / max(|a|, 1)) -> int16
  kRqpEnc0Eps, kRqpEnc0GammaM, kRqpEnc0GammaShift,
  kRqpInHEps, kRqpInHGammaM, kRqpInHGammaShift,
  kRqpInZEps, kRqpInZGammaM, kRqpInZGammaShift,
  kRqpInAEps, kRqpInAGammaM, kRqpInAGammaShift,
  kRqpBlockEps, kRqpBlockGammaM, kRqpBlockGammaShift,
  kRqpPrior0Eps, kRqpPrior0GammaM, kRqpPrior0GammaShift,
  kRqpPrior1Eps, kRqpPrior1GammaM, kRqpPrior1GammaShift,
  kRqpPost0Eps, kRqpPost0GammaM, kRqpPost0GammaShift,
  kRqpEmbedLnEps, kRqpEmbedLnGammaM, kRqpEmbedLnGammaShift,
  kRqpResetMultiplier, kRqpResetShift,  // r (Q15) x c (gate step) -> the tanh table's input step
  kRqpActivationBits,                   // 8 or 16: the SiLU outputs (hidden activations)
  kRqpCount
};
// Rows of the kind-5 table tensor kQRssmLuts, 257 int16 entries each (q::kSiluLutSize):
// one SiLU table per hidden layer, then sigmoid (reset gate, output Q15), tanh (candidate,
// output in the latent step 1 / 32767) and sigmoid (update gate, Q15).
enum RssmLut : int {
  kLutEnc0 = 0, kLutInH, kLutInZ, kLutInA, kLutBlock, kLutPrior0, kLutPrior1, kLutPost0,
  kLutResetSigmoid, kLutCandidateTanh, kLutUpdateSigmoid,
  kRssmLutCount
};

// The tensors a kind needs, in file order, with shapes derived from the dimensions.
// Returns the count, or -1 with *err set for an unknown kind or unusable dimensions.
// `flags`: the header's layout flags (kFlagInt16Weights changes kind 4's weight tensors).
int expected_tensors(ModelKind kind, const ModelDims& dims, TensorSpec* out, Error* err, std::uint32_t flags = 0);

struct ModelView {
  ModelKind kind = ModelKind::kJepa;
  ModelDims dims;
  float rms_eps = 0.0f;
  float ln_eps = 0.0f;
  std::uint32_t flags = 0;  // the header's flags (kFlagMetadata, kind 4's layout flags)
  int tensor_count = 0;
  TensorSpec specs[kMaxTensors] = {};
  const float* data[kMaxTensors] = {};  // f32 tensors: points into the parsed span; else null
  const std::uint8_t* bytes[kMaxTensors] = {};  // every tensor, whatever its dtype
  const char* metadata = nullptr;  // the metadata block, not NUL-terminated; null if none
  std::uint32_t metadata_size = 0;

  const float* tensor(TensorId id) const;
  // Integer tensors; null if absent or of another dtype.
  const std::int8_t* tensor_i8(TensorId id) const;
  const std::int16_t* tensor_i16(TensorId id) const;
  const std::int32_t* tensor_i32(TensorId id) const;
  const TensorSpec* spec(TensorId id) const;
};

// Validates `file` (header, CRC, layer table, shapes) and fills `out` with pointers
// into it. The span must outlive every model bound to the view.
Error parse_model(ByteSpan file, ModelView* out);

// Writing (host tools and tests). fill() writes spec.rows * spec.cols floats.
using TensorFill = void (*)(void* ctx, const TensorSpec& spec, float* dst);

// Any dtype: fill writes dtype_size(spec.dtype) * rows * cols bytes.
using TensorFillRaw = void (*)(void* ctx, const TensorSpec& spec, void* dst);
Error write_model_raw(ModelKind kind, const ModelDims& dims, float rms_eps, float ln_eps,
                      TensorFillRaw fill, void* ctx, std::uint8_t* out, std::size_t capacity,
                      std::size_t* written, const char* metadata = nullptr, std::size_t metadata_size = 0,
                      std::uint32_t layout_flags = 0);

// metadata_size > 0 adds the metadata block (and sets kFlagMetadata). layout_flags:
// kFlagInt16Weights (kind 4) or 0.
std::size_t model_file_size(ModelKind kind, const ModelDims& dims, std::size_t metadata_size = 0,
                            std::uint32_t layout_flags = 0);
Error write_model(ModelKind kind, const ModelDims& dims, float rms_eps, float ln_eps,
                  TensorFill fill, void* ctx, std::uint8_t* out, std::size_t capacity,
                  std::size_t* written, const char* metadata = nullptr, std::size_t metadata_size = 0);

}  // namespace dc
