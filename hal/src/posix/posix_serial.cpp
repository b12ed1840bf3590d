// termios2 (asm/termbits.h) carries an arbitrary baud in c_ispeed/c_ospeed with BOTHER;
// it cannot be mixed with <termios.h> in one translation unit, so raw mode is set by
// hand on its flags (what cfmakeraw does).
#include "dreamchunk/hal/posix/posix_serial.hpp"

#include <asm/termbits.h>
#include <errno.h>
#include <fcntl.h>
#include <linux/serial.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <time.h>
#include <unistd.h>

namespace dc {
namespace hal {
namespace posix {

PosixSerial::~PosixSerial() { close(); }

void PosixSerial::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

Status PosixSerial::open(const char* path, std::uint32_t baud) {
  close();
  fd_ = ::open(path, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd_ < 0) {
    last_errno_ = errno;
    return Status::kIoError;
  }
  const Status s = set_baud(baud);
  if (s != Status::kOk) {
    close();
    return s;
  }
  serial_struct ss{};
  low_latency_ = false;
  if (ioctl(fd_, TIOCGSERIAL, &ss) == 0) {
    ss.flags |= ASYNC_LOW_LATENCY;
    low_latency_ = ioctl(fd_, TIOCSSERIAL, &ss) == 0;
  }
  flush_input();
  return Status::kOk;
}

Status PosixSerial::set_baud(std::uint32_t baud) {
  if (fd_ < 0) return Status::kNotReady;
  if (baud == 0) return Status::kBadArgument;
  termios2 t{};
  if (ioctl(fd_, TCGETS2, &t) != 0) {
    last_errno_ = errno;
    return Status::kIoError;
  }
  t.c_iflag &= ~static_cast<tcflag_t>(IGNBRK | BRKINT | PARMRK | ISTRIP | INLCR | IGNCR | ICRNL | IXON | IXOFF | IXANY);
  t.c_oflag &= ~static_cast<tcflag_t>(OPOST);
  t.c_lflag &= ~static_cast<tcflag_t>(ECHO | ECHONL | ICANON | ISIG | IEXTEN);
  t.c_cflag &= ~static_cast<tcflag_t>(CSIZE | PARENB | CSTOPB | CRTSCTS | CBAUD | (CBAUD << IBSHIFT));
  t.c_cflag |= static_cast<tcflag_t>(CS8 | CREAD | CLOCAL | BOTHER | (BOTHER << IBSHIFT));
  t.c_ispeed = baud;
  t.c_ospeed = baud;
  t.c_cc[VMIN] = 0;
  t.c_cc[VTIME] = 0;
  if (ioctl(fd_, TCSETS2, &t) != 0) {
    last_errno_ = errno;
    return Status::kIoError;
  }
  baud_ = baud;
  return Status::kOk;
}

Status PosixSerial::write(const std::uint8_t* data, std::size_t n) {
  if (fd_ < 0) return Status::kNotReady;
  std::size_t done = 0;
  while (done < n) {
    const ssize_t w = ::write(fd_, data + done, n - done);
    if (w > 0) {
      done += static_cast<std::size_t>(w);
      continue;
    }
    if (w < 0 && errno == EINTR) continue;
    if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      pollfd p{fd_, POLLOUT, 0};
      const timespec ts{0, 100 * 1000 * 1000};
      if (ppoll(&p, 1, &ts, nullptr) <= 0) {
        last_errno_ = errno;
        return Status::kIoError;
      }
      continue;
    }
    last_errno_ = errno;
    return Status::kIoError;
  }
  return Status::kOk;
}

Status PosixSerial::read(std::uint8_t* data, std::size_t capacity, std::uint32_t timeout_us, std::size_t* received) {
  *received = 0;
  if (fd_ < 0) return Status::kNotReady;
  for (;;) {
    const ssize_t r = ::read(fd_, data, capacity);
    if (r > 0) {
      *received = static_cast<std::size_t>(r);
      return Status::kOk;
    }
    if (r < 0 && errno == EINTR) continue;
    if (r < 0 && errno != EAGAIN && errno != EWOULDBLOCK) {
      last_errno_ = errno;
      return Status::kIoError;
    }
    if (r == 0 && timeout_us == 0) return Status::kTimeout;
    if (timeout_us == 0) return Status::kTimeout;
    pollfd p{fd_, POLLIN, 0};
    const timespec ts{static_cast<time_t>(timeout_us / 1000000u), static_cast<long>(timeout_us % 1000000u) * 1000L};
    const int k = ppoll(&p, 1, &ts, nullptr);
    if (k == 0) return Status::kTimeout;
    if (k < 0) {
      if (errno == EINTR) return Status::kTimeout;
      last_errno_ = errno;
      return Status::kIoError;
    }
    if ((p.revents & (POLLERR | POLLNVAL)) != 0 || ((p.revents & POLLHUP) != 0 && (p.revents & POLLIN) == 0)) {
      last_errno_ = EIO;
      return Status::kIoError;  // the other end closed (the emulator exited, the adapter was unplugged)
    }
    timeout_us = 0;  // one wait per call: data is there now, or the caller re-checks its deadline
    const ssize_t r2 = ::read(fd_, data, capacity);
    if (r2 > 0) {
      *received = static_cast<std::size_t>(r2);
      return Status::kOk;
    }
    return Status::kTimeout;
  }
}

void PosixSerial::flush_input() {
  if (fd_ >= 0) ioctl(fd_, TCFLSH, TCIFLUSH);
}

std::uint64_t MonotonicClock::now_us() const {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::uint64_t>(ts.tv_sec) * 1000000u + static_cast<std::uint64_t>(ts.tv_nsec) / 1000u;
}

}  // namespace posix
}  // namespace hal
}  // namespace dc
