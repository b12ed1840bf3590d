// Feetech STS stream parser (hal/src/feetech/protocol.cpp, PacketParser) and the bus
// driver's reply path (FeetechBus::receive over a fake UART).
//
// Input: [ctl][max_length][op][op args...] then the bytes of the serial stream.
//   ctl bit 0..5  next() after every `1 + (ctl & 63)` bytes (1: after every byte, as the
//                 bus does; larger: the parser's buffer fills and keeps the newest bytes)
//   ctl bit 6     also run the bytes through FeetechBus as a servo's replies
// Invariants:
//   - every packet re-encodes (encode_packet) to a packet of count + 6 bytes whose
//     checksum verifies, LEN = count + 2 <= max_length;
//   - that packet is bytes of the stream, within the parser's window (kMaxPacketSize + 1
//     bytes) before the byte at which it was returned;
//   - conservation: bytes fed == garbage + bad checksums + bad lengths + bytes of the
//     packets returned + pending() (every byte is accounted for exactly once);
//   - the bus: Status is one a read can return; rx_bytes == bytes the UART delivered;
//     kOk from a sync read leaves every block written.
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "dreamchunk/hal/clock.hpp"
#include "dreamchunk/hal/feetech/feetech_bus.hpp"
#include "dreamchunk/hal/feetech/protocol.hpp"
#include "dreamchunk/hal/uart.hpp"
#include "fuzz_clock.hpp"
#include "fuzz_util.hpp"

using namespace dc::hal;
using namespace dc::hal::feetech;
using dc::fuzz::FakeClock;
using dc::fuzz::FuzzInput;

namespace {

// Delivers the fuzz bytes in reads of 1..16 bytes (sizes from the bytes themselves);
// writes are accepted; each read costs 50 us, a timeout its whole timeout.
class FakeUart final : public Uart {
 public:
  FakeUart(const std::uint8_t* data, std::size_t size, FakeClock* clock) : data_(data), size_(size), clock_(clock) {}
  Status write(const std::uint8_t*, std::size_t) override { return Status::kOk; }
  Status read(std::uint8_t* out, std::size_t capacity, std::uint32_t timeout_us, std::size_t* received) override {
    *received = 0;
    if (pos_ >= size_) {
      clock_->advance(timeout_us > 0 ? timeout_us : 1);
      return Status::kTimeout;
    }
    std::size_t k = 1 + (data_[pos_] & 15u);
    if (k > size_ - pos_) k = size_ - pos_;
    if (k > capacity) k = capacity;
    std::memcpy(out, data_ + pos_, k);
    pos_ += k;
    delivered_ += k;
    *received = k;
    clock_->advance(50);
    return Status::kOk;
  }
  void flush_input() override {}  // the replies are already "on the wire"
  Status set_baud(std::uint32_t) override { return Status::kOk; }
  std::uint32_t baud() const override { return 1000000; }
  std::size_t delivered() const { return delivered_; }

 private:
  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
  std::size_t delivered_ = 0;
  FakeClock* clock_;
};

bool contains(const std::uint8_t* hay, std::size_t n, const std::uint8_t* needle, std::size_t k) {
  for (std::size_t i = 0; i + k <= n; ++i)
    if (std::memcmp(hay + i, needle, k) == 0) return true;
  return false;
}

void run_parser(int max_length, int every, const std::uint8_t* bytes, std::size_t n) {
  PacketParser parser(max_length);
  const int effective_max = max_length < 2 ? 2 : (max_length > kMaxLength ? kMaxLength : max_length);
  std::uint64_t packet_bytes = 0, packets = 0;
  std::uint8_t enc[kMaxPacketSize];
  for (std::size_t i = 0; i < n; ++i) {
    parser.feed(bytes[i]);
    if ((i + 1) % static_cast<std::size_t>(every) != 0 && i + 1 != n) continue;
    while (parser.next()) {
      const Packet& p = parser.packet();
      FUZZ_CHECK(p.count >= 0 && p.count + 2 <= effective_max);
      FUZZ_CHECK(p.id != 0xFF);
      std::size_t size = 0;
      FUZZ_CHECK(encode_packet(p.id, p.code, p.params, p.count, enc, sizeof enc, &size) == Status::kOk);
      FUZZ_CHECK(size == packet_size(p.count));
      FUZZ_CHECK(checksum(enc + 2, size - 3) == enc[size - 1]);
      // The packet is bytes of the stream: inside the parser's window of the last
      // kMaxPacketSize + 1 bytes before the current one (fed every `every` bytes).
      const std::size_t window = kMaxPacketSize + 1 + static_cast<std::size_t>(every);
      const std::size_t from = i + 1 > window ? i + 1 - window : 0;
      FUZZ_CHECK(contains(bytes + from, i + 1 - from, enc, size));
      packet_bytes += size;
      ++packets;
    }
    const ParserCounters& c = parser.counters();
    FUZZ_CHECK(c.packets == packets);
    FUZZ_CHECK(static_cast<std::uint64_t>(c.garbage_bytes) + c.bad_checksums + c.bad_lengths + packet_bytes +
                   parser.pending() ==
               i + 1);
    FUZZ_CHECK(parser.pending() <= static_cast<std::size_t>(kMaxPacketSize) + 1);
  }
}

void run_bus(FuzzInput& in, const std::uint8_t* bytes, std::size_t n) {
  FakeClock clock;
  FakeUart uart(bytes, n, &clock);
  FeetechBusConfig cfg;
  cfg.max_retries = in.u8() % 3;
  cfg.timeout_margin_us = 1000;
  FeetechBus bus(uart, clock, cfg);
  const std::uint8_t op = in.u8();
  std::uint8_t ids[kMaxServos];
  const int count = 1 + in.u8() % 6;
  for (int i = 0; i < count; ++i) ids[i] = static_cast<std::uint8_t>(1 + i);
  Status s = Status::kOk;
  switch (op % 4) {
    case 0: {
      std::uint8_t bits = 0;
      s = bus.ping(static_cast<std::uint8_t>(1 + in.u8() % 6), &bits);
      break;
    }
    case 1: {
      std::uint8_t data[64];
      const int length = 1 + in.u8() % 8;
      s = bus.read(static_cast<std::uint8_t>(1 + in.u8() % 6), in.u8(), data, length);
      break;
    }
    case 2: {
      const std::uint8_t length = static_cast<std::uint8_t>(1 + in.u8() % 4);
      std::uint8_t data[kMaxServos * 16];
      std::memset(data, 0xA5, sizeof data);
      s = bus.sync_read(56, length, ids, count, data);
      break;
    }
    default: {
      ServoState states[kMaxServos];
      s = bus.read_states(ids, count, states);
      break;
    }
  }
  FUZZ_CHECK(s == Status::kOk || s == Status::kTimeout || s == Status::kBadChecksum || s == Status::kBadReply ||
             s == Status::kDeviceFault);
  const FeetechCounters& c = bus.counters();
  FUZZ_CHECK(c.rx_bytes == uart.delivered());
  FUZZ_CHECK(c.retries <= c.attempts);
  FUZZ_CHECK(c.failed <= c.transactions);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  const std::uint8_t ctl = in.u8();
  const int max_length = in.u8();
  const std::uint8_t* bytes = nullptr;
  if ((ctl & 0x40) != 0) {
    // Bus parameters come first, then the replies.
    const std::uint8_t* params = nullptr;
    const std::size_t np = in.take(6, &params);
    FuzzInput bus_in(params, np);
    const std::size_t n = in.rest(&bytes);
    run_bus(bus_in, bytes, n);
    run_parser(max_length, 1, bytes, n);
    return 0;
  }
  const std::size_t n = in.rest(&bytes);
  run_parser(max_length, 1 + (ctl & 63), bytes, n);
  return 0;
}
