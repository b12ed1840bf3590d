// POSIX serial back end of hal::Uart for Linux boards (and the emulator's pty): raw
// 8N1, any baud rate through termios2/BOTHER (1 Mbps for the STS bus), VMIN = VTIME = 0
// with ppoll for microsecond read timeouts, and ASYNC_LOW_LATENCY where the driver
// supports it (USB-serial adapters otherwise batch replies for up to 16 ms).
// Built on Linux only (hal/CMakeLists.txt).
#pragma once

#include <cstdint>

#include "dreamchunk/hal/clock.hpp"
#include "dreamchunk/hal/uart.hpp"

namespace dc {
namespace hal {
namespace posix {

class PosixSerial final : public Uart {
 public:
  PosixSerial() = default;
  ~PosixSerial();
  PosixSerial(const PosixSerial&) = delete;
  PosixSerial& operator=(const PosixSerial&) = delete;

  Status open(const char* path, std::uint32_t baud);
  void close();
  bool is_open() const { return fd_ >= 0; }
  // Whether the driver accepted ASYNC_LOW_LATENCY (a pty does not have it).
  bool low_latency() const { return low_latency_; }
  // errno of the last failure, for the log.
  int last_errno() const { return last_errno_; }

  Status write(const std::uint8_t* data, std::size_t n) override;
  Status read(std::uint8_t* data, std::size_t capacity, std::uint32_t timeout_us, std::size_t* received) override;
  void flush_input() override;
  Status set_baud(std::uint32_t baud) override;
  std::uint32_t baud() const override { return baud_; }

 private:
  int fd_ = -1;
  std::uint32_t baud_ = 0;
  bool low_latency_ = false;
  int last_errno_ = 0;
};

// CLOCK_MONOTONIC in microseconds.
class MonotonicClock final : public Clock {
 public:
  std::uint64_t now_us() const override;
};

}  // namespace posix
}  // namespace hal
}  // namespace dc
