// CAN recording and replay in can-utils' log format. Every preset: RecordingCanBus over an
// in-memory bus (every frame kind sent and received comes back from its log line with the
// fake clock's time + the epoch offset; a failing sink never fails the bus), CanLogPlayer
// on tests/data/can/candump_sample.log (an embedded copy, compared with the file on the
// host) at speed 1, 2 and as fast as possible, error frames skipped, the interface and
// direction filters, refused sends, loops, malformed lines, a record -> replay round trip.
// Host only (DC_CAN_RECORD_POSIX): FileCanLogSink writes a log that log2asc accepts, the
// realtime offset, and `dreamchunk can-play` end to end over a pty pair (DC_DREAMCHUNK).
#include <doctest/doctest.h>

#include <cstdint>
#include <cstring>
#include <initializer_list>

#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/can/can_error.hpp"
#include "dreamchunk/hal/can/can_log.hpp"
#include "dreamchunk/hal/can/can_player.hpp"
#include "dreamchunk/hal/can/can_recorder.hpp"
#include "dreamchunk/hal/clock.hpp"

#ifdef DC_CAN_RECORD_POSIX
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdlib.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <string>
#include <thread>

#include "dreamchunk/hal/can/slcan.hpp"
#include "dreamchunk/hal/posix/file_can_log_sink.hpp"
#include "dreamchunk/hal/posix/posix_serial.hpp"
#endif

using namespace dc::hal::can;
using dc::hal::Status;

namespace {

class FakeClock final : public dc::hal::Clock {
 public:
  std::uint64_t now_us() const override { return now; }
  std::uint64_t now = 0;
};

// An in-memory bus: keeps what is sent (with the clock's time), hands out a queue of
// frames to receive, refuses on request.
class MemBus final : public CanBus {
 public:
  static constexpr int kMax = 64;
  explicit MemBus(const FakeClock* clock = nullptr) : clock_(clock) {}

  Status send(const CanFrame& f) override {
    if (refuse_all != Status::kOk) return refuse_all;
    if (refuse_id_set && f.id == refuse_id) return refuse_status;
    if (!frame_sendable(f)) return Status::kBadArgument;
    REQUIRE(sent_count < kMax);
    sent[sent_count] = f;
    sent_at[sent_count] = clock_ != nullptr ? clock_->now_us() : 0;
    ++sent_count;
    return Status::kOk;
  }
  Status receive(CanFrame* f, std::uint32_t timeout_us) override {
    last_timeout_us = timeout_us;
    if (rx_head >= rx_count) return Status::kTimeout;
    *f = rx[rx_head++];
    return Status::kOk;
  }
  Status set_filters(const CanFilter* filters, int n) override {
    filter_calls++;
    last_filter_count = n;
    if (n > 0) last_filter = filters[0];
    return Status::kOk;
  }
  bool fd() const override { return fd_capable; }
  const char* name() const override { return "membus"; }

  void queue(const CanFrame& f) {
    REQUIRE(rx_count < kMax);
    rx[rx_count++] = f;
  }

  CanFrame sent[kMax];
  std::uint64_t sent_at[kMax] = {};
  int sent_count = 0;
  CanFrame rx[kMax];
  int rx_head = 0, rx_count = 0;
  std::uint32_t last_timeout_us = 0;
  int filter_calls = 0, last_filter_count = -1;
  CanFilter last_filter;
  bool fd_capable = true;
  Status refuse_all = Status::kOk;
  bool refuse_id_set = false;
  std::uint32_t refuse_id = 0;
  Status refuse_status = Status::kBufferTooSmall;

 private:
  const FakeClock* clock_;
};

// A sink into a fixed buffer; fails on request or when full.
class MemSink final : public CanLogSink {
 public:
  bool write(const char* line, std::size_t n) override {
    ++calls;
    if (fail || len + n >= sizeof text) return false;
    std::memcpy(text + len, line, n);
    len += n;
    text[len] = '\0';
    ++lines;
    return true;
  }
  char text[8192] = {};
  std::size_t len = 0;
  int lines = 0, calls = 0;
  bool fail = false;
};

CanFrame data_frame(std::uint32_t id, std::uint8_t flags, std::uint8_t len, std::uint8_t seed = 0x21) {
  CanFrame f;
  f.id = id;
  f.flags = flags;
  f.len = len;
  if ((flags & kRemote) == 0) {
    for (int i = 0; i < len; ++i) f.data[i] = static_cast<std::uint8_t>(seed + 11 * i);
  }
  return f;
}

CanFrame bus_off_frame() {
  CanErrorEvent ev;
  ev.set(CanErrorFlag::kBusOff);
  CanFrame f;
  encode_error_frame(ev, &f);
  return f;
}

bool same_frame(const CanFrame& a, const CanFrame& b) {
  if (a.id != b.id || a.len != b.len || a.flags != b.flags) return false;
  return (a.flags & kRemote) != 0 || std::memcmp(a.data, b.data, a.len) == 0;
}

// The n-th line (0-based) of text into out (without '\n'); its length, or -1.
int nth_line(const char* text, int n, char* out, std::size_t capacity) {
  const char* p = text;
  for (int i = 0; i < n; ++i) {
    p = std::strchr(p, '\n');
    if (p == nullptr) return -1;
    ++p;
  }
  const char* e = std::strchr(p, '\n');
  if (e == nullptr) return -1;
  const std::size_t k = static_cast<std::size_t>(e - p);
  if (k + 1 > capacity) return -1;
  std::memcpy(out, p, k);
  out[k] = '\0';
  return static_cast<int>(k);
}

// tests/data/can/candump_sample.log, byte for byte (the host build compares the two).
constexpr char kSampleLog[] =
    "(1700000000.000000) can0 001#7FFF7FF0000337FF\n"
    "(1700000000.000180) can0 011#117FF87FF7FF1F1E\n"
    "(1700000000.000400) can0 002#7FFF7FF0000337FF\n"
    "(1700000000.000590) can0 012#128010800800201F\n"
    "(1700000000.001000) can0 7FF#0100CC0000000000\n"
    "(1700000000.001200) can0 12345678#DEADBEEF\n"
    "(1700000000.001300) can0 123#R\n"
    "(1700000000.001400) can0 321#R8\n"
    "(1700000000.002000) can0 001##17FFF7FF0000337FF7FFF7FF0000337FF\n"
    "(1700000000.002100) can0 002##0\n"
    "(1700000000.003000) can0 20000004#0004000000000000\n"
    "(1700000000.003001) can0 20000040#0000000000000000\n"
    "(1700000000.003500) can0 20000100#0000000000000000\n";
constexpr std::size_t kSampleLen = sizeof kSampleLog - 1;

// The sample's 10 data / remote frames: id, flags, length, offset from the first record (us).
struct Expected {
  std::uint32_t id;
  std::uint8_t flags, len;
  std::uint64_t at_us;
};
constexpr Expected kSampleSent[] = {
    {0x001, 0, 8, 0},
    {0x011, 0, 8, 180},
    {0x002, 0, 8, 400},
    {0x012, 0, 8, 590},
    {0x7FF, 0, 8, 1000},
    {0x12345678, kExtendedId, 4, 1200},
    {0x123, kRemote, 0, 1300},
    {0x321, kRemote, 8, 1400},
    {0x001, kFd | kBitRateSwitch, 16, 2000},
    {0x002, kFd, 0, 2100},
};
constexpr int kSampleSentCount = 10;
// Every record's offset (the error frames included): where next_due_us() must step.
constexpr std::uint64_t kSampleRecordUs[] = {0, 180, 400, 590, 1000, 1200, 1300, 1400, 2000, 2100, 3000, 3001, 3500};

void check_sample_frames(const MemBus& bus, std::uint64_t t0, double speed) {
  REQUIRE(bus.sent_count == kSampleSentCount);
  for (int i = 0; i < kSampleSentCount; ++i) {
    CAPTURE(i);
    const CanFrame& f = bus.sent[i];
    CHECK(f.id == kSampleSent[i].id);
    CHECK(f.flags == kSampleSent[i].flags);
    CHECK(f.len == kSampleSent[i].len);
    CHECK(bus.sent_at[i] == t0 + static_cast<std::uint64_t>(static_cast<double>(kSampleSent[i].at_us) / speed));
  }
  const std::uint8_t mit[8] = {0x7F, 0xFF, 0x7F, 0xF0, 0x00, 0x03, 0x37, 0xFF};
  CHECK(std::memcmp(bus.sent[0].data, mit, 8) == 0);
  const std::uint8_t reply[8] = {0x11, 0x7F, 0xF8, 0x7F, 0xF7, 0xFF, 0x1F, 0x1E};
  CHECK(std::memcmp(bus.sent[1].data, reply, 8) == 0);
  const std::uint8_t ext[4] = {0xDE, 0xAD, 0xBE, 0xEF};
  CHECK(std::memcmp(bus.sent[5].data, ext, 4) == 0);
  CHECK(std::memcmp(bus.sent[8].data, mit, 8) == 0);  // the FD frame: the MIT command twice
  CHECK(std::memcmp(bus.sent[8].data + 8, mit, 8) == 0);
}

// Plays the sample with an ideal caller: the clock jumps to each next_due_us().
void play_ideal(CanLogPlayer& player, FakeClock& clock, int* polls) {
  *polls = 0;
  while (player.poll(clock.now)) {
    ++*polls;
    REQUIRE(player.next_due_us() > clock.now);  // returned because the next one is not due
    clock.now = player.next_due_us();
  }
  ++*polls;
}

}  // namespace

// ---------------------------------------------------------------------------
// RecordingCanBus
// ---------------------------------------------------------------------------

TEST_CASE("recorder: every sent and received frame is one log line that reads back") {
  FakeClock clock;
  clock.now = 5000123;  // a monotonic time
  MemBus inner(&clock);
  MemSink sink;
  RecordingConfig rc;
  rc.epoch_offset_us = 1700000000000000 - 5000000;  // realtime - monotonic
  RecordingCanBus bus(inner, sink, clock, rc);
  CHECK(bus.interface_valid());
  CHECK(std::strcmp(bus.interface(), "can0") == 0);
  CHECK(std::strcmp(bus.name(), "membus") == 0);
  CHECK(bus.fd());
  inner.fd_capable = false;
  CHECK_FALSE(bus.fd());
  inner.fd_capable = true;

  const CanFrame sent[] = {data_frame(0x123, 0, 4),
                           data_frame(0x1ABCDE00, kExtendedId, 8),
                           data_frame(0x7FF, kRemote, 3),
                           data_frame(0x456, kFd | kBitRateSwitch, 64),
                           data_frame(0x000, 0, 0)};
  CanFrame esi = data_frame(0x011, kFd | kErrorStateIndicator, 12);
  const CanFrame received[] = {data_frame(0x17, kFd, 24, 0x90), bus_off_frame(), esi,
                               data_frame(0x1FFFFFFF, kExtendedId | kRemote, 0)};
  for (const CanFrame& f : received) inner.queue(f);

  // Interleaved: send, receive, send, ... each 250 us apart.
  std::uint64_t expect_ts[9] = {};
  bool expect_sent[9] = {};
  CanFrame expect_frame[9];
  int k = 0, s = 0, r = 0;
  while (s < 5 || r < 4) {
    clock.now += 250;
    if (s < 5 && (k % 2 == 0 || r >= 4)) {
      REQUIRE(bus.send(sent[s]) == Status::kOk);
      expect_frame[k] = sent[s++];
      expect_sent[k] = true;
    } else {
      CanFrame got;
      REQUIRE(bus.receive(&got, 1234) == Status::kOk);
      CHECK(inner.last_timeout_us == 1234);
      CHECK(same_frame(got, received[r]));
      expect_frame[k] = received[r++];
    }
    expect_ts[k] = clock.now + 1700000000000000 - 5000000;
    ++k;
  }
  REQUIRE(k == 9);
  CHECK(inner.sent_count == 5);
  CHECK(bus.frames_logged() == 9);
  CHECK(bus.counters().sent_logged == 5);
  CHECK(bus.counters().received_logged == 4);
  CHECK(bus.sink_failures() == 0);
  CHECK(bus.counters().format_failures == 0);
  CHECK(sink.lines == 9);

  CanLogReader reader(sink.text, sink.len);
  CanLogRecord rec;
  for (int i = 0; i < 9; ++i) {
    CAPTURE(i);
    REQUIRE(reader.next(&rec));
    CHECK(rec.timestamp_us == expect_ts[i]);
    CHECK(std::strcmp(rec.interface, "can0") == 0);
    CHECK(rec.direction == 0);  // plain candump -l lines
    CHECK(same_frame(rec.frame, expect_frame[i]));
    CHECK(expect_sent[i] == (i % 2 == 0 || i == 8));
  }
  CHECK_FALSE(reader.next(&rec));
  CHECK(reader.rejected() == 0);
  // One exact line: the first send, at 5000373 monotonic.
  char line[160];
  REQUIRE(nth_line(sink.text, 0, line, sizeof line) > 0);
  CHECK(std::strcmp(line, "(1700000000.000373) can0 123#212C3742") == 0);
  REQUIRE(nth_line(sink.text, 3, line, sizeof line) > 0);  // the bus-off error frame, received
  CHECK(std::strcmp(line, "(1700000000.001123) can0 20000040#0000000000000000") == 0);

  // set_filters is forwarded, not logged.
  CanFilter flt;
  flt.id = 0x11;
  flt.mask = 0x7F0;
  CHECK(bus.set_filters(&flt, 1) == Status::kOk);
  CHECK(inner.filter_calls == 1);
  CHECK(inner.last_filter_count == 1);
  CHECK(inner.last_filter.mask == 0x7F0);
  CHECK(bus.frames_logged() == 9);
}

TEST_CASE("recorder: a failing sink is counted and never fails the bus") {
  FakeClock clock;
  MemBus inner(&clock);
  MemSink sink;
  RecordingCanBus bus(inner, sink, clock);
  sink.fail = true;
  inner.queue(data_frame(0x55, 0, 2));
  inner.queue(bus_off_frame());
  CHECK(bus.send(data_frame(0x10, 0, 8)) == Status::kOk);
  CanFrame got;
  CHECK(bus.receive(&got, 0) == Status::kOk);
  CHECK(got.id == 0x55);
  CHECK(inner.sent_count == 1);
  CHECK(sink.calls == 2);
  CHECK(bus.sink_failures() == 2);
  CHECK(bus.frames_logged() == 0);
  sink.fail = false;  // the sink recovers: logging goes on
  CHECK(bus.receive(&got, 0) == Status::kOk);
  CHECK((got.flags & kErrorFrame) != 0);
  CHECK(bus.frames_logged() == 1);
  CHECK(bus.sink_failures() == 2);
  CHECK(sink.lines == 1);
}

TEST_CASE("recorder: refused sends and timeouts are not logged; the inner status comes back") {
  FakeClock clock;
  MemBus inner(&clock);
  MemSink sink;
  RecordingCanBus bus(inner, sink, clock);
  inner.refuse_all = Status::kBufferTooSmall;
  CHECK(bus.send(data_frame(0x10, 0, 8)) == Status::kBufferTooSmall);
  inner.refuse_all = Status::kOk;
  CHECK(bus.send(data_frame(0x10, kRemote | kFd, 0)) == Status::kBadArgument);  // not sendable
  CanFrame got;
  CHECK(bus.receive(&got, 100) == Status::kTimeout);
  CHECK(sink.calls == 0);
  CHECK(bus.frames_logged() == 0);
  CHECK(bus.sink_failures() == 0);
}

TEST_CASE("recorder: interface, negative offset, frame timestamps, direction marks, pause") {
  FakeClock clock;
  clock.now = 10000000;
  MemBus inner(&clock);
  SUBCASE("another interface name and a negative offset") {
    MemSink sink;
    RecordingConfig rc;
    rc.interface = "vcan12";
    rc.epoch_offset_us = -2500000;
    RecordingCanBus bus(inner, sink, clock, rc);
    REQUIRE(bus.send(data_frame(0x1, 0, 1)) == Status::kOk);
    CHECK(std::strncmp(sink.text, "(0000000007.500000) vcan12 001#21\n", sink.len) == 0);
    clock.now = 1000000;  // offset larger than the clock: clamped at 0
    REQUIRE(bus.send(data_frame(0x1, 0, 1)) == Status::kOk);
    char line[96];
    REQUIRE(nth_line(sink.text, 1, line, sizeof line) > 0);
    CHECK(std::strcmp(line, "(0000000000.000000) vcan12 001#21") == 0);
  }
  SUBCASE("an interface name too long or empty: nothing logged, counted") {
    MemSink sink;
    RecordingConfig rc;
    rc.interface = "a_very_long_ifname";
    RecordingCanBus bus(inner, sink, clock, rc);
    CHECK_FALSE(bus.interface_valid());
    CHECK(bus.send(data_frame(0x1, 0, 1)) == Status::kOk);
    CHECK(inner.sent_count == 1);
    CHECK(bus.counters().format_failures == 1);
    CHECK(bus.counters().last_format_error == CanLogError::kBadFrame);
    CHECK(sink.calls == 0);
    rc.interface = "";
    RecordingCanBus empty(inner, sink, clock, rc);
    CHECK_FALSE(empty.interface_valid());
    rc.interface = "exactly15chars_";
    RecordingCanBus fifteen(inner, sink, clock, rc);
    CHECK(fifteen.interface_valid());
  }
  SUBCASE("received frames with the back end's receive time") {
    MemSink sink;
    RecordingConfig rc;
    rc.epoch_offset_us = 1000000;
    rc.frame_timestamps = true;
    RecordingCanBus bus(inner, sink, clock, rc);
    CanFrame stamped = data_frame(0x2, 0, 0);
    stamped.timestamp_us = 9999000;  // received before the clock's now
    inner.queue(stamped);
    inner.queue(data_frame(0x3, 0, 0));  // no receive time: the clock's
    CanFrame got;
    REQUIRE(bus.receive(&got, 0) == Status::kOk);
    REQUIRE(bus.receive(&got, 0) == Status::kOk);
    REQUIRE(bus.send(data_frame(0x4, 0, 0)) == Status::kOk);  // sent: always the clock
    CanLogReader reader(sink.text, sink.len);
    CanLogRecord rec;
    REQUIRE(reader.next(&rec));
    CHECK(rec.timestamp_us == 10999000);
    REQUIRE(reader.next(&rec));
    CHECK(rec.timestamp_us == 11000000);
    REQUIRE(reader.next(&rec));
    CHECK(rec.timestamp_us == 11000000);
  }
  SUBCASE("direction marks, as candump -l -x") {
    MemSink sink;
    RecordingConfig rc;
    rc.mark_direction = true;
    RecordingCanBus bus(inner, sink, clock, rc);
    inner.queue(data_frame(0x11, kFd | kBitRateSwitch, 64));
    REQUIRE(bus.send(data_frame(0x01, kFd | kBitRateSwitch, 64)) == Status::kOk);
    CanFrame got;
    REQUIRE(bus.receive(&got, 0) == Status::kOk);
    char line[200];
    REQUIRE(nth_line(sink.text, 0, line, sizeof line) > 0);
    CHECK(std::strstr(line, " can0 001##1") != nullptr);
    CHECK(std::strcmp(line + std::strlen(line) - 2, " T") == 0);
    REQUIRE(nth_line(sink.text, 1, line, sizeof line) > 0);
    CHECK(std::strcmp(line + std::strlen(line) - 2, " R") == 0);
    CanLogReader reader(sink.text, sink.len);
    CanLogRecord rec;
    REQUIRE(reader.next(&rec));
    CHECK(rec.direction == 'T');
    CHECK(same_frame(rec.frame, data_frame(0x01, kFd | kBitRateSwitch, 64)));
    REQUIRE(reader.next(&rec));
    CHECK(rec.direction == 'R');
    CHECK(same_frame(rec.frame, data_frame(0x11, kFd | kBitRateSwitch, 64)));
  }
  SUBCASE("paused: the bus works, nothing is logged") {
    MemSink sink;
    RecordingCanBus bus(inner, sink, clock);
    bus.set_recording(false);
    CHECK_FALSE(bus.recording());
    CHECK(bus.send(data_frame(0x1, 0, 1)) == Status::kOk);
    CHECK(inner.sent_count == 1);
    CHECK(sink.calls == 0);
    bus.set_recording(true);
    CHECK(bus.send(data_frame(0x1, 0, 1)) == Status::kOk);
    CHECK(sink.lines == 1);
  }
}

// ---------------------------------------------------------------------------
// CanLogPlayer
// ---------------------------------------------------------------------------

TEST_CASE("player: the sample log at speed 1, at the recorded times") {
  FakeClock clock;
  clock.now = 7000000;
  const std::uint64_t t0 = clock.now;
  MemBus bus(&clock);
  CanLogPlayer player(bus, CanLogReader(kSampleLog, kSampleLen));
  CHECK(player.config_status() == Status::kOk);
  CHECK_FALSE(player.started());
  // The first poll sends the first record only and says when the second is due.
  REQUIRE(player.poll(clock.now));
  CHECK(player.started());
  CHECK(player.start_us() == t0);
  CHECK(bus.sent_count == 1);
  CHECK(player.next_due_us() == t0 + 180);
  // A poll before that sends nothing.
  clock.now = t0 + 179;
  REQUIRE(player.poll(clock.now));
  CHECK(bus.sent_count == 1);
  // The ideal caller: next_due_us() steps through every record's time.
  int step = 1;
  clock.now = player.next_due_us();
  while (player.poll(clock.now)) {
    ++step;
    REQUIRE(step < 13);
    CHECK(player.next_due_us() == t0 + kSampleRecordUs[step]);
    clock.now = player.next_due_us();
  }
  CHECK(step == 12);
  CHECK(player.done());
  CHECK_FALSE(player.poll(clock.now + 1000000));
  check_sample_frames(bus, t0, 1.0);
  const CanPlayerCounters& c = player.counters();
  CHECK(c.records == 13);
  CHECK(c.sent == 10);
  CHECK(c.skipped_error_frames == 3);
  CHECK(c.skipped == 0);
  CHECK(c.send_failures == 0);
  CHECK(c.last_send_status == Status::kOk);
  CHECK(c.max_lateness_us == 0);
  CHECK(c.total_lateness_us == 0);
  CHECK(c.rejected_lines == 0);
  CHECK(c.passes == 1);
}

TEST_CASE("player: the sample log at speed 2 and at speed 0.5") {
  for (const double speed : {2.0, 0.5}) {
    CAPTURE(speed);
    FakeClock clock;
    clock.now = 100;
    MemBus bus(&clock);
    CanPlayerConfig cfg;
    cfg.speed = speed;
    CanLogPlayer player(bus, CanLogReader(kSampleLog, kSampleLen), cfg);
    int polls = 0;
    play_ideal(player, clock, &polls);
    CHECK(polls == (speed == 2.0 ? 12 : 13));  // at speed 2 the error frames at 3000 and 3001 us are both due at 1500
    check_sample_frames(bus, 100, speed);
    CHECK(clock.now == 100 + static_cast<std::uint64_t>(3500 / speed));  // the last error frame's time
    CHECK(player.counters().sent == 10);
    CHECK(player.counters().skipped_error_frames == 3);
    CHECK(player.counters().max_lateness_us == 0);
  }
}

TEST_CASE("player: a coarse caller sends late frames and measures the lateness") {
  FakeClock clock;
  clock.now = 0;
  MemBus bus(&clock);
  CanLogPlayer player(bus, CanLogReader(kSampleLog, kSampleLen));
  // Polls every millisecond: records at 180, 400, 590 go at 1000, ...
  int polls = 0;
  while (player.poll(clock.now)) {
    ++polls;
    clock.now += 1000;
  }
  CHECK(polls == 4);  // 0, 1000, 2000, 3000 return true; 4000 ends it
  REQUIRE(bus.sent_count == 10);
  const std::uint64_t at[10] = {0, 1000, 1000, 1000, 1000, 2000, 2000, 2000, 2000, 3000};
  for (int i = 0; i < 10; ++i) CHECK(bus.sent_at[i] == at[i]);
  const CanPlayerCounters& c = player.counters();
  CHECK(c.max_lateness_us == 900);  // 002##0 due at 2100, sent at 3000
  CHECK(c.total_lateness_us == 820 + 600 + 410 + 0 + 800 + 700 + 600 + 0 + 900);
  CHECK(c.skipped_error_frames == 3);
}

TEST_CASE("player: as fast as possible, in bursts") {
  FakeClock clock;
  clock.now = 42;
  SUBCASE("one poll") {
    MemBus bus(&clock);
    CanPlayerConfig cfg;
    cfg.fast = true;
    cfg.speed = 0;  // ignored when fast
    CanLogPlayer player(bus, CanLogReader(kSampleLog, kSampleLen), cfg);
    CHECK(player.config_status() == Status::kOk);
    CHECK_FALSE(player.poll(clock.now));
    CHECK(player.done());
    REQUIRE(bus.sent_count == 10);
    for (int i = 0; i < 10; ++i) CHECK(bus.sent[i].id == kSampleSent[i].id);
    CHECK(player.counters().max_lateness_us == 0);
    CHECK(player.counters().skipped_error_frames == 3);
  }
  SUBCASE("at most 4 sends per poll") {
    MemBus bus(&clock);
    CanPlayerConfig cfg;
    cfg.fast = true;
    cfg.max_sends_per_poll = 4;
    CanLogPlayer player(bus, CanLogReader(kSampleLog, kSampleLen), cfg);
    REQUIRE(player.poll(clock.now));
    CHECK(bus.sent_count == 4);
    CHECK(player.next_due_us() <= clock.now);  // the next one is due already
    REQUIRE(player.poll(clock.now));
    CHECK(bus.sent_count == 8);
    CHECK_FALSE(player.poll(clock.now));
    CHECK(bus.sent_count == 10);
  }
  SUBCASE("the limit also holds at recorded timing") {
    MemBus bus(&clock);
    CanPlayerConfig cfg;
    cfg.max_sends_per_poll = 2;
    CanLogPlayer player(bus, CanLogReader(kSampleLog, kSampleLen), cfg);
    REQUIRE(player.poll(42));
    clock.now = 42 + 1400;  // 8 frames are due
    REQUIRE(player.poll(clock.now));
    CHECK(bus.sent_count == 3);
    CHECK(player.next_due_us() == 42 + 590);
  }
}

TEST_CASE("player: the interface filter") {
  static const char kLog[] =
      "(1700000000.000000) can0 001#01\n"
      "(1700000000.000100) can1 101#02\n"
      "(1700000000.000200) can0 002#03\n"
      "(1700000000.000300) can1 20000040#0000000000000000\n"
      "(1700000000.000400) can1 102#04\n"
      "(1700000000.000500) vcan1 103#05\n";
  FakeClock clock;
  clock.now = 1000;
  SUBCASE("can1 only, on the log's time base") {
    MemBus bus(&clock);
    CanPlayerConfig cfg;
    cfg.interface = "can1";
    CanLogPlayer player(bus, CanLogReader(kLog, sizeof kLog - 1), cfg);
    int polls = 0;
    play_ideal(player, clock, &polls);
    REQUIRE(bus.sent_count == 2);
    CHECK(bus.sent[0].id == 0x101);
    CHECK(bus.sent_at[0] == 1100);  // the log's first record (can0) is the start
    CHECK(bus.sent[1].id == 0x102);
    CHECK(bus.sent_at[1] == 1400);
    CHECK(player.counters().skipped == 3);  // can0 twice, vcan1 (a prefix is not a match)
    CHECK(player.counters().skipped_error_frames == 1);
  }
  SUBCASE("empty: every interface") {
    MemBus bus(&clock);
    CanLogPlayer player(bus, CanLogReader(kLog, sizeof kLog - 1));
    int polls = 0;
    play_ideal(player, clock, &polls);
    CHECK(bus.sent_count == 5);
    CHECK(player.counters().skipped == 0);
  }
  SUBCASE("an interface not in the log: nothing sent") {
    MemBus bus(&clock);
    CanPlayerConfig cfg;
    cfg.interface = "can9";
    CanLogPlayer player(bus, CanLogReader(kLog, sizeof kLog - 1), cfg);
    int polls = 0;
    play_ideal(player, clock, &polls);
    CHECK(bus.sent_count == 0);
    CHECK(player.counters().skipped == 6);
    CHECK(player.counters().skipped_error_frames == 0);  // filtered out before
  }
}

TEST_CASE("player: frames the bus refuses are counted; the replay goes on") {
  FakeClock clock;
  MemBus bus(&clock);
  bus.refuse_id_set = true;
  bus.refuse_id = 0x7FF;
  bus.refuse_status = Status::kBufferTooSmall;
  CanLogPlayer player(bus, CanLogReader(kSampleLog, kSampleLen));
  int polls = 0;
  play_ideal(player, clock, &polls);
  CHECK(bus.sent_count == 9);
  CHECK(bus.sent[4].id == 0x12345678);  // 0x7FF missing, the rest in order
  const CanPlayerCounters& c = player.counters();
  CHECK(c.sent == 9);
  CHECK(c.send_failures == 1);
  CHECK(c.last_send_status == Status::kBufferTooSmall);
  CHECK(c.skipped_error_frames == 3);

  // A classic-only bus refuses the FD frames with kBadArgument.
  MemBus classic(&clock);
  struct ClassicOnly final : public CanBus {
    explicit ClassicOnly(CanBus& b) : inner(b) {}
    Status send(const CanFrame& f) override { return (f.flags & kFd) != 0 ? Status::kBadArgument : inner.send(f); }
    Status receive(CanFrame* f, std::uint32_t t) override { return inner.receive(f, t); }
    Status set_filters(const CanFilter* fl, int n) override { return inner.set_filters(fl, n); }
    bool fd() const override { return false; }
    const char* name() const override { return "classic"; }
    CanBus& inner;
  } only(classic);
  CanPlayerConfig fast;
  fast.fast = true;
  CanLogPlayer p3(only, CanLogReader(kSampleLog, kSampleLen), fast);
  CHECK_FALSE(p3.poll(0));
  CHECK(p3.counters().sent == 8);
  CHECK(p3.counters().send_failures == 2);
  CHECK(p3.counters().last_send_status == Status::kBadArgument);
  CHECK(classic.sent_count == 8);
}

TEST_CASE("player: bad configurations play nothing") {
  FakeClock clock;
  MemBus bus(&clock);
  for (const double speed : {0.0, -1.0}) {
    CanPlayerConfig cfg;
    cfg.speed = speed;
    CanLogPlayer player(bus, CanLogReader(kSampleLog, kSampleLen), cfg);
    CHECK(player.config_status() == Status::kBadArgument);
    CHECK_FALSE(player.poll(0));
    CHECK(player.done());
  }
  CanPlayerConfig cfg;
  cfg.direction = 'X';
  CanLogPlayer player(bus, CanLogReader(kSampleLog, kSampleLen), cfg);
  CHECK(player.config_status() == Status::kBadArgument);
  CHECK_FALSE(player.poll(0));
  CHECK(bus.sent_count == 0);
}

TEST_CASE("player: loops restart where the last record was due") {
  static const char kLog[] =
      "(1700000000.000000) can0 001#01\n"
      "(1700000000.000100) can0 002#02\n"
      "(1700000000.000300) can0 003#03\n";
  FakeClock clock;
  clock.now = 50;
  SUBCASE("three passes") {
    MemBus bus(&clock);
    CanPlayerConfig cfg;
    cfg.loops = 3;
    CanLogPlayer player(bus, CanLogReader(kLog, sizeof kLog - 1), cfg);
    int polls = 0;
    while (player.poll(clock.now)) {
      ++polls;
      clock.now = player.next_due_us();
    }
    REQUIRE(bus.sent_count == 9);
    const std::uint64_t at[9] = {50, 150, 350, 350, 450, 650, 650, 750, 950};
    for (int i = 0; i < 9; ++i) {
      CAPTURE(i);
      CHECK(bus.sent[i].id == static_cast<std::uint32_t>(i % 3 + 1));
      CHECK(bus.sent_at[i] == at[i]);
    }
    CHECK(player.counters().passes == 3);
    CHECK(player.counters().records == 9);
  }
  SUBCASE("0 = until stopped") {
    MemBus bus(&clock);
    CanPlayerConfig cfg;
    cfg.loops = 0;
    CanLogPlayer player(bus, CanLogReader(kLog, sizeof kLog - 1), cfg);
    for (int i = 0; i < 20; ++i) {
      REQUIRE(player.poll(clock.now));
      clock.now = player.next_due_us();
    }
    CHECK(bus.sent_count >= 20);
    CHECK(player.counters().passes >= 6);
    CHECK_FALSE(player.done());
  }
  SUBCASE("an empty log ends at once, even looping forever") {
    MemBus bus(&clock);
    CanPlayerConfig cfg;
    cfg.loops = 0;
    static const char kEmpty[] = "\n   \nnot a log line\n";
    CanLogPlayer player(bus, CanLogReader(kEmpty, sizeof kEmpty - 1), cfg);
    CHECK_FALSE(player.poll(0));
    CHECK(player.done());
    CHECK(player.counters().records == 0);
    CHECK(player.counters().rejected_lines == 1);
    CHECK(player.counters().passes == 1);
  }
}

TEST_CASE("player: malformed lines are skipped and counted; ESI is cleared; direction filter") {
  static const char kLog[] =
      "(1700000000.000000) can0 001#01 T\n"
      "garbage\n"
      "(1700000000.000010) can0 011#0203 R\n"
      "(1700000000.000020) can0 12#01\n"
      "(1700000000.000030) can0 021##3AABB T\n"
      "\n"
      "(1700000000.000040) can0 031##2CC R\n";
  FakeClock clock;
  SUBCASE("every direction") {
    MemBus bus(&clock);
    CanPlayerConfig cfg;
    cfg.fast = true;
    CanLogPlayer player(bus, CanLogReader(kLog, sizeof kLog - 1), cfg);
    CHECK_FALSE(player.poll(0));
    REQUIRE(bus.sent_count == 4);
    CHECK(bus.sent[2].id == 0x021);
    CHECK(bus.sent[2].flags == (kFd | kBitRateSwitch));  // ESI dropped, BRS kept
    CHECK(bus.sent[2].len == 2);
    CHECK(bus.sent[3].flags == kFd);
    CHECK(player.counters().rejected_lines == 2);
    CHECK(player.reader().error_count(CanLogError::kBadId) == 1);
    CHECK(player.counters().send_failures == 0);
  }
  SUBCASE("T only: what the host sent") {
    MemBus bus(&clock);
    CanPlayerConfig cfg;
    cfg.fast = true;
    cfg.direction = 'T';
    CanLogPlayer player(bus, CanLogReader(kLog, sizeof kLog - 1), cfg);
    CHECK_FALSE(player.poll(0));
    REQUIRE(bus.sent_count == 2);
    CHECK(bus.sent[0].id == 0x001);
    CHECK(bus.sent[1].id == 0x021);
    CHECK(player.counters().skipped == 2);
  }
}

TEST_CASE("record, then replay: the same frames at the same relative times") {
  FakeClock clock;
  clock.now = 3000000;
  MemBus inner(&clock);
  MemSink sink;
  RecordingConfig rc;
  rc.epoch_offset_us = 1690000000000000;
  rc.mark_direction = true;
  RecordingCanBus rec(inner, sink, clock, rc);
  const CanFrame frames[] = {data_frame(0x001, 0, 8), data_frame(0x1ABCDE, kExtendedId, 3), data_frame(0x7FF, kRemote, 2),
                             data_frame(0x002, kFd | kBitRateSwitch, 48), data_frame(0x003, kFd, 20)};
  const std::uint64_t gaps[] = {0, 333, 1000, 17, 250000};
  for (int i = 0; i < 5; ++i) {
    clock.now += gaps[i];
    REQUIRE(rec.send(frames[i]) == Status::kOk);
    if (i == 2) {  // a reply and an error report arrive in between
      inner.queue(data_frame(0x011, 0, 8, 0x77));
      inner.queue(bus_off_frame());
      CanFrame got;
      REQUIRE(rec.receive(&got, 0) == Status::kOk);
      REQUIRE(rec.receive(&got, 0) == Status::kOk);
    }
  }
  REQUIRE(rec.frames_logged() == 7);

  FakeClock play_clock;
  play_clock.now = 10;
  MemBus out(&play_clock);
  CanPlayerConfig cfg;
  cfg.direction = 'T';
  CanLogPlayer player(out, CanLogReader(sink.text, sink.len), cfg);
  int polls = 0;
  play_ideal(player, play_clock, &polls);
  REQUIRE(out.sent_count == 5);
  std::uint64_t t = 10;
  for (int i = 0; i < 5; ++i) {
    CAPTURE(i);
    t += gaps[i];
    CHECK(same_frame(out.sent[i], frames[i]));
    CHECK(out.sent_at[i] == t);
  }
  CHECK(player.counters().skipped == 2);  // the R lines
  CHECK(player.counters().skipped_error_frames == 0);
}

// ---------------------------------------------------------------------------
// Host: the file sink, log2asc, the sample file, dreamchunk can-play
// ---------------------------------------------------------------------------
#ifdef DC_CAN_RECORD_POSIX

namespace {

bool have_tool(const char* name) {
  char cmd[128];
  std::snprintf(cmd, sizeof cmd, "command -v %s >/dev/null 2>&1", name);
  return std::system(cmd) == 0;
}

// Runs a shell command; its exit code, and its output (stdout + stderr) in out.
int run(const char* cmd, char* out, std::size_t capacity) {
  FILE* p = popen(cmd, "r");
  if (p == nullptr) return -1;
  std::size_t n = 0;
  while (n + 1 < capacity) {
    const std::size_t r = std::fread(out + n, 1, capacity - 1 - n, p);
    if (r == 0) break;
    n += r;
  }
  out[n] = '\0';
  const int status = pclose(p);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::size_t read_file(const char* path, char* out, std::size_t capacity) {
  FILE* f = std::fopen(path, "rb");
  if (f == nullptr) return 0;
  const std::size_t n = std::fread(out, 1, capacity - 1, f);
  std::fclose(f);
  out[n] = '\0';
  return n;
}

std::uint64_t realtime_now_us() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::uint64_t>(ts.tv_sec) * 1000000u + static_cast<std::uint64_t>(ts.tv_nsec) / 1000u;
}

struct TempDir {
  char path[64] = "/tmp/dc_can_record_XXXXXX";
  TempDir() { REQUIRE(mkdtemp(path) != nullptr); }
  std::string file(const char* name) const { return std::string(path) + "/" + name; }
  ~TempDir() {
    char cmd[128];
    std::snprintf(cmd, sizeof cmd, "rm -rf %s", path);
    if (std::system(cmd) != 0) std::fprintf(stderr, "cannot remove %s\n", path);
  }
};

}  // namespace

TEST_CASE("the embedded sample is tests/data/can/candump_sample.log; the player replays the file") {
  static char text[16384];
  const std::size_t n = read_file(DC_TEST_DATA_DIR "/can/candump_sample.log", text, sizeof text);
  REQUIRE(n == kSampleLen);
  CHECK(std::memcmp(text, kSampleLog, n) == 0);
  FakeClock clock;
  clock.now = 123;
  MemBus bus(&clock);
  CanLogPlayer player(bus, CanLogReader(text, n));
  int polls = 0;
  play_ideal(player, clock, &polls);
  check_sample_frames(bus, 123, 1.0);
  CHECK(player.counters().skipped_error_frames == 3);
}

TEST_CASE("file sink: a recorded log that log2asc accepts and that reads back") {
  using dc::hal::posix::FileCanLogSink;
  TempDir dir;
  const std::string path = dir.file("rec.log");
  FileCanLogSink sink;
  CHECK_FALSE(sink.is_open());
  CHECK_FALSE(sink.write("x\n", 2));
  CHECK(sink.flush() == Status::kNotReady);
  CHECK(sink.close() == Status::kOk);
  CHECK(sink.open("") == Status::kBadArgument);
  CHECK(sink.open(nullptr) == Status::kBadArgument);
  CHECK(sink.open((dir.file("no/such/dir/x.log")).c_str()) == Status::kIoError);
  CHECK(sink.last_errno() == ENOENT);
  REQUIRE(sink.open(path.c_str()) == Status::kOk);

  dc::hal::posix::MonotonicClock clock;
  MemBus inner;
  RecordingConfig rc;
  rc.epoch_offset_us = dc::hal::posix::realtime_offset_us();
  const std::uint64_t before = realtime_now_us();
  RecordingCanBus bus(inner, sink, clock, rc);
  const CanFrame frames[] = {data_frame(0x001, 0, 8),           data_frame(0x1ABCDE, kExtendedId, 4),
                             data_frame(0x7FF, kRemote, 0),      data_frame(0x321, kRemote, 3),
                             data_frame(0x002, kFd | kBitRateSwitch, 64), data_frame(0x003, kFd, 12),
                             bus_off_frame()};
  for (int i = 0; i < 6; ++i) REQUIRE(bus.send(frames[i]) == Status::kOk);
  inner.queue(frames[6]);
  CanFrame got;
  REQUIRE(bus.receive(&got, 0) == Status::kOk);
  const std::uint64_t after = realtime_now_us();
  CHECK(bus.frames_logged() == 7);
  CHECK(bus.sink_failures() == 0);
  CHECK(sink.lines_written() == 7);
  CHECK(sink.flush() == Status::kOk);
  CHECK(sink.close() == Status::kOk);
  CHECK_FALSE(sink.is_open());
  CHECK(bus.send(frames[0]) == Status::kOk);  // closed sink: the bus still sends
  CHECK(bus.sink_failures() == 1);

  static char text[8192];
  const std::size_t n = read_file(path.c_str(), text, sizeof text);
  REQUIRE(n > 0);
  CanLogReader reader(text, n);
  CanLogRecord r;
  int i = 0;
  while (reader.next(&r)) {
    REQUIRE(i < 7);
    CAPTURE(i);
    CHECK(same_frame(r.frame, frames[i]));
    CHECK(std::strcmp(r.interface, "can0") == 0);
    // Wall-clock times, as candump -l writes them (a small allowance for the offset's read).
    CHECK(r.timestamp_us + 2000 >= before);
    CHECK(r.timestamp_us <= after + 2000);
    ++i;
  }
  CHECK(i == 7);
  CHECK(reader.rejected() == 0);

  if (!have_tool("log2asc")) {
    MESSAGE("SKIP log2asc check: can-utils not installed (apt-get install can-utils)");
    return;
  }
  static char out[65536];
  char cmd[512];
  std::snprintf(cmd, sizeof cmd, "log2asc -I %s can0 2>&1", path.c_str());
  CHECK(run(cmd, out, sizeof out) == 0);
  CHECK(std::strstr(out, "incorrect") == nullptr);
  CHECK(std::strstr(out, "1ABCDEx") != nullptr);
  CHECK(std::strstr(out, "CANFD") != nullptr);
  CHECK(std::strstr(out, "ErrorFrame") != nullptr);

  // With direction marks (candump -l -x): log2asc writes Tx / Rx.
  const std::string marked = dir.file("marked.log");
  REQUIRE(sink.open(marked.c_str()) == Status::kOk);
  rc.mark_direction = true;
  RecordingCanBus mbus(inner, sink, clock, rc);
  inner.queue(frames[0]);
  REQUIRE(mbus.send(frames[1]) == Status::kOk);
  REQUIRE(mbus.receive(&got, 0) == Status::kOk);
  REQUIRE(sink.close() == Status::kOk);
  std::snprintf(cmd, sizeof cmd, "log2asc -I %s can0 2>&1", marked.c_str());
  CHECK(run(cmd, out, sizeof out) == 0);
  CHECK(std::strstr(out, "incorrect") == nullptr);
  CHECK(std::strstr(out, "Tx") != nullptr);
  CHECK(std::strstr(out, "Rx") != nullptr);
}

TEST_CASE("realtime_offset_us: CLOCK_REALTIME - CLOCK_MONOTONIC") {
  dc::hal::posix::MonotonicClock mono;
  const std::int64_t off = dc::hal::posix::realtime_offset_us();
  const std::int64_t direct = static_cast<std::int64_t>(realtime_now_us()) - static_cast<std::int64_t>(mono.now_us());
  CHECK(off > 0);
  CHECK(off - direct < 5000);
  CHECK(direct - off < 5000);
}

namespace {

// An slcan adapter on a pty's master side: answers set-up, acknowledges frames, and keeps
// each frame the host sends with the time it arrived.
struct PtyAdapter {
  int master = -1, slave = -1;
  char slave_path[128] = {};
  std::atomic<bool> stop{false};
  std::atomic<int> count{0};
  CanFrame frames[64];
  std::uint64_t at_us[64] = {};
  std::thread thread;

  PtyAdapter() {
    master = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
    REQUIRE(master >= 0);
    REQUIRE(grantpt(master) == 0);
    REQUIRE(unlockpt(master) == 0);
    REQUIRE(ptsname_r(master, slave_path, sizeof slave_path) == 0);
    slave = ::open(slave_path, O_RDWR | O_NOCTTY | O_NONBLOCK);  // kept open: no hang-up between clients
    REQUIRE(slave >= 0);
    thread = std::thread([this]() { loop(); });
  }
  ~PtyAdapter() {
    stop.store(true);
    thread.join();
    ::close(slave);
    ::close(master);
  }
  void loop() {
    SlcanDevice dev;
    SlcanDeviceOutput out;
    dc::hal::posix::MonotonicClock clock;
    std::uint8_t buf[512];
    while (!stop.load()) {
      pollfd p{master, POLLIN, 0};
      if (poll(&p, 1, 5) <= 0) continue;
      const ssize_t n = ::read(master, buf, sizeof buf);
      if (n <= 0) {
        const timespec ts{0, 1000000};
        nanosleep(&ts, nullptr);
        continue;
      }
      const std::uint64_t now = clock.now_us();
      for (ssize_t i = 0; i < n; ++i) {
        if (!dev.push(buf[i], &out)) continue;
        if (out.reply_len > 0 && ::write(master, out.reply, out.reply_len) < 0) continue;
        if (!out.has_frame) continue;
        const int k = count.load();
        if (k < 64) {
          frames[k] = out.frame;
          at_us[k] = now;
          count.store(k + 1);
        }
      }
    }
  }
};

bool env_dreamchunk(const char** path) {
  *path = std::getenv("DC_DREAMCHUNK");
  if (*path == nullptr || access(*path, X_OK) != 0) {
    MESSAGE("SKIP dreamchunk can-play end to end: DC_DREAMCHUNK unset or not built (ctest sets it)");
    return false;
  }
  return true;
}

}  // namespace

TEST_CASE("dreamchunk can-play: the sample over an slcan pty at speed 0.02, and the named errors") {
  const char* exe = nullptr;
  if (!env_dreamchunk(&exe)) return;
  TempDir dir;
  const std::string session = dir.file("session.log");
  static char out[16384];
  char cmd[1024];
  {
    PtyAdapter adapter;
    std::snprintf(cmd, sizeof cmd,
                  "%s can-play %s/can/candump_sample.log --slcan %s --data-bitrate 5000000 --speed 0.02 --quiet "
                  "--record %s 2>&1",
                  exe, DC_TEST_DATA_DIR, adapter.slave_path, session.c_str());
    const int rc = run(cmd, out, sizeof out);
    MESSAGE(out);
    CHECK(rc == 0);
    CHECK(std::strstr(out, "sent=10 ") != nullptr);
    CHECK(std::strstr(out, "skipped_error_frames=3 ") != nullptr);
    CHECK(std::strstr(out, "send_failures=0 ") != nullptr);
    CHECK(std::strstr(out, "logged=10 ") != nullptr);
    const timespec ts{0, 20000000};
    nanosleep(&ts, nullptr);  // the adapter thread reads the last bytes
    REQUIRE(adapter.count.load() == kSampleSentCount);
    for (int i = 0; i < kSampleSentCount; ++i) {
      CAPTURE(i);
      CHECK(adapter.frames[i].id == kSampleSent[i].id);
      CHECK(adapter.frames[i].flags == kSampleSent[i].flags);
      CHECK(adapter.frames[i].len == kSampleSent[i].len);
      // At 1/50 of the recorded pace, each frame no earlier than its time (a few ms for the
      // pty) and not much later.
      const std::int64_t expect = static_cast<std::int64_t>(kSampleSent[i].at_us) * 50;
      const std::int64_t got = static_cast<std::int64_t>(adapter.at_us[i] - adapter.at_us[0]);
      CHECK(got >= expect - 5000);
      CHECK(got <= expect + 50000);
    }
  }
  // The session recording: the 10 frames, marked as sent.
  static char text[8192];
  const std::size_t n = read_file(session.c_str(), text, sizeof text);
  CanLogReader reader(text, n);
  CanLogRecord r;
  int sent = 0;
  while (reader.next(&r)) {
    if (r.direction == 'T') ++sent;
  }
  CHECK(sent == 10);

  std::snprintf(cmd, sizeof cmd, "%s can-play %s --socketcan vcan0 2>&1", exe, dir.file("missing.log").c_str());
  CHECK(run(cmd, out, sizeof out) == 3);
  CHECK(std::strstr(out, "error file_missing") != nullptr);

  const std::string errors_only = dir.file("errors.log");
  FILE* f = std::fopen(errors_only.c_str(), "w");
  REQUIRE(f != nullptr);
  std::fputs("(1700000000.003001) can0 20000040#0000000000000000\n", f);
  std::fclose(f);
  std::snprintf(cmd, sizeof cmd, "%s can-play %s --socketcan vcan0 2>&1", exe, errors_only.c_str());
  CHECK(run(cmd, out, sizeof out) == 4);
  CHECK(std::strstr(out, "error nothing_to_play") != nullptr);
  std::snprintf(cmd, sizeof cmd, "%s can-play %s/can/candump_sample.log --interface can7 --socketcan vcan0 2>&1", exe,
                DC_TEST_DATA_DIR);
  CHECK(run(cmd, out, sizeof out) == 4);

  std::snprintf(cmd, sizeof cmd, "%s can-play %s/can/candump_sample.log --socketcan dc_no_such0 2>&1", exe,
                DC_TEST_DATA_DIR);
  CHECK(run(cmd, out, sizeof out) == 5);
  CHECK(std::strstr(out, "error bus_open_failed") != nullptr);
  std::snprintf(cmd, sizeof cmd, "%s can-play %s/can/candump_sample.log --slcan %s 2>&1", exe, DC_TEST_DATA_DIR,
                dir.file("no_such_tty").c_str());
  CHECK(run(cmd, out, sizeof out) == 5);
  CHECK(std::strstr(out, "error bus_open_failed") != nullptr);

  // Classic slcan (no --data-bitrate): the two FD frames are refused, named, exit 6.
  {
    PtyAdapter adapter;
    std::snprintf(cmd, sizeof cmd, "%s can-play %s/can/candump_sample.log --slcan %s --fast --quiet 2>&1", exe,
                  DC_TEST_DATA_DIR, adapter.slave_path);
    CHECK(run(cmd, out, sizeof out) == 6);
    CHECK(std::strstr(out, "sent=8 ") != nullptr);
    CHECK(std::strstr(out, "send_failures=2 last_send_status=bad_argument") != nullptr);
    CHECK(std::strstr(out, "error send_failed") != nullptr);
  }
}

#endif  // DC_CAN_RECORD_POSIX
