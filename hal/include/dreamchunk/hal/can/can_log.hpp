// Recording and replay in can-utils' log format (what `candump -l` writes, `canplayer`
// replays and `log2asc` converts), one frame per line:
//   (1700000000.123456) can0 123#DEADBEEF        standard id: 3 hex digits
//   (1700000000.123456) can0 12345678#0102       extended id: 8 hex digits
//   (1700000000.123456) can0 123#R   123#R3      remote frame, optional length digit
//   (1700000000.123456) can0 123##1DEADBEEF      CAN FD: the digit after ## is the FD
//                                                flags nibble (1 = BRS, 2 = ESI)
//   (1700000000.123456) can0 20000080#0000000000000000   error frame: CAN_ERR_FLAG in the id
// Timestamps are seconds.microseconds (exactly 6 digits). The parser also accepts what
// can-utils' own writers add: '.' between data bytes, a "_D" raw-DLC suffix on 8-byte
// classic frames (ignored), and a trailing " R" / " T" direction (asc2log writes it).
// No heap, no exceptions; the caller owns every buffer.
#pragma once

#include <cstddef>
#include <cstdint>

#include "dreamchunk/hal/can/can_bus.hpp"

namespace dc {
namespace hal {
namespace can {

constexpr std::uint32_t kLogErrorFlag = 0x20000000u;  // CAN_ERR_FLAG: marks an error frame's id
constexpr std::size_t kLogMaxInterface = 15;          // IFNAMSIZ - 1
// "(" 20 "." 6 ") " ifname " " 8 "##" 1 128 "\n" and a NUL.
constexpr std::size_t kLogMaxLine = 1 + 20 + 1 + 6 + 2 + kLogMaxInterface + 1 + 8 + 3 + 128 + 1 + 1;

enum class CanLogError : std::uint8_t {
  kOk = 0,
  kEmpty,            // an empty or blank line (readers skip these)
  kNoTimestamp,      // no "(" at the start, or no ")"
  kBadTimestamp,     // not digits "." 6 digits, or too large
  kNoInterface,      // nothing between the timestamp and the frame
  kBadInterface,     // longer than 15 characters, or a control character in it
  kNoFrame,          // the line ends after the interface
  kBadId,            // not 3 or 8 hex digits before '#'
  kIdOutOfRange,     // an extended id above 0x1FFFFFFF (without the error flag)
  kNoSeparator,      // no '#' after the id
  kBadHex,           // a non-hex character in the data or the FD flags
  kOddHexDigits,     // a data byte with one digit
  kTooMuchData,      // more than 8 (classic) or 64 (FD) bytes
  kBadFdLength,      // an FD payload length no FD frame has (e.g. 13 bytes)
  kBadRemote,        // a remote frame with a length digit above 8, an FD or error remote
  kBadDlcSuffix,     // "_x" not a hex digit 9..F after exactly 8 data bytes
  kTrailingGarbage,  // anything after the frame but a direction token and whitespace
  kBufferTooSmall,   // writer: the caller's buffer
  kBadFrame,         // writer: the frame cannot be written (id, length, flags)
};
constexpr int kCanLogErrorCount = 19;
const char* can_log_error_name(CanLogError e);

struct CanLogRecord {
  std::uint64_t timestamp_us = 0;  // the log's (wall clock) time; also frame.timestamp_us
  char interface[kLogMaxInterface + 1] = {};
  CanFrame frame;
  char direction = 0;  // 'R' / 'T' when the line said so, else 0
};

// One line, '\n' included (and a NUL after it, not counted in *n).
CanLogError format_can_log_line(const CanFrame& frame, std::uint64_t timestamp_us, const char* interface, char* out,
                                std::size_t capacity, std::size_t* n);
// One line, without or with its '\n' / "\r\n".
CanLogError parse_can_log_line(const char* line, std::size_t n, CanLogRecord* record);

// Replays a log held in memory line by line; malformed lines are counted by error and
// skipped, blank lines skipped.
class CanLogReader {
 public:
  CanLogReader(const char* text, std::size_t n) : text_(text), n_(n) {}
  // The next good record: true, or false at the end of the text.
  bool next(CanLogRecord* record);
  std::uint32_t lines() const { return lines_; }
  std::uint32_t records() const { return records_; }
  std::uint32_t rejected() const { return rejected_; }
  std::uint32_t error_count(CanLogError e) const { return errors_[static_cast<int>(e)]; }
  // The line number (1-based) and error of the last rejected line, for the log.
  std::uint32_t last_rejected_line() const { return last_rejected_line_; }
  CanLogError last_error() const { return last_error_; }

 private:
  const char* text_;
  std::size_t n_;
  std::size_t pos_ = 0;
  std::uint32_t lines_ = 0, records_ = 0, rejected_ = 0, last_rejected_line_ = 0;
  CanLogError last_error_ = CanLogError::kOk;
  std::uint32_t errors_[kCanLogErrorCount] = {};
};

}  // namespace can
}  // namespace hal
}  // namespace dc
