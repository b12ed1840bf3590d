#include "dreamchunk/hal/posix/file_can_log_sink.hpp"

#include <errno.h>
#include <time.h>

namespace dc {
namespace hal {
namespace posix {

namespace {

std::int64_t read_us(clockid_t id) {
  timespec ts{};
  clock_gettime(id, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000 + static_cast<std::int64_t>(ts.tv_nsec) / 1000;
}

}  // namespace

FileCanLogSink::~FileCanLogSink() { close(); }

Status FileCanLogSink::open(const char* path) {
  close();
  if (path == nullptr || path[0] == '\0') return Status::kBadArgument;
  file_ = std::fopen(path, "w");
  if (file_ == nullptr) {
    last_errno_ = errno;
    return Status::kIoError;
  }
  lines_ = bytes_ = 0;
  write_failures_ = 0;
  return Status::kOk;
}

bool FileCanLogSink::write(const char* line, std::size_t n) {
  if (file_ == nullptr) {
    ++write_failures_;
    return false;
  }
  if (std::fwrite(line, 1, n, file_) != n) {
    last_errno_ = errno;
    ++write_failures_;
    return false;
  }
  ++lines_;
  bytes_ += n;
  return true;
}

Status FileCanLogSink::flush() {
  if (file_ == nullptr) return Status::kNotReady;
  if (std::fflush(file_) != 0) {
    last_errno_ = errno;
    return Status::kIoError;
  }
  return Status::kOk;
}

Status FileCanLogSink::close() {
  if (file_ == nullptr) return Status::kOk;
  bool ok = std::fflush(file_) == 0;
  if (!ok) last_errno_ = errno;
  if (std::fclose(file_) != 0 && ok) {
    ok = false;
    last_errno_ = errno;
  }
  file_ = nullptr;
  return ok ? Status::kOk : Status::kIoError;
}

std::int64_t realtime_offset_us() {
  std::int64_t best = 0, best_window = -1;
  for (int i = 0; i < 3; ++i) {
    const std::int64_t m0 = read_us(CLOCK_MONOTONIC);
    const std::int64_t r = read_us(CLOCK_REALTIME);
    const std::int64_t m1 = read_us(CLOCK_MONOTONIC);
    const std::int64_t window = m1 - m0;
    if (best_window < 0 || window < best_window) {
      best_window = window;
      best = r - (m0 + window / 2);
    }
  }
  return best;
}

}  // namespace posix
}  // namespace hal
}  // namespace dc
