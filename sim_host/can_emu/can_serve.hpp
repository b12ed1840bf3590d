// The transports of `dreamchunk can-emu` (docs/can-emu.md): the emulator is the bus's
// other end on
//   - a frame transport: a hal::posix::SocketCanBus, either a raw CAN socket on an
//     interface (SocketCAN, where the kernel has AF_CAN) or one end of a
//     socketpair(AF_UNIX, SOCK_SEQPACKET) carrying kernel can_frame bytes (tests);
//     a bus-off burst is an error frame from "the controller" at its start (bus_off,
//     tx counter 255) and one at its end (restarted, back to error active) - injected on
//     the socketpair; a kernel socket cannot carry injected error frames (counted);
//   - slcan on a file descriptor (a pty master): the emulator is the USB-CAN adapter
//     (hal::can::SlcanDevice); a bus-off burst raises the status flags (error passive +
//     bus error: LAWICEL has no bus-off flag) reported by the next F, and every frame the
//     host sends during it is refused with BEL.
// Single-threaded loops; they end when *stop or done() is true.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>

#include "can_emu/can_emulator.hpp"
#include "dreamchunk/hal/can/slcan.hpp"
#include "dreamchunk/hal/posix/socketcan.hpp"

namespace dc {
namespace sim {

struct CanServeHooks {
  const std::atomic<bool>* stop = nullptr;
  std::function<bool()> done;      // true: serving ends
  int extra_fd = -1;               // polled beside the bus (the sensor channel)
  std::function<void()> on_extra;  // extra_fd is readable
};

struct CanTransportCounters {
  std::uint64_t frames_in = 0;           // frames from the host
  std::uint64_t frames_out = 0;          // frames written to the host
  std::uint64_t send_errors = 0;
  std::uint64_t error_frames_sent = 0;   // injected error frames (frame transport)
  std::uint64_t error_frames_unsent = 0; // bus events a kernel socket could not carry
  std::uint64_t receive_errors = 0;
  std::uint64_t slcan_refused = 0;       // frames answered with BEL during a bus-off burst
  std::uint64_t slcan_status_raised = 0;
  std::uint64_t slcan_encode_errors = 0;
  std::uint64_t write_errors = 0;
};

std::uint64_t can_emu_monotonic_us();
// The error frame a frame transport sends for a bus event (bus-off: tx error counter 255;
// the end: restarted, back to error active), as hal decodes it (decode_error_frame).
hal::can::CanFrame bus_event_frame(BusEvent e);

void serve_can_frames(CanEmulator& emu, hal::posix::SocketCanBus& bus, const CanServeHooks& hooks,
                      CanTransportCounters* counters);
void serve_can_slcan(CanEmulator& emu, int fd, const CanServeHooks& hooks, CanTransportCounters* counters,
                     hal::can::SlcanDevice* device);

}  // namespace sim
}  // namespace dc
