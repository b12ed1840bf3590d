#include "dreamchunk/hal/status.hpp"

namespace dc {
namespace hal {

const char* status_name(Status s) {
  switch (s) {
    case Status::kOk: return "ok";
    case Status::kTimeout: return "timeout";
    case Status::kBadChecksum: return "bad_checksum";
    case Status::kBadReply: return "bad_reply";
    case Status::kDeviceFault: return "device_fault";
    case Status::kOutOfRange: return "out_of_range";
    case Status::kNotReady: return "not_ready";
    case Status::kBufferTooSmall: return "buffer_too_small";
    case Status::kBadArgument: return "bad_argument";
    case Status::kIoError: return "io_error";
  }
  return "unknown_status";
}

}  // namespace hal
}  // namespace dc
