// Feetech STS codec and streaming parser (SPEC.md section 5): every instruction's
// bytes, checksum, words, sign-magnitude fields, every error bit, and a parser that
// resynchronises after garbage, split reads, corrupt and truncated packets.
#include <doctest/doctest.h>

#include <cstring>

#include "dreamchunk/hal/feetech/protocol.hpp"
#include "dreamchunk/hal/feetech/sts3215_registers.hpp"

using namespace dc::hal;
using namespace dc::hal::feetech;

namespace {

// The checksum as the SPEC states it, written out independently of the codec.
std::uint8_t spec_checksum(const std::uint8_t* pkt, std::size_t total) {
  unsigned sum = 0;
  for (std::size_t i = 2; i + 1 < total; ++i) sum += pkt[i];
  return static_cast<std::uint8_t>(~sum & 0xFFu);
}

template <std::size_t N>
bool equals(const std::uint8_t* got, std::size_t size, const std::uint8_t (&want)[N]) {
  return size == N && std::memcmp(got, want, N) == 0;
}

int feed_all(PacketParser& p, const std::uint8_t* data, std::size_t n, Packet* out, int max_out) {
  int found = 0;
  for (std::size_t i = 0; i < n; ++i) {
    p.feed(data[i]);
    while (p.next()) {
      if (found < max_out) {
        out[found] = p.packet();
        // params point into the parser: copy what the test needs before the next feed
        out[found].params = nullptr;
      }
      ++found;
    }
  }
  return found;
}

}  // namespace

TEST_CASE("instruction packets match the SPEC byte for byte") {
  std::uint8_t b[64];
  std::size_t n = 0;

  REQUIRE(encode_ping(1, b, sizeof b, &n) == Status::kOk);
  const std::uint8_t ping[] = {0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB};
  CHECK(equals(b, n, ping));

  REQUIRE(encode_read(1, 56, 2, b, sizeof b, &n) == Status::kOk);
  const std::uint8_t read[] = {0xFF, 0xFF, 0x01, 0x04, 0x02, 0x38, 0x02, 0xBE};
  CHECK(equals(b, n, read));

  const std::uint8_t goal[2] = {0x00, 0x08};  // 2048, little-endian
  REQUIRE(encode_write(1, 42, goal, 2, b, sizeof b, &n) == Status::kOk);
  const std::uint8_t write[] = {0xFF, 0xFF, 0x01, 0x05, 0x03, 0x2A, 0x00, 0x08, 0xC4};
  CHECK(equals(b, n, write));

  REQUIRE(encode_reg_write(1, 42, goal, 2, b, sizeof b, &n) == Status::kOk);
  const std::uint8_t reg_write[] = {0xFF, 0xFF, 0x01, 0x05, 0x04, 0x2A, 0x00, 0x08, 0xC3};
  CHECK(equals(b, n, reg_write));

  REQUIRE(encode_action(kBroadcastId, b, sizeof b, &n) == Status::kOk);
  const std::uint8_t action[] = {0xFF, 0xFF, 0xFE, 0x02, 0x05, 0xFA};
  CHECK(equals(b, n, action));

  REQUIRE(encode_reset(1, b, sizeof b, &n) == Status::kOk);
  const std::uint8_t reset[] = {0xFF, 0xFF, 0x01, 0x02, 0x0A, 0xF2};
  CHECK(equals(b, n, reset));
}

TEST_CASE("sync write of 6 goal positions is 26 bytes, sync read 14, each reply 8 (SPEC wire budget)") {
  const std::uint8_t ids[6] = {1, 2, 3, 4, 5, 6};
  std::uint8_t data[12];
  for (int i = 0; i < 6; ++i) put_u16(data + 2 * i, static_cast<std::uint16_t>(1000 + 100 * i));
  std::uint8_t b[64];
  std::size_t n = 0;
  REQUIRE(encode_sync_write(42, 2, ids, 6, data, b, sizeof b, &n) == Status::kOk);
  CHECK(n == 26);
  CHECK(n == sync_write_size(2, 6));
  CHECK(b[2] == kBroadcastId);
  CHECK(b[3] == (2 + 1) * 6 + 4);
  CHECK(b[4] == 0x83);
  CHECK(b[5] == 42);
  CHECK(b[6] == 2);
  for (int i = 0; i < 6; ++i) {
    CHECK(b[7 + 3 * i] == ids[i]);
    CHECK(get_u16(b + 8 + 3 * i) == 1000 + 100 * i);
  }
  CHECK(b[n - 1] == spec_checksum(b, n));

  REQUIRE(encode_sync_read(56, 2, ids, 6, b, sizeof b, &n) == Status::kOk);
  CHECK(n == 14);
  CHECK(b[3] == 6 + 4);
  CHECK(b[4] == 0x82);
  CHECK(b[5] == 56);
  CHECK(b[6] == 2);
  CHECK(std::memcmp(b + 7, ids, 6) == 0);
  CHECK(b[n - 1] == spec_checksum(b, n));

  const std::uint8_t pos[2] = {0x34, 0x12};
  REQUIRE(encode_status(3, 0, pos, 2, b, sizeof b, &n) == Status::kOk);
  CHECK(n == 8);
  CHECK(status_size(2) == 8);
  CHECK(sync_write_size(2, 6) + sync_read_size(6) + 6 * status_size(2) == 88);
  CHECK(wire_time_us(88, 1000000) == 880);
  CHECK(wire_time_us(1, 115200) == 87);  // rounded up
}

TEST_CASE("encoders refuse small buffers and impossible arguments with named errors") {
  std::uint8_t b[8];
  std::size_t n = 99;
  const std::uint8_t d[4] = {1, 2, 3, 4};
  const std::uint8_t ids[3] = {1, 2, 3};
  CHECK(encode_write(1, 42, d, 4, b, sizeof b, &n) == Status::kBufferTooSmall);  // needs 11
  CHECK(n == 0);
  CHECK(encode_sync_write(42, 2, ids, 3, d, b, sizeof b, &n) == Status::kBufferTooSmall);
  CHECK(encode_sync_read(56, 2, ids, 3, b, 5, &n) == Status::kBufferTooSmall);
  CHECK(encode_read(kBroadcastId, 56, 2, b, sizeof b, &n) == Status::kBadArgument);
  CHECK(encode_read(1, 56, 0, b, sizeof b, &n) == Status::kBadArgument);
  CHECK(encode_write(0xFF, 42, d, 1, b, sizeof b, &n) == Status::kBadArgument);
  CHECK(encode_write(1, 42, d, 0, b, sizeof b, &n) == Status::kBadArgument);
  const std::uint8_t bad_ids[2] = {1, kBroadcastId};
  std::uint8_t big[64];
  CHECK(encode_sync_read(56, 2, bad_ids, 2, big, sizeof big, &n) == Status::kBadArgument);
  CHECK(encode_sync_write(42, 2, ids, 0, d, big, sizeof big, &n) == Status::kBadArgument);
  std::uint8_t huge[300] = {};
  CHECK(encode_packet(1, 3, huge, 254, big, sizeof big, &n) == Status::kBadArgument);
  CHECK(std::strcmp(status_name(Status::kBufferTooSmall), "buffer_too_small") == 0);
  CHECK(std::strcmp(status_name(Status::kBadArgument), "bad_argument") == 0);
  CHECK(std::strcmp(status_name(Status::kIoError), "io_error") == 0);
}

TEST_CASE("little-endian words and sign-magnitude fields") {
  std::uint8_t w[2];
  put_u16(w, 0xABCD);
  CHECK(w[0] == 0xCD);
  CHECK(w[1] == 0xAB);
  CHECK(get_u16(w) == 0xABCD);

  // bit 15: position, speed, current
  CHECK(encode_sign_magnitude(100, 15) == 100);
  CHECK(encode_sign_magnitude(-100, 15) == 0x8064);
  CHECK(decode_sign_magnitude(0x8064, 15) == -100);
  CHECK(decode_sign_magnitude(0x0FFF, 15) == 4095);
  // bit 10: load (|load| <= 1023)
  CHECK(encode_sign_magnitude(-500, 10) == (0x400 | 500));
  CHECK(decode_sign_magnitude(0x400 | 500, 10) == -500);
  CHECK(encode_sign_magnitude(5000, 10) == 1023);  // saturates
  // bit 11: homing offset (|offset| <= 2047)
  CHECK(encode_sign_magnitude(-2047, 11) == 0x0FFF);
  CHECK(decode_sign_magnitude(0x0FFF, 11) == -2047);
  CHECK(decode_sign_magnitude(0x0800, 11) == 0);  // "negative zero"
  for (int v = -2047; v <= 2047; v += 89) CHECK(decode_sign_magnitude(encode_sign_magnitude(v, 11), 11) == v);
}

TEST_CASE("every error bit has a name") {
  CHECK(std::strcmp(servo_fault_name(ServoFault::kVoltage), "voltage") == 0);
  CHECK(std::strcmp(servo_fault_name(ServoFault::kAngle), "angle") == 0);
  CHECK(std::strcmp(servo_fault_name(ServoFault::kOverheat), "overheat") == 0);
  CHECK(std::strcmp(servo_fault_name(ServoFault::kOvercurrent), "overcurrent") == 0);
  CHECK(std::strcmp(servo_fault_name(ServoFault::kOverload), "overload") == 0);
  for (ServoFault f : kAllServoFaults) {
    const auto bits = static_cast<std::uint8_t>(f);
    int bit = 0;
    while (((bits >> bit) & 1) == 0) ++bit;
    CHECK(std::strcmp(error_bit_name(bit), servo_fault_name(f)) == 0);
    CHECK(has_fault(bits, f));
  }
  char text[64];
  describe_error_bits(0x21, text, sizeof text);
  CHECK(std::strcmp(text, "voltage|overload") == 0);
  describe_error_bits(0, text, sizeof text);
  CHECK(std::strcmp(text, "none") == 0);
  describe_error_bits(0x10, text, sizeof text);
  CHECK(std::strcmp(text, "error_bit_4") == 0);
  describe_error_bits(0xFF, text, 12);  // truncated at a name boundary, NUL-terminated
  CHECK(std::strcmp(text, "voltage") == 0);

  // A status packet carrying each bit parses with the bit intact.
  for (int bit = 0; bit < 8; ++bit) {
    std::uint8_t b[16];
    std::size_t n = 0;
    const std::uint8_t data[2] = {0x00, 0x08};
    REQUIRE(encode_status(2, static_cast<std::uint8_t>(1u << bit), data, 2, b, sizeof b, &n) == Status::kOk);
    PacketParser p;
    for (std::size_t i = 0; i < n; ++i) p.feed(b[i]);
    REQUIRE(p.next());
    CHECK(p.packet().code == (1u << bit));
    CHECK(p.packet().id == 2);
    CHECK(get_u16(p.packet().params) == 2048);
  }
}

TEST_CASE("parser: byte-at-a-time split reads, back-to-back packets") {
  std::uint8_t stream[64];
  std::size_t n = 0, k = 0;
  const std::uint8_t d1[2] = {0x10, 0x02};
  REQUIRE(encode_status(1, 0, d1, 2, stream, sizeof stream, &k) == Status::kOk);
  n += k;
  REQUIRE(encode_status(2, 0x20, d1, 2, stream + n, sizeof stream - n, &k) == Status::kOk);
  n += k;
  REQUIRE(encode_ping(7, stream + n, sizeof stream - n, &k) == Status::kOk);
  n += k;
  PacketParser p;
  Packet got[4];
  CHECK(feed_all(p, stream, n, got, 4) == 3);
  CHECK(got[0].id == 1);
  CHECK(got[1].id == 2);
  CHECK(got[1].code == 0x20);
  CHECK(got[2].id == 7);
  CHECK(got[2].code == 0x01);
  CHECK(got[2].count == 0);
  CHECK(p.counters().garbage_bytes == 0);
  CHECK(p.counters().bad_checksums == 0);
}

TEST_CASE("parser resynchronises after garbage, bad checksums and false headers") {
  std::uint8_t good[16];
  std::size_t gn = 0;
  const std::uint8_t d[2] = {0x00, 0x07};
  REQUIRE(encode_status(4, 0, d, 2, good, sizeof good, &gn) == Status::kOk);

  SUBCASE("garbage, including lone FFs and FF FF FF, before a packet") {
    std::uint8_t s[64];
    const std::uint8_t junk[] = {0x00, 0x13, 0xFF, 0x42, 0xFF, 0xFF, 0xFF};
    std::memcpy(s, junk, sizeof junk);
    std::memcpy(s + sizeof junk, good, gn);
    PacketParser p;
    Packet got[2];
    CHECK(feed_all(p, s, sizeof junk + gn, got, 2) == 1);
    CHECK(got[0].id == 4);
    CHECK(p.counters().garbage_bytes == 7);  // 00 13 FF 42, then 3 of the 5 FFs before the id
  }
  SUBCASE("a corrupt packet followed by a good one") {
    std::uint8_t s[64];
    std::memcpy(s, good, gn);
    s[5] ^= 0x04;  // one flipped data bit
    std::memcpy(s + gn, good, gn);
    PacketParser p;
    Packet got[2];
    CHECK(feed_all(p, s, 2 * gn, got, 2) == 1);
    CHECK(p.counters().bad_checksums == 1);
  }
  SUBCASE("a false header whose LEN swallows the real packet") {
    // FF FF 09 0A ...: with the default maximum LEN the parser waits for 14 bytes, the
    // checksum fails, and the rescan finds the real packet inside them.
    std::uint8_t s[64] = {0xFF, 0xFF, 0x09, 0x0A};
    std::memcpy(s + 4, good, gn);
    for (int i = 0; i < 8; ++i) s[4 + gn + i] = 0x00;
    PacketParser p;
    Packet got[2];
    CHECK(feed_all(p, s, 4 + gn + 8, got, 2) == 1);
    CHECK(got[0].id == 4);
    CHECK(p.counters().bad_checksums >= 1);
  }
  SUBCASE("a LEN above the expected maximum is rejected without waiting") {
    std::uint8_t s[64] = {0xFF, 0xFF, 0x09, 0x30};
    std::memcpy(s + 4, good, gn);
    PacketParser p(4);  // a status packet with 2 data bytes has LEN 4
    Packet got[2];
    CHECK(feed_all(p, s, 4 + gn, got, 2) == 1);
    CHECK(p.counters().bad_lengths == 1);
    CHECK(p.counters().bad_checksums == 0);
  }
  SUBCASE("LEN below 2 is impossible") {
    std::uint8_t s[64] = {0xFF, 0xFF, 0x01, 0x01, 0xFD};
    std::memcpy(s + 5, good, gn);
    PacketParser p;
    Packet got[2];
    CHECK(feed_all(p, s, 5 + gn, got, 2) == 1);
    CHECK(p.counters().bad_lengths == 1);
  }
}

TEST_CASE("parser: a truncated packet is pending, never returned; reset drops it") {
  std::uint8_t good[16];
  std::size_t gn = 0;
  const std::uint8_t d[2] = {0x00, 0x07};
  REQUIRE(encode_status(4, 0, d, 2, good, sizeof good, &gn) == Status::kOk);
  PacketParser p;
  for (std::size_t i = 0; i + 2 < gn; ++i) {
    p.feed(good[i]);
    CHECK_FALSE(p.next());
  }
  CHECK(p.pending() == gn - 2);
  p.reset();
  CHECK(p.pending() == 0);
  Packet got[1];
  CHECK(feed_all(p, good, gn, got, 1) == 1);
}

TEST_CASE("parser survives random noise without crashing and finds packets after it") {
  std::uint32_t x = 12345;
  PacketParser p;
  int found = 0;
  for (int i = 0; i < 20000; ++i) {
    x = x * 1664525u + 1013904223u;
    p.feed(static_cast<std::uint8_t>(x >> 24));
    while (p.next()) {
      REQUIRE(p.packet().count >= 0);
      REQUIRE(p.packet().count <= kMaxParams);
      ++found;
    }
  }
  std::uint8_t good[16];
  std::size_t gn = 0;
  REQUIRE(encode_ping(9, good, sizeof good, &gn) == Status::kOk);
  // Whatever the noise left pending, a few copies of a valid packet get through.
  int nine = 0;
  for (int r = 0; r < 50; ++r)
    for (std::size_t i = 0; i < gn; ++i) {
      p.feed(good[i]);
      while (p.next()) nine += p.packet().id == 9 ? 1 : 0;
    }
  CHECK(nine >= 45);
  CHECK(p.counters().garbage_bytes > 1000);
  (void)found;
}

TEST_CASE("register map: one table, consistent with the SPEC") {
  CHECK(find_register(reg::kGoalPosition)->size == 2);
  CHECK(find_register(reg::kPresentPosition)->access == Access::kReadOnly);
  CHECK(find_register(reg::kHomingOffset)->encoding == Encoding::kSignMagnitude);
  CHECK(find_register(reg::kHomingOffset)->sign_bit == 11);
  CHECK(find_register(reg::kPresentLoad)->sign_bit == 10);
  CHECK(find_register(reg::kPresentCurrent)->sign_bit == 15);
  CHECK(find_register(reg::kId)->area == Area::kEeprom);
  CHECK(find_register(reg::kTorqueEnable)->area == Area::kRam);
  CHECK(find_register(reg::kModelNumber)->factory_default == 777);
  CHECK(find_register(43) == nullptr);
  CHECK(register_covering(43) == find_register(42));
  // Sorted, non-overlapping, inside the register file; EEPROM strictly below RAM.
  for (int i = 0; i < kSts3215RegisterCount; ++i) {
    const Register& r = kSts3215Registers[i];
    CHECK(r.address + r.size <= kRegisterFileSize);
    CHECK((r.area == Area::kEeprom) == (r.address < kFirstRamAddress));
    if (i > 0) CHECK(kSts3215Registers[i - 1].address + kSts3215Registers[i - 1].size <= r.address);
  }
  CHECK(baud_index(1000000) == 0);
  CHECK(baud_index(115200) == 4);
  CHECK(baud_index(38400) == 7);
  CHECK(baud_index(9600) == -1);
}
