// Replaying a can-utils log (can_log.hpp) onto a CanBus at the recorded timing, as
// can-utils' canplayer does: the log's first record maps to the start (the first poll()),
// every later record is due at start + (t - t_first) / speed. The caller owns the time:
// poll(now_us) sends every record due by now_us and returns when the next one is not yet
// due; next_due_us() says when that is (sleep, or wait in bus.receive(), until then).
//
// What is not sent: records of another interface or direction (skipped), error frames
// (reports of a controller, not bus data: skipped_error_frames), frames the bus refuses
// (send_failures, last_send_status; the replay goes on). ESI is a receiver's indicator and
// is cleared before sending. Malformed lines are skipped by the reader (rejected_lines).
// No heap, no exceptions, no OS header.
#pragma once

#include <cstdint>

#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/can/can_log.hpp"
#include "dreamchunk/hal/status.hpp"

namespace dc {
namespace hal {
namespace can {

struct CanPlayerConfig {
  double speed = 1.0;           // > 0: 2 plays twice as fast, 0.5 at half speed
  bool fast = false;            // as fast as possible: every record is due at once (speed ignored)
  const char* interface = "";   // only records of this interface; "" (or nullptr): every record
  char direction = 0;           // 'T' / 'R': only records marked so (candump -l -x, RecordingConfig::mark_direction); 0: all
  std::uint32_t loops = 1;      // passes over the log; 0 = until stopped. Pass k+1 starts where pass k's last record was due.
  std::uint32_t max_sends_per_poll = 0;  // 0: no limit; else poll() returns after this many sends (to read replies between)
};

struct CanPlayerCounters {
  std::uint32_t records = 0;               // good records read (over every pass)
  std::uint32_t sent = 0;                  // frames the bus took
  std::uint32_t skipped = 0;               // another interface or direction
  std::uint32_t skipped_error_frames = 0;  // error frames: not sendable
  std::uint32_t send_failures = 0;         // the bus refused the frame (last_send_status)
  Status last_send_status = Status::kOk;
  std::uint64_t max_lateness_us = 0;       // the latest send after its due time (0 in fast mode)
  std::uint64_t total_lateness_us = 0;     // sum over sent frames (mean = total / sent)
  std::uint32_t rejected_lines = 0;        // malformed lines of the log (one pass)
  std::uint32_t passes = 0;                // completed passes over the log
};

class CanLogPlayer {
 public:
  // The reader is copied as it stands (a fresh reader: the whole log); loops rewind to
  // that copy. The log text must outlive the player.
  CanLogPlayer(CanBus& bus, const CanLogReader& reader, const CanPlayerConfig& config = CanPlayerConfig{});

  // kBadArgument for a speed that is not > 0 (unless fast) or a direction other than 0 /
  // 'T' / 'R'; poll() then plays nothing.
  Status config_status() const { return config_status_; }
  // The first call starts the replay at now_us. Sends every record due at now_us (at most
  // max_sends_per_poll); true while records remain, false when the replay is over.
  bool poll(std::uint64_t now_us);
  // When the next record is due (after poll() returned true); <= now in fast mode or when
  // max_sends_per_poll cut the poll short.
  std::uint64_t next_due_us() const { return pending_due_us_; }
  bool started() const { return started_; }
  bool done() const { return done_; }
  std::uint64_t start_us() const { return start_us_; }
  const CanPlayerCounters& counters() const { return counters_; }
  // The current pass over the log (its error counts by CanLogError).
  const CanLogReader& reader() const { return reader_; }

 private:
  bool load_next();  // the next record into pending_; false at the end of the replay
  bool selected(const CanLogRecord& r) const;
  void play(const CanLogRecord& r, std::uint64_t now_us);

  CanBus& bus_;
  const CanLogReader initial_;
  CanLogReader reader_;
  CanPlayerConfig config_;
  Status config_status_ = Status::kOk;
  bool started_ = false, done_ = false, has_pending_ = false, have_first_ = false;
  std::uint64_t start_us_ = 0, pass_start_us_ = 0, first_log_us_ = 0;
  std::uint64_t pending_due_us_ = 0, last_due_us_ = 0;
  std::uint32_t pass_records_ = 0;
  CanLogRecord pending_;
  CanPlayerCounters counters_;
};

}  // namespace can
}  // namespace hal
}  // namespace dc
