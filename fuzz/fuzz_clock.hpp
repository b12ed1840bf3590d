// A hal::Clock that a libFuzzer target advances by hand: the bus and adapter timeouts of
// the Feetech and slcan targets pass on it instead of on the wall clock (docs/fuzzing.md).
// Apart from fuzz_util.hpp because only the targets that link dc_hal may include HAL headers.
#pragma once

#include <cstdint>

#include "dreamchunk/hal/clock.hpp"

namespace dc {
namespace fuzz {

class FakeClock final : public hal::Clock {
 public:
  std::uint64_t now_us() const override { return now_; }
  void advance(std::uint64_t us) { now_ += us; }

 private:
  std::uint64_t now_ = 1000;
};

}  // namespace fuzz
}  // namespace dc
