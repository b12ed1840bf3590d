// The can-utils log reader (hal/src/can/can_log.cpp): CanLogReader over a whole log and
// parse_can_log_line on each of its lines.
//
// Input: the log text (no prefix: the seeds are candump -l files).
// Invariants:
//   - the reader's counts add up: lines = records + rejected + blank lines, rejected =
//     the sum of its per-error counters, and it returns exactly the records
//     parse_can_log_line accepts on the same lines, in order;
//   - an accepted record: the interface is 1..15 characters without blanks; the frame
//     is an error frame (classic length, id without the error flag) or a frame the CAN
//     layer can carry (ids, lengths, flags as frame_sendable, ESI only on FD); the
//     timestamp is the frame's;
//   - round trip: format_can_log_line() of the record parses back to the same record.
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/can/can_log.hpp"
#include "fuzz_util.hpp"

using namespace dc::hal;
using namespace dc::hal::can;

namespace {

bool same_record(const CanLogRecord& a, const CanLogRecord& b) {
  if (a.timestamp_us != b.timestamp_us || std::strcmp(a.interface, b.interface) != 0) return false;
  const CanFrame &x = a.frame, &y = b.frame;
  if (x.id != y.id || x.len != y.len || x.flags != y.flags || x.timestamp_us != y.timestamp_us) return false;
  return (x.flags & kRemote) != 0 || std::memcmp(x.data, y.data, x.len) == 0;
}

void check_record(const CanLogRecord& r) {
  const std::size_t if_len = std::strlen(r.interface);
  FUZZ_CHECK(if_len >= 1 && if_len <= kLogMaxInterface);
  for (std::size_t i = 0; i < if_len; ++i) FUZZ_CHECK(r.interface[i] != ' ' && r.interface[i] != '\t');
  const CanFrame& f = r.frame;
  FUZZ_CHECK(f.timestamp_us == r.timestamp_us);
  FUZZ_CHECK(r.direction == 0 || r.direction == 'R' || r.direction == 'T');
  if ((f.flags & kErrorFrame) != 0) {
    FUZZ_CHECK(f.flags == kErrorFrame && f.len <= kMaxClassicData && f.id <= kExtendedIdMask);
  } else {
    CanFrame check = f;
    check.flags = static_cast<std::uint8_t>(check.flags & ~kErrorStateIndicator);
    FUZZ_CHECK(frame_sendable(check));
    FUZZ_CHECK((f.flags & kErrorStateIndicator) == 0 || (f.flags & kFd) != 0);
  }
  char line[kLogMaxLine + 1];
  std::size_t n = 0;
  FUZZ_CHECK(format_can_log_line(f, r.timestamp_us, r.interface, line, sizeof line, &n) == CanLogError::kOk);
  FUZZ_CHECK(n >= 2 && line[n - 1] == '\n' && line[n] == '\0');
  CanLogRecord back;
  FUZZ_CHECK(parse_can_log_line(line, n, &back) == CanLogError::kOk);
  CanLogRecord want = r;
  want.direction = 0;  // the writer does not write a direction
  FUZZ_CHECK(same_record(want, back) && back.direction == 0);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const char* text = reinterpret_cast<const char*>(data);
  CanLogReader reader(text, size);
  // The same lines, split here, through parse_can_log_line.
  std::size_t pos = 0;
  std::uint32_t lines = 0, blank = 0, good = 0, bad = 0;
  CanLogRecord r;
  for (;;) {
    CanLogRecord expected;
    bool have_expected = false;
    while (pos < size && !have_expected) {
      std::size_t end = pos;
      while (end < size && text[end] != '\n') ++end;
      ++lines;
      const CanLogError e = parse_can_log_line(text + pos, end - pos, &expected);
      pos = end < size ? end + 1 : end;
      if (e == CanLogError::kOk) {
        have_expected = true;
        ++good;
      } else if (e == CanLogError::kEmpty) {
        ++blank;
      } else {
        FUZZ_CHECK(static_cast<int>(e) < kCanLogErrorCount && e != CanLogError::kBufferTooSmall &&
                   e != CanLogError::kBadFrame);
        ++bad;
      }
    }
    const bool got = reader.next(&r);
    FUZZ_CHECK(got == have_expected);
    if (!got) break;
    FUZZ_CHECK(same_record(r, expected) && r.direction == expected.direction);
    check_record(r);
  }
  FUZZ_CHECK(reader.lines() == lines && reader.records() == good && reader.rejected() == bad);
  FUZZ_CHECK(reader.lines() == reader.records() + reader.rejected() + blank);
  std::uint32_t sum = 0;
  for (int i = 0; i < kCanLogErrorCount; ++i) sum += reader.error_count(static_cast<CanLogError>(i));
  FUZZ_CHECK(sum == reader.rejected());
  return 0;
}
