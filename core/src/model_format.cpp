#include "dreamchunk/model_format.hpp"

#include <cstring>

#include "dreamchunk/crc32.hpp"
#include "dreamchunk/quant/fixed_point.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"

// Tensors are read in place as float, so the target must store floats little-endian.
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "model files are little-endian");

namespace dc {
namespace {

// Header field offsets (docs/model-format.md).
constexpr std::size_t kOffMagic = 0, kOffVersion = 4, kOffKind = 6, kOffFileSize = 8,
                      kOffTensorCount = 12, kOffTableOffset = 16, kOffFlags = 20,
                      kOffRmsEps = 24, kOffLnEps = 28, kOffDims = 32;

std::uint16_t get_u16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
std::uint32_t get_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
float get_f32(const std::uint8_t* p) {
  const std::uint32_t u = get_u32(p);
  float f;
  std::memcpy(&f, &u, sizeof f);
  return f;
}
void put_u16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
void put_u32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
void put_f32(std::uint8_t* p, float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, sizeof u);
  put_u32(p, u);
}

std::size_t align_up(std::size_t n) { return (n + kTensorAlign - 1) & ~(kTensorAlign - 1); }

// Builds the spec list with a tiny appender so each kind reads as its network.
struct Specs {
  TensorSpec* out;
  int n = 0;
  void add(TensorId id, std::uint32_t rows, std::uint32_t cols = 1, DType dtype = DType::kF32) {
    if (n < kMaxTensors) out[n] = TensorSpec{id, rows, cols, dtype};
    ++n;
  }
  // Quantized Linear: int8 (int16 with kFlagInt16Weights) weight, int32 bias, [RMSNorm
  // gamma int16], requantization (2 or, with int16 weights, 3 int32 per channel), [SiLU table].
  bool wide_weights = false;
  bool wide_input_layers = false;  // kFlagInt16InputLayers: the input layers int16
  bool wide(TensorId w) const { return wide_weights || (wide_input_layers && is_input_layer(w)); }
  void q_dense(TensorId w, TensorId rq, std::uint32_t out_dim, std::uint32_t in_dim) {
    add(w, out_dim, in_dim, wide(w) ? DType::kI16 : DType::kI8);
    add(static_cast<TensorId>(static_cast<int>(w) + 1), out_dim, 1, DType::kI32);
    add(rq, out_dim, wide(w) ? 3 : 2, DType::kI32);
  }
  void q_dense_norm(TensorId w, TensorId rq, TensorId lut, std::uint32_t out_dim, std::uint32_t in_dim) {
    q_dense_norm_no_table(w, rq, out_dim, in_dim);
    add(lut, static_cast<std::uint32_t>(q::kSiluLutSize), 1, DType::kI16);
  }
  // The same without its own table (kind 5 keeps every table in one tensor).
  void q_dense_norm_no_table(TensorId w, TensorId rq, std::uint32_t out_dim, std::uint32_t in_dim) {
    add(w, out_dim, in_dim, wide(w) ? DType::kI16 : DType::kI8);
    add(static_cast<TensorId>(static_cast<int>(w) + 1), out_dim, 1, DType::kI32);
    add(static_cast<TensorId>(static_cast<int>(w) + 2), out_dim, 1, DType::kI16);
    add(rq, out_dim, wide(w) ? 3 : 2, DType::kI32);
  }
  // Linear(in -> out) followed by RMSNorm(out): weight, bias, norm scale.
  void dense_norm(TensorId w, std::uint32_t out_dim, std::uint32_t in_dim) {
    add(w, out_dim, in_dim);
    add(static_cast<TensorId>(static_cast<int>(w) + 1), out_dim);
    add(static_cast<TensorId>(static_cast<int>(w) + 2), out_dim);
  }
  void dense(TensorId w, std::uint32_t out_dim, std::uint32_t in_dim) {
    add(w, out_dim, in_dim);
    add(static_cast<TensorId>(static_cast<int>(w) + 1), out_dim);
  }
};

bool only_slots_used(const ModelDims& d, const int* used, int n_used) {
  for (int i = 0; i < kDimCount; ++i) {
    bool is_used = false;
    for (int j = 0; j < n_used; ++j) is_used = is_used || used[j] == i;
    if (is_used ? d[i] == 0 : d[i] != 0) return false;
  }
  return true;
}

}  // namespace

const char* tensor_name(TensorId id) {
  static const char* const kNames[] = {
      "?",
      "enc.w0", "enc.b0", "enc.norm0", "enc.w1", "enc.b1",
      "proj.w0", "proj.b0", "proj.norm0", "proj.w1", "proj.b1", "latent_ln.scale", "latent_ln.bias",
      "act.w0", "act.b0", "act.norm0", "act.w1", "act.b1",
      "pred.w0", "pred.b0", "pred.norm0", "pred.w1", "pred.b1", "pred.norm1", "pred.w2", "pred.b2",
      "pred_ln.scale", "pred_ln.bias",
      "embed_ln.scale", "embed_ln.bias",
      "gru.in_h.w", "gru.in_h.b", "gru.in_h.norm", "gru.in_z.w", "gru.in_z.b", "gru.in_z.norm",
      "gru.in_a.w", "gru.in_a.b", "gru.in_a.norm",
      "gru.block.w", "gru.block.b", "gru.block.norm", "gru.gate.w", "gru.gate.b",
      "prior.w0", "prior.b0", "prior.norm0", "prior.w1", "prior.b1", "prior.norm1", "prior.w2", "prior.b2",
      "post.w0", "post.b0", "post.norm0", "post.w1", "post.b1",
      "pol.obs_mean", "pol.obs_std", "pol.act_mean", "pol.act_std",
      "pol.w0", "pol.b0", "pol.norm0", "pol.w1", "pol.b1", "pol.norm1", "pol.w2", "pol.b2", "pol.norm2",
      "pol.w3", "pol.b3",
      "q.params", "enc.rq0", "enc.lut0", "enc.rq1", "proj.rq0", "proj.lut0", "proj.rq1",
      "act.rq0", "act.lut0", "act.rq1", "pred.rq0", "pred.lut0", "pred.rq1", "pred.lut1", "pred.rq2",
      "q.obs_in.offset", "q.obs_in.rq", "q.act_in.offset", "q.act_in.rq",
      "rssm.luts", "gru.in_h.rq", "gru.in_z.rq", "gru.in_a.rq", "gru.block.rq", "gru.gate.rq",
      "prior.rq0", "prior.rq1", "prior.rq2", "post.rq0", "post.rq1",
  };
  static_assert(sizeof kNames / sizeof kNames[0] == static_cast<int>(TensorId::kTensorIdEnd),
                "one name per tensor id");
  const auto i = static_cast<std::size_t>(id);
  return i < sizeof kNames / sizeof kNames[0] ? kNames[i] : "?";
}

std::size_t dtype_size(DType t) {
  switch (t) {
    case DType::kF32: return 4;
    case DType::kI8: return 1;
    case DType::kI16: return 2;
    case DType::kI32: return 4;
  }
  return 0;
}

int expected_tensors(ModelKind kind, const ModelDims& d, TensorSpec* out, Error* err, std::uint32_t flags) {
  Specs s{out};
  *err = Error::kOk;
  // Layout flags: kind 4 any of kInt8LayoutFlags, kind 5 only the weight widths, others none.
  const std::uint32_t allowed = kind == ModelKind::kJepaInt8 ? kInt8LayoutFlags
                                : kind == ModelKind::kRssmInt8 ? kFlagInt16Weights | kFlagInt16InputLayers
                                                               : 0u;
  if ((flags & ~allowed) != 0) {
    *err = Error::kUnsupportedVersion;
    return -1;
  }
  s.wide_weights = (flags & kFlagInt16Weights) != 0;
  s.wide_input_layers = (flags & kFlagInt16InputLayers) != 0;
  if (kind == ModelKind::kJepaInt8) {
    static const int kUsed[] = {kDimObs, kDimAction, kDimHidden, kDimEmbed, kDimLatent,
                                kDimActionHidden, kDimActionEmbed, kDimPredHidden};
    // int16 inputs (observation, action) times int8 weights must fit the int32
    // accumulator: in <= 512; norm widths <= 1024 keep Q11 x gamma in int32.
    bool ok = only_slots_used(d, kUsed, 8) && d[kDimObs] <= 512 && d[kDimAction] <= 512;
    for (int i = kDimHidden; i <= kDimPredHidden; ++i) ok = ok && d[i] <= 1024;
    if (!ok) {
      *err = Error::kBadDimensions;
      return -1;
    }
    const std::uint32_t O = d[kDimObs], A = d[kDimAction], H = d[kDimHidden], E = d[kDimEmbed],
                        Z = d[kDimLatent], AH = d[kDimActionHidden], AE = d[kDimActionEmbed],
                        PH = d[kDimPredHidden];
    s.add(TensorId::kQParams, kQParamCount, 1, DType::kI32);
    if ((flags & kFlagElementInputs) != 0) {
      s.add(TensorId::kQObsInOffset, O, 1, DType::kI32);
      s.add(TensorId::kQObsInRq, O, 2, DType::kI32);
      s.add(TensorId::kQActInOffset, A, 1, DType::kI32);
      s.add(TensorId::kQActInRq, A, 2, DType::kI32);
    }
    s.q_dense_norm(TensorId::kEncW0, TensorId::kQEncRq0, TensorId::kQEncLut0, H, O);
    s.q_dense(TensorId::kEncW1, TensorId::kQEncRq1, E, H);
    s.q_dense_norm(TensorId::kProjW0, TensorId::kQProjRq0, TensorId::kQProjLut0, H, E);
    s.q_dense(TensorId::kProjW1, TensorId::kQProjRq1, Z, H);
    s.add(TensorId::kLatentLnScale, Z, 1, DType::kI16);
    s.add(TensorId::kLatentLnBias, Z, 1, DType::kI32);
    s.q_dense_norm(TensorId::kActW0, TensorId::kQActRq0, TensorId::kQActLut0, AH, A);
    s.q_dense(TensorId::kActW1, TensorId::kQActRq1, AE, AH);
    s.q_dense_norm(TensorId::kPredW0, TensorId::kQPredRq0, TensorId::kQPredLut0, PH, Z + AE);
    s.q_dense_norm(TensorId::kPredW1, TensorId::kQPredRq1, TensorId::kQPredLut1, PH, PH);
    s.q_dense(TensorId::kPredW2, TensorId::kQPredRq2, Z, PH);
    s.add(TensorId::kPredLnScale, Z, 1, DType::kI16);
    s.add(TensorId::kPredLnBias, Z, 1, DType::kI32);
    return s.n;
  }
  if (kind == ModelKind::kJepa) {
    static const int kUsed[] = {kDimObs, kDimAction, kDimHidden, kDimEmbed, kDimLatent,
                                kDimActionHidden, kDimActionEmbed, kDimPredHidden};
    if (!only_slots_used(d, kUsed, 8)) {
      *err = Error::kBadDimensions;
      return -1;
    }
    const std::uint32_t O = d[kDimObs], A = d[kDimAction], H = d[kDimHidden], E = d[kDimEmbed],
                        Z = d[kDimLatent], AH = d[kDimActionHidden], AE = d[kDimActionEmbed],
                        PH = d[kDimPredHidden];
    s.dense_norm(TensorId::kEncW0, H, O);
    s.dense(TensorId::kEncW1, E, H);
    s.dense_norm(TensorId::kProjW0, H, E);
    s.dense(TensorId::kProjW1, Z, H);
    s.add(TensorId::kLatentLnScale, Z);
    s.add(TensorId::kLatentLnBias, Z);
    s.dense_norm(TensorId::kActW0, AH, A);
    s.dense(TensorId::kActW1, AE, AH);
    s.dense_norm(TensorId::kPredW0, PH, Z + AE);
    s.dense_norm(TensorId::kPredW1, PH, PH);
    s.dense(TensorId::kPredW2, Z, PH);
    s.add(TensorId::kPredLnScale, Z);
    s.add(TensorId::kPredLnBias, Z);
    return s.n;
  }
  if (kind == ModelKind::kRssmInt8) {
    static const int kUsed[] = {kDimObs, kDimAction, kDimHidden, kDimEmbed,
                                kDimDeter, kDimStochCats, kDimStochClasses, kDimBlocks};
    // Norm widths <= 1024 keep Q11 x gamma in int32; the int32 accumulators of int8
    // weights are bounded per channel after the layout (validate_int8_rssm).
    bool ok = only_slots_used(d, kUsed, 8) && d[kDimDeter] % d[kDimBlocks] == 0 && d[kDimStochClasses] <= 255;
    for (int i : kUsed) ok = ok && d[i] <= 1024;
    if (!ok) {
      *err = Error::kBadDimensions;
      return -1;
    }
    const std::uint32_t O = d[kDimObs], A = d[kDimAction], H = d[kDimHidden], E = d[kDimEmbed],
                        D = d[kDimDeter], S = d[kDimStochCats] * d[kDimStochClasses],
                        BW = D / d[kDimBlocks];
    s.add(TensorId::kQParams, kRqpCount, 1, DType::kI32);
    s.add(TensorId::kQRssmLuts, kRssmLutCount, static_cast<std::uint32_t>(q::kSiluLutSize), DType::kI16);
    s.q_dense_norm_no_table(TensorId::kEncW0, TensorId::kQEncRq0, H, O);
    s.q_dense(TensorId::kEncW1, TensorId::kQEncRq1, E, H);
    s.add(TensorId::kEmbedLnScale, E, 1, DType::kI16);
    s.add(TensorId::kEmbedLnBias, E, 1, DType::kI32);
    s.q_dense_norm_no_table(TensorId::kInHW, TensorId::kQInHRq, H, D);
    s.q_dense_norm_no_table(TensorId::kInZW, TensorId::kQInZRq, H, S);
    s.q_dense_norm_no_table(TensorId::kInAW, TensorId::kQInARq, H, A);
    s.q_dense_norm_no_table(TensorId::kBlockW, TensorId::kQBlockRq, D, 3 * H + BW);
    s.q_dense(TensorId::kGateW, TensorId::kQGateRq, 3 * D, BW);
    s.q_dense_norm_no_table(TensorId::kPriorW0, TensorId::kQPriorRq0, H, D);
    s.q_dense_norm_no_table(TensorId::kPriorW1, TensorId::kQPriorRq1, H, H);
    s.q_dense(TensorId::kPriorW2, TensorId::kQPriorRq2, S, H);
    s.q_dense_norm_no_table(TensorId::kPostW0, TensorId::kQPostRq0, H, D + E);
    s.q_dense(TensorId::kPostW1, TensorId::kQPostRq1, S, H);
    return s.n;
  }
  if (kind == ModelKind::kRssm) {
    static const int kUsed[] = {kDimObs, kDimAction, kDimHidden, kDimEmbed,
                                kDimDeter, kDimStochCats, kDimStochClasses, kDimBlocks};
    if (!only_slots_used(d, kUsed, 8) || d[kDimDeter] % d[kDimBlocks] != 0 ||
        d[kDimStochClasses] > 255) {
      *err = Error::kBadDimensions;
      return -1;
    }
    const std::uint32_t O = d[kDimObs], A = d[kDimAction], H = d[kDimHidden], E = d[kDimEmbed],
                        D = d[kDimDeter], S = d[kDimStochCats] * d[kDimStochClasses],
                        BW = D / d[kDimBlocks];
    s.dense_norm(TensorId::kEncW0, H, O);
    s.dense(TensorId::kEncW1, E, H);
    s.add(TensorId::kEmbedLnScale, E);
    s.add(TensorId::kEmbedLnBias, E);
    s.dense_norm(TensorId::kInHW, H, D);
    s.dense_norm(TensorId::kInZW, H, S);
    s.dense_norm(TensorId::kInAW, H, A);
    // Each block maps [x_h; x_z; x_a; h_block] (3H + BW) to BW outputs; rows are
    // stacked block after block, so the weight is D x (3H + BW).
    s.dense_norm(TensorId::kBlockW, D, 3 * H + BW);
    // Gate BlockLinear: block b maps its BW inputs to (r, c, u), 3 BW outputs.
    s.dense(TensorId::kGateW, 3 * D, BW);
    s.dense_norm(TensorId::kPriorW0, H, D);
    s.dense_norm(TensorId::kPriorW1, H, H);
    s.dense(TensorId::kPriorW2, S, H);
    s.dense_norm(TensorId::kPostW0, H, D + E);
    s.dense(TensorId::kPostW1, S, H);
    return s.n;
  }
  if (kind == ModelKind::kFlowPolicy) {
    // kDimRelative is optional (0: absolute actions), the others required.
    static const int kUsed[] = {kDimObs, kDimAction, kDimHidden, kDimChunk, kDimTimeFeatures};
    ModelDims required = d;
    required[kDimRelative] = 0;
    if (!only_slots_used(required, kUsed, 5) || d[kDimTimeFeatures] % 2 != 0 || d[kDimRelative] > d[kDimAction] ||
        d[kDimRelative] > d[kDimObs]) {
      *err = Error::kBadDimensions;
      return -1;
    }
    const std::uint32_t O = d[kDimObs], A = d[kDimAction], H = d[kDimHidden], C = d[kDimChunk],
                        T = d[kDimTimeFeatures];
    s.add(TensorId::kPolObsMean, O);
    s.add(TensorId::kPolObsStd, O);
    s.add(TensorId::kPolActMean, A);
    s.add(TensorId::kPolActStd, A);
    s.dense_norm(TensorId::kPolW0, H, O + C * A + T);
    s.dense_norm(TensorId::kPolW1, H, H);
    s.dense_norm(TensorId::kPolW2, H, H);
    s.dense(TensorId::kPolW3, C * A, H);
    return s.n;
  }
  *err = Error::kUnknownModelKind;
  return -1;
}

const float* ModelView::tensor(TensorId id) const {
  for (int i = 0; i < tensor_count; ++i)
    if (specs[i].id == id) return data[i];
  return nullptr;
}

const TensorSpec* ModelView::spec(TensorId id) const {
  for (int i = 0; i < tensor_count; ++i)
    if (specs[i].id == id) return &specs[i];
  return nullptr;
}

namespace {
const std::uint8_t* typed_tensor(const ModelView& v, TensorId id, DType t) {
  for (int i = 0; i < v.tensor_count; ++i)
    if (v.specs[i].id == id) return v.specs[i].dtype == t ? v.bytes[i] : nullptr;
  return nullptr;
}

// Every (multiplier, shift[, pre-shift]) row of a requantization tensor in range.
Error check_requant_rows(const TensorSpec& s, const std::uint8_t* bytes) {
  std::int32_t m, sh, pre = 0;
  const std::size_t row = 4 * static_cast<std::size_t>(s.cols);
  for (std::uint32_t o = 0; o < s.rows; ++o) {
    std::memcpy(&m, bytes + row * o, 4);
    std::memcpy(&sh, bytes + row * o + 4, 4);
    if (s.cols == 3) std::memcpy(&pre, bytes + row * o + 8, 4);
    if (m < q::kMinMultiplier) return Error::kBadRequantMultiplier;
    if (sh < q::kMinShift || sh > q::kMaxShift) return Error::kBadRequantShift;
    if (pre < 0 || pre > q::kMaxPreShift) return Error::kBadRequantShift;
  }
  return Error::kOk;
}

// int8 activations: SiLU entries are outputs in int8 steps x 128, |entry| <= 127 x 128;
// int16 activations: int16 steps, |entry| <= 32767.
std::int32_t silu_limit(std::int32_t act_bits) { return act_bits == 8 ? 127 * 128 : 32767; }

// Every entry of one 257-entry table in [lo, hi].
Error check_table(const std::uint8_t* bytes, std::int32_t lo, std::int32_t hi) {
  std::int16_t e;
  for (int j = 0; j < q::kSiluLutSize; ++j) {
    std::memcpy(&e, bytes + 2 * j, 2);
    if (e > hi || e < lo) return Error::kBadLut;
  }
  return Error::kOk;
}

// The int32 accumulator of an int8-weight Linear cannot overflow: per output channel,
// |bias| + sum_i |w_i| max|x_i| <= 2^31 - 1, the inputs' bounds given per column segment
// (the last segment covers the remaining columns; every partial sum of every twin is
// bounded by the same figure).
struct InputSegment {
  std::uint32_t cols;
  std::int32_t max_abs;
};
Error check_accumulator(const ModelView& v, TensorId weight, const InputSegment* segs, int n_segs) {
  const TensorSpec* s = v.spec(weight);
  const std::int8_t* w = v.tensor_i8(weight);
  const std::int32_t* b = v.tensor_i32(static_cast<TensorId>(static_cast<int>(weight) + 1));
  if (s == nullptr || w == nullptr || b == nullptr) return Error::kOk;  // int16 weights: int64 accumulator
  for (std::uint32_t o = 0; o < s->rows; ++o) {
    std::int64_t bound = b[o] < 0 ? -static_cast<std::int64_t>(b[o]) : b[o];
    int g = 0;
    std::uint32_t seg_end = segs[0].cols;
    for (std::uint32_t col = 0; col < s->cols; ++col) {
      if (col == seg_end && g + 1 < n_segs) seg_end += segs[++g].cols;
      const std::int32_t wi = w[static_cast<std::size_t>(o) * s->cols + col];
      bound += static_cast<std::int64_t>(wi < 0 ? -wi : wi) * segs[g].max_abs;
    }
    if (bound > INT32_MAX) return Error::kAccumulatorOverflow;
  }
  return Error::kOk;
}

// The values of an int8 JEPA's quantization tensors (the layout is checked already).
Error validate_int8_jepa(const ModelView& v) {
  const std::int32_t* qp = v.tensor_i32(TensorId::kQParams);
  const int pairs[][2] = {{kQpObsMultiplier, kQpObsShift}, {kQpActMultiplier, kQpActShift},
                          {kQpEnc0GammaM, kQpEnc0GammaShift}, {kQpProj0GammaM, kQpProj0GammaShift},
                          {kQpAct0GammaM, kQpAct0GammaShift}, {kQpPred0GammaM, kQpPred0GammaShift},
                          {kQpPred1GammaM, kQpPred1GammaShift}, {kQpLatentLnGammaM, kQpLatentLnGammaShift},
                          {kQpPredLnGammaM, kQpPredLnGammaShift}, {kQpResidualMultiplier, kQpResidualShift}};
  for (const auto& p : pairs) {
    if (qp[p[0]] < q::kMinMultiplier) return Error::kBadRequantMultiplier;
    if (qp[p[1]] < q::kMinShift || qp[p[1]] > q::kMaxShift) return Error::kBadRequantShift;
  }
  const int eps_slots[] = {kQpEnc0Eps, kQpProj0Eps, kQpAct0Eps, kQpPred0Eps, kQpPred1Eps,
                           kQpLatentLnEps, kQpPredLnEps};
  for (int s : eps_slots)
    if (qp[s] < 0) return Error::kBadQuantParams;
  const std::int32_t act_bits = qp[kQpActivationBits];
  if (act_bits != 8 && act_bits != 16) return Error::kBadQuantParams;
  const std::int32_t latent_bits = qp[kQpLatentBits];
  if (latent_bits != 8 && latent_bits != 16) return Error::kBadQuantParams;
  // The wide residual's int64 LayerNorm sums are exact up to this latent width.
  if ((v.flags & kFlagWideResidual) != 0 && v.dims[kDimLatent] > static_cast<std::uint32_t>(q::kWideResidualMaxDim))
    return Error::kBadDimensions;
  // An int16 latent is an int16 input of the predictor's first Linear.
  if (latent_bits == 16 && v.dims[kDimLatent] + v.dims[kDimActionEmbed] > 516) return Error::kBadDimensions;
  // int16 activations into int8 weights: in x 127 x 32767 must fit the int32 accumulator
  // (int16 weights accumulate in int64: no bound; the input layers, int16 alone with
  // kFlagInt16InputLayers, take the observation and the action, not activations).
  const bool wide_weights = (v.flags & kFlagInt16Weights) != 0;
  if (act_bits == 16 && !wide_weights) {
    const ModelDims& d = v.dims;
    if (d[kDimHidden] > 516 || d[kDimPredHidden] > 516 || d[kDimActionHidden] > 516) return Error::kBadDimensions;
  }
  const auto scale_bits = static_cast<std::uint32_t>(qp[kQpLatentScaleBits]);
  const std::uint32_t exponent = (scale_bits >> 23) & 0xFFu;
  if ((scale_bits >> 31) != 0 || exponent == 0 || exponent == 0xFF) return Error::kBadQuantParams;
  for (int i = 0; i < v.tensor_count; ++i) {
    const TensorSpec& s = v.specs[i];
    const char* name = tensor_name(s.id);
    const bool is_rq = std::strstr(name, ".rq") != nullptr, is_lut = std::strstr(name, ".lut") != nullptr;
    if (is_rq) {
      const Error e = check_requant_rows(s, v.bytes[i]);
      if (e != Error::kOk) return e;
    }
    if (is_lut) {
      const Error e = check_table(v.bytes[i], -silu_limit(act_bits), silu_limit(act_bits));
      if (e != Error::kOk) return e;
    }
  }
  // Every int8-weight Linear's int32 accumulator, bias included, as kind 5's: the limits on
  // the dimensions above bound the products only (and for |w| <= 127), so a large bias
  // overflowed the sum (found by fuzzing: fuzz/fuzz_model_loader.cpp). The inputs: the
  // observation and the action int16; hidden activations and the embedding in the
  // activation range; the predictor's [z; e_a] in the latent's range.
  const std::int32_t a = act_bits == 16 ? 32767 : 127, z = latent_bits == 16 ? 32767 : 127;
  const InputSegment activations[] = {{1, a}}, int16_inputs[] = {{1, 32767}}, latent[] = {{1, z}};
  struct Layer {
    TensorId w;
    const InputSegment* segs;
  };
  const Layer layers[] = {{TensorId::kEncW0, int16_inputs}, {TensorId::kEncW1, activations},
                          {TensorId::kProjW0, activations}, {TensorId::kProjW1, activations},
                          {TensorId::kActW0, int16_inputs}, {TensorId::kActW1, activations},
                          {TensorId::kPredW0, latent},      {TensorId::kPredW1, activations},
                          {TensorId::kPredW2, activations}};
  for (const Layer& l : layers) {
    const Error e = check_accumulator(v, l.w, l.segs, 1);
    if (e != Error::kOk) return e;
  }
  return Error::kOk;
}

// The values of an int8 RSSM's quantization tensors (kind 5; the layout is checked).
Error validate_int8_rssm(const ModelView& v) {
  const std::int32_t* qp = v.tensor_i32(TensorId::kQParams);
  for (int slot = kRqpObsMultiplier; slot <= kRqpResetShift;) {
    // Norm triples (eps, M, shift) from kRqpEnc0Eps to the embedding LayerNorm, pairs around them.
    const bool norm = slot >= kRqpEnc0Eps && slot <= kRqpEmbedLnEps;
    if (norm && qp[slot] < 0) return Error::kBadQuantParams;
    const int m = norm ? slot + 1 : slot;
    if (qp[m] < q::kMinMultiplier) return Error::kBadRequantMultiplier;
    if (qp[m + 1] < q::kMinShift || qp[m + 1] > q::kMaxShift) return Error::kBadRequantShift;
    slot = m + 2;
  }
  const std::int32_t act_bits = qp[kRqpActivationBits];
  if (act_bits != 8 && act_bits != 16) return Error::kBadQuantParams;
  for (int i = 0; i < v.tensor_count; ++i) {
    if (std::strstr(tensor_name(v.specs[i].id), ".rq") == nullptr) continue;
    const Error e = check_requant_rows(v.specs[i], v.bytes[i]);
    if (e != Error::kOk) return e;
  }
  // SiLU tables as kind 4's; sigmoid entries in [0, 32767] (Q15), tanh in +-32767.
  const std::uint8_t* luts = reinterpret_cast<const std::uint8_t*>(v.tensor_i16(TensorId::kQRssmLuts));
  for (int t = 0; t < kRssmLutCount; ++t) {
    const bool sigmoid = t == kLutResetSigmoid || t == kLutUpdateSigmoid;
    const std::int32_t hi = t >= kLutResetSigmoid ? 32767 : silu_limit(act_bits);
    const std::int32_t lo = sigmoid ? 0 : (t == kLutCandidateTanh ? -32767 : -hi);
    const Error e = check_table(luts + 2 * static_cast<std::size_t>(q::kSiluLutSize) * t, lo, hi);
    if (e != Error::kOk) return e;
  }
  const ModelDims& d = v.dims;
  const std::int32_t a = act_bits == 16 ? 32767 : 127, x16 = 32767;  // activations, int16 inputs
  const std::uint32_t H = d[kDimHidden], D = d[kDimDeter], BW = D / d[kDimBlocks];
  const InputSegment activations[] = {{H, a}}, int16_inputs[] = {{1, x16}}, block[] = {{3 * H, a}, {BW, x16}};
  struct Layer {
    TensorId w;
    const InputSegment* segs;
    int n;
  };
  // Observation, action, h, z and [h; embed] are int16 inputs; block g sees [x; h_g].
  const Layer layers[] = {{TensorId::kEncW0, int16_inputs, 1},  {TensorId::kEncW1, activations, 1},
                          {TensorId::kInHW, int16_inputs, 1},   {TensorId::kInZW, int16_inputs, 1},
                          {TensorId::kInAW, int16_inputs, 1},   {TensorId::kBlockW, block, 2},
                          {TensorId::kGateW, activations, 1},   {TensorId::kPriorW0, int16_inputs, 1},
                          {TensorId::kPriorW1, activations, 1}, {TensorId::kPriorW2, activations, 1},
                          {TensorId::kPostW0, int16_inputs, 1}, {TensorId::kPostW1, activations, 1}};
  for (const Layer& l : layers) {
    const Error e = check_accumulator(v, l.w, l.segs, l.n);
    if (e != Error::kOk) return e;
  }
  return Error::kOk;
}
}  // namespace

const std::int8_t* ModelView::tensor_i8(TensorId id) const {
  return reinterpret_cast<const std::int8_t*>(typed_tensor(*this, id, DType::kI8));
}
const std::int16_t* ModelView::tensor_i16(TensorId id) const {
  return reinterpret_cast<const std::int16_t*>(typed_tensor(*this, id, DType::kI16));
}
const std::int32_t* ModelView::tensor_i32(TensorId id) const {
  return reinterpret_cast<const std::int32_t*>(typed_tensor(*this, id, DType::kI32));
}

Error parse_model(ByteSpan file, ModelView* out) {
  const std::uint8_t* p = file.data;
  if (p == nullptr || file.size < 4) return Error::kTruncated;
  if (get_u32(p + kOffMagic) != kModelMagic) return Error::kBadMagic;
  if (file.size < kModelHeaderSize) return Error::kTruncated;
  if (get_u16(p + kOffVersion) != kModelVersion) return Error::kUnsupportedVersion;
  const auto kind = static_cast<ModelKind>(get_u16(p + kOffKind));
  if (kind != ModelKind::kJepa && kind != ModelKind::kRssm && kind != ModelKind::kFlowPolicy &&
      kind != ModelKind::kJepaInt8 && kind != ModelKind::kRssmInt8)
    return Error::kUnknownModelKind;
  const std::uint32_t file_size = get_u32(p + kOffFileSize);
  const std::uint32_t count = get_u32(p + kOffTensorCount);
  const std::uint32_t table = get_u32(p + kOffTableOffset);
  if (file_size > file.size) return Error::kTruncated;
  if (file_size < kModelHeaderSize + 4) return Error::kBadLayerTable;
  if (reinterpret_cast<std::uintptr_t>(p) % alignof(float) != 0) return Error::kMisaligned;
  if (crc32(p, file_size - 4) != get_u32(p + file_size - 4)) return Error::kCrcMismatch;
  const std::uint32_t flags = get_u32(p + kOffFlags);
  if ((flags & ~(kFlagMetadata | kInt8LayoutFlags)) != 0) return Error::kUnsupportedVersion;
  // Where the tensors must end: before the metadata block, or before the CRC.
  std::size_t tensors_end = file_size - 4;
  std::uint32_t metadata_size = 0;
  if ((flags & kFlagMetadata) != 0) {
    if (file_size < kModelHeaderSize + 8) return Error::kBadLayerTable;
    metadata_size = get_u32(p + file_size - 8);
    if (metadata_size == 0 || metadata_size > file_size - 8 - kModelHeaderSize) return Error::kBadLayerTable;
    tensors_end = file_size - 8 - metadata_size;
  }

  ModelView v;
  v.kind = kind;
  v.rms_eps = get_f32(p + kOffRmsEps);
  v.ln_eps = get_f32(p + kOffLnEps);
  v.flags = flags;
  if (!(v.rms_eps > 0.0f) || !(v.ln_eps > 0.0f)) return Error::kBadDimensions;
  for (int i = 0; i < kDimCount; ++i) v.dims[i] = get_u32(p + kOffDims + 4 * static_cast<std::size_t>(i));
  Error err = Error::kOk;
  const int n = expected_tensors(kind, v.dims, v.specs, &err, flags & kInt8LayoutFlags);
  if (n < 0) return err;
  if (n > kMaxTensors) return Error::kOverCapacity;
  if (count != static_cast<std::uint32_t>(n) || table != kModelHeaderSize) return Error::kBadLayerTable;
  const std::size_t data_start = kModelHeaderSize + kTensorEntrySize * count;
  if (data_start > tensors_end) return Error::kBadLayerTable;

  std::size_t expected_offset = align_up(data_start);
  for (int i = 0; i < n; ++i) {
    const std::uint8_t* e = p + kModelHeaderSize + kTensorEntrySize * static_cast<std::size_t>(i);
    const auto id = static_cast<TensorId>(get_u16(e));
    const auto dtype = get_u16(e + 2);
    const std::uint32_t rows = get_u32(e + 4), cols = get_u32(e + 8), offset = get_u32(e + 12);
    if (id != v.specs[i].id || dtype != static_cast<std::uint16_t>(v.specs[i].dtype)) return Error::kBadLayerTable;
    if (rows != v.specs[i].rows || cols != v.specs[i].cols) return Error::kLayerShapeMismatch;
    // Tensors are packed in table order at aligned offsets: one layout, no overlaps.
    if (offset != expected_offset) return Error::kBadLayerTable;
    const std::size_t bytes = static_cast<std::size_t>(rows) * cols * dtype_size(v.specs[i].dtype);
    if (offset + bytes > tensors_end) return metadata_size > 0 ? Error::kBadLayerTable : Error::kTruncated;
    v.bytes[i] = p + offset;
    if (v.specs[i].dtype == DType::kF32) v.data[i] = reinterpret_cast<const float*>(p + offset);
    expected_offset = align_up(offset + bytes);
  }
  // The metadata block, when present, starts right after the last tensor (aligned).
  if (metadata_size > 0) {
    if (expected_offset != tensors_end) return Error::kBadLayerTable;
    v.metadata = reinterpret_cast<const char*>(p + tensors_end);
    v.metadata_size = metadata_size;
  }
  v.tensor_count = n;
  if (kind == ModelKind::kJepaInt8) {
    const Error q = validate_int8_jepa(v);
    if (q != Error::kOk) return q;
  }
  if (kind == ModelKind::kRssmInt8) {
    const Error q = validate_int8_rssm(v);
    if (q != Error::kOk) return q;
  }
  *out = v;
  return Error::kOk;
}

std::size_t model_file_size(ModelKind kind, const ModelDims& dims, std::size_t metadata_size,
                            std::uint32_t layout_flags) {
  TensorSpec specs[kMaxTensors];
  Error err;
  const int n = expected_tensors(kind, dims, specs, &err, layout_flags);
  if (n < 0 || n > kMaxTensors) return 0;
  std::size_t off = align_up(kModelHeaderSize + kTensorEntrySize * static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i)
    off = align_up(off + static_cast<std::size_t>(specs[i].rows) * specs[i].cols * dtype_size(specs[i].dtype));
  return off + (metadata_size > 0 ? metadata_size + 4 : 0) + 4;
}

namespace {
struct FloatFill {
  TensorFill fill;
  void* ctx;
};
void float_fill(void* ctx, const TensorSpec& spec, void* dst) {
  auto* f = static_cast<FloatFill*>(ctx);
  f->fill(f->ctx, spec, static_cast<float*>(dst));
}
}  // namespace

Error write_model(ModelKind kind, const ModelDims& dims, float rms_eps, float ln_eps,
                  TensorFill fill, void* ctx, std::uint8_t* out, std::size_t capacity,
                  std::size_t* written, const char* metadata, std::size_t metadata_size) {
  if (kind == ModelKind::kJepaInt8 || kind == ModelKind::kRssmInt8) return Error::kWrongModelKind;  // integer tensors: write_model_raw
  FloatFill f{fill, ctx};
  return write_model_raw(kind, dims, rms_eps, ln_eps, float_fill, &f, out, capacity, written, metadata,
                         metadata_size);
}

Error write_model_raw(ModelKind kind, const ModelDims& dims, float rms_eps, float ln_eps,
                      TensorFillRaw fill, void* ctx, std::uint8_t* out, std::size_t capacity,
                      std::size_t* written, const char* metadata, std::size_t metadata_size,
                      std::uint32_t layout_flags) {
  TensorSpec specs[kMaxTensors];
  Error err = Error::kOk;
  const int n = expected_tensors(kind, dims, specs, &err, layout_flags);
  if (n < 0) return err;
  if (n > kMaxTensors) return Error::kOverCapacity;
  if (metadata_size > 0 && metadata == nullptr) return Error::kBadConfig;
  const std::size_t size = model_file_size(kind, dims, metadata_size, layout_flags);
  if (size > capacity) return Error::kBufferTooSmall;
  if (size > 0xFFFFFFFFu) return Error::kOverCapacity;
  if (reinterpret_cast<std::uintptr_t>(out) % alignof(float) != 0) return Error::kMisaligned;
  std::memset(out, 0, size);
  put_u32(out + kOffMagic, kModelMagic);
  put_u16(out + kOffVersion, kModelVersion);
  put_u16(out + kOffKind, static_cast<std::uint16_t>(kind));
  put_u32(out + kOffFileSize, static_cast<std::uint32_t>(size));
  put_u32(out + kOffTensorCount, static_cast<std::uint32_t>(n));
  put_u32(out + kOffTableOffset, kModelHeaderSize);
  put_u32(out + kOffFlags, (metadata_size > 0 ? kFlagMetadata : 0u) | layout_flags);
  put_f32(out + kOffRmsEps, rms_eps);
  put_f32(out + kOffLnEps, ln_eps);
  for (int i = 0; i < kDimCount; ++i) put_u32(out + kOffDims + 4 * static_cast<std::size_t>(i), dims[i]);
  std::size_t off = align_up(kModelHeaderSize + kTensorEntrySize * static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) {
    std::uint8_t* e = out + kModelHeaderSize + kTensorEntrySize * static_cast<std::size_t>(i);
    put_u16(e, static_cast<std::uint16_t>(specs[i].id));
    put_u16(e + 2, static_cast<std::uint16_t>(specs[i].dtype));
    put_u32(e + 4, specs[i].rows);
    put_u32(e + 8, specs[i].cols);
    put_u32(e + 12, static_cast<std::uint32_t>(off));
    fill(ctx, specs[i], out + off);
    off = align_up(off + static_cast<std::size_t>(specs[i].rows) * specs[i].cols * dtype_size(specs[i].dtype));
  }
  if (metadata_size > 0) {
    std::memcpy(out + off, metadata, metadata_size);
    put_u32(out + off + metadata_size, static_cast<std::uint32_t>(metadata_size));
  }
  put_u32(out + size - 4, crc32(out, size - 4));
  *written = size;
  return Error::kOk;
}

}  // namespace dc
