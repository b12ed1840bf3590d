// Helpers shared by the libFuzzer targets (docs/fuzzing.md).
//
//   FUZZ_CHECK(cond)  an invariant: on violation print where and abort(), so libFuzzer
//                     records the input as a crash (logic bugs, not only memory errors).
//   FuzzInput         takes parameters from the front of the fuzzer's bytes (a byte, a
//                     little-endian integer, a bounded length); what is left is the data.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#define FUZZ_CHECK(cond)                                                                     \
  do {                                                                                       \
    if (!(cond)) {                                                                           \
      std::fprintf(stderr, "fuzz invariant violated: %s at %s:%d\n", #cond, __FILE__, __LINE__); \
      std::abort();                                                                          \
    }                                                                                        \
  } while (0)

namespace dc {
namespace fuzz {

class FuzzInput {
 public:
  FuzzInput(const std::uint8_t* data, std::size_t size) : p_(data), n_(size) {}

  std::size_t left() const { return n_; }
  const std::uint8_t* data() const { return p_; }

  // One byte, 0 once the input is used up.
  std::uint8_t u8() {
    if (n_ == 0) return 0;
    --n_;
    return *p_++;
  }
  std::uint16_t u16() { return static_cast<std::uint16_t>(u8() | (u8() << 8)); }
  std::uint32_t u32() { return static_cast<std::uint32_t>(u16()) | (static_cast<std::uint32_t>(u16()) << 16); }
  std::uint64_t u64() { return static_cast<std::uint64_t>(u32()) | (static_cast<std::uint64_t>(u32()) << 32); }
  bool flag() { return (u8() & 1u) != 0; }
  float f32() {
    const std::uint32_t bits = u32();
    float f;
    std::memcpy(&f, &bits, sizeof f);
    return f;
  }
  // Up to max bytes (fewer when the input ends): *out points into the input.
  std::size_t take(std::size_t max, const std::uint8_t** out) {
    const std::size_t k = max < n_ ? max : n_;
    *out = p_;
    p_ += k;
    n_ -= k;
    return k;
  }
  // The rest of the input.
  std::size_t rest(const std::uint8_t** out) { return take(n_, out); }

 private:
  const std::uint8_t* p_;
  std::size_t n_;
};

// Bit-exact float comparison (NaN payloads included).
inline bool same_bits(float a, float b) { return std::memcmp(&a, &b, sizeof a) == 0; }

}  // namespace fuzz
}  // namespace dc
