// Errors are values with names a person can read in a log (STYLE.md: no exceptions).
#pragma once

#include <cstdint>

namespace dc {

enum class Error : std::uint8_t {
  kOk = 0,
  // Model file (core/include/dreamchunk/model_format.hpp).
  kBadMagic,
  kUnsupportedVersion,
  kUnknownModelKind,
  kTruncated,
  kCrcMismatch,
  kOverCapacity,
  kLayerShapeMismatch,
  kBadLayerTable,
  kMisaligned,
  kWrongModelKind,
  kBadDimensions,
  // Execution cycle.
  kBadConfig,
  kNotConfigured,
  kNonFiniteObservation,
  kNonFiniteAction,
  kStaleBatch,
  kBadBatchShape,
  kBufferTooSmall,
  // int8 model files (kinds 4 and 5): the values of its quantization tensors.
  kBadRequantMultiplier,
  kBadRequantShift,
  kBadQuantParams,
  kBadLut,
  // int8 RSSM file (kind 5): a Linear whose int32 accumulator could overflow.
  kAccumulatorOverflow,
};

// Stable, human-readable name ("bad_magic", ...), for logs and test messages.
const char* error_name(Error e);

}  // namespace dc
