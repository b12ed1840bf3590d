// Private to the x86 twins of the int8 kernels (quant_kernels.cpp, quant_linear.cpp).
#pragma once

#if defined(__SSE2__)
#include <immintrin.h>

#include <cstdint>

namespace dc {
namespace q {
namespace x86 {

// Whether this CPU runs AVX2 (asked once; the build itself stays baseline x86-64): the
// matmul's and the norms' AVX2 twins both dispatch on it.
inline bool has_avx2() {
  static const bool has = __builtin_cpu_supports("avx2");
  return has;
}

// The exact int64 total of PMADDWD pair sums kept split as int32 lanes of their high and
// low 16 bits (|pair sum| < 2^31; each lane sums fewer than 2^16 of them): sum(hi) 2^16 +
// sum(lo).
__attribute__((target("avx2"))) inline std::int64_t hsum_wide_avx2(__m256i hi, __m256i lo) {
  alignas(32) std::int32_t h[8], l[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(h), hi);
  _mm256_store_si256(reinterpret_cast<__m256i*>(l), lo);
  std::int64_t sh = 0, sl = 0;
  for (int k = 0; k < 8; ++k) {
    sh += h[k];
    sl += l[k];
  }
  return sh * 65536 + sl;
}

}  // namespace x86
}  // namespace q
}  // namespace dc
#endif
