#include "dreamchunk/error.hpp"

namespace dc {

const char* error_name(Error e) {
  switch (e) {
    case Error::kOk: return "ok";
    case Error::kBadMagic: return "bad_magic";
    case Error::kUnsupportedVersion: return "unsupported_version";
    case Error::kUnknownModelKind: return "unknown_model_kind";
    case Error::kTruncated: return "truncated";
    case Error::kCrcMismatch: return "crc_mismatch";
    case Error::kOverCapacity: return "over_capacity";
    case Error::kLayerShapeMismatch: return "layer_shape_mismatch";
    case Error::kBadLayerTable: return "bad_layer_table";
    case Error::kMisaligned: return "misaligned";
    case Error::kWrongModelKind: return "wrong_model_kind";
    case Error::kBadDimensions: return "bad_dimensions";
    case Error::kBadConfig: return "bad_config";
    case Error::kNotConfigured: return "not_configured";
    case Error::kNonFiniteObservation: return "non_finite_observation";
    case Error::kNonFiniteAction: return "non_finite_action";
    case Error::kStaleBatch: return "stale_batch";
    case Error::kBadBatchShape: return "bad_batch_shape";
    case Error::kBufferTooSmall: return "buffer_too_small";
    case Error::kBadRequantMultiplier: return "bad_requant_multiplier";
    case Error::kBadRequantShift: return "bad_requant_shift";
    case Error::kBadQuantParams: return "bad_quant_params";
    case Error::kBadLut: return "bad_lut";
    case Error::kAccumulatorOverflow: return "accumulator_overflow";
  }
  return "unknown_error";
}

}  // namespace dc
