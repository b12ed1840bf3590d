// FNV-1a, 32 bit: the golden hash of dreams and selections in the cross-target tests
// and the Cortex-M7 tick image. Not a checksum of files (that is crc32.hpp).
#pragma once

#include <cstddef>
#include <cstdint>

namespace dc {

constexpr std::uint32_t kFnvBasis = 2166136261u;

inline std::uint32_t fnv1a(std::uint32_t h, const void* data, std::size_t n) {
  const auto* p = static_cast<const std::uint8_t*>(data);
  for (std::size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 16777619u;
  return h;
}

}  // namespace dc
