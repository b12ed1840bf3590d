// A seeded integer RSSM file (kind 5) built from integers only: the same bytes on every
// target, so the cross-target golden test can hash what the model computes. Shifts put
// the activations in sensible ranges for small_rssm_int8_dims(); the tables are integer
// stand-ins (hard-swish, hard-sigmoid, hard-tanh): any valid table serves a
// bit-exactness test.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "dreamchunk/model_format.hpp"
#include "dreamchunk/quant/int8_kernels.hpp"
#include "dreamchunk/rng.hpp"
#include "test_int8_model.hpp"
#include "test_models.hpp"

namespace dc {
namespace test {

// 3 hidden + block width = 80 fits TestCaps' width 96; deter + stoch = 32 its latent.
inline ModelDims small_rssm_int8_dims() { return rssm_dims(12, 3, 24, 16, 16, 4, 4, 2); }

inline std::int32_t rssm_seeded_shift(TensorId rq) {
  switch (rq) {
    case TensorId::kQEncRq0: case TensorId::kQInARq: return -8;  // int16 inputs -> h
    case TensorId::kQInHRq: case TensorId::kQInZRq: case TensorId::kQPriorRq0: return -9;  // latent inputs
    case TensorId::kQPostRq0: return -9;
    case TensorId::kQEncRq1: return 0;   // int8 activations -> int16 LayerNorm input
    case TensorId::kQBlockRq: return -5;  // [x; h_g]
    default: return -1;                   // int8 activations -> int16 gates / logits
  }
}

inline void fill_rssm_int8_seeded(void* ctx, const TensorSpec& spec, void* dst) {
  auto* rng = static_cast<Pcg32*>(ctx);
  const std::size_t count = static_cast<std::size_t>(spec.rows) * spec.cols;
  const char* name = tensor_name(spec.id);
  if (spec.id == TensorId::kQParams) {
    auto* qp = static_cast<std::int32_t*>(dst);
    for (std::size_t i = 0; i < count; ++i) qp[i] = 0;
    qp[kRqpObsMultiplier] = seeded_multiplier(*rng);
    qp[kRqpObsShift] = -3;  // Q16 +-1 -> ~ +-8000
    qp[kRqpActMultiplier] = seeded_multiplier(*rng);
    qp[kRqpActShift] = -1;  // Q16 +-1 -> ~ +-24000
    for (int e = kRqpEnc0Eps; e <= kRqpPost0Eps; e += 3) {
      qp[e] = static_cast<std::int32_t>(1 + rng->bounded(8));
      qp[e + 1] = seeded_multiplier(*rng);
      qp[e + 2] = -12;  // Q11 x gamma (~2^25) -> t ~ 4096 per unit
    }
    qp[kRqpEmbedLnEps] = static_cast<std::int32_t>(1 + rng->bounded(64));
    qp[kRqpEmbedLnGammaM] = seeded_multiplier(*rng);
    qp[kRqpEmbedLnGammaShift] = -11;  // -> ~8000 int16 steps per unit
    qp[kRqpResetMultiplier] = seeded_multiplier(*rng);
    qp[kRqpResetShift] = -14;  // r (Q15) x gate -> about the gate's step
    qp[kRqpActivationBits] = 8;
    return;
  }
  if (spec.id == TensorId::kQRssmLuts) {
    // Inputs t = 256 j - 32768 in steps of 1/4096 (SiLU) or 1/2048 (gates).
    auto* lut = static_cast<std::int16_t*>(dst);
    for (int row = 0; row < kRssmLutCount; ++row)
      for (int j = 0; j < q::kSiluLutSize; ++j) {
        const std::int64_t t = 256 * j - 32768;
        std::int64_t e;
        if (row == kLutResetSigmoid || row == kLutUpdateSigmoid) {
          e = (t + 3 * 2048) * 32768 / (6 * 2048);  // hard-sigmoid, Q15
          e = e < 0 ? 0 : (e > 32767 ? 32767 : e);
        } else if (row == kLutCandidateTanh) {
          e = t * 16;  // hard-tanh, step 1 / 32767
          e = e < -32767 ? -32767 : (e > 32767 ? 32767 : e);
        } else {
          std::int64_t r = t + 3 * 4096;  // hard-swish t relu6(t + 3) / 6, output step 1/16 x 128
          r = r < 0 ? 0 : (r > 6 * 4096 ? 6 * 4096 : r);
          e = t * r / (6 * 4096) / 2;
          e = e > 127 * 128 ? 127 * 128 : (e < -127 * 128 ? -127 * 128 : e);
        }
        lut[row * q::kSiluLutSize + j] = static_cast<std::int16_t>(e);
      }
    return;
  }
  if (std::strstr(name, ".rq") != nullptr) {
    auto* rq = static_cast<std::int32_t*>(dst);
    for (std::uint32_t o = 0; o < spec.rows; ++o) {
      rq[2 * o] = seeded_multiplier(*rng);
      rq[2 * o + 1] = rssm_seeded_shift(spec.id) - static_cast<std::int32_t>(rng->bounded(2));
    }
    return;
  }
  switch (spec.dtype) {
    case DType::kI8: {
      auto* w = static_cast<std::int8_t*>(dst);
      for (std::size_t i = 0; i < count; ++i) w[i] = static_cast<std::int8_t>(static_cast<int>(rng->bounded(255)) - 127);
      break;
    }
    case DType::kI16: {  // norm gammas around 1 (16384)
      auto* g = static_cast<std::int16_t*>(dst);
      for (std::size_t i = 0; i < count; ++i) g[i] = static_cast<std::int16_t>(12000 + static_cast<int>(rng->bounded(9000)));
      break;
    }
    case DType::kI32: {  // biases and the embedding LayerNorm's beta
      auto* b = static_cast<std::int32_t*>(dst);
      const int range = std::strstr(name, "ln.bias") != nullptr ? 800 : 2000;
      for (std::size_t i = 0; i < count; ++i) b[i] = static_cast<std::int32_t>(rng->bounded(2 * range + 1)) - range;
      break;
    }
    case DType::kF32: break;
  }
}

inline std::size_t make_rssm_int8_seeded_model(std::uint64_t seed, std::uint8_t* buf, std::size_t capacity) {
  Pcg32 rng(seed);
  std::size_t written = 0;
  const Error e = write_model_raw(ModelKind::kRssmInt8, small_rssm_int8_dims(), 1e-6f, 1e-5f, fill_rssm_int8_seeded,
                                  &rng, buf, capacity, &written);
  return e == Error::kOk ? written : 0;
}

}  // namespace test
}  // namespace dc
