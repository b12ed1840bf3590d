// FeetechBus over a scripted in-memory bus (every preset, no OS): transactions,
// bounded retries, timeouts from baud and packet size, named faults and counters.
#include <doctest/doctest.h>

#include <cstring>

#include "dreamchunk/hal/feetech/feetech_bus.hpp"

using namespace dc::hal;
using namespace dc::hal::feetech;

namespace {

struct FakeClock final : Clock {
  std::uint64_t t = 0;
  std::uint64_t now_us() const override { return t; }
};

// A minimal servo bus written from the SPEC: register files with EEPROM lock, replies
// queued on write(), faults on request. Replies arrive in chunks of `chunk` bytes.
class FakeBus final : public Uart {
 public:
  explicit FakeBus(FakeClock& clock) : clock_(clock) {
    for (int id = 1; id <= 6; ++id) {
      std::uint8_t* r = regs[id];
      put_u16(r + 3, 777);
      r[5] = static_cast<std::uint8_t>(id);
      r[55] = 1;  // locked
      put_u16(r + 56, static_cast<std::uint16_t>(1000 + id));
      present[id] = true;
    }
  }

  Status write(const std::uint8_t* d, std::size_t n) override {
    tx_bytes += n;
    PacketParser p;
    for (std::size_t i = 0; i < n; ++i) {
      p.feed(d[i]);
      while (p.next()) handle(p.packet());
    }
    return Status::kOk;
  }
  Status read(std::uint8_t* d, std::size_t cap, std::uint32_t timeout_us, std::size_t* got) override {
    *got = 0;
    if (rx_size == rx_pos) {
      clock_.t += timeout_us;
      return Status::kTimeout;
    }
    std::size_t k = rx_size - rx_pos;
    if (k > chunk) k = chunk;
    if (k > cap) k = cap;
    std::memcpy(d, rx + rx_pos, k);
    rx_pos += k;
    *got = k;
    clock_.t += 10 * k;  // 1 Mbps
    return Status::kOk;
  }
  void flush_input() override { rx_pos = rx_size = 0; }
  Status set_baud(std::uint32_t b) override {
    baud_ = b;
    return Status::kOk;
  }
  std::uint32_t baud() const override { return baud_; }

  std::uint8_t regs[256][71] = {};
  bool present[256] = {};
  std::uint8_t error_bits[256] = {};
  int drop_replies = 0;     // the next k replies are lost
  int corrupt_replies = 0;  // the next k replies have a flipped data bit
  int wrong_id_replies = 0;
  int drop_id = 0;          // replies of this id are lost (drop_id_count times, -1 = always)
  int drop_id_count = 0;
  std::size_t chunk = 3;
  std::size_t tx_bytes = 0;
  int last_sync_read_count = 0;
  int replies_sent = 0;
  std::uint8_t pending_reg[256][8] = {};
  int pending_len[256] = {};
  std::uint8_t pending_addr[256] = {};

 private:
  void reply(std::uint8_t id, const std::uint8_t* data, int n) {
    if (drop_replies > 0) {
      --drop_replies;
      return;
    }
    if (drop_id == id && drop_id_count != 0) {
      if (drop_id_count > 0) --drop_id_count;
      return;
    }
    std::size_t k = 0;
    std::uint8_t out_id = id;
    if (wrong_id_replies > 0) {
      --wrong_id_replies;
      out_id = static_cast<std::uint8_t>(id + 10);
    }
    encode_status(out_id, error_bits[id], data, n, rx + rx_size, sizeof rx - rx_size, &k);
    if (corrupt_replies > 0 && k > 5) {
      --corrupt_replies;
      rx[rx_size + 5] ^= 0x10;
    }
    rx_size += k;
    ++replies_sent;
  }
  void store(std::uint8_t id, std::uint8_t addr, const std::uint8_t* d, int n) {
    for (int i = 0; i < n; ++i) {
      const int a = addr + i;
      if (a < 40 && regs[id][55] != 0) continue;  // EEPROM locked
      regs[id][a] = d[i];
    }
  }
  void handle(const Packet& p) {
    const std::uint8_t id = p.id;
    const bool bcast = id == kBroadcastId;
    if (!bcast && !present[id]) return;
    switch (static_cast<Instruction>(p.code)) {
      case Instruction::kPing: reply(id, nullptr, 0); break;
      case Instruction::kRead: reply(id, regs[id] + p.params[0], p.params[1]); break;
      case Instruction::kWrite:
        store(id, p.params[0], p.params + 1, p.count - 1);
        if (!bcast) reply(id, nullptr, 0);
        break;
      case Instruction::kRegWrite:
        pending_addr[id] = p.params[0];
        pending_len[id] = p.count - 1;
        std::memcpy(pending_reg[id], p.params + 1, static_cast<std::size_t>(p.count - 1));
        reply(id, nullptr, 0);
        break;
      case Instruction::kAction:
        for (int s = 1; s <= 6; ++s)
          if ((bcast || s == id) && pending_len[s] > 0) {
            store(static_cast<std::uint8_t>(s), pending_addr[s], pending_reg[s], pending_len[s]);
            pending_len[s] = 0;
          }
        if (!bcast) reply(id, nullptr, 0);
        break;
      case Instruction::kSyncWrite: {
        const int len = p.params[1];
        for (int off = 2; off + len + 1 <= p.count; off += len + 1)
          if (present[p.params[off]]) store(p.params[off], p.params[0], p.params + off + 1, len);
        break;
      }
      case Instruction::kSyncRead:
        last_sync_read_count = p.count - 2;
        for (int i = 2; i < p.count; ++i)
          if (present[p.params[i]]) reply(p.params[i], regs[p.params[i]] + p.params[0], p.params[1]);
        break;
      default: break;
    }
  }
  FakeClock& clock_;
  std::uint32_t baud_ = 1000000;
  std::uint8_t rx[4096] = {};
  std::size_t rx_size = 0, rx_pos = 0;
};

const std::uint8_t kIds[6] = {1, 2, 3, 4, 5, 6};

}  // namespace

TEST_CASE("ping, read, write, reg-write + action, sync write and sync read") {
  FakeClock clock;
  FakeBus fake(clock);
  FeetechBus bus(fake, clock);
  std::uint8_t err = 0xFF;
  CHECK(bus.ping(3, &err) == Status::kOk);
  CHECK(err == 0);
  std::uint16_t model = 0;
  CHECK(bus.read_model_number(2, &model) == Status::kOk);
  CHECK(model == kSts3215ModelNumber);
  CHECK(bus.write_u16(4, reg::kGoalPosition, 3000) == Status::kOk);
  CHECK(get_u16(fake.regs[4] + 42) == 3000);

  const std::uint8_t g[2] = {0x10, 0x01};
  CHECK(bus.reg_write(5, reg::kGoalPosition, g, 2) == Status::kOk);
  CHECK(get_u16(fake.regs[5] + 42) == 0);  // not applied before ACTION
  CHECK(bus.action() == Status::kOk);       // broadcast: no reply expected
  CHECK(get_u16(fake.regs[5] + 42) == 0x0110);

  const std::uint16_t goals[6] = {100, 200, 300, 400, 500, 4095};
  CHECK(bus.write_goal_positions(kIds, 6, goals) == Status::kOk);
  for (int i = 0; i < 6; ++i) CHECK(get_u16(fake.regs[i + 1] + 42) == goals[i]);

  std::uint16_t pos[6] = {};
  CHECK(bus.read_positions(kIds, 6, pos) == Status::kOk);
  for (int i = 0; i < 6; ++i) CHECK(pos[i] == 1001 + i);

  const std::uint16_t speeds[6] = {10, 20, 30, 40, 50, 60};
  CHECK(bus.write_goals(kIds, 6, goals, speeds, 200) == Status::kOk);
  CHECK(fake.regs[6][41] == 200);
  CHECK(get_u16(fake.regs[6] + 46) == 60);

  put_u16(fake.regs[2] + 60, encode_sign_magnitude(-250, 10));
  fake.regs[2][62] = 121;
  fake.regs[2][63] = 36;
  put_u16(fake.regs[2] + 69, encode_sign_magnitude(-40, 15));
  ServoState st[6];
  CHECK(bus.read_states(kIds, 6, st) == Status::kOk);
  CHECK(st[1].position == 1002);
  CHECK(st[1].load == -250);
  CHECK(st[1].voltage == 121);
  CHECK(st[1].temperature == 36);
  CHECK(st[1].current == -40);

  CHECK(bus.counters().retries == 0);
  CHECK(bus.counters().failed == 0);
  // Bytes on the wire of one read + write cycle of 6 positions: the SPEC's 88.
  const auto tx0 = bus.counters().tx_bytes, rx0 = bus.counters().rx_bytes;
  CHECK(bus.read_positions(kIds, 6, pos) == Status::kOk);
  CHECK(bus.write_goal_positions(kIds, 6, goals) == Status::kOk);
  CHECK(bus.counters().tx_bytes - tx0 + bus.counters().rx_bytes - rx0 == 88);
}

TEST_CASE("configure unlocks EEPROM, writes the settings and locks again") {
  FakeClock clock;
  FakeBus fake(clock);
  FeetechBus bus(fake, clock);
  fake.regs[1][7] = 250;
  // Locked: a plain write to EEPROM is acknowledged but does not stick.
  CHECK(bus.write_u8(1, reg::kReturnDelay, 0) == Status::kOk);
  CHECK(fake.regs[1][7] == 250);
  ServoSettings s;
  s.min_angle_limit = 700;
  s.max_angle_limit = 3300;
  s.set_homing_offset = true;
  s.homing_offset = -1200;
  CHECK(bus.configure(1, s) == Status::kOk);
  CHECK(fake.regs[1][7] == 0);
  CHECK(fake.regs[1][21] == 16);
  CHECK(fake.regs[1][22] == 32);
  CHECK(fake.regs[1][23] == 0);
  CHECK(get_u16(fake.regs[1] + 9) == 700);
  CHECK(get_u16(fake.regs[1] + 11) == 3300);
  CHECK(decode_sign_magnitude(get_u16(fake.regs[1] + 31), 11) == -1200);
  CHECK(fake.regs[1][55] == 1);
  CHECK(fake.regs[1][41] == 254);
  s.homing_offset = 3000;
  CHECK(bus.configure(1, s) == Status::kBadArgument);
}

TEST_CASE("a lost reply is retried; a servo that never answers fails with kTimeout after the retries") {
  FakeClock clock;
  FakeBus fake(clock);
  FeetechBusConfig cfg;
  cfg.max_retries = 2;
  FeetechBus bus(fake, clock, cfg);
  fake.drop_replies = 1;
  std::uint8_t err = 0;
  CHECK(bus.ping(1, &err) == Status::kOk);
  CHECK(bus.counters().retries == 1);
  CHECK(bus.counters().timeouts == 1);
  CHECK(bus.last_attempt_error() == Status::kTimeout);

  fake.present[4] = false;
  const std::uint64_t t0 = clock.t;
  CHECK(bus.ping(4, &err) == Status::kTimeout);
  CHECK(bus.counters().failed == 1);
  CHECK(bus.counters().retries == 3);
  // Three attempts, each waiting exactly its derived deadline, then one margin of
  // silence after each timeout (late replies are drained before a retry).
  CHECK(clock.t - t0 == 3u * bus.reply_timeout_us(6, 1, 6) + 3u * cfg.timeout_margin_us);
}

TEST_CASE("sync read retries only the servos that did not answer") {
  FakeClock clock;
  FakeBus fake(clock);
  FeetechBus bus(fake, clock);
  fake.drop_id = 3;
  fake.drop_id_count = 1;
  std::uint16_t pos[6] = {};
  CHECK(bus.read_positions(kIds, 6, pos) == Status::kOk);
  CHECK(fake.last_sync_read_count == 1);  // the retry asked servo 3 alone
  CHECK(pos[2] == 1003);
  CHECK(bus.counters().retries == 1);
  CHECK(bus.counters().timeouts == 1);

  fake.drop_id_count = -1;  // servo 3 is gone
  pos[2] = 0;
  CHECK(bus.read_positions(kIds, 6, pos) == Status::kTimeout);
  CHECK(bus.counters().failed == 1);
}

TEST_CASE("corrupt and foreign replies are named, counted and retried") {
  FakeClock clock;
  FakeBus fake(clock);
  FeetechBusConfig cfg;
  cfg.max_retries = 1;
  FeetechBus bus(fake, clock, cfg);
  std::uint16_t pos[6] = {};
  fake.corrupt_replies = 1;
  CHECK(bus.read_positions(kIds, 6, pos) == Status::kOk);
  CHECK(bus.counters().bad_checksums == 1);
  CHECK(bus.counters().retries == 1);
  CHECK(bus.last_attempt_error() == Status::kBadChecksum);

  fake.corrupt_replies = 2;  // first attempt and its retry
  std::uint16_t v = 0;
  CHECK(bus.read_u16(2, reg::kPresentPosition, &v) == Status::kBadChecksum);

  fake.wrong_id_replies = 2;
  CHECK(bus.read_u16(2, reg::kPresentPosition, &v) == Status::kBadReply);
  CHECK(bus.counters().bad_replies == 2);
  CHECK(bus.counters().failed == 2);
  CHECK(std::strcmp(status_name(bus.last_attempt_error()), "bad_reply") == 0);
}

TEST_CASE("every error bit reaches the caller as kDeviceFault with the bits named, without retries") {
  FakeClock clock;
  FakeBus fake(clock);
  FeetechBus bus(fake, clock);
  for (int bit = 0; bit < 8; ++bit) {
    fake.error_bits[5] = static_cast<std::uint8_t>(1u << bit);
    std::uint16_t pos[6] = {};
    CHECK(bus.read_positions(kIds, 6, pos) == Status::kDeviceFault);
    CHECK(pos[4] == 1005);  // the data of a reply with error bits is still valid
    CHECK(bus.servo_error(5) == (1u << bit));
    CHECK(bus.servo_error(4) == 0);
    CHECK(bus.counters().fault_bits[bit] == 1);
  }
  CHECK(bus.counters().retries == 0);
  fake.error_bits[5] = static_cast<std::uint8_t>(ServoFault::kOverload);
  CHECK(bus.ping(5) == Status::kDeviceFault);
  char text[32];
  describe_error_bits(bus.servo_error(5), text, sizeof text);
  CHECK(std::strcmp(text, "overload") == 0);
  fake.error_bits[5] = 0;
  CHECK(bus.ping(5) == Status::kOk);
}

TEST_CASE("out-of-range goals are refused before anything is sent; bad arguments are named") {
  FakeClock clock;
  FakeBus fake(clock);
  FeetechBus bus(fake, clock);
  const std::uint16_t goals[6] = {100, 200, 4096, 400, 500, 600};
  const std::size_t tx0 = fake.tx_bytes;
  CHECK(bus.write_goal_positions(kIds, 6, goals) == Status::kOutOfRange);
  CHECK(fake.tx_bytes == tx0);
  CHECK(get_u16(fake.regs[1] + 42) == 0);
  std::uint16_t pos[20];
  std::uint8_t ids[20] = {};
  CHECK(bus.read_positions(ids, 20, pos) == Status::kBadArgument);
  CHECK(bus.ping(kBroadcastId) == Status::kBadArgument);
}

TEST_CASE("reply deadlines follow the baud rate, packet sizes and return delay") {
  FakeClock clock;
  FakeBus fake(clock);
  FeetechBusConfig cfg;
  cfg.timeout_margin_us = 1000;
  cfg.return_delay_us = 0;
  FeetechBus bus(fake, clock, cfg);
  // 1 Mbps sync read of 6 positions: 14 request bytes + 6 x 8 reply bytes = 620 us.
  CHECK(bus.reply_timeout_us(14, 6, 8) == 620 + 1000);
  cfg.return_delay_us = 500;
  bus.set_config(cfg);
  CHECK(bus.reply_timeout_us(14, 6, 8) == 620 + 6 * 500 + 1000);
  fake.set_baud(115200);
  CHECK(bus.reply_timeout_us(8, 1, 8) == 695 + 695 + 500 + 1000);  // 80 bits at 115200 rounded up
}

TEST_CASE("a failing port is io_error, counted, and ends the transaction at once") {
  struct BrokenUart final : Uart {
    bool fail_write = false;
    Status write(const std::uint8_t*, std::size_t) override { return fail_write ? Status::kIoError : Status::kOk; }
    Status read(std::uint8_t*, std::size_t, std::uint32_t, std::size_t* got) override {
      *got = 0;
      return Status::kIoError;
    }
    void flush_input() override {}
    Status set_baud(std::uint32_t) override { return Status::kOk; }
    std::uint32_t baud() const override { return 1000000; }
  };
  FakeClock clock;  // never advances: only an immediate give-up terminates
  BrokenUart uart;
  FeetechBusConfig cfg;
  cfg.max_retries = 1;
  FeetechBus bus(uart, clock, cfg);
  std::uint16_t pos[6];
  CHECK(bus.read_positions(kIds, 6, pos) == Status::kIoError);
  CHECK(bus.counters().io_errors == 2);
  uart.fail_write = true;
  const std::uint16_t goals[6] = {1, 2, 3, 4, 5, 6};
  CHECK(bus.write_goal_positions(kIds, 6, goals) == Status::kIoError);
  CHECK(bus.ping(1) == Status::kIoError);
  CHECK(bus.counters().failed == 3);
}
