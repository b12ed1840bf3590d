// Feetech STS packet codec (SPEC.md section 5): instruction and status packets,
// checksum, little-endian STS words, sign-magnitude fields, and a streaming parser that
// resynchronises after garbage, split reads and bad checksums.
//
//   instruction: FF FF ID LEN INST P1..Pn CHK     LEN = n + 2
//   status:      FF FF ID LEN ERR  D1..Dn CHK     CHK = ~(ID + LEN + INST/ERR + sum P) & 0xFF
//
// Encoders write into caller buffers and return kBufferTooSmall / kBadArgument instead
// of writing past them. No heap, no exceptions.
#pragma once

#include <cstddef>
#include <cstdint>

#include "dreamchunk/hal/status.hpp"

namespace dc {
namespace hal {
namespace feetech {

enum class Instruction : std::uint8_t {
  kPing = 0x01,
  kRead = 0x02,
  kWrite = 0x03,
  kRegWrite = 0x04,
  kAction = 0x05,
  kReset = 0x0A,  // factory reset (Feetech Python SDK)
  kSyncRead = 0x82,
  kSyncWrite = 0x83,
};
const char* instruction_name(std::uint8_t instruction);

constexpr std::uint8_t kBroadcastId = 0xFE;
constexpr std::uint8_t kMaxServoId = 0xFD;
constexpr int kHeaderSize = 2;      // FF FF
constexpr int kOverhead = 6;        // FF FF ID LEN INST/ERR ... CHK
constexpr int kMaxLength = 255;     // LEN byte
constexpr int kMaxParams = kMaxLength - 2;
constexpr int kMaxPacketSize = kMaxLength + 4;

// Status error byte (SPEC section 5). Each bit is a named servo fault.
enum class ServoFault : std::uint8_t {
  kVoltage = 0x01,      // input voltage outside the limits (registers 14/15)
  kAngle = 0x02,        // angle sensor / encoder error
  kOverheat = 0x04,     // temperature above register 13
  kOvercurrent = 0x08,  // current above the protection current (register 28)
  kOverload = 0x20,     // load above the overload torque for the protection time; latches
};
constexpr ServoFault kAllServoFaults[] = {ServoFault::kVoltage, ServoFault::kAngle, ServoFault::kOverheat,
                                          ServoFault::kOvercurrent, ServoFault::kOverload};
constexpr std::uint8_t kKnownErrorBits = 0x2F;
// "voltage", "angle", "overheat", "overcurrent", "overload"; for a bit the SPEC does not
// name (0x10, 0x40, 0x80): "error_bit_4" etc.
const char* servo_fault_name(ServoFault f);
const char* error_bit_name(int bit);  // bit index 0..7
inline bool has_fault(std::uint8_t error, ServoFault f) { return (error & static_cast<std::uint8_t>(f)) != 0; }
// Writes "overload|voltage"-style text of the set bits into out (NUL-terminated); "none" for 0.
void describe_error_bits(std::uint8_t error, char* out, std::size_t capacity);

// ---- words and fields ------------------------------------------------------------------

inline void put_u16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v & 0xFF);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
inline std::uint16_t get_u16(const std::uint8_t* p) {
  return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}

// Sign-magnitude with the sign in bit `sign_bit` (15 position/speed/current, 10 load,
// 11 homing offset). The magnitude saturates at 2^sign_bit - 1.
std::uint16_t encode_sign_magnitude(std::int32_t value, int sign_bit);
std::int32_t decode_sign_magnitude(std::uint16_t raw, int sign_bit);

std::uint8_t checksum(const std::uint8_t* from_id, std::size_t count);  // over ID .. last param

// ---- encoders ----------------------------------------------------------------------------
// All return kOk and set *size, or kBufferTooSmall / kBadArgument (then *size = 0).

Status encode_packet(std::uint8_t id, std::uint8_t instruction_or_error, const std::uint8_t* params, int count,
                     std::uint8_t* out, std::size_t capacity, std::size_t* size);
inline Status encode_status(std::uint8_t id, std::uint8_t error, const std::uint8_t* data, int count,
                            std::uint8_t* out, std::size_t capacity, std::size_t* size) {
  return encode_packet(id, error, data, count, out, capacity, size);
}
Status encode_ping(std::uint8_t id, std::uint8_t* out, std::size_t capacity, std::size_t* size);
Status encode_read(std::uint8_t id, std::uint8_t address, std::uint8_t length, std::uint8_t* out,
                   std::size_t capacity, std::size_t* size);
Status encode_write(std::uint8_t id, std::uint8_t address, const std::uint8_t* data, int count, std::uint8_t* out,
                    std::size_t capacity, std::size_t* size);
Status encode_reg_write(std::uint8_t id, std::uint8_t address, const std::uint8_t* data, int count,
                        std::uint8_t* out, std::size_t capacity, std::size_t* size);
Status encode_action(std::uint8_t id, std::uint8_t* out, std::size_t capacity, std::size_t* size);
Status encode_reset(std::uint8_t id, std::uint8_t* out, std::size_t capacity, std::size_t* size);
// data: n blocks of `length` bytes, in the order of ids.
Status encode_sync_write(std::uint8_t address, std::uint8_t length, const std::uint8_t* ids, int n,
                         const std::uint8_t* data, std::uint8_t* out, std::size_t capacity, std::size_t* size);
Status encode_sync_read(std::uint8_t address, std::uint8_t length, const std::uint8_t* ids, int n,
                        std::uint8_t* out, std::size_t capacity, std::size_t* size);

// Sizes on the wire, for timeouts and the bytes-per-cycle figures.
constexpr std::size_t packet_size(int params) { return static_cast<std::size_t>(params) + kOverhead; }
constexpr std::size_t sync_write_size(int length, int n) { return packet_size(2 + (length + 1) * n); }
constexpr std::size_t sync_read_size(int n) { return packet_size(2 + n); }
constexpr std::size_t status_size(int data) { return packet_size(data); }

// Time a packet takes on the wire: 10 bit times per byte (start, 8 data, stop), rounded up.
constexpr std::uint32_t wire_time_us(std::size_t bytes, std::uint32_t baud) {
  return baud == 0 ? 0u
                   : static_cast<std::uint32_t>((static_cast<std::uint64_t>(bytes) * 10u * 1000000u + baud - 1) / baud);
}

// ---- streaming parser ----------------------------------------------------------------

// A parsed packet; its params point into the parser and stay valid until the next
// feed()/next().
struct Packet {
  std::uint8_t id = 0;
  std::uint8_t code = 0;  // instruction (instruction packet) or error byte (status packet)
  const std::uint8_t* params = nullptr;
  int count = 0;
};

struct ParserCounters {
  std::uint32_t packets = 0;
  std::uint32_t garbage_bytes = 0;  // skipped while looking for a header
  std::uint32_t bad_checksums = 0;
  std::uint32_t bad_lengths = 0;    // LEN < 2 or above the configured maximum
};

// Packet framing over an arbitrary byte stream (split reads, garbage, corrupt packets).
// Use: for each received byte feed(b), then while (next()) use packet(). Everything the
// parser holds is derived from its buffer: after a bad checksum it drops one byte and
// scans the rest again, so a valid packet hidden behind a false header is still found.
class PacketParser {
 public:
  // Packets whose LEN exceeds max_length are rejected at once (no waiting for bytes
  // that a short status packet never sends): the bus sets it to the LEN it expects.
  explicit PacketParser(int max_length = kMaxLength) { set_max_length(max_length); }
  void set_max_length(int max_length) {
    max_length_ = max_length < 2 ? 2 : (max_length > kMaxLength ? kMaxLength : max_length);
  }
  void reset() {
    size_ = 0;
    consumed_ = 0;
  }
  void feed(std::uint8_t byte);
  bool next();
  const Packet& packet() const { return packet_; }
  const ParserCounters& counters() const { return counters_; }
  // Bytes of a started but incomplete packet (0 when idle).
  std::size_t pending() const { return size_ - consumed_; }

 private:
  void drop(std::size_t n);
  std::uint8_t buf_[kMaxPacketSize + 1] = {};
  std::size_t size_ = 0;
  std::size_t consumed_ = 0;  // bytes of the packet last returned by next()
  int max_length_ = kMaxLength;
  Packet packet_;
  ParserCounters counters_;
};

}  // namespace feetech
}  // namespace hal
}  // namespace dc
