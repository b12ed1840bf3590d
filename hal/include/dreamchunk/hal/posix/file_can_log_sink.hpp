// A can::CanLogSink writing a can-utils log file (what `candump -l` writes, log2asc and
// canplayer read) through stdio, and the realtime-minus-monotonic clock offset that puts
// wall-clock times into a log recorded on MonotonicClock (can_recorder.hpp).
// Built on Linux only (dc_hal_posix). No heap of ours (stdio's buffer), no exceptions.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>

#include "dreamchunk/hal/can/can_recorder.hpp"
#include "dreamchunk/hal/status.hpp"

namespace dc {
namespace hal {
namespace posix {

class FileCanLogSink final : public can::CanLogSink {
 public:
  FileCanLogSink() = default;
  ~FileCanLogSink();  // flushes and closes
  FileCanLogSink(const FileCanLogSink&) = delete;
  FileCanLogSink& operator=(const FileCanLogSink&) = delete;

  // Creates or truncates path for writing (closing a file already open). kBadArgument for
  // a null or empty path, kIoError when it cannot be opened (last_errno()).
  Status open(const char* path);
  // False when not open or the write failed (last_errno()); a partial line is not retried.
  bool write(const char* line, std::size_t n) override;
  // Hands stdio's buffer to the kernel: kNotReady when not open, kIoError on failure.
  Status flush();
  // Flushes and closes: kIoError when either failed (a full disk shows here), kOk when
  // nothing was open.
  Status close();
  bool is_open() const { return file_ != nullptr; }
  std::uint64_t lines_written() const { return lines_; }
  std::uint64_t bytes_written() const { return bytes_; }
  std::uint32_t write_failures() const { return write_failures_; }
  int last_errno() const { return last_errno_; }

 private:
  std::FILE* file_ = nullptr;
  std::uint64_t lines_ = 0, bytes_ = 0;
  std::uint32_t write_failures_ = 0;
  int last_errno_ = 0;
};

// CLOCK_REALTIME - CLOCK_MONOTONIC in microseconds, read back to back (the smallest of
// three tries' windows): RecordingConfig::epoch_offset_us for a recorder on MonotonicClock.
std::int64_t realtime_offset_us();

}  // namespace posix
}  // namespace hal
}  // namespace dc
