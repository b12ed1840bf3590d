// HAL results: values with names, like the core's dc::Error (no exceptions).
#pragma once

#include <cstdint>

namespace dc {
namespace hal {

enum class Status : std::uint8_t {
  kOk = 0,
  kTimeout,        // no (complete) reply in the time the bus allows
  kBadChecksum,    // a reply arrived but failed its checksum
  kBadReply,       // malformed or from the wrong device
  kDeviceFault,    // the device reported an error (overload, overheat, ...)
  kOutOfRange,     // a command outside the calibrated range was refused or clamped
  kNotReady,       // not initialised / disconnected
  kBufferTooSmall, // a caller-provided buffer cannot hold the packet or the data
  kBadArgument,    // an argument outside what the protocol can express (id, length, count)
  kIoError,        // the serial port failed (open, configure, read or write)
};

const char* status_name(Status s);

}  // namespace hal
}  // namespace dc
