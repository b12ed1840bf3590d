#include "dreamchunk/hal/feetech/protocol.hpp"

#include <cstring>

namespace dc {
namespace hal {
namespace feetech {

const char* instruction_name(std::uint8_t instruction) {
  switch (static_cast<Instruction>(instruction)) {
    case Instruction::kPing: return "ping";
    case Instruction::kRead: return "read";
    case Instruction::kWrite: return "write";
    case Instruction::kRegWrite: return "reg_write";
    case Instruction::kAction: return "action";
    case Instruction::kReset: return "reset";
    case Instruction::kSyncRead: return "sync_read";
    case Instruction::kSyncWrite: return "sync_write";
  }
  return "unknown_instruction";
}

const char* servo_fault_name(ServoFault f) {
  switch (f) {
    case ServoFault::kVoltage: return "voltage";
    case ServoFault::kAngle: return "angle";
    case ServoFault::kOverheat: return "overheat";
    case ServoFault::kOvercurrent: return "overcurrent";
    case ServoFault::kOverload: return "overload";
  }
  return "unknown_fault";
}

const char* error_bit_name(int bit) {
  static const char* const kNames[8] = {"voltage", "angle", "overheat", "overcurrent",
                                        "error_bit_4", "overload", "error_bit_6", "error_bit_7"};
  return bit >= 0 && bit < 8 ? kNames[bit] : "unknown_fault";
}

void describe_error_bits(std::uint8_t error, char* out, std::size_t capacity) {
  if (capacity == 0) return;
  out[0] = '\0';
  if (error == 0) {
    std::strncpy(out, "none", capacity - 1);
    out[capacity - 1] = '\0';
    return;
  }
  std::size_t used = 0;
  for (int bit = 0; bit < 8; ++bit) {
    if ((error & (1u << bit)) == 0) continue;
    const char* name = error_bit_name(bit);
    const std::size_t n = std::strlen(name);
    const std::size_t sep = used > 0 ? 1 : 0;
    if (used + sep + n + 1 > capacity) break;
    if (sep) out[used++] = '|';
    std::memcpy(out + used, name, n);
    used += n;
    out[used] = '\0';
  }
}

std::uint16_t encode_sign_magnitude(std::int32_t value, int sign_bit) {
  const std::int32_t max_mag = (1 << sign_bit) - 1;
  std::int32_t mag = value < 0 ? -value : value;
  if (mag > max_mag) mag = max_mag;
  std::uint32_t raw = static_cast<std::uint32_t>(mag);
  if (value < 0) raw |= 1u << sign_bit;
  return static_cast<std::uint16_t>(raw);
}

std::int32_t decode_sign_magnitude(std::uint16_t raw, int sign_bit) {
  const std::int32_t mag = raw & ((1 << sign_bit) - 1);
  return (raw & (1u << sign_bit)) != 0 ? -mag : mag;
}

std::uint8_t checksum(const std::uint8_t* from_id, std::size_t count) {
  std::uint32_t sum = 0;
  for (std::size_t i = 0; i < count; ++i) sum += from_id[i];
  return static_cast<std::uint8_t>(~sum & 0xFF);
}

Status encode_packet(std::uint8_t id, std::uint8_t instruction_or_error, const std::uint8_t* params, int count,
                     std::uint8_t* out, std::size_t capacity, std::size_t* size) {
  *size = 0;
  if (count < 0 || count > kMaxParams || id == 0xFF || (count > 0 && params == nullptr)) return Status::kBadArgument;
  const std::size_t total = packet_size(count);
  if (out == nullptr || capacity < total) return Status::kBufferTooSmall;
  out[0] = 0xFF;
  out[1] = 0xFF;
  out[2] = id;
  out[3] = static_cast<std::uint8_t>(count + 2);
  out[4] = instruction_or_error;
  if (count > 0) std::memcpy(out + 5, params, static_cast<std::size_t>(count));
  out[total - 1] = checksum(out + 2, total - 3);
  *size = total;
  return Status::kOk;
}

Status encode_ping(std::uint8_t id, std::uint8_t* out, std::size_t capacity, std::size_t* size) {
  return encode_packet(id, static_cast<std::uint8_t>(Instruction::kPing), nullptr, 0, out, capacity, size);
}

Status encode_read(std::uint8_t id, std::uint8_t address, std::uint8_t length, std::uint8_t* out,
                   std::size_t capacity, std::size_t* size) {
  *size = 0;
  if (id == kBroadcastId || length == 0) return Status::kBadArgument;  // a broadcast read has no single reply
  const std::uint8_t p[2] = {address, length};
  return encode_packet(id, static_cast<std::uint8_t>(Instruction::kRead), p, 2, out, capacity, size);
}

namespace {

Status encode_address_data(std::uint8_t id, Instruction inst, std::uint8_t address, const std::uint8_t* data,
                           int count, std::uint8_t* out, std::size_t capacity, std::size_t* size) {
  *size = 0;
  if (id == 0xFF || count < 1 || count > kMaxParams - 1 || data == nullptr) return Status::kBadArgument;
  const std::size_t total = packet_size(count + 1);
  if (out == nullptr || capacity < total) return Status::kBufferTooSmall;
  // Assemble in place: params = address, data.
  out[5] = address;
  std::memcpy(out + 6, data, static_cast<std::size_t>(count));
  out[0] = 0xFF;
  out[1] = 0xFF;
  out[2] = id;
  out[3] = static_cast<std::uint8_t>(count + 3);
  out[4] = static_cast<std::uint8_t>(inst);
  out[total - 1] = checksum(out + 2, total - 3);
  *size = total;
  return Status::kOk;
}

}  // namespace

Status encode_write(std::uint8_t id, std::uint8_t address, const std::uint8_t* data, int count, std::uint8_t* out,
                    std::size_t capacity, std::size_t* size) {
  return encode_address_data(id, Instruction::kWrite, address, data, count, out, capacity, size);
}

Status encode_reg_write(std::uint8_t id, std::uint8_t address, const std::uint8_t* data, int count,
                        std::uint8_t* out, std::size_t capacity, std::size_t* size) {
  return encode_address_data(id, Instruction::kRegWrite, address, data, count, out, capacity, size);
}

Status encode_action(std::uint8_t id, std::uint8_t* out, std::size_t capacity, std::size_t* size) {
  return encode_packet(id, static_cast<std::uint8_t>(Instruction::kAction), nullptr, 0, out, capacity, size);
}

Status encode_reset(std::uint8_t id, std::uint8_t* out, std::size_t capacity, std::size_t* size) {
  return encode_packet(id, static_cast<std::uint8_t>(Instruction::kReset), nullptr, 0, out, capacity, size);
}

Status encode_sync_write(std::uint8_t address, std::uint8_t length, const std::uint8_t* ids, int n,
                         const std::uint8_t* data, std::uint8_t* out, std::size_t capacity, std::size_t* size) {
  *size = 0;
  if (n < 1 || length < 1 || ids == nullptr || data == nullptr || 2 + (length + 1) * n > kMaxParams)
    return Status::kBadArgument;
  for (int i = 0; i < n; ++i)
    if (ids[i] > kMaxServoId) return Status::kBadArgument;
  const std::size_t total = sync_write_size(length, n);
  if (out == nullptr || capacity < total) return Status::kBufferTooSmall;
  out[0] = 0xFF;
  out[1] = 0xFF;
  out[2] = kBroadcastId;
  out[3] = static_cast<std::uint8_t>((length + 1) * n + 4);
  out[4] = static_cast<std::uint8_t>(Instruction::kSyncWrite);
  out[5] = address;
  out[6] = length;
  std::uint8_t* p = out + 7;
  for (int i = 0; i < n; ++i) {
    *p++ = ids[i];
    std::memcpy(p, data + static_cast<std::size_t>(i) * length, length);
    p += length;
  }
  out[total - 1] = checksum(out + 2, total - 3);
  *size = total;
  return Status::kOk;
}

Status encode_sync_read(std::uint8_t address, std::uint8_t length, const std::uint8_t* ids, int n,
                        std::uint8_t* out, std::size_t capacity, std::size_t* size) {
  *size = 0;
  if (n < 1 || length < 1 || ids == nullptr || 2 + n > kMaxParams || length > kMaxParams) return Status::kBadArgument;
  for (int i = 0; i < n; ++i)
    if (ids[i] > kMaxServoId) return Status::kBadArgument;
  const std::size_t total = sync_read_size(n);
  if (out == nullptr || capacity < total) return Status::kBufferTooSmall;
  out[0] = 0xFF;
  out[1] = 0xFF;
  out[2] = kBroadcastId;
  out[3] = static_cast<std::uint8_t>(n + 4);
  out[4] = static_cast<std::uint8_t>(Instruction::kSyncRead);
  out[5] = address;
  out[6] = length;
  std::memcpy(out + 7, ids, static_cast<std::size_t>(n));
  out[total - 1] = checksum(out + 2, total - 3);
  *size = total;
  return Status::kOk;
}

// ---- parser --------------------------------------------------------------------------

void PacketParser::drop(std::size_t n) {
  if (n >= size_) {
    size_ = 0;
    return;
  }
  std::memmove(buf_, buf_ + n, size_ - n);
  size_ -= n;
}

void PacketParser::feed(std::uint8_t byte) {
  if (consumed_ > 0) {
    drop(consumed_);
    consumed_ = 0;
  }
  if (size_ == sizeof buf_) {  // only when next() was not called: keep the newest bytes
    drop(1);
    ++counters_.garbage_bytes;
  }
  buf_[size_++] = byte;
}

bool PacketParser::next() {
  if (consumed_ > 0) {
    drop(consumed_);
    consumed_ = 0;
  }
  for (;;) {
    if (size_ == 0) return false;
    if (buf_[0] != 0xFF) {
      drop(1);
      ++counters_.garbage_bytes;
      continue;
    }
    if (size_ < 2) return false;
    // FF x (x != FF), or FF FF FF: the first FF cannot start a packet (0xFF is no id).
    if (buf_[1] != 0xFF || (size_ >= 3 && buf_[2] == 0xFF)) {
      drop(1);
      ++counters_.garbage_bytes;
      continue;
    }
    if (size_ < 4) return false;
    const int len = buf_[3];
    if (len < 2 || len > max_length_) {
      drop(1);
      ++counters_.bad_lengths;
      continue;
    }
    const std::size_t total = static_cast<std::size_t>(len) + 4;
    if (size_ < total) return false;
    if (checksum(buf_ + 2, total - 3) != buf_[total - 1]) {
      // Drop only the first byte: a real header may hide inside the false packet.
      drop(1);
      ++counters_.bad_checksums;
      continue;
    }
    packet_.id = buf_[2];
    packet_.code = buf_[4];
    packet_.params = buf_ + 5;
    packet_.count = len - 2;
    consumed_ = total;
    ++counters_.packets;
    return true;
  }
}

}  // namespace feetech
}  // namespace hal
}  // namespace dc
