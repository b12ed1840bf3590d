// Recording a CAN bus in can-utils' log format (can_log.hpp), what `candump -l` writes:
// RecordingCanBus is a CanBus over another CanBus that forwards every call and writes each
// frame successfully sent and each frame received (data and error frames) as one log line
// to a CanLogSink (a file on Linux: posix/file_can_log_sink.hpp; a RAM ring or a UART on a
// board). Recording never blocks or fails the bus: a line the sink refuses is counted
// (sink_failures) and the frame still goes through.
//
// Timestamps are clock.now_us() + epoch_offset_us: with MonotonicClock on Linux pass the
// realtime-minus-monotonic offset (posix::realtime_offset_us()) and the log has wall-clock
// times as candump writes them. No heap, no exceptions, no OS header.
#pragma once

#include <cstddef>
#include <cstdint>

#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/can/can_log.hpp"
#include "dreamchunk/hal/clock.hpp"
#include "dreamchunk/hal/status.hpp"

namespace dc {
namespace hal {
namespace can {

// Where log lines go. write() gets one complete line, '\n' included (n counts it); false:
// the line was not taken (full, closed, I/O error).
class CanLogSink {
 public:
  virtual bool write(const char* line, std::size_t n) = 0;

 protected:
  ~CanLogSink() = default;
};

struct RecordingConfig {
  const char* interface = "can0";  // the log's interface name (1..15 characters, copied)
  std::int64_t epoch_offset_us = 0;  // added to clock.now_us() (Linux: realtime_offset_us())
  // Received frames: log the back end's receive time (CanFrame::timestamp_us, when
  // non-zero) instead of clock.now_us(). Only when that time is on `clock`'s time base
  // (SocketCanBus and SlcanBus stamp on MonotonicClock).
  bool frame_timestamps = false;
  // Append " T" (sent) / " R" (received) to each line, as `candump -l -x` does; log2asc
  // turns them into Tx / Rx, parse_can_log_line reads them (CanLogRecord::direction) and
  // CanLogPlayer can replay one direction. Off: exactly the `candump -l` line.
  bool mark_direction = false;
};

struct RecordingCounters {
  std::uint32_t frames_logged = 0;    // lines the sink took
  std::uint32_t sent_logged = 0;      // of which sent frames
  std::uint32_t received_logged = 0;  // of which received frames (data and error)
  std::uint32_t sink_failures = 0;    // the sink returned false (the frame went through)
  std::uint32_t format_failures = 0;  // the frame or the interface name cannot be written
  CanLogError last_format_error = CanLogError::kOk;
};

class RecordingCanBus final : public CanBus {
 public:
  RecordingCanBus(CanBus& inner, CanLogSink& sink, const Clock& clock, const RecordingConfig& config = RecordingConfig{});
  RecordingCanBus(const RecordingCanBus&) = delete;
  RecordingCanBus& operator=(const RecordingCanBus&) = delete;

  // Forwarded; a frame is logged when the inner bus returns kOk.
  Status send(const CanFrame& frame) override;
  Status receive(CanFrame* frame, std::uint32_t timeout_us) override;
  Status set_filters(const CanFilter* filters, int n) override { return inner_.set_filters(filters, n); }
  bool fd() const override { return inner_.fd(); }
  const char* name() const override { return inner_.name(); }

  // Pause / resume recording (the bus keeps working).
  void set_recording(bool on) { recording_ = on; }
  bool recording() const { return recording_; }
  // False when the configured interface name is empty or longer than 15 characters:
  // nothing is logged then (each frame is a format failure).
  bool interface_valid() const { return interface_valid_; }
  const char* interface() const { return interface_; }
  const RecordingCounters& counters() const { return counters_; }
  std::uint32_t frames_logged() const { return counters_.frames_logged; }
  std::uint32_t sink_failures() const { return counters_.sink_failures; }
  CanBus& inner() { return inner_; }

 private:
  void log(const CanFrame& frame, std::uint64_t clock_us, char direction);

  CanBus& inner_;
  CanLogSink& sink_;
  const Clock& clock_;
  std::int64_t epoch_offset_us_;
  bool frame_timestamps_;
  bool mark_direction_;
  bool recording_ = true;
  bool interface_valid_ = false;
  char interface_[kLogMaxInterface + 1] = {};
  RecordingCounters counters_;
};

}  // namespace can
}  // namespace hal
}  // namespace dc
