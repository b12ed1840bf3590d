// Feetech STS serial bus driver: ServoBus over a Uart and a Clock (SPEC.md section 5).
//
// Every transaction: flush stale input, send, then parse status packets until the
// expected replies are in or the deadline passes. The deadline is derived from the
// baud rate and packet lengths: wire(request) + per reply (return delay + wire(reply))
// + a margin for the host's serial stack (USB adapters add up to ~1 ms even with
// low-latency mode). A failed transaction is retried a bounded number of times (sync
// read retries only the servos that did not answer). A reply with error bits set is a
// valid reply: its data is used, the bits are kept per servo and named, kDeviceFault is
// returned, and it is not retried (an overload latches until a power cycle). After a
// timeout the bus waits for one margin of silence before the retry, so that a reply
// arriving late is not taken for the retry's (STS packets carry no sequence number).
// No heap: every buffer is a member sized for kMaxServos.
#pragma once

#include <cstddef>
#include <cstdint>

#include "dreamchunk/hal/clock.hpp"
#include "dreamchunk/hal/feetech/protocol.hpp"
#include "dreamchunk/hal/feetech/sts3215_registers.hpp"
#include "dreamchunk/hal/servo_bus.hpp"
#include "dreamchunk/hal/uart.hpp"

namespace dc {
namespace hal {
namespace feetech {

constexpr int kMaxServos = 16;

struct FeetechBusConfig {
  std::uint32_t return_delay_us = 0;     // what the servos' register 7 holds (x 2 us)
  std::uint32_t timeout_margin_us = 3000; // serial stack latency allowance per transaction
  int max_retries = 2;                   // attempts after the first one
};

// Per-fault counters: every error a transaction can meet has a name and a counter.
struct FeetechCounters {
  std::uint32_t transactions = 0;
  std::uint32_t attempts = 0;
  std::uint32_t retries = 0;
  std::uint32_t failed = 0;            // still failing after the retries
  std::uint32_t timeouts = 0;          // an expected reply missing at the deadline
  std::uint32_t bad_checksums = 0;
  std::uint32_t bad_lengths = 0;       // a header with an impossible LEN
  std::uint32_t garbage_bytes = 0;     // bytes skipped to find a header
  std::uint32_t bad_replies = 0;       // valid packet from an unexpected id or of the wrong size
  std::uint32_t device_faults = 0;     // replies with error bits set
  std::uint32_t fault_bits[8] = {};    // per error bit (see error_bit_name)
  std::uint32_t io_errors = 0;
  std::uint32_t late_bytes = 0;        // drained after a timeout, before the retry
  std::uint64_t tx_bytes = 0;
  std::uint64_t rx_bytes = 0;
};

// Present state of one servo (registers 56..70 in one read).
struct ServoState {
  std::uint16_t position = 0;       // counts
  std::int16_t speed = 0;           // counts/s
  std::int16_t load = 0;            // 0.1 %
  std::uint8_t voltage = 0;         // 0.1 V
  std::uint8_t temperature = 0;     // deg C
  std::uint8_t moving = 0;
  std::int16_t current = 0;         // 6.5 mA
};

// What configure() writes (LeRobot's SO-101 setup by default: SPEC section 5).
struct ServoSettings {
  std::uint8_t return_delay = 0;  // 2 us units
  std::uint8_t p_gain = 16;
  std::uint8_t i_gain = 0;
  std::uint8_t d_gain = 32;
  std::uint8_t acceleration = 254;
  std::uint16_t min_angle_limit = 0;
  std::uint16_t max_angle_limit = 4095;
  bool set_homing_offset = false;
  std::int16_t homing_offset = 0;  // |offset| <= 2047, sign-magnitude bit 11
};

class FeetechBus final : public ServoBus {
 public:
  FeetechBus(Uart& uart, const Clock& clock, const FeetechBusConfig& config = FeetechBusConfig())
      : uart_(uart), clock_(clock), config_(config) {}

  const FeetechBusConfig& config() const { return config_; }
  void set_config(const FeetechBusConfig& c) { config_ = c; }

  // ---- instructions ----
  Status ping(std::uint8_t id, std::uint8_t* error_bits = nullptr);
  Status read(std::uint8_t id, std::uint8_t address, std::uint8_t* data, int length);
  // Broadcast (id 0xFE) writes get no reply.
  Status write(std::uint8_t id, std::uint8_t address, const std::uint8_t* data, int length);
  Status reg_write(std::uint8_t id, std::uint8_t address, const std::uint8_t* data, int length);
  Status action(std::uint8_t id = kBroadcastId);
  // n blocks of `length` bytes (in the order of ids); no reply.
  Status sync_write(std::uint8_t address, std::uint8_t length, const std::uint8_t* ids, int n,
                    const std::uint8_t* data);
  // Fills data with n blocks of `length` bytes. A servo that does not answer within the
  // retries makes the call fail (kTimeout etc.); its block is left untouched.
  Status sync_read(std::uint8_t address, std::uint8_t length, const std::uint8_t* ids, int n, std::uint8_t* data);

  // ---- typed helpers ----
  Status write_u8(std::uint8_t id, std::uint8_t address, std::uint8_t value);
  Status write_u16(std::uint8_t id, std::uint8_t address, std::uint16_t value);
  Status read_u16(std::uint8_t id, std::uint8_t address, std::uint16_t* value);
  Status read_model_number(std::uint8_t id, std::uint16_t* model);
  Status torque_enable(const std::uint8_t* ids, int n, bool on);
  // Torque off, unlock EEPROM, write return delay, P/I/D, angle limits (and the homing
  // offset), lock again, acceleration; each write acknowledged.
  Status configure(std::uint8_t id, const ServoSettings& s);

  // ---- ServoBus ----
  Status read_positions(const std::uint8_t* ids, int n, std::uint16_t* counts) override;
  Status write_goal_positions(const std::uint8_t* ids, int n, const std::uint16_t* counts) override;
  Status read_goal_positions(const std::uint8_t* ids, int n, std::uint16_t* counts) override;  // sync read of 42
  // Sync write of acceleration (41), goal position (42), goal time (44 = 0), goal speed (46).
  Status write_goals(const std::uint8_t* ids, int n, const std::uint16_t* counts, const std::uint16_t* speeds,
                     std::uint8_t acceleration);
  Status read_states(const std::uint8_t* ids, int n, ServoState* states);

  // Error bits of the last reply from `id` (0 = healthy or never heard).
  std::uint8_t servo_error(std::uint8_t id) const { return last_error_[id]; }
  // The status of the last failing attempt (a retried timeout shows here even if the
  // retry succeeded) and of the last transaction.
  Status last_attempt_error() const { return last_attempt_error_; }
  const FeetechCounters& counters() const { return counters_; }

  // Reply deadline of one transaction (us): wire(request) + replies * (return delay +
  // wire(reply)) + margin.
  std::uint32_t reply_timeout_us(std::size_t request_bytes, int replies, std::size_t reply_bytes) const;

 private:
  Status send(const std::uint8_t* packet, std::size_t n);
  // Receives up to `expected` status packets from ids[0..n) (each with `data_len` data
  // bytes) until all are in or the deadline. got[i] is set for each reply received.
  Status receive(const std::uint8_t* ids, int n, int data_len, std::uint8_t* data, bool* got,
                 std::uint32_t timeout_us);
  Status transact_one(std::uint8_t id, const std::uint8_t* packet, std::size_t n, int data_len, std::uint8_t* data);
  void note_error_bits(std::uint8_t id, std::uint8_t error);
  void note_failure(Status s);
  void drain_late_replies();

  Uart& uart_;
  const Clock& clock_;
  FeetechBusConfig config_;
  FeetechCounters counters_;
  PacketParser parser_;
  std::uint8_t tx_[kMaxPacketSize] = {};
  std::uint8_t rx_[64] = {};
  std::uint8_t block_[kMaxServos * 16] = {};
  std::uint8_t last_error_[256] = {};
  Status last_attempt_error_ = Status::kOk;
};

}  // namespace feetech
}  // namespace hal
}  // namespace dc
