#include "dreamchunk/hal/feetech/feetech_bus.hpp"

#include <cstring>

namespace dc {
namespace hal {
namespace feetech {

std::uint32_t FeetechBus::reply_timeout_us(std::size_t request_bytes, int replies, std::size_t reply_bytes) const {
  const std::uint32_t baud = uart_.baud();
  std::uint32_t t = wire_time_us(request_bytes, baud) + config_.timeout_margin_us;
  for (int i = 0; i < replies; ++i) t += config_.return_delay_us + wire_time_us(reply_bytes, baud);
  return t;
}

void FeetechBus::note_error_bits(std::uint8_t id, std::uint8_t error) {
  last_error_[id] = error;
  if (error == 0) return;
  ++counters_.device_faults;
  for (int bit = 0; bit < 8; ++bit)
    if (error & (1u << bit)) ++counters_.fault_bits[bit];
}

void FeetechBus::drain_late_replies() {
  // A reply later than its deadline (a host stalled past the margin, a USB adapter
  // holding bytes) must not be taken for the retry's: wait for one margin of silence.
  std::size_t k = 0;
  for (int i = 0; i < 8; ++i) {
    if (uart_.read(rx_, sizeof rx_, config_.timeout_margin_us, &k) != Status::kOk) break;
    counters_.late_bytes += static_cast<std::uint32_t>(k);
    counters_.rx_bytes += k;
  }
}

void FeetechBus::note_failure(Status s) {
  last_attempt_error_ = s;
  switch (s) {
    case Status::kTimeout:
      ++counters_.timeouts;
      drain_late_replies();
      break;
    case Status::kIoError: ++counters_.io_errors; break;
    default: break;  // checksum, length and reply errors are counted as they are parsed
  }
}

Status FeetechBus::send(const std::uint8_t* packet, std::size_t n) {
  uart_.flush_input();
  ++counters_.attempts;
  counters_.tx_bytes += n;
  return uart_.write(packet, n);
}

Status FeetechBus::receive(const std::uint8_t* ids, int n, int data_len, std::uint8_t* data, bool* got,
                           std::uint32_t timeout_us) {
  parser_.reset();
  parser_.set_max_length(data_len + 2);
  const ParserCounters before = parser_.counters();
  std::uint32_t bad_replies = 0;
  int missing = 0;
  for (int i = 0; i < n; ++i) missing += got[i] ? 0 : 1;
  const std::uint64_t deadline = clock_.now_us() + timeout_us;
  Status io = Status::kOk;
  while (missing > 0) {
    const std::uint64_t now = clock_.now_us();
    if (now >= deadline) break;
    std::size_t k = 0;
    const Status r = uart_.read(rx_, sizeof rx_, static_cast<std::uint32_t>(deadline - now), &k);
    if (r == Status::kTimeout) continue;  // the deadline check ends the loop
    if (r != Status::kOk) {
      io = Status::kIoError;  // a port that fails or is not open: no reply can come
      break;
    }
    counters_.rx_bytes += k;
    for (std::size_t b = 0; b < k; ++b) {
      parser_.feed(rx_[b]);
      while (parser_.next()) {
        const Packet& p = parser_.packet();
        int slot = -1;
        for (int i = 0; i < n; ++i)
          if (ids[i] == p.id && !got[i]) slot = i;
        if (slot < 0 || p.count != data_len) {
          ++bad_replies;
          continue;
        }
        if (data_len > 0) std::memcpy(data + slot * data_len, p.params, static_cast<std::size_t>(data_len));
        note_error_bits(p.id, p.code);
        got[slot] = true;
        --missing;
      }
    }
  }
  const ParserCounters& after = parser_.counters();
  const std::uint32_t bad_checksums = after.bad_checksums - before.bad_checksums;
  const std::uint32_t bad_lengths = after.bad_lengths - before.bad_lengths;
  counters_.bad_checksums += bad_checksums;
  counters_.bad_lengths += bad_lengths;
  counters_.garbage_bytes += after.garbage_bytes - before.garbage_bytes;
  counters_.bad_replies += bad_replies;
  if (io != Status::kOk) return io;
  if (missing == 0) return Status::kOk;
  // The most specific reason a reply is missing: it arrived corrupt, arrived from the
  // wrong servo or malformed, or never arrived.
  if (bad_checksums > 0) return Status::kBadChecksum;
  if (bad_replies > 0 || bad_lengths > 0) return Status::kBadReply;
  return Status::kTimeout;
}

Status FeetechBus::transact_one(std::uint8_t id, const std::uint8_t* packet, std::size_t n, int data_len,
                                std::uint8_t* data) {
  ++counters_.transactions;
  Status s = Status::kOk;
  for (int attempt = 0; attempt <= config_.max_retries; ++attempt) {
    if (attempt > 0) ++counters_.retries;
    s = send(packet, n);
    if (s == Status::kOk) {
      if (id == kBroadcastId) return Status::kOk;
      bool got = false;
      s = receive(&id, 1, data_len, data, &got, reply_timeout_us(n, 1, status_size(data_len)));
      if (s == Status::kOk) return last_error_[id] != 0 ? Status::kDeviceFault : Status::kOk;
    }
    note_failure(s);
  }
  ++counters_.failed;
  return s;
}

Status FeetechBus::ping(std::uint8_t id, std::uint8_t* error_bits) {
  std::size_t n = 0;
  const Status e = encode_ping(id, tx_, sizeof tx_, &n);
  if (e != Status::kOk) return e;
  if (id == kBroadcastId) return Status::kBadArgument;  // every servo would answer at once
  const Status s = transact_one(id, tx_, n, 0, nullptr);
  if (error_bits != nullptr) *error_bits = last_error_[id];
  return s;
}

Status FeetechBus::read(std::uint8_t id, std::uint8_t address, std::uint8_t* data, int length) {
  if (length < 1 || length > static_cast<int>(sizeof rx_) || data == nullptr) return Status::kBadArgument;
  std::size_t n = 0;
  const Status e = encode_read(id, address, static_cast<std::uint8_t>(length), tx_, sizeof tx_, &n);
  if (e != Status::kOk) return e;
  return transact_one(id, tx_, n, length, data);
}

Status FeetechBus::write(std::uint8_t id, std::uint8_t address, const std::uint8_t* data, int length) {
  std::size_t n = 0;
  const Status e = encode_write(id, address, data, length, tx_, sizeof tx_, &n);
  if (e != Status::kOk) return e;
  return transact_one(id, tx_, n, 0, nullptr);
}

Status FeetechBus::reg_write(std::uint8_t id, std::uint8_t address, const std::uint8_t* data, int length) {
  std::size_t n = 0;
  const Status e = encode_reg_write(id, address, data, length, tx_, sizeof tx_, &n);
  if (e != Status::kOk) return e;
  return transact_one(id, tx_, n, 0, nullptr);
}

Status FeetechBus::action(std::uint8_t id) {
  std::size_t n = 0;
  const Status e = encode_action(id, tx_, sizeof tx_, &n);
  if (e != Status::kOk) return e;
  return transact_one(id, tx_, n, 0, nullptr);
}

Status FeetechBus::sync_write(std::uint8_t address, std::uint8_t length, const std::uint8_t* ids, int n,
                              const std::uint8_t* data) {
  if (n < 1 || n > kMaxServos) return Status::kBadArgument;
  std::size_t size = 0;
  const Status e = encode_sync_write(address, length, ids, n, data, tx_, sizeof tx_, &size);
  if (e != Status::kOk) return e;
  ++counters_.transactions;
  const Status s = send(tx_, size);  // no reply: nothing to retry on
  if (s != Status::kOk) {
    note_failure(s);
    ++counters_.failed;
  }
  return s;
}

Status FeetechBus::sync_read(std::uint8_t address, std::uint8_t length, const std::uint8_t* ids, int n,
                             std::uint8_t* data) {
  if (n < 1 || n > kMaxServos || length < 1 || length > 16 || ids == nullptr || data == nullptr)
    return Status::kBadArgument;
  ++counters_.transactions;
  bool got[kMaxServos] = {};
  std::uint8_t sub_ids[kMaxServos];
  Status s = Status::kOk;
  for (int attempt = 0; attempt <= config_.max_retries; ++attempt) {
    // First attempt: all servos; retries: only those that did not answer.
    int m = 0;
    for (int i = 0; i < n; ++i)
      if (!got[i]) sub_ids[m++] = ids[i];
    if (m == 0) break;
    if (attempt > 0) ++counters_.retries;
    std::size_t size = 0;
    s = encode_sync_read(address, length, sub_ids, m, tx_, sizeof tx_, &size);
    if (s != Status::kOk) return s;
    s = send(tx_, size);
    if (s == Status::kOk) {
      bool sub_got[kMaxServos] = {};
      s = receive(sub_ids, m, length, block_, sub_got, reply_timeout_us(size, m, status_size(length)));
      for (int j = 0, i = 0; j < m; ++j) {
        while (ids[i] != sub_ids[j] || got[i]) ++i;
        if (sub_got[j]) {
          std::memcpy(data + i * length, block_ + j * length, length);
          got[i] = true;
        }
      }
    }
    if (s == Status::kOk) break;
    note_failure(s);
  }
  if (s != Status::kOk) {
    ++counters_.failed;
    return s;
  }
  for (int i = 0; i < n; ++i)
    if (last_error_[ids[i]] != 0) return Status::kDeviceFault;
  return Status::kOk;
}

Status FeetechBus::write_u8(std::uint8_t id, std::uint8_t address, std::uint8_t value) {
  return write(id, address, &value, 1);
}

Status FeetechBus::write_u16(std::uint8_t id, std::uint8_t address, std::uint16_t value) {
  std::uint8_t b[2];
  put_u16(b, value);
  return write(id, address, b, 2);
}

Status FeetechBus::read_u16(std::uint8_t id, std::uint8_t address, std::uint16_t* value) {
  std::uint8_t b[2] = {};
  const Status s = read(id, address, b, 2);
  if (s == Status::kOk || s == Status::kDeviceFault) *value = get_u16(b);
  return s;
}

Status FeetechBus::read_model_number(std::uint8_t id, std::uint16_t* model) {
  return read_u16(id, reg::kModelNumber, model);
}

Status FeetechBus::torque_enable(const std::uint8_t* ids, int n, bool on) {
  Status first = Status::kOk;
  for (int i = 0; i < n; ++i) {
    const Status s = write_u8(ids[i], reg::kTorqueEnable, on ? 1 : 0);
    if (first == Status::kOk && s != Status::kOk) first = s;
  }
  return first;
}

Status FeetechBus::configure(std::uint8_t id, const ServoSettings& c) {
  if (c.min_angle_limit > c.max_angle_limit || c.max_angle_limit > 4095 || c.homing_offset > 2047 ||
      c.homing_offset < -2047)
    return Status::kBadArgument;
  Status s = write_u8(id, reg::kTorqueEnable, 0);
  // EEPROM (addresses < 40) is written with the lock (55) open, then locked again.
  if (s == Status::kOk) s = write_u8(id, reg::kLock, 0);
  if (s == Status::kOk) s = write_u8(id, reg::kReturnDelay, c.return_delay);
  if (s == Status::kOk) s = write_u8(id, reg::kPCoefficient, c.p_gain);
  if (s == Status::kOk) s = write_u8(id, reg::kDCoefficient, c.d_gain);
  if (s == Status::kOk) s = write_u8(id, reg::kICoefficient, c.i_gain);
  if (s == Status::kOk) s = write_u16(id, reg::kMinAngleLimit, c.min_angle_limit);
  if (s == Status::kOk) s = write_u16(id, reg::kMaxAngleLimit, c.max_angle_limit);
  if (s == Status::kOk && c.set_homing_offset)
    s = write_u16(id, reg::kHomingOffset, encode_sign_magnitude(c.homing_offset, 11));
  if (s == Status::kOk) s = write_u8(id, reg::kLock, 1);
  if (s == Status::kOk) s = write_u8(id, reg::kAcceleration, c.acceleration);
  return s;
}

Status FeetechBus::read_goal_positions(const std::uint8_t* ids, int n, std::uint16_t* counts) {
  if (n < 1 || n > kMaxServos) return Status::kBadArgument;
  std::uint8_t raw[kMaxServos * 2];
  const Status s = sync_read(reg::kGoalPosition, 2, ids, n, raw);
  if (s != Status::kOk && s != Status::kDeviceFault) return s;
  for (int i = 0; i < n; ++i) {
    const std::uint16_t v = get_u16(raw + 2 * i);
    counts[i] = static_cast<std::uint16_t>(v > 4095 ? 4095 : v);
  }
  return s;
}

Status FeetechBus::read_positions(const std::uint8_t* ids, int n, std::uint16_t* counts) {
  if (n < 1 || n > kMaxServos) return Status::kBadArgument;
  std::uint8_t raw[kMaxServos * 2];
  const Status s = sync_read(reg::kPresentPosition, 2, ids, n, raw);
  if (s != Status::kOk && s != Status::kDeviceFault) return s;
  for (int i = 0; i < n; ++i) {
    // Position mode (register 33 = 0) reports 0..4095; the sign bit only appears in
    // multi-turn modes, which this driver does not support.
    const std::int32_t v = decode_sign_magnitude(get_u16(raw + 2 * i), 15);
    counts[i] = static_cast<std::uint16_t>(v < 0 ? 0 : (v > 4095 ? 4095 : v));
  }
  return s;
}

Status FeetechBus::write_goal_positions(const std::uint8_t* ids, int n, const std::uint16_t* counts) {
  if (n < 1 || n > kMaxServos) return Status::kBadArgument;
  std::uint8_t raw[kMaxServos * 2];
  for (int i = 0; i < n; ++i) {
    if (counts[i] > 4095) return Status::kOutOfRange;  // refused, nothing is sent
    put_u16(raw + 2 * i, encode_sign_magnitude(counts[i], 15));
  }
  return sync_write(reg::kGoalPosition, 2, ids, n, raw);
}

Status FeetechBus::write_goals(const std::uint8_t* ids, int n, const std::uint16_t* counts,
                               const std::uint16_t* speeds, std::uint8_t acceleration) {
  if (n < 1 || n > kMaxServos) return Status::kBadArgument;
  constexpr int kBlock = 7;  // 41 acceleration, 42 goal position, 44 goal time, 46 goal speed
  std::uint8_t raw[kMaxServos * kBlock];
  for (int i = 0; i < n; ++i) {
    if (counts[i] > 4095) return Status::kOutOfRange;
    std::uint8_t* b = raw + kBlock * i;
    b[0] = acceleration;
    put_u16(b + 1, encode_sign_magnitude(counts[i], 15));
    put_u16(b + 3, 0);
    put_u16(b + 5, encode_sign_magnitude(speeds != nullptr ? speeds[i] : 0, 15));
  }
  return sync_write(reg::kAcceleration, kBlock, ids, n, raw);
}

Status FeetechBus::read_states(const std::uint8_t* ids, int n, ServoState* states) {
  if (n < 1 || n > kMaxServos) return Status::kBadArgument;
  constexpr int kBlock = 15;  // 56 .. 70
  std::uint8_t raw[kMaxServos * kBlock];
  const Status s = sync_read(reg::kPresentPosition, kBlock, ids, n, raw);
  if (s != Status::kOk && s != Status::kDeviceFault) return s;
  for (int i = 0; i < n; ++i) {
    const std::uint8_t* b = raw + kBlock * i;
    ServoState& st = states[i];
    const std::int32_t pos = decode_sign_magnitude(get_u16(b + 0), 15);
    st.position = static_cast<std::uint16_t>(pos < 0 ? 0 : pos);
    st.speed = static_cast<std::int16_t>(decode_sign_magnitude(get_u16(b + 2), 15));
    st.load = static_cast<std::int16_t>(decode_sign_magnitude(get_u16(b + 4), 10));
    st.voltage = b[6];
    st.temperature = b[7];
    st.moving = b[10];
    st.current = static_cast<std::int16_t>(decode_sign_magnitude(get_u16(b + 13), 15));
  }
  return s;
}

}  // namespace feetech
}  // namespace hal
}  // namespace dc
