// slcan, host side (hal/src/can/slcan.cpp): SlcanBus's line reader and reply / frame
// parser on what an adapter sends. The bus is opened against the real device side
// (SlcanDevice answers the set-up commands), then the UART delivers the fuzz bytes.
//
// Input: [ctl][filter id lo][filter id hi] then the adapter's bytes.
//   ctl bit 0 timestamps (Z1), bit 1 listen-only, bit 2 CAN FD (Y2), bit 3 one receive
//   filter (standard id from the prefix, mask 0x700), bits 4-7 how many bytes one read returns
// Invariants:
//   - open() succeeds against the device side;
//   - every frame receive() returns is well formed: an error frame (then its event is
//     the status flags' event), or a data / remote frame whose id fits its kind, whose
//     length is a classic (<= 8) or FD length, remote only classic, BRS only FD, no ESI;
//     it passes the filter; encoded again (slcan_encode_frame) and decoded it is the
//     same frame;
//   - counters: frames_received == data frames returned; the error counter of every
//     rejected line is counted once (sum of slcan errors + reader drops <= lines seen);
//   - the UART's bytes are all consumed and receive() then times out.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <deque>

#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/can/can_error.hpp"
#include "dreamchunk/hal/can/slcan.hpp"
#include "dreamchunk/hal/clock.hpp"
#include "dreamchunk/hal/uart.hpp"
#include "fuzz_clock.hpp"
#include "fuzz_util.hpp"

using namespace dc::hal;
using namespace dc::hal::can;
using dc::fuzz::FakeClock;
using dc::fuzz::FuzzInput;

namespace {

// Set-up: writes go to an SlcanDevice and its replies come back. Then: the fuzz bytes.
class AdapterUart final : public Uart {
 public:
  AdapterUart(FakeClock* clock, std::size_t chunk) : clock_(clock), chunk_(chunk) {}
  Status write(const std::uint8_t* data, std::size_t n) override {
    for (std::size_t i = 0; i < n; ++i) {
      SlcanDeviceOutput out;
      if (device_.push(data[i], &out))
        for (std::size_t k = 0; k < out.reply_len; ++k) replies_.push_back(static_cast<std::uint8_t>(out.reply[k]));
    }
    return Status::kOk;
  }
  Status read(std::uint8_t* out, std::size_t capacity, std::uint32_t timeout_us, std::size_t* received) override {
    *received = 0;
    std::size_t k = 0;
    while (k < capacity && k < chunk_ && !replies_.empty()) {
      out[k++] = replies_.front();
      replies_.pop_front();
    }
    while (k < capacity && k < chunk_ && pos_ < size_) out[k++] = data_[pos_++];
    if (k == 0) {
      clock_->advance(timeout_us > 0 ? timeout_us : 1);
      return Status::kTimeout;
    }
    *received = k;
    clock_->advance(10);
    return Status::kOk;
  }
  void flush_input() override { replies_.clear(); }
  Status set_baud(std::uint32_t) override { return Status::kOk; }
  std::uint32_t baud() const override { return 115200; }
  void serve(const std::uint8_t* data, std::size_t size) {
    data_ = data;
    size_ = size;
  }
  bool drained() const { return pos_ == size_ && replies_.empty(); }

 private:
  FakeClock* clock_;
  std::size_t chunk_;
  SlcanDevice device_;
  std::deque<std::uint8_t> replies_;
  const std::uint8_t* data_ = nullptr;
  std::size_t size_ = 0, pos_ = 0;
};

bool same_frame(const CanFrame& a, const CanFrame& b) {
  if (a.id != b.id || a.len != b.len || a.flags != b.flags) return false;
  return (a.flags & kRemote) != 0 || std::memcmp(a.data, b.data, a.len) == 0;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  const std::uint8_t ctl = in.u8();
  const std::uint16_t filter_id = static_cast<std::uint16_t>(in.u16() & kStandardIdMask);
  const std::uint8_t* bytes = nullptr;
  const std::size_t n = in.rest(&bytes);

  FakeClock clock;
  AdapterUart uart(&clock, 1 + ((ctl >> 4) & 15u) * 17);
  SlcanBus bus(uart, clock);
  SlcanConfig cfg;
  cfg.bitrate = 500000;
  cfg.timestamps = (ctl & 1u) != 0;
  cfg.listen_only = (ctl & 2u) != 0;
  cfg.data_bitrate = (ctl & 4u) != 0 ? 2000000 : 0;
  FUZZ_CHECK(bus.open(cfg) == Status::kOk);
  CanFilter filter;
  filter.id = filter_id;
  filter.mask = 0x700;
  const bool filtered = (ctl & 8u) != 0;
  if (filtered) FUZZ_CHECK(bus.set_filters(&filter, 1) == Status::kOk);
  const CanCounters before = bus.counters();
  uart.serve(bytes, n);

  std::uint32_t data_frames = 0;
  char line[kSlcanMaxLine + 1];
  for (int guard = 0;; ++guard) {
    FUZZ_CHECK(guard <= static_cast<int>(n) + 1);
    CanFrame f;
    const Status s = bus.receive(&f, 100000000);  // long enough for every byte (10 us per read)
    if (s == Status::kTimeout) break;
    FUZZ_CHECK(s == Status::kOk);
    if ((f.flags & kErrorFrame) != 0) {
      CanErrorEvent expected, got;
      FUZZ_CHECK(slcan_status_to_event(bus.last_status_flags(), &expected));
      FUZZ_CHECK(decode_error_frame(f, &got) == Status::kOk);
      FUZZ_CHECK(got.flags == expected.flags);
      continue;
    }
    ++data_frames;
    FUZZ_CHECK(frame_sendable(f));
    FUZZ_CHECK(!filtered || filters_pass(&filter, 1, f));
    std::size_t k = 0;
    FUZZ_CHECK(slcan_encode_frame(f, true, false, 0, line, sizeof line, &k) == SlcanError::kOk);
    FUZZ_CHECK(k >= 2 && line[k - 1] == '\r');
    CanFrame back;
    bool has_ts = true;
    std::uint16_t ts = 1;
    FUZZ_CHECK(slcan_decode_frame(line, k - 1, &back, &has_ts, &ts) == SlcanError::kOk);
    FUZZ_CHECK(!has_ts && same_frame(f, back));
    // Echo it: refused only when it is FD and the bus was opened without a data bit rate.
    const Status es = bus.send(f);
    FUZZ_CHECK(es == Status::kOk || ((f.flags & kFd) != 0 && !bus.fd() && es == Status::kBadArgument));
  }
  FUZZ_CHECK(uart.drained());
  const CanCounters& c = bus.counters();
  FUZZ_CHECK(c.frames_received - before.frames_received == data_frames);
  const SlcanCounters& sc = bus.slcan_counters();
  std::uint64_t errors = 0;
  for (int i = 0; i < kSlcanErrorCount; ++i) errors += sc.errors[i];
  FUZZ_CHECK(errors + sc.ok_replies + sc.error_replies + sc.tx_acks + sc.status_replies + sc.info_replies +
                 c.frames_received + c.frames_filtered <=
             n + 64);
  return 0;
}
