// A seeded int8 JEPA file (kind 4) built from integers only: the same bytes on every
// target, so the cross-target golden test can hash what the model computes. The
// multiplier shifts put activations in sensible ranges for small_jepa_dims(); the SiLU
// table is an integer hard-swish (any valid table serves a bit-exactness test).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "dreamchunk/model_format.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"
#include "dreamchunk/rng.hpp"

namespace dc {
namespace test {

struct Int8Seed {
  Pcg32 rng;
  const ModelDims* dims;
  int latent_bits;  // 8 or 16: an int16 latent and action embedding get 8 more bits of output
};

inline std::int32_t seeded_multiplier(Pcg32& rng) {
  return static_cast<std::int32_t>((1u << 30) + (rng.next() >> 2));
}

// Output shift of each Linear (by its requant id), chosen for unit-ish activations.
inline std::int32_t seeded_shift(TensorId rq) {
  switch (rq) {
    case TensorId::kQEncRq0: case TensorId::kQActRq0: return -8;  // int16 inputs -> h
    case TensorId::kQEncRq1: case TensorId::kQActRq1: return -8;  // -> int8 embedding
    case TensorId::kQPredRq0: return -3;  // wider input (latent + embedding)
    default: return -2;                    // int8 inputs -> int16 h / LayerNorm input
  }
}

inline void fill_int8_seeded(void* ctx, const TensorSpec& spec, void* dst) {
  auto* s = static_cast<Int8Seed*>(ctx);
  Pcg32& rng = s->rng;
  const std::size_t count = static_cast<std::size_t>(spec.rows) * spec.cols;
  const char* name = tensor_name(spec.id);
  if (spec.id == TensorId::kQParams) {
    auto* qp = static_cast<std::int32_t*>(dst);
    for (std::size_t i = 0; i < count; ++i) qp[i] = 0;
    qp[kQpObsMultiplier] = seeded_multiplier(rng);
    qp[kQpObsShift] = -3;  // Q16 +-1 -> ~ +-8000
    qp[kQpActMultiplier] = seeded_multiplier(rng);
    qp[kQpActShift] = -4;
    const int rms[] = {kQpEnc0Eps, kQpProj0Eps, kQpAct0Eps, kQpPred0Eps, kQpPred1Eps};
    for (int e : rms) {
      qp[e] = static_cast<std::int32_t>(1 + rng.bounded(8));
      qp[e + 1] = seeded_multiplier(rng);
      qp[e + 2] = -12;  // Q11 x gamma (~2^25) -> t ~ 4096 per unit
    }
    const int ln[] = {kQpLatentLnEps, kQpPredLnEps};
    for (int e : ln) {
      qp[e] = static_cast<std::int32_t>(1 + rng.bounded(64));
      qp[e + 1] = seeded_multiplier(rng);
      qp[e + 2] = s->latent_bits == 16 ? -11 : -19;  // -> ~32 int8 (~8000 int16) steps per unit
    }
    qp[kQpResidualMultiplier] = seeded_multiplier(rng);
    qp[kQpResidualShift] = s->latent_bits == 16 ? -2 : 6;
    qp[kQpLatentScaleBits] = 0x3D010204;  // about 1/32
    qp[kQpActivationBits] = 8;
    qp[kQpLatentBits] = s->latent_bits;
    return;
  }
  if (std::strstr(name, ".rq") != nullptr) {
    auto* rq = static_cast<std::int32_t*>(dst);
    for (std::uint32_t o = 0; o < spec.rows; ++o) {
      rq[2 * o] = seeded_multiplier(rng);
      const bool wide = s->latent_bits == 16 && spec.id == TensorId::kQActRq1;
      rq[2 * o + 1] = seeded_shift(spec.id) + (wide ? 8 : 0) - static_cast<std::int32_t>(rng.bounded(2));
    }
    return;
  }
  if (std::strstr(name, ".lut") != nullptr) {
    // Entry j: t = 256 j - 32768 in steps of 1/4096; hard-swish t relu6(t + 3) / 6,
    // output step 1/16 stored x 128.
    auto* lut = static_cast<std::int16_t*>(dst);
    for (int j = 0; j < q::kSiluLutSize; ++j) {
      const std::int64_t t = 256 * j - 32768;
      std::int64_t r = t + 3 * 4096;
      r = r < 0 ? 0 : (r > 6 * 4096 ? 6 * 4096 : r);
      const std::int64_t hs = t * r / (6 * 4096);  // steps of 1/4096
      std::int64_t e = hs / 2;                     // x 16 x 128 / 4096
      e = e > 127 * 128 ? 127 * 128 : (e < -127 * 128 ? -127 * 128 : e);
      lut[j] = static_cast<std::int16_t>(e);
    }
    return;
  }
  switch (spec.dtype) {
    case DType::kI8: {
      auto* w = static_cast<std::int8_t*>(dst);
      for (std::size_t i = 0; i < count; ++i) w[i] = static_cast<std::int8_t>(static_cast<int>(rng.bounded(255)) - 127);
      break;
    }
    case DType::kI16: {  // norm gammas around 1 (16384)
      auto* g = static_cast<std::int16_t*>(dst);
      for (std::size_t i = 0; i < count; ++i) g[i] = static_cast<std::int16_t>(12000 + static_cast<int>(rng.bounded(9000)));
      break;
    }
    case DType::kI32: {  // biases and LayerNorm betas
      auto* b = static_cast<std::int32_t*>(dst);
      const int range = std::strstr(name, "ln.bias") != nullptr ? 8 : 2000;
      for (std::size_t i = 0; i < count; ++i) b[i] = static_cast<std::int32_t>(rng.bounded(2 * range + 1)) - range;
      break;
    }
    case DType::kF32: break;
  }
}

inline std::size_t make_int8_seeded_model(const ModelDims& dims, std::uint64_t seed, std::uint8_t* buf,
                                          std::size_t capacity, int latent_bits = 8) {
  Int8Seed s{Pcg32(seed), &dims, latent_bits};
  std::size_t written = 0;
  const Error e = write_model_raw(ModelKind::kJepaInt8, dims, 1e-6f, 1e-5f, fill_int8_seeded, &s, buf, capacity, &written);
  return e == Error::kOk ? written : 0;
}

// The seeded file with int16 weights (kFlagInt16Weights), from a parsed int8 file of
// kind 4 or 5: w16 = 256 w8 + a seeded low byte, bias x 256, pre-shift 8, so the
// activations stay in the seeded ranges and the low bytes and the narrowing's rounding
// change every result.
// With kFlagInt16InputLayers alone only the input layers (is_input_layer: enc.w0 and
// act.w0, the RSSM's enc.w0 and gru.in_a.w; their biases and rq rows) are widened so.
// With kFlagElementInputs the four input tables are seeded: offsets within +-0.25 (Q8.24),
// steps giving the per-tensor inputs' ~8000 int16 steps per unit (2^8 more fractional bits).
struct WideFromInt8 {
  const ModelView* v;
  Pcg32 rng;
  std::uint32_t flags = kFlagInt16Weights;
};
inline void fill_wide(void* ctx, const TensorSpec& spec, void* dst) {
  auto* c = static_cast<WideFromInt8*>(ctx);
  const ModelView& v = *c->v;
  const std::size_t count = static_cast<std::size_t>(spec.rows) * spec.cols;
  if (spec.id == TensorId::kQObsInOffset || spec.id == TensorId::kQActInOffset) {
    auto* off = static_cast<std::int32_t*>(dst);
    for (std::size_t i = 0; i < count; ++i) off[i] = -(1 << 22) + static_cast<std::int32_t>(c->rng.bounded((1u << 23) + 1));
    return;
  }
  if (spec.id == TensorId::kQObsInRq || spec.id == TensorId::kQActInRq) {
    auto* rq = static_cast<std::int32_t*>(dst);
    for (std::uint32_t i = 0; i < spec.rows; ++i) {
      rq[2 * i] = seeded_multiplier(c->rng);
      rq[2 * i + 1] = (spec.id == TensorId::kQObsInRq ? -11 : -12) - static_cast<std::int32_t>(c->rng.bounded(2));
    }
    return;
  }
  const TensorSpec* src = v.spec(spec.id);
  const std::uint8_t* bytes = nullptr;
  for (int i = 0; i < v.tensor_count; ++i)
    if (v.specs[i].id == spec.id) bytes = v.bytes[i];
  const char* name = tensor_name(spec.id);
  // kFlagInt16InputLayers widens the input layers only (is_input_layer; their rq rows have 3 columns).
  const bool all = (c->flags & kFlagInt16Weights) != 0, inputs = (c->flags & kFlagInt16InputLayers) != 0;
  const bool widened_bias =
      all || (inputs && is_input_layer(static_cast<TensorId>(static_cast<int>(spec.id) - 1)));
  if (!all && !inputs) {
    std::memcpy(dst, bytes, count * dtype_size(spec.dtype));
  } else if (std::strstr(name, ".rq") != nullptr && spec.cols == 3 && src->cols == 2) {
    auto* rq = static_cast<std::int32_t*>(dst);
    const auto* r8 = reinterpret_cast<const std::int32_t*>(bytes);
    for (std::uint32_t o = 0; o < spec.rows; ++o) {
      rq[3 * o] = r8[2 * o];
      rq[3 * o + 1] = r8[2 * o + 1];
      rq[3 * o + 2] = 8;
    }
  } else if (spec.dtype == DType::kI16 && src->dtype == DType::kI8) {
    auto* w = static_cast<std::int16_t*>(dst);
    const auto* w8 = reinterpret_cast<const std::int8_t*>(bytes);
    for (std::size_t i = 0; i < count; ++i) {
      const std::int32_t v16 = w8[i] * 256 + (-128 + static_cast<std::int32_t>(c->rng.bounded(256)));
      w[i] = static_cast<std::int16_t>(v16 < -32767 ? -32767 : (v16 > 32767 ? 32767 : v16));
    }
  } else if (widened_bias && std::strstr(name, ".b") != nullptr && std::strstr(name, "ln.") == nullptr &&
             spec.cols == 1 && spec.dtype == DType::kI32 && spec.id != TensorId::kQParams) {
    auto* b = static_cast<std::int32_t*>(dst);
    const auto* b8 = reinterpret_cast<const std::int32_t*>(bytes);
    for (std::size_t i = 0; i < count; ++i) b[i] = b8[i] * 256;
  } else {
    std::memcpy(dst, bytes, count * dtype_size(spec.dtype));
  }
}

}  // namespace test
}  // namespace dc
