// CAN codecs on every preset: error-frame decoding (a synthetic frame of every class),
// slcan encode / decode round trips, every malformed slcan input, the device side of
// slcan, and the can-utils log writer / parser with every malformed line.
#include <doctest/doctest.h>

#include <cstdint>
#include <cstring>
#include <initializer_list>

#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/can/can_error.hpp"
#include "dreamchunk/hal/can/can_log.hpp"
#include "dreamchunk/hal/can/slcan.hpp"

using namespace dc::hal::can;
using dc::hal::Status;

namespace {

CanFrame error_frame(std::uint32_t cls, std::initializer_list<std::uint8_t> data) {
  CanFrame f;
  f.flags = kErrorFrame;
  f.id = cls;
  f.len = 8;
  int i = 0;
  for (std::uint8_t b : data) f.data[i++] = b;
  return f;
}

CanFrame data_frame(std::uint32_t id, std::uint8_t flags, std::uint8_t len, std::uint8_t seed = 0x10) {
  CanFrame f;
  f.id = id;
  f.flags = flags;
  f.len = len;
  if ((flags & kRemote) == 0) {
    for (int i = 0; i < len; ++i) f.data[i] = static_cast<std::uint8_t>(seed + 7 * i);
  }
  return f;
}

bool same_frame(const CanFrame& a, const CanFrame& b) {
  if (a.id != b.id || a.len != b.len || a.flags != b.flags) return false;
  if ((a.flags & kRemote) != 0) return true;
  return std::memcmp(a.data, b.data, a.len) == 0;
}

SlcanError decode(const char* line, CanFrame* f, bool* ts = nullptr, std::uint16_t* ms = nullptr) {
  bool t = false;
  std::uint16_t m = 0;
  const SlcanError e = slcan_decode_frame(line, std::strlen(line), f, &t, &m);
  if (ts != nullptr) *ts = t;
  if (ms != nullptr) *ms = m;
  return e;
}

CanLogError parse(const char* line, CanLogRecord* r) { return parse_can_log_line(line, std::strlen(line), r); }

bool text_is(const char* s, std::size_t n, const char* want) { return n == std::strlen(want) && std::memcmp(s, want, n) == 0; }

// Replies of a device to a command string, concatenated (no heap: the bare-metal preset runs this).
struct Replies {
  char text[64] = {};
  std::size_t n = 0;
  bool operator==(const char* want) const { return text_is(text, n, want); }
};

}  // namespace

// ---------------------------------------------------------------------------
// Frames
// ---------------------------------------------------------------------------

TEST_CASE("frame checks: FD lengths, sendable frames, filters") {
  const std::uint8_t lens[] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};
  for (std::uint8_t dlc = 0; dlc < 16; ++dlc) {
    CHECK(fd_dlc_to_len(dlc) == lens[dlc]);
    CHECK(fd_len_to_dlc(lens[dlc]) == dlc);
  }
  CHECK(fd_len_to_dlc(9) == 0xFF);
  CHECK(fd_len_to_dlc(13) == 0xFF);
  CHECK(fd_len_to_dlc(65) == 0xFF);

  CHECK(frame_sendable(data_frame(0x7FF, 0, 8)));
  CHECK_FALSE(frame_sendable(data_frame(0x800, 0, 8)));
  CHECK(frame_sendable(data_frame(0x1FFFFFFF, kExtendedId, 0)));
  CHECK_FALSE(frame_sendable(data_frame(0x20000000, kExtendedId, 0)));
  CHECK_FALSE(frame_sendable(data_frame(0x10, 0, 9)));
  CHECK(frame_sendable(data_frame(0x10, kFd | kBitRateSwitch, 64)));
  CHECK_FALSE(frame_sendable(data_frame(0x10, kFd, 13)));
  CHECK_FALSE(frame_sendable(data_frame(0x10, kFd | kRemote, 0)));
  CHECK_FALSE(frame_sendable(data_frame(0x10, kBitRateSwitch, 8)));
  CHECK_FALSE(frame_sendable(error_frame(kErrClassBusOff, {})));

  const CanFilter filters[2] = {{0x010, 0x7F0, false}, {0x1ABCDE00, 0x1FFFFF00, true}};
  CHECK(filters_pass(filters, 0, data_frame(0x555, 0, 1)));
  CHECK(filters_pass(filters, 2, data_frame(0x01F, 0, 1)));
  CHECK_FALSE(filters_pass(filters, 2, data_frame(0x020, 0, 1)));
  CHECK_FALSE(filters_pass(filters, 2, data_frame(0x01F, kExtendedId, 1)));  // kind must match
  CHECK(filters_pass(filters, 2, data_frame(0x1ABCDE42, kExtendedId, 1)));
  CHECK(filters_pass(filters, 2, error_frame(kErrClassBusOff, {})));  // error frames always pass
}

// ---------------------------------------------------------------------------
// Error frames
// ---------------------------------------------------------------------------

TEST_CASE("error frames: every class decoded into named flags") {
  CanErrorEvent ev;
  CHECK(decode_error_frame(data_frame(0x123, 0, 8), &ev) == Status::kBadArgument);

  REQUIRE(decode_error_frame(error_frame(kErrClassTxTimeout, {}), &ev) == Status::kOk);
  CHECK(ev.has(CanErrorFlag::kTxTimeout));
  CHECK(ev.flags == (1u << static_cast<unsigned>(CanErrorFlag::kTxTimeout)));

  REQUIRE(decode_error_frame(error_frame(kErrClassLostArbitration, {17}), &ev) == Status::kOk);
  CHECK(ev.has(CanErrorFlag::kLostArbitration));
  CHECK(ev.arbitration_bit == 17);

  struct {
    std::uint8_t bit;
    CanErrorFlag flag;
  } ctrl[] = {{kErrCtrlRxOverflow, CanErrorFlag::kRxOverflow}, {kErrCtrlTxOverflow, CanErrorFlag::kTxOverflow},
              {kErrCtrlRxWarning, CanErrorFlag::kRxWarning},   {kErrCtrlTxWarning, CanErrorFlag::kTxWarning},
              {kErrCtrlRxPassive, CanErrorFlag::kRxPassive},   {kErrCtrlTxPassive, CanErrorFlag::kTxPassive},
              {kErrCtrlActive, CanErrorFlag::kBackToActive}};
  for (const auto& c : ctrl) {
    REQUIRE(decode_error_frame(error_frame(kErrClassController, {0, c.bit}), &ev) == Status::kOk);
    CHECK(ev.has(CanErrorFlag::kController));
    CHECK(ev.has(c.flag));
    CHECK(ev.controller_status == c.bit);
    int set = 0;
    for (int i = 0; i < kCanErrorFlagCount; ++i) set += ev.has(static_cast<CanErrorFlag>(i)) ? 1 : 0;
    CHECK(set == 2);
  }
  // Controller details are only read with the controller class bit.
  REQUIRE(decode_error_frame(error_frame(kErrClassBusError, {0, kErrCtrlRxPassive}), &ev) == Status::kOk);
  CHECK_FALSE(ev.has(CanErrorFlag::kRxPassive));

  REQUIRE(decode_error_frame(error_frame(kErrClassProtocol | kErrClassBusError,
                                         {0, 0, kErrProtStuff | kErrProtTx, kErrProtLocAck}),
                             &ev) == Status::kOk);
  CHECK(ev.has(CanErrorFlag::kProtocol));
  CHECK(ev.has(CanErrorFlag::kBusError));
  CHECK(ev.protocol_type == (kErrProtStuff | kErrProtTx));
  CHECK(std::strcmp(can_protocol_location_name(ev.protocol_location), "ack_slot") == 0);
  CHECK(std::strcmp(can_protocol_violation_name(kErrProtStuff), "stuff") == 0);

  REQUIRE(decode_error_frame(error_frame(kErrClassTransceiver, {0, 0, 0, 0, kErrTrxCanlShortToGnd}), &ev) == Status::kOk);
  CHECK(ev.has(CanErrorFlag::kTransceiver));
  CHECK(std::strcmp(can_transceiver_status_name(ev.transceiver_status), "canl_short_to_gnd") == 0);

  REQUIRE(decode_error_frame(error_frame(kErrClassNoAck, {}), &ev) == Status::kOk);
  CHECK(ev.has(CanErrorFlag::kNoAck));
  REQUIRE(decode_error_frame(error_frame(kErrClassBusOff, {}), &ev) == Status::kOk);
  CHECK(ev.has(CanErrorFlag::kBusOff));
  REQUIRE(decode_error_frame(error_frame(kErrClassRestarted, {}), &ev) == Status::kOk);
  CHECK(ev.has(CanErrorFlag::kRestarted));

  REQUIRE(decode_error_frame(error_frame(kErrClassController | kErrClassCounters,
                                         {0, kErrCtrlTxPassive, 0, 0, 0, 0, 130, 5}),
                             &ev) == Status::kOk);
  CHECK(ev.has_error_counters);
  CHECK(ev.tx_error_counter == 130);
  CHECK(ev.rx_error_counter == 5);
  // Without the counter class, data[6..7] are not counters.
  REQUIRE(decode_error_frame(error_frame(kErrClassBusOff, {0, 0, 0, 0, 0, 0, 200, 200}), &ev) == Status::kOk);
  CHECK_FALSE(ev.has_error_counters);

  // A short error frame reads missing bytes as 0.
  CanFrame short_frame = error_frame(kErrClassLostArbitration, {9});
  short_frame.len = 0;
  REQUIRE(decode_error_frame(short_frame, &ev) == Status::kOk);
  CHECK(ev.arbitration_bit == 0);
}

TEST_CASE("error frames: names, encode round trip, state machine, counters") {
  for (int i = 0; i < kCanErrorFlagCount; ++i) {
    const char* n = can_error_flag_name(static_cast<CanErrorFlag>(i));
    CHECK(std::strcmp(n, "unknown_can_error") != 0);
    for (int j = 0; j < i; ++j) CHECK(std::strcmp(n, can_error_flag_name(static_cast<CanErrorFlag>(j))) != 0);
  }
  CHECK(std::strcmp(can_error_flag_name(CanErrorFlag::kBusOff), "bus_off") == 0);
  CHECK(std::strcmp(can_error_state_name(CanErrorState::kErrorPassive), "error_passive") == 0);
  CHECK(std::strcmp(can_protocol_location_name(0x77), "unknown") == 0);

  CanErrorEvent in;
  in.set(CanErrorFlag::kRxPassive);
  in.set(CanErrorFlag::kNoAck);
  in.set(CanErrorFlag::kLostArbitration);
  in.arbitration_bit = 3;
  in.protocol_type = kErrProtForm;
  in.protocol_location = kErrProtLocCrcDel;
  in.has_error_counters = true;
  in.tx_error_counter = 7;
  in.rx_error_counter = 140;
  CanFrame f;
  encode_error_frame(in, &f);
  CHECK(f.flags == kErrorFrame);
  CHECK(f.len == 8);
  CHECK(f.id == (kErrClassController | kErrClassNoAck | kErrClassLostArbitration | kErrClassProtocol | kErrClassCounters));
  CanErrorEvent out;
  REQUIRE(decode_error_frame(f, &out) == Status::kOk);
  CHECK(out.has(CanErrorFlag::kRxPassive));
  CHECK(out.has(CanErrorFlag::kController));
  CHECK(out.has(CanErrorFlag::kNoAck));
  CHECK(out.has(CanErrorFlag::kProtocol));
  CHECK(out.arbitration_bit == 3);
  CHECK(out.protocol_location == kErrProtLocCrcDel);
  CHECK(out.rx_error_counter == 140);

  CanErrorState s = CanErrorState::kErrorActive;
  CanErrorEvent e;
  e.set(CanErrorFlag::kTxWarning);
  s = next_error_state(s, e);
  CHECK(s == CanErrorState::kErrorWarning);
  e = CanErrorEvent{};
  e.set(CanErrorFlag::kTxPassive);
  s = next_error_state(s, e);
  CHECK(s == CanErrorState::kErrorPassive);
  e = CanErrorEvent{};
  e.set(CanErrorFlag::kBusOff);
  s = next_error_state(s, e);
  CHECK(s == CanErrorState::kBusOff);
  e = CanErrorEvent{};
  e.has_error_counters = true;  // counters alone do not end bus-off
  CHECK(next_error_state(s, e) == CanErrorState::kBusOff);
  e = CanErrorEvent{};
  e.set(CanErrorFlag::kRestarted);
  s = next_error_state(s, e);
  CHECK(s == CanErrorState::kErrorActive);
  e = CanErrorEvent{};
  e.has_error_counters = true;
  e.tx_error_counter = 100;
  CHECK(next_error_state(s, e) == CanErrorState::kErrorWarning);
  e.tx_error_counter = 128;
  CHECK(next_error_state(s, e) == CanErrorState::kErrorPassive);
  e = CanErrorEvent{};
  e.set(CanErrorFlag::kLostArbitration);
  CHECK(next_error_state(CanErrorState::kErrorWarning, e) == CanErrorState::kErrorWarning);

  CanCounters c;
  e = CanErrorEvent{};
  e.set(CanErrorFlag::kBusOff);
  e.set(CanErrorFlag::kController);
  count_error_event(e, &c);
  count_error_event(e, &c);
  CHECK(c.error_frames == 2);
  CHECK(c.error_count(CanErrorFlag::kBusOff) == 2);
  CHECK(c.error_count(CanErrorFlag::kController) == 2);
  CHECK(c.error_count(CanErrorFlag::kNoAck) == 0);
}

// ---------------------------------------------------------------------------
// slcan
// ---------------------------------------------------------------------------

TEST_CASE("slcan: bit rate codes and status flags") {
  CHECK(slcan_bitrate_code(10000) == 0);
  CHECK(slcan_bitrate_code(500000) == 6);
  CHECK(slcan_bitrate_code(1000000) == 8);
  CHECK(slcan_bitrate_code(83333) == -1);
  CHECK(slcan_bitrate_from_code(7) == 800000);
  CHECK(slcan_bitrate_from_code(9) == 0);
  CHECK(slcan_data_bitrate_code(5000000) == 5);
  CHECK(slcan_data_bitrate_code(3000000) == -1);

  CanErrorEvent ev;
  CHECK_FALSE(slcan_status_to_event(0, &ev));
  REQUIRE(slcan_status_to_event(kSlcanStatusErrorPassive | kSlcanStatusBusError | kSlcanStatusDataOverrun, &ev));
  CHECK(ev.has(CanErrorFlag::kRxPassive));
  CHECK(ev.has(CanErrorFlag::kTxPassive));
  CHECK(ev.has(CanErrorFlag::kBusError));
  CHECK(ev.has(CanErrorFlag::kRxOverflow));
  CHECK(ev.has(CanErrorFlag::kController));
  CHECK_FALSE(ev.has(CanErrorFlag::kBusOff));
  REQUIRE(slcan_status_to_event(kSlcanStatusArbitrationLost, &ev));
  CHECK(ev.has(CanErrorFlag::kLostArbitration));
  CHECK_FALSE(ev.has(CanErrorFlag::kController));
  CanErrorEvent bus_off;
  bus_off.set(CanErrorFlag::kBusOff);
  CHECK(slcan_status_from_event(bus_off) == (kSlcanStatusErrorPassive | kSlcanStatusBusError));
}

TEST_CASE("slcan: frame encode / decode round trips") {
  const CanFrame frames[] = {
      data_frame(0x000, 0, 0),
      data_frame(0x7FF, 0, 8),
      data_frame(0x123, 0, 3),
      data_frame(0x1FFFFFFF, kExtendedId, 8),
      data_frame(0x00000001, kExtendedId, 1),
      data_frame(0x321, kRemote, 5),
      data_frame(0x1234567, kExtendedId | kRemote, 0),
      data_frame(0x011, kFd, 12),
      data_frame(0x7FF, kFd | kBitRateSwitch, 64),
      data_frame(0x1ABCDEF0, kFd | kExtendedId, 48),
      data_frame(0x1ABCDEF0, kFd | kExtendedId | kBitRateSwitch, 0),
  };
  for (const CanFrame& f : frames) {
    for (int ts = 0; ts < 2; ++ts) {
      char line[kSlcanMaxLine + 1];
      std::size_t n = 0;
      REQUIRE(slcan_encode_frame(f, true, ts == 1, 0xEA5F, line, sizeof line, &n) == SlcanError::kOk);
      REQUIRE(n >= 2);
      CHECK(line[n - 1] == '\r');
      CanFrame back;
      bool has_ts = false;
      std::uint16_t ms = 0;
      REQUIRE(slcan_decode_frame(line, n - 1, &back, &has_ts, &ms) == SlcanError::kOk);
      CHECK(same_frame(f, back));
      CHECK(has_ts == (ts == 1));
      if (ts == 1) CHECK(ms == 0xEA5F);
    }
  }
  // Exact text of the LAWICEL forms.
  char line[kSlcanMaxLine + 1];
  std::size_t n = 0;
  CanFrame f = data_frame(0x123, 0, 2);
  f.data[0] = 0xDE;
  f.data[1] = 0xAD;
  REQUIRE(slcan_encode_frame(f, false, false, 0, line, sizeof line, &n) == SlcanError::kOk);
  CHECK(text_is(line, n, "t1232DEAD\r"));
  REQUIRE(slcan_encode_frame(data_frame(0x12ABCDEF, kExtendedId | kRemote, 4), false, true, 0x0102, line, sizeof line, &n) ==
          SlcanError::kOk);
  CHECK(text_is(line, n, "R12ABCDEF40102\r"));
  REQUIRE(slcan_encode_frame(data_frame(0x7FF, kFd | kBitRateSwitch, 12, 0), true, false, 0, line, sizeof line, &n) ==
          SlcanError::kOk);
  CHECK(text_is(line, 5, "b7FF9"));
  CHECK(n == 5 + 24 + 1);
  // Lower-case hex is read too.
  CanFrame back;
  REQUIRE(decode("t1232dead", &back) == SlcanError::kOk);
  CHECK(back.data[1] == 0xAD);
}

TEST_CASE("slcan: every refused frame and malformed line") {
  char line[kSlcanMaxLine + 1];
  std::size_t n = 0;
  CHECK(slcan_encode_frame(data_frame(0x800, 0, 1), true, false, 0, line, sizeof line, &n) == SlcanError::kBadFrame);
  CHECK(slcan_encode_frame(error_frame(kErrClassBusOff, {}), true, false, 0, line, sizeof line, &n) == SlcanError::kBadFrame);
  CHECK(slcan_encode_frame(data_frame(0x10, kFd, 8), false, false, 0, line, sizeof line, &n) == SlcanError::kFdNotEnabled);
  CHECK(slcan_encode_frame(data_frame(0x10, 0, 8), true, false, 0, line, 21, &n) == SlcanError::kBufferTooSmall);
  CHECK(slcan_encode_frame(data_frame(0x10, 0, 8), true, false, 0, line, 22, &n) == SlcanError::kOk);

  CanFrame f;
  CHECK(decode("", &f) == SlcanError::kUnknownLine);
  CHECK(decode("x123", &f) == SlcanError::kUnknownLine);
  CHECK(decode("t12", &f) == SlcanError::kTruncated);
  CHECK(decode("t123", &f) == SlcanError::kTruncated);
  CHECK(decode("t1232DE", &f) == SlcanError::kTruncated);
  CHECK(decode("T1234567", &f) == SlcanError::kTruncated);
  CHECK(decode("t12G1AA", &f) == SlcanError::kBadHex);
  CHECK(decode("t123XAA", &f) == SlcanError::kBadHex);
  CHECK(decode("t1231AZ", &f) == SlcanError::kBadHex);
  CHECK(decode("t1231AA12G4", &f) == SlcanError::kBadHex);  // the timestamp
  CHECK(decode("t1231AA1", &f) == SlcanError::kBadLength);
  CHECK(decode("t1231AA12345", &f) == SlcanError::kBadLength);
  CHECK(decode("t1239001122334455667788", &f) == SlcanError::kBadDlc);
  CHECK(decode("r123F", &f) == SlcanError::kBadDlc);
  CHECK(decode("t8001AA", &f) == SlcanError::kBadId);
  CHECK(decode("T200000001AA", &f) == SlcanError::kBadId);
  // FD DLC F is 64 bytes: 128 hex digits needed.
  CHECK(decode("d123F00", &f) == SlcanError::kTruncated);
  for (int i = 0; i < kSlcanErrorCount; ++i) {
    CHECK(std::strcmp(slcan_error_name(static_cast<SlcanError>(i)), "unknown_slcan_error") != 0);
  }
}

TEST_CASE("slcan: the line reader survives garbage, BEL and overlong lines") {
  SlcanLineReader r;
  auto feed = [&](const char* s, int* lines, int* bels, char* last) {
    for (std::size_t i = 0; s[i] != '\0'; ++i) {
      const SlcanLineReader::Event e = r.push(static_cast<std::uint8_t>(s[i]));
      if (e == SlcanLineReader::Event::kLine) {
        ++*lines;
        std::strcpy(last, r.line());
      }
      if (e == SlcanLineReader::Event::kBel) ++*bels;
    }
  };
  int lines = 0, bels = 0;
  char last[kSlcanMaxLine + 1] = {};
  feed("t1\x01" "t1230\r", &lines, &bels, last);  // garbage inside a line: that line dropped, next read
  CHECK(lines == 1);
  CHECK(std::strcmp(last, "t1230") == 0);
  CHECK(r.garbage_bytes() == 1);
  CHECK(r.dropped_lines() == 1);
  feed("\x07", &lines, &bels, last);
  CHECK(bels == 1);
  feed("t12\x07", &lines, &bels, last);  // a BEL ends a partial line
  CHECK(bels == 2);
  CHECK(r.dropped_lines() == 2);
  feed("\r", &lines, &bels, last);  // CR alone: an OK reply (empty line)
  CHECK(lines == 2);
  CHECK(std::strlen(last) == 0);
  feed("z\r\n", &lines, &bels, last);  // LF ignored
  CHECK(lines == 3);
  CHECK(std::strcmp(last, "z") == 0);
  char longline[400];
  std::memset(longline, 'A', 300);
  longline[300] = '\r';
  longline[301] = '\0';
  feed(longline, &lines, &bels, last);
  CHECK(lines == 3);
  CHECK(r.overlong_lines() == 1);
  feed("t1230\r", &lines, &bels, last);
  CHECK(lines == 4);
}

TEST_CASE("slcan device: set-up, frames, refusals, status, received frames") {
  SlcanDevice dev;
  SlcanDeviceOutput out;
  auto cmd = [&](const char* s) {
    Replies r;
    for (std::size_t i = 0; s[i] != '\0'; ++i) {
      if (dev.push(static_cast<std::uint8_t>(s[i]), &out)) {
        std::memcpy(r.text + r.n, out.reply, out.reply_len);
        r.n += out.reply_len;
      }
    }
    return r;
  };
  const char* bel = "\a";
  CHECK(cmd("O\r") == bel);  // no bit rate yet
  CHECK(cmd("C\r") == bel);  // not open
  CHECK(cmd("S9\r") == bel);
  CHECK(cmd("S8\r") == "\r");
  CHECK(dev.bitrate() == 1000000u);
  CHECK(cmd("Y3\r") == bel);
  CHECK(cmd("Y5\r") == "\r");
  CHECK(dev.data_bitrate() == 5000000u);
  CHECK(cmd("Z1\r") == "\r");
  CHECK(cmd("t1230\r") == bel);  // closed
  CHECK(cmd("O\r") == "\r");
  CHECK(dev.is_open());
  CHECK(cmd("S6\r") == bel);  // no set-up while open
  CHECK(cmd("Z0\r") == bel);
  CHECK(cmd("t1232DEAD\r") == "z\r");
  CHECK(out.has_frame);
  CHECK(out.frame.id == 0x123u);
  CHECK(out.frame.len == 2);
  CHECK(out.frame.data[1] == 0xAD);
  CHECK(cmd("T0000ABCD0\r") == "Z\r");
  CHECK((out.frame.flags & kExtendedId) != 0);
  CHECK(cmd("b1238") == "");  // nothing until CR
  CHECK(cmd("0011223344556677\r") == "z\r");
  CHECK((out.frame.flags & (kFd | kBitRateSwitch)) == (kFd | kBitRateSwitch));
  CHECK(cmd("t12G0\r") == bel);
  CHECK(dev.counters().error_count(SlcanError::kBadHex) == 1);
  CHECK(cmd("q\r") == bel);
  CHECK(dev.counters().error_count(SlcanError::kUnknownLine) == 1);
  CHECK(cmd("V\r") == "V1013\r");
  CHECK(cmd("N\r") == "NDC01\r");
  CHECK(cmd("F\r") == "F00\r");
  dev.raise_status(kSlcanStatusErrorPassive | kSlcanStatusBusError);
  CHECK(cmd("F\r") == "FA0\r");
  CHECK(cmd("F\r") == "F00\r");  // read clears
  CHECK(dev.counters().frames_from_host == 3);

  char line[kSlcanMaxLine + 1];
  std::size_t n = 0;
  CanFrame rx = data_frame(0x456, 0, 1, 0x5A);
  REQUIRE(dev.encode_received(rx, 61234, line, sizeof line, &n) == SlcanError::kOk);
  CHECK(text_is(line, n, "t45615A04D2\r"));  // 61234 ms mod 60000 = 1234 = 0x04D2
  CHECK(cmd("C\r") == "\r");
  REQUIRE(dev.encode_received(rx, 0, line, sizeof line, &n) == SlcanError::kOk);
  CHECK(n == 0);  // closed: nothing goes to the host
  CHECK(cmd("L\r") == "\r");
  CHECK(dev.listen_only());
  CHECK(cmd("t1230\r") == bel);  // listen-only sends nothing

  SlcanDeviceConfig classic;
  classic.fd_capable = false;
  SlcanDevice dev2(classic);
  Replies r2;
  for (const char* s = "S8\rY5\rO\rd1230\r"; *s != '\0'; ++s) {
    if (dev2.push(static_cast<std::uint8_t>(*s), &out)) {
      std::memcpy(r2.text + r2.n, out.reply, out.reply_len);
      r2.n += out.reply_len;
    }
  }
  CHECK(r2 == "\r\a\r\a");
  CHECK(dev2.counters().error_count(SlcanError::kFdNotEnabled) == 2);
}

// ---------------------------------------------------------------------------
// can-utils log
// ---------------------------------------------------------------------------

TEST_CASE("can log: the documented lines, written exactly") {
  char out[kLogMaxLine];
  std::size_t n = 0;
  CanFrame f = data_frame(0x123, 0, 4);
  const std::uint8_t dead[] = {0xDE, 0xAD, 0xBE, 0xEF};
  std::memcpy(f.data, dead, 4);
  REQUIRE(format_can_log_line(f, 1700000000123456ull, "can0", out, sizeof out, &n) == CanLogError::kOk);
  CHECK(text_is(out, n, "(1700000000.123456) can0 123#DEADBEEF\n"));
  CHECK(out[n] == '\0');

  REQUIRE(format_can_log_line(data_frame(0x00000ABC, kExtendedId, 0), 5, "vcan0", out, sizeof out, &n) == CanLogError::kOk);
  CHECK(text_is(out, n, "(0000000000.000005) vcan0 00000ABC#\n"));
  REQUIRE(format_can_log_line(data_frame(0x123, kRemote, 0), 0, "can0", out, sizeof out, &n) == CanLogError::kOk);
  CHECK(text_is(out, n, "(0000000000.000000) can0 123#R\n"));
  REQUIRE(format_can_log_line(data_frame(0x123, kRemote, 3), 0, "can0", out, sizeof out, &n) == CanLogError::kOk);
  CHECK(text_is(out, n, "(0000000000.000000) can0 123#R3\n"));
  CanFrame fd = data_frame(0x123, kFd | kBitRateSwitch, 12, 0);
  REQUIRE(format_can_log_line(fd, 1000000, "can1", out, sizeof out, &n) == CanLogError::kOk);
  CHECK(text_is(out, n, "(0000000001.000000) can1 123##100070E151C232A31383F464D\n"));
  CanFrame fd_esi = data_frame(0x7FF, kFd | kErrorStateIndicator, 0);
  REQUIRE(format_can_log_line(fd_esi, 0, "can0", out, sizeof out, &n) == CanLogError::kOk);
  CHECK(text_is(out, n, "(0000000000.000000) can0 7FF##2\n"));
  REQUIRE(format_can_log_line(error_frame(kErrClassBusError, {}), 0, "can0", out, sizeof out, &n) == CanLogError::kOk);
  CHECK(text_is(out, n, "(0000000000.000000) can0 20000080#0000000000000000\n"));

  // Refusals.
  CHECK(format_can_log_line(f, 0, "can0", out, 38, &n) == CanLogError::kBufferTooSmall);
  CHECK(format_can_log_line(f, 0, "can0", out, 39, &n) == CanLogError::kOk);
  CHECK(format_can_log_line(data_frame(0x800, 0, 0), 0, "can0", out, sizeof out, &n) == CanLogError::kBadFrame);
  CHECK(format_can_log_line(data_frame(0x10, kFd, 13), 0, "can0", out, sizeof out, &n) == CanLogError::kBadFrame);
  CHECK(format_can_log_line(data_frame(0x10, kErrorStateIndicator, 1), 0, "can0", out, sizeof out, &n) == CanLogError::kBadFrame);
  CHECK(format_can_log_line(f, 0, "", out, sizeof out, &n) == CanLogError::kBadFrame);
  CHECK(format_can_log_line(f, 0, "a_very_long_name0", out, sizeof out, &n) == CanLogError::kBadFrame);
}

TEST_CASE("can log: write / parse round trips") {
  const CanFrame frames[] = {
      data_frame(0x000, 0, 0),
      data_frame(0x7FF, 0, 8),
      data_frame(0x1FFFFFFF, kExtendedId, 8),
      data_frame(0x5, kExtendedId, 2),
      data_frame(0x321, kRemote, 0),
      data_frame(0x321, kRemote, 8),
      data_frame(0x1234, kExtendedId | kRemote, 2),
      data_frame(0x100, kFd, 0),
      data_frame(0x101, kFd | kBitRateSwitch, 64),
      data_frame(0x1ABCDE, kFd | kExtendedId | kErrorStateIndicator, 20),
      error_frame(kErrClassController | kErrClassCounters, {0, kErrCtrlTxPassive, 0, 0, 0, 0, 135, 2}),
  };
  std::uint64_t ts = 1700000000000000ull;
  for (const CanFrame& f : frames) {
    char out[kLogMaxLine];
    std::size_t n = 0;
    REQUIRE(format_can_log_line(f, ts, "can0", out, sizeof out, &n) == CanLogError::kOk);
    CanLogRecord r;
    REQUIRE(parse_can_log_line(out, n, &r) == CanLogError::kOk);
    CHECK(same_frame(f, r.frame));
    CHECK(r.timestamp_us == ts);
    CHECK(r.frame.timestamp_us == ts);
    CHECK(std::strcmp(r.interface, "can0") == 0);
    CHECK(r.direction == 0);
    ts += 999;
  }
}

TEST_CASE("can log: what can-utils writes is read") {
  CanLogRecord r;
  REQUIRE(parse("(1700000000.123456) can0 123#DEADBEEF", &r) == CanLogError::kOk);
  CHECK(r.frame.id == 0x123u);
  CHECK(r.frame.len == 4);
  CHECK(r.frame.data[3] == 0xEF);
  REQUIRE(parse("(1700000000.123456) can0 123#11.22.3344\r\n", &r) == CanLogError::kOk);  // '.' separators, CRLF
  CHECK(r.frame.len == 4);
  CHECK(r.frame.data[2] == 0x33);
  REQUIRE(parse("(1797842283.217897) can0 12345678#0102 R", &r) == CanLogError::kOk);  // asc2log's direction
  CHECK(r.direction == 'R');
  CHECK(r.frame.flags == kExtendedId);
  REQUIRE(parse("(1.000001) slcan0 7A1#r", &r) == CanLogError::kOk);
  CHECK(r.frame.flags == kRemote);
  CHECK(r.timestamp_us == 1000001u);
  REQUIRE(parse("(0.000000) can0 123#1122334455667788_E", &r) == CanLogError::kOk);
  CHECK(r.frame.len == 8);
  REQUIRE(parse("(0.000000) can0 123##3", &r) == CanLogError::kOk);
  CHECK(r.frame.flags == (kFd | kBitRateSwitch | kErrorStateIndicator));
  REQUIRE(parse("(0.000000) can0 32345678#0000000000000000", &r) == CanLogError::kOk);  // error flag set in 8 digits
  CHECK(r.frame.flags == kErrorFrame);
  CHECK(r.frame.id == 0x12345678u);
  REQUIRE(parse("(0.000000) can0 123# T", &r) == CanLogError::kOk);
  CHECK(r.direction == 'T');
  CHECK(r.frame.len == 0);
}

TEST_CASE("can log: every malformed line has its name") {
  CanLogRecord r;
  CHECK(parse("", &r) == CanLogError::kEmpty);
  CHECK(parse("   \r\n", &r) == CanLogError::kEmpty);
  CHECK(parse("1700000000.1 can0 123#", &r) == CanLogError::kNoTimestamp);
  CHECK(parse("(1700000000.12345) can0 123#", &r) == CanLogError::kBadTimestamp);
  CHECK(parse("(1700000000.1234567) can0 123#", &r) == CanLogError::kBadTimestamp);
  CHECK(parse("(.123456) can0 123#", &r) == CanLogError::kBadTimestamp);
  CHECK(parse("(1700000000) can0 123#", &r) == CanLogError::kBadTimestamp);
  CHECK(parse("(1700000000.123456 can0 123#", &r) == CanLogError::kBadTimestamp);
  CHECK(parse("(12345678901234.000000) can0 123#", &r) == CanLogError::kBadTimestamp);
  CHECK(parse("(1.000000)", &r) == CanLogError::kNoInterface);
  CHECK(parse("(1.000000) a_very_long_name0 123#", &r) == CanLogError::kBadInterface);
  CHECK(parse("(1.000000) can0", &r) == CanLogError::kNoFrame);
  CHECK(parse("(1.000000) can0   ", &r) == CanLogError::kNoFrame);
  CHECK(parse("(1.000000) can0 12#00", &r) == CanLogError::kBadId);
  CHECK(parse("(1.000000) can0 1234#00", &r) == CanLogError::kBadId);
  CHECK(parse("(1.000000) can0 12G#00", &r) == CanLogError::kBadId);
  CHECK(parse("(1.000000) can0 800#00", &r) == CanLogError::kIdOutOfRange);
  CHECK(parse("(1.000000) can0 40000000#00", &r) == CanLogError::kIdOutOfRange);
  CHECK(parse("(1.000000) can0 123", &r) == CanLogError::kNoSeparator);
  CHECK(parse("(1.000000) can0 123 R", &r) == CanLogError::kNoSeparator);
  CHECK(parse("(1.000000) can0 123#0G", &r) == CanLogError::kBadHex);
  CHECK(parse("(1.000000) can0 123#00X1", &r) == CanLogError::kBadHex);
  CHECK(parse("(1.000000) can0 123##X00", &r) == CanLogError::kBadHex);
  CHECK(parse("(1.000000) can0 123##", &r) == CanLogError::kBadHex);
  CHECK(parse("(1.000000) can0 123#001", &r) == CanLogError::kOddHexDigits);
  CHECK(parse("(1.000000) can0 123#0", &r) == CanLogError::kOddHexDigits);
  CHECK(parse("(1.000000) can0 123#001122334455667788", &r) == CanLogError::kTooMuchData);
  char big[300];
  std::strcpy(big, "(1.000000) can0 123##0");
  for (int i = 0; i < 65; ++i) std::strcat(big, "AB");
  CHECK(parse(big, &r) == CanLogError::kTooMuchData);
  CHECK(parse("(1.000000) can0 123##0001122334455667788AA", &r) == CanLogError::kBadFdLength);  // 9 bytes
  CHECK(parse("(1.000000) can0 123#R9", &r) == CanLogError::kBadRemote);
  CHECK(parse("(1.000000) can0 123##0R", &r) == CanLogError::kBadRemote);
  CHECK(parse("(1.000000) can0 20000040#R", &r) == CanLogError::kBadRemote);
  CHECK(parse("(1.000000) can0 123#11223344_9", &r) == CanLogError::kBadDlcSuffix);
  CHECK(parse("(1.000000) can0 123#1122334455667788_3", &r) == CanLogError::kBadDlcSuffix);
  CHECK(parse("(1.000000) can0 123#00 extra", &r) == CanLogError::kTrailingGarbage);
  CHECK(parse("(1.000000) can0 123#00 R R", &r) == CanLogError::kTrailingGarbage);
  for (int i = 0; i < kCanLogErrorCount; ++i) {
    CHECK(std::strcmp(can_log_error_name(static_cast<CanLogError>(i)), "unknown_can_log_error") != 0);
  }
}

// Found by fuzzing (fuzz/fuzz_can_log.cpp): a NUL (or another control character) was taken
// into the interface name, so the record's C-string name read back as another name (here
// an empty one, which format_can_log_line then refused): the line is malformed.
TEST_CASE("can log: a control character in the interface name is bad_interface") {
  CanLogRecord r;
  const char nul_first[] = "(1700000000.003000) \0can0 2000F004#00040000000000000";
  CHECK(parse_can_log_line(nul_first, sizeof nul_first - 1, &r) == CanLogError::kBadInterface);
  const char nul_inside[] = "(1.000000) ca\0n0 123#00";
  CHECK(parse_can_log_line(nul_inside, sizeof nul_inside - 1, &r) == CanLogError::kBadInterface);
  CHECK(parse("(1.000000) ca\x01n0 123#00", &r) == CanLogError::kBadInterface);
  CHECK(parse("(1.000000) can\x7F 123#00", &r) == CanLogError::kBadInterface);
  REQUIRE(parse("(1.000000) vcan-0.\xC3\xA9 123#00", &r) == CanLogError::kOk);  // any other byte is a name
  CHECK(std::strcmp(r.interface, "vcan-0.\xC3\xA9") == 0);
}

TEST_CASE("can log: the reader replays good lines and counts bad ones") {
  const char text[] =
      "(1700000000.000100) can0 001#01\n"
      "\n"
      "(1700000000.000200) can0 002#0\n"
      "garbage\n"
      "(1700000000.000300) can1 12345678##1AABB\r\n"
      "(1700000000.000400) can0 003#R";
  CanLogReader reader(text, sizeof text - 1);
  CanLogRecord r;
  REQUIRE(reader.next(&r));
  CHECK(r.frame.id == 1u);
  REQUIRE(reader.next(&r));
  CHECK(r.frame.id == 0x12345678u);
  CHECK(std::strcmp(r.interface, "can1") == 0);
  CHECK(r.frame.len == 2);
  REQUIRE(reader.next(&r));
  CHECK(r.frame.flags == kRemote);
  CHECK_FALSE(reader.next(&r));
  CHECK(reader.lines() == 6);
  CHECK(reader.records() == 3);
  CHECK(reader.rejected() == 2);
  CHECK(reader.error_count(CanLogError::kOddHexDigits) == 1);
  CHECK(reader.error_count(CanLogError::kNoTimestamp) == 1);
  CHECK(reader.last_rejected_line() == 4);
}
