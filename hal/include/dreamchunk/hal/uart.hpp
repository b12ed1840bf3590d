// A byte stream to a half-duplex servo bus: what a board implements (a UART with DMA on
// a microcontroller, termios on Linux: hal/posix_serial.hpp) for the Feetech driver.
#pragma once

#include <cstddef>
#include <cstdint>

#include "dreamchunk/hal/status.hpp"

namespace dc {
namespace hal {

class Uart {
 public:
  // Queues all n bytes for transmission (returns once they are accepted by the driver,
  // not necessarily on the wire). kIoError on failure.
  virtual Status write(const std::uint8_t* data, std::size_t n) = 0;
  // Waits up to timeout_us for at least one byte, then returns what is available (at
  // most capacity) in *received: kOk (received >= 1), kTimeout (received = 0), kIoError.
  virtual Status read(std::uint8_t* data, std::size_t capacity, std::uint32_t timeout_us, std::size_t* received) = 0;
  // Discards received bytes not yet read (stale replies of an earlier transaction).
  virtual void flush_input() = 0;
  virtual Status set_baud(std::uint32_t baud) = 0;
  virtual std::uint32_t baud() const = 0;

 protected:
  ~Uart() = default;
};

}  // namespace hal
}  // namespace dc
