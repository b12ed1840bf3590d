// Conformance of the STS3215 bus emulator, written from the protocol description
// (SPEC.md section 5): requests are literal byte strings with hand-computed checksums,
// replies are checked byte for byte or field by field. No OS: time is an input.
#include <doctest/doctest.h>

#include <cstring>
#include <initializer_list>
#include <vector>

#include "servo_emu/servo_emulator.hpp"

using dc::sim::EmuConfig;
using dc::sim::ServoEmulator;

namespace {

using Bytes = std::vector<std::uint8_t>;

// FF FF ID LEN INST P.. CHK with CHK = ~(ID + LEN + INST + sum P), as the SPEC states.
Bytes packet(std::uint8_t id, std::uint8_t inst, std::initializer_list<std::uint8_t> params) {
  Bytes b = {0xFF, 0xFF, id, static_cast<std::uint8_t>(params.size() + 2), inst};
  b.insert(b.end(), params.begin(), params.end());
  unsigned sum = 0;
  for (std::size_t i = 2; i < b.size(); ++i) sum += b[i];
  b.push_back(static_cast<std::uint8_t>(~sum & 0xFF));
  return b;
}

struct Reply {
  std::uint8_t id, error;
  Bytes data;
  bool checksum_ok;
};

// Splits the emulator's output into status packets (FF FF ID LEN ERR D.. CHK).
std::vector<Reply> replies(ServoEmulator& emu, std::uint64_t until_us = ~0ull) {
  std::vector<std::uint8_t> out;
  emu.take_due(until_us, &out);
  std::vector<Reply> r;
  std::size_t i = 0;
  while (i + 6 <= out.size()) {
    REQUIRE(out[i] == 0xFF);
    REQUIRE(out[i + 1] == 0xFF);
    const std::size_t len = out[i + 3];
    REQUIRE(i + 4 + len <= out.size());
    unsigned sum = 0;
    for (std::size_t k = i + 2; k < i + 3 + len; ++k) sum += out[k];
    Reply rep{out[i + 2], out[i + 4], Bytes(out.begin() + static_cast<long>(i) + 5, out.begin() + static_cast<long>(i + 3 + len)),
              static_cast<std::uint8_t>(~sum & 0xFF) == out[i + 3 + len]};
    r.push_back(rep);
    i += 4 + len;
  }
  CHECK(i == out.size());
  return r;
}

void send(ServoEmulator& emu, const Bytes& b, std::uint64_t t_us) { emu.receive(b.data(), b.size(), t_us); }

EmuConfig unpaced() {
  EmuConfig c;
  c.pace = false;
  return c;
}

int u16(const Bytes& d, std::size_t at) { return d[at] | (d[at + 1] << 8); }

}  // namespace

TEST_CASE("PING: a status packet without data, byte for byte") {
  ServoEmulator emu(unpaced());
  send(emu, {0xFF, 0xFF, 0x01, 0x02, 0x01, 0xFB}, 0);
  std::vector<std::uint8_t> out;
  emu.take_due(~0ull, &out);
  const std::vector<std::uint8_t> want = {0xFF, 0xFF, 0x01, 0x02, 0x00, 0xFC};
  CHECK(out == want);
  // A servo that is not on the bus stays silent.
  send(emu, packet(9, 0x01, {}), 0);
  CHECK(replies(emu).empty());
}

TEST_CASE("READ: model number 777 little-endian, id, a corrupt request is ignored") {
  ServoEmulator emu(unpaced());
  send(emu, packet(3, 0x02, {3, 2}), 0);
  auto r = replies(emu);
  REQUIRE(r.size() == 1);
  CHECK(r[0].id == 3);
  CHECK(r[0].error == 0);
  CHECK(r[0].checksum_ok);
  REQUIRE(r[0].data.size() == 2);
  CHECK(r[0].data[0] == 0x09);  // 777 = 0x0309
  CHECK(r[0].data[1] == 0x03);
  send(emu, packet(3, 0x02, {5, 1}), 0);
  r = replies(emu);
  REQUIRE(r.size() == 1);
  CHECK(r[0].data[0] == 3);
  Bytes bad = packet(3, 0x02, {5, 1});
  bad.back() ^= 0x01;
  send(emu, bad, 0);
  CHECK(replies(emu).empty());
  CHECK(emu.counters().bad_checksums == 1);
}

TEST_CASE("WRITE goal + torque: the servo model moves there; broadcast writes get no reply") {
  ServoEmulator emu(unpaced());
  send(emu, packet(2, 0x03, {40, 1}), 0);  // torque enable
  auto r = replies(emu);
  REQUIRE(r.size() == 1);
  CHECK(r[0].data.empty());
  send(emu, packet(2, 0x03, {42, 0x00, 0x0A}), 0);  // goal 2560
  CHECK(replies(emu).size() == 1);
  emu.advance(1500000);
  CHECK(emu.present_position(1) >= 2550);
  CHECK(emu.present_position(1) <= 2570);
  CHECK(emu.present_position(0) == 2048);  // the others did not move

  send(emu, packet(0xFE, 0x03, {41, 50}), 2000000);  // acceleration of every servo
  CHECK(replies(emu).empty());
  for (int i = 0; i < 6; ++i) CHECK(emu.registers(i)[41] == 50);
  // Read-only registers ignore writes.
  send(emu, packet(1, 0x03, {56, 0x00, 0x00}), 2000000);
  CHECK(replies(emu).size() == 1);
  CHECK(emu.present_position(0) == 2048);
  CHECK(emu.counters().read_only_writes == 2);
}

TEST_CASE("EEPROM lock: with lock = 1 a write is live but lost at power cycle; with lock = 0 it is saved") {
  ServoEmulator emu(unpaced());
  CHECK(emu.registers(0)[55] == 1);
  send(emu, packet(1, 0x03, {21, 20}), 0);  // P = 20, locked
  replies(emu);
  CHECK(emu.registers(0)[21] == 20);
  CHECK(emu.counters().locked_eeprom_writes == 1);
  emu.power_cycle();
  CHECK(emu.registers(0)[21] == 32);  // factory P
  send(emu, packet(1, 0x03, {55, 0}), 0);  // unlock
  send(emu, packet(1, 0x03, {21, 16}), 0);
  send(emu, packet(1, 0x03, {55, 1}), 0);  // lock
  CHECK(replies(emu).size() == 3);
  emu.power_cycle();
  CHECK(emu.registers(0)[21] == 16);
  CHECK(emu.registers(0)[55] == 1);  // the lock register is RAM: locked again at power-on
}

TEST_CASE("REG_WRITE waits for ACTION; RESET restores defaults but keeps the id") {
  ServoEmulator emu(unpaced());
  send(emu, packet(4, 0x04, {46, 0x64, 0x00}), 0);  // goal speed 100, registered
  CHECK(replies(emu).size() == 1);
  CHECK(emu.registers(3)[46] == 0);
  send(emu, packet(0xFE, 0x05, {}), 0);  // broadcast ACTION: no reply
  CHECK(replies(emu).empty());
  CHECK(emu.registers(3)[46] == 100);
  send(emu, packet(4, 0x0A, {}), 0);
  CHECK(replies(emu).size() == 1);
  CHECK(emu.registers(3)[46] == 0);
  CHECK(emu.registers(3)[5] == 4);
}

TEST_CASE("SYNC WRITE sets each listed servo, SYNC READ answers in list order with L + 6 bytes each") {
  ServoEmulator emu(unpaced());
  // FF FF FE LEN 83 addr L {ID d1 d2} x 3, LEN = (L+1) N + 4 = 13
  send(emu, packet(0xFE, 0x83, {42, 2, 1, 0x10, 0x08, 3, 0x20, 0x08, 5, 0x30, 0x08}), 0);
  CHECK(replies(emu).empty());
  CHECK(u16(Bytes(emu.registers(0) + 42, emu.registers(0) + 44), 0) == 0x0810);
  CHECK(u16(Bytes(emu.registers(2) + 42, emu.registers(2) + 44), 0) == 0x0820);
  CHECK(u16(Bytes(emu.registers(4) + 42, emu.registers(4) + 44), 0) == 0x0830);
  CHECK(emu.registers(1)[42] == 0);

  // FF FF FE N+4 82 addr L ID1..IDN: ids 6, 2, 7 (absent), 1
  send(emu, packet(0xFE, 0x82, {42, 2, 6, 2, 7, 1}), 0);
  std::vector<std::uint8_t> raw;
  emu.take_due(~0ull, &raw);
  CHECK(raw.size() == 3u * (2 + 6));
  ServoEmulator again(unpaced());
  send(again, packet(0xFE, 0x83, {42, 2, 1, 0x10, 0x08}), 0);
  send(again, packet(0xFE, 0x82, {42, 2, 6, 2, 7, 1}), 0);
  auto r = replies(again);
  REQUIRE(r.size() == 3);
  CHECK(r[0].id == 6);
  CHECK(r[1].id == 2);
  CHECK(r[2].id == 1);
  CHECK(u16(r[2].data, 0) == 0x0810);
  for (const Reply& x : r) CHECK(x.checksum_ok);
}

TEST_CASE("response status level 0: only PING and READ are answered") {
  ServoEmulator emu(unpaced());
  send(emu, packet(1, 0x03, {8, 0}), 0);
  CHECK(replies(emu).empty());  // the level is checked after the write is applied
  send(emu, packet(1, 0x03, {41, 10}), 0);
  CHECK(replies(emu).empty());
  send(emu, packet(1, 0x02, {41, 1}), 0);
  CHECK(replies(emu).size() == 1);
  send(emu, packet(1, 0x01, {}), 0);
  CHECK(replies(emu).size() == 1);
}

TEST_CASE("byte pacing at the baud rate and the return delay register") {
  EmuConfig c;  // paced, 1 Mbps: 10 us per byte
  ServoEmulator emu(c);
  const Bytes req = packet(0xFE, 0x82, {56, 2, 1, 2, 3, 4, 5, 6});  // 14 bytes
  REQUIRE(req.size() == 14);
  send(emu, req, 1000);
  // Request on the wire 1000 .. 1140 us, then 6 replies of 8 bytes back to back.
  auto& out = emu.output();
  REQUIRE(out.size() == 48);
  CHECK(out.front().t_us == 1150);
  CHECK(out.back().t_us == 1140 + 480);
  CHECK(replies(emu, 1139).empty());
  CHECK(replies(emu, 1140 + 80).size() == 1);
  CHECK(replies(emu).size() == 5);

  // Return delay 100 (200 us) on servo 1.
  send(emu, packet(1, 0x03, {55, 0}), 10000);
  send(emu, packet(1, 0x03, {7, 100}), 20000);
  replies(emu);
  send(emu, packet(1, 0x01, {}), 30000);
  REQUIRE(emu.output().size() == 6);
  CHECK(emu.output().front().t_us == 30000 + 60 + 200 + 10);
}

TEST_CASE("angle limits clamp and count goals; the calibration's range is counted separately") {
  EmuConfig c = unpaced();
  c.have_calibration = true;
  for (int j = 0; j < 6; ++j) {
    c.calibration.motor[j].id = j + 1;
    c.calibration.motor[j].range_min = 1000;
    c.calibration.motor[j].range_max = 3000;
  }
  ServoEmulator emu(c);
  CHECK(emu.present_position(0) == 2000);  // powers on at the calibration pose (range middle)
  send(emu, packet(1, 0x03, {55, 0}), 0);
  send(emu, packet(1, 0x03, {11, 0xC4, 0x09}), 0);  // max angle limit 2500
  send(emu, packet(1, 0x03, {40, 1}), 0);
  send(emu, packet(1, 0x03, {42, 0xB8, 0x0B}), 0);  // goal 3000: beyond the limit, inside the calibration
  send(emu, packet(1, 0x03, {42, 0xA0, 0x0F}), 0);  // goal 4000: beyond both
  CHECK(replies(emu).size() == 5);
  emu.advance(2000000);
  CHECK(emu.present_position(0) <= 2510);
  CHECK(emu.present_position(0) >= 2490);
  const auto stats = emu.servo_stats();
  CHECK(stats[0].goals_written == 2);
  CHECK(stats[0].out_of_limit_goals == 2);
  CHECK(stats[0].out_of_calibration_goals == 1);
  CHECK(stats[0].goal_max == 4000);
}

TEST_CASE("homing offset: present = actual - offset (sign-magnitude bit 11)") {
  ServoEmulator emu(unpaced());
  CHECK(emu.present_position(0) == 2048);
  send(emu, packet(1, 0x03, {55, 0}), 0);
  send(emu, packet(1, 0x03, {31, 0x2C, 0x01}), 0);  // +300
  replies(emu);
  CHECK(emu.present_position(0) == 1748);
  send(emu, packet(1, 0x03, {31, 0x2C, 0x09}), 0);  // -300: bit 11 set
  replies(emu);
  CHECK(emu.present_position(0) == 2348);
}

TEST_CASE("faults: dropped and corrupted replies") {
  EmuConfig c = unpaced();
  c.faults.drop_probability = 1.0;
  ServoEmulator drop(c);
  send(drop, packet(1, 0x01, {}), 0);
  CHECK(replies(drop).empty());
  CHECK(drop.counters().dropped_replies == 1);

  c.faults.drop_probability = 0.0;
  c.faults.corrupt_probability = 1.0;
  ServoEmulator corrupt(c);
  int bad = 0;
  for (int i = 0; i < 20; ++i) {
    send(corrupt, packet(2, 0x02, {56, 2}), 0);
    std::vector<std::uint8_t> out;
    corrupt.take_due(~0ull, &out);
    REQUIRE(out.size() == 8);
    const std::vector<std::uint8_t> clean = {0xFF, 0xFF, 0x02, 0x04, 0x00, 0x00, 0x08,
                                             static_cast<std::uint8_t>(~(2 + 4 + 0 + 0 + 8) & 0xFF)};
    int diff_bits = 0;
    for (int k = 0; k < 8; ++k) diff_bits += __builtin_popcount(out[k] ^ clean[k]);
    CHECK(diff_bits == 1);  // exactly one flipped bit
    bad += out != clean;
  }
  CHECK(bad == 20);
  CHECK(corrupt.counters().corrupted_replies == 20);
}

TEST_CASE("faults: overload latches until a power cycle") {
  EmuConfig c = unpaced();
  c.faults.overload_id = 3;
  c.faults.overload_at_s = 0.5;
  ServoEmulator emu(c);
  send(emu, packet(3, 0x03, {40, 1}), 0);
  send(emu, packet(3, 0x03, {42, 0x00, 0x0A}), 0);
  auto r = replies(emu);
  CHECK(r.back().error == 0);
  emu.advance(600000);
  send(emu, packet(3, 0x01, {}), 600000);
  r = replies(emu);
  REQUIRE(r.size() == 1);
  CHECK(r[0].error == 0x20);
  send(emu, packet(3, 0x03, {40, 1}), 700000);  // cannot re-enable the torque
  r = replies(emu);
  CHECK(r[0].error == 0x20);
  CHECK(emu.registers(2)[40] == 0);
  send(emu, packet(4, 0x01, {}), 700000);
  CHECK(replies(emu)[0].error == 0);  // the others are healthy
  emu.power_cycle();
  send(emu, packet(3, 0x01, {}), 800000);
  CHECK(replies(emu)[0].error == 0);
}

TEST_CASE("faults: a duplicate id makes data replies collide; a vanished servo goes silent") {
  EmuConfig c = unpaced();
  c.faults.duplicate_id = 2;
  ServoEmulator emu(c);
  send(emu, packet(2, 0x01, {}), 0);  // identical ping replies: the collision is invisible
  auto r = replies(emu);
  REQUIRE(r.size() == 1);
  CHECK(r[0].checksum_ok);
  send(emu, packet(2, 0x02, {56, 2}), 0);  // positions differ: the AND of both breaks the checksum
  r = replies(emu);
  REQUIRE(r.size() == 1);
  CHECK_FALSE(r[0].checksum_ok);
  CHECK(emu.counters().collided_replies == 1);

  EmuConfig v = unpaced();
  v.faults.vanish_id = 5;
  v.faults.vanish_at_s = 1.0;
  ServoEmulator gone(v);
  send(gone, packet(5, 0x01, {}), 0);
  CHECK(replies(gone).size() == 1);
  gone.advance(1001000);
  send(gone, packet(5, 0x01, {}), 1001000);
  CHECK(replies(gone).empty());
  CHECK(gone.counters().vanished_requests == 1);
}

TEST_CASE("garbage and split requests: the emulator resynchronises") {
  ServoEmulator emu(unpaced());
  const Bytes junk = {0x00, 0xFF, 0x13, 0xFF, 0xFF, 0xFF};
  send(emu, junk, 0);
  const Bytes ping = packet(6, 0x01, {});
  for (std::uint8_t b : ping) emu.receive(&b, 1, 0);
  auto r = replies(emu);
  REQUIRE(r.size() == 1);
  CHECK(r[0].id == 6);
}
