// slcan, adapter side (hal/src/can/slcan.cpp): SlcanDevice's command parser on what a
// host sends, and its encoder of received frames.
//
// Input: [ctl] then the host's bytes.
//   ctl bit 0 fd_capable, bit 1 ack_frames; bits 2-7: after every command, a bus frame
//   built from the command's own bytes is encoded for the host (encode_received)
// Invariants, per completed command:
//   - the reply is one of CR, BEL, z CR / Z CR (an accepted frame, ack_frames),
//     Fxx CR, the version or serial + CR; at most 16 bytes;
//   - an accepted frame is sendable (frame_sendable), FD only with a data bit rate, and
//     only while open and not listen-only; encoded again and decoded it is the same frame;
//   - state: open implies a bit rate was set; listen-only implies open;
//   - counters: commands = completed pushes, refused = BEL replies, frames_from_host =
//     accepted frames;
//   - encode_received: while closed nothing; else kOk with a line that decodes to the
//     frame (ESI dropped), with a timestamp exactly when Z1 is on, or a named refusal.
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/can/slcan.hpp"
#include "fuzz_util.hpp"

using namespace dc::hal;
using namespace dc::hal::can;
using dc::fuzz::FuzzInput;

namespace {

bool same_frame(const CanFrame& a, const CanFrame& b) {
  if (a.id != b.id || a.len != b.len || a.flags != b.flags) return false;
  return (a.flags & kRemote) != 0 || std::memcmp(a.data, b.data, a.len) == 0;
}

// A bus frame from a few input bytes (any kind the CAN layer can carry).
CanFrame frame_from(const std::uint8_t* p, std::size_t n, std::size_t at) {
  auto b = [&](std::size_t i) -> std::uint8_t { return n == 0 ? 0 : p[(at + i) % n]; };
  CanFrame f;
  f.flags = static_cast<std::uint8_t>(b(0) & (kExtendedId | kFd | kBitRateSwitch | kRemote | kErrorStateIndicator));
  f.id = (static_cast<std::uint32_t>(b(1)) | (static_cast<std::uint32_t>(b(2)) << 8) |
          (static_cast<std::uint32_t>(b(3)) << 16)) &
         ((f.flags & kExtendedId) != 0 ? kExtendedIdMask : kStandardIdMask);
  f.len = (f.flags & kFd) != 0 ? fd_dlc_to_len(b(4) & 15u) : static_cast<std::uint8_t>(b(4) % 9);
  for (int i = 0; i < f.len; ++i) f.data[i] = b(5 + static_cast<std::size_t>(i));
  return f;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  const std::uint8_t ctl = in.u8();
  SlcanDeviceConfig cfg;
  cfg.fd_capable = (ctl & 1u) != 0;
  cfg.ack_frames = (ctl & 2u) != 0;
  SlcanDevice dev(cfg);
  const std::uint8_t* bytes = nullptr;
  const std::size_t n = in.rest(&bytes);
  std::uint32_t commands = 0, refused = 0, frames = 0;
  char line[kSlcanMaxLine + 1];
  for (std::size_t i = 0; i < n; ++i) {
    SlcanDeviceOutput out;
    const bool was_open = dev.is_open(), was_listen = dev.listen_only();
    if (!dev.push(bytes[i], &out)) continue;
    ++commands;
    FUZZ_CHECK(out.reply_len >= 1 && out.reply_len <= sizeof out.reply);
    const char* r = out.reply;
    const std::size_t rl = out.reply_len;
    const bool bel = rl == 1 && r[0] == static_cast<char>(kSlcanError);
    if (bel) ++refused;
    FUZZ_CHECK(bel || r[rl - 1] == '\r');
    if (out.has_frame) {
      ++frames;
      FUZZ_CHECK(!bel && was_open && !was_listen);
      FUZZ_CHECK(cfg.ack_frames ? (rl == 2 && (r[0] == 'z' || r[0] == 'Z')) : rl == 1);
      const CanFrame& f = out.frame;
      FUZZ_CHECK(frame_sendable(f));
      FUZZ_CHECK((f.flags & kFd) == 0 || (cfg.fd_capable && dev.data_bitrate() != 0));
      std::size_t k = 0;
      FUZZ_CHECK(slcan_encode_frame(f, true, false, 0, line, sizeof line, &k) == SlcanError::kOk);
      CanFrame back;
      bool ts = true;
      std::uint16_t ms = 1;
      FUZZ_CHECK(slcan_decode_frame(line, k - 1, &back, &ts, &ms) == SlcanError::kOk && !ts && same_frame(f, back));
    } else if (!bel) {
      FUZZ_CHECK(rl == 1 || r[0] == 'F' || r[0] == 'V' || r[0] == 'N');
      if (r[0] == 'F') FUZZ_CHECK(rl == 4);
    }
    FUZZ_CHECK(!dev.is_open() || dev.bitrate() != 0);
    FUZZ_CHECK(!dev.listen_only() || dev.is_open());
    if ((ctl >> 2) == 0) continue;
    // A frame from the bus for the host.
    const CanFrame bus = frame_from(bytes, n, i * (ctl >> 2));
    std::size_t k = 0;
    const SlcanError e = dev.encode_received(bus, i * 37u, line, sizeof line, &k);
    if (!dev.is_open()) {
      FUZZ_CHECK(e == SlcanError::kOk && k == 0);
      continue;
    }
    if (e != SlcanError::kOk) {
      FUZZ_CHECK(e == SlcanError::kFdNotEnabled || e == SlcanError::kBadFrame || e == SlcanError::kBufferTooSmall);
      continue;
    }
    FUZZ_CHECK(k >= 2 && line[k - 1] == '\r');
    CanFrame back;
    bool ts = false;
    std::uint16_t ms = 0;
    FUZZ_CHECK(slcan_decode_frame(line, k - 1, &back, &ts, &ms) == SlcanError::kOk);
    CanFrame want = bus;
    want.flags = static_cast<std::uint8_t>(want.flags & ~kErrorStateIndicator);
    FUZZ_CHECK(same_frame(want, back));
    FUZZ_CHECK(ts == dev.timestamps());
    if (ts) FUZZ_CHECK(ms < 60000 && ms == (i * 37u) % 60000);
  }
  const SlcanDeviceCounters& c = dev.counters();
  FUZZ_CHECK(c.commands == commands && c.refused == refused && c.frames_from_host == frames);
  return 0;
}
