#include "can_emu/can_serve.hpp"

#include <errno.h>
#include <poll.h>
#include <time.h>
#include <unistd.h>

#include <vector>

#include "dreamchunk/hal/can/can_error.hpp"

namespace dc {
namespace sim {

namespace can = hal::can;

std::uint64_t can_emu_monotonic_us() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::uint64_t>(ts.tv_sec) * 1000000u + static_cast<std::uint64_t>(ts.tv_nsec) / 1000u;
}

can::CanFrame bus_event_frame(BusEvent e) {
  can::CanErrorEvent ev;
  if (e == BusEvent::kBusOffStart) {
    ev.set(can::CanErrorFlag::kBusOff);
    ev.has_error_counters = true;
    ev.tx_error_counter = 255;
  } else {
    ev.set(can::CanErrorFlag::kRestarted);
    ev.set(can::CanErrorFlag::kBackToActive);
    ev.has_error_counters = true;
  }
  can::CanFrame f;
  can::encode_error_frame(ev, &f);
  return f;
}

namespace {

bool stopping(const CanServeHooks& hooks) {
  return (hooks.stop != nullptr && hooks.stop->load()) || (hooks.done && hooks.done());
}

void poll_extra(const CanServeHooks& hooks) {
  if (hooks.extra_fd < 0 || !hooks.on_extra) return;
  pollfd p{hooks.extra_fd, POLLIN, 0};
  if (poll(&p, 1, 0) > 0 && (p.revents & POLLIN) != 0) hooks.on_extra();
}


bool write_all(int fd, const char* data, std::size_t n) {
  std::size_t off = 0;
  int spins = 0;
  while (off < n) {
    const ssize_t w = ::write(fd, data + off, n - off);
    if (w > 0) {
      off += static_cast<std::size_t>(w);
    } else if (w < 0 && (errno == EAGAIN || errno == EINTR)) {
      if (++spins > 10000) return false;
      pollfd p{fd, POLLOUT, 0};
      poll(&p, 1, 1);
    } else {
      return false;
    }
  }
  return true;
}

}  // namespace

void serve_can_frames(CanEmulator& emu, hal::posix::SocketCanBus& bus, const CanServeHooks& hooks,
                      CanTransportCounters* c) {
  std::vector<can::CanFrame> replies;
  replies.reserve(16);
  while (!stopping(hooks)) {
    emu.advance_to(can_emu_monotonic_us());
    for (BusEvent e = emu.take_bus_event(); e != BusEvent::kNone; e = emu.take_bus_event()) {
      const can::CanFrame f = bus_event_frame(e);
      if (bus.kernel_socket()) {
        ++c->error_frames_unsent;
      } else if (bus.inject(f) == hal::Status::kOk) {
        ++c->error_frames_sent;
      } else {
        ++c->send_errors;
      }
    }
    poll_extra(hooks);
    can::CanFrame f;
    const hal::Status s = bus.receive(&f, 1000);
    if (s == hal::Status::kTimeout) continue;
    if (s != hal::Status::kOk) {
      ++c->receive_errors;
      if (!bus.is_open()) return;
      continue;
    }
    ++c->frames_in;
    replies.clear();
    emu.on_host_frame(f, can_emu_monotonic_us(), &replies);
    for (const can::CanFrame& r : replies) {
      if (bus.send(r) == hal::Status::kOk) {
        ++c->frames_out;
      } else {
        ++c->send_errors;
      }
    }
  }
}

void serve_can_slcan(CanEmulator& emu, int fd, const CanServeHooks& hooks, CanTransportCounters* c,
                     can::SlcanDevice* device) {
  std::vector<can::CanFrame> replies;
  replies.reserve(16);
  std::uint8_t buf[512];
  char line[can::kSlcanMaxLine + 2];
  while (!stopping(hooks)) {
    emu.advance_to(can_emu_monotonic_us());
    for (BusEvent e = emu.take_bus_event(); e != BusEvent::kNone; e = emu.take_bus_event()) {
      if (e == BusEvent::kBusOffStart) {
        device->raise_status(can::kSlcanStatusErrorPassive | can::kSlcanStatusBusError);
        ++c->slcan_status_raised;
      }
    }
    pollfd fds[2] = {{fd, POLLIN, 0}, {hooks.extra_fd, POLLIN, 0}};
    const int k = poll(fds, hooks.extra_fd >= 0 ? 2 : 1, 1);
    if (k > 0 && hooks.extra_fd >= 0 && (fds[1].revents & POLLIN) != 0 && hooks.on_extra) hooks.on_extra();
    if (k <= 0) continue;
    if ((fds[0].revents & POLLIN) == 0) {
      if ((fds[0].revents & (POLLHUP | POLLERR)) != 0) {
        const timespec idle{0, 1000000};
        nanosleep(&idle, nullptr);
      }
      continue;
    }
    const ssize_t r = ::read(fd, buf, sizeof buf);
    if (r <= 0) continue;
    for (ssize_t i = 0; i < r; ++i) {
      can::SlcanDeviceOutput out;
      if (!device->push(buf[i], &out)) continue;
      const char* reply = out.reply;
      std::size_t reply_len = out.reply_len;
      replies.clear();
      if (out.has_frame) {
        ++c->frames_in;
        const bool refused = emu.bus_off();
        emu.on_host_frame(out.frame, can_emu_monotonic_us(), &replies);
        if (refused) {
          // The adapter cannot transmit while its controller is off the bus.
          static const char kBel[1] = {static_cast<char>(can::kSlcanError)};
          reply = kBel;
          reply_len = 1;
          ++c->slcan_refused;
        }
      }
      if (reply_len > 0 && !write_all(fd, reply, reply_len)) ++c->write_errors;
      for (const can::CanFrame& f : replies) {
        std::size_t n = 0;
        const can::SlcanError e =
            device->encode_received(f, can_emu_monotonic_us() / 1000u, line, sizeof line, &n);
        if (e != can::SlcanError::kOk) {
          ++c->slcan_encode_errors;
          continue;
        }
        if (n > 0 && write_all(fd, line, n)) {
          ++c->frames_out;
        } else if (n > 0) {
          ++c->write_errors;
        }
      }
    }
  }
}

}  // namespace sim
}  // namespace dc
