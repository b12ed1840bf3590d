// Multiply-accumulates of one JEPA world-model call, counted from a model's layer table:
// the rows x cols of every Linear weight of the encoder (encode) or of the action
// encoder and predictor (predict, one candidate, one dream step). The float model
// (kind 1) and its quantized twin (kind 4) share the tensor ids, so one count serves
// both. Used by the benchmarks (MAC/s against the machine's peak) and the Cortex-M7 tick
// image (MACs of the worst tick).
#pragma once

#include <cstdint>
#include <initializer_list>

#include "dreamchunk/model_format.hpp"

namespace dc {

struct JepaMacs {
  std::uint64_t encode = 0;   // one observation
  std::uint64_t predict = 0;  // one candidate, one dream step
};

inline JepaMacs jepa_macs(const ModelView& v) {
  auto layer = [&v](TensorId id) -> std::uint64_t {
    const TensorSpec* s = v.spec(id);
    return s != nullptr ? static_cast<std::uint64_t>(s->rows) * s->cols : 0u;
  };
  JepaMacs m;
  for (TensorId id : {TensorId::kEncW0, TensorId::kEncW1, TensorId::kProjW0, TensorId::kProjW1}) m.encode += layer(id);
  for (TensorId id : {TensorId::kActW0, TensorId::kActW1, TensorId::kPredW0, TensorId::kPredW1, TensorId::kPredW2})
    m.predict += layer(id);
  return m;
}

}  // namespace dc
