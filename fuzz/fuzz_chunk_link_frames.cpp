// The chunk link's frame receiver (hal/src/link/chunk_link.cpp, LinkReceiver): stream
// mode (poll_stream: sync word, length bound, CRC, resynchronisation) and datagram mode
// (on_datagram), the MAC, the replay window and the reassembly of fragments.
//
// Random bytes almost never carry a valid CRC and never a valid HMAC, so the harness
// itself builds authentic frames (the real LinkSender with the shared key) and lets the
// input decide what happens to them: the input is a program of operations.
//   [ctl][mtu][op...]
//   ctl bit 0    stream (else datagrams)
//   ctl bit 1    clean: only whole messages, garbage that cannot hold a sync byte, exact
//                replays and delivery; the receiver must then deliver every message,
//                in order, byte for byte, and count exactly what was injected
//   ctl bits 2-3 reassembly buffer: 64, 300, 1200 or 4096 bytes (clean: 4096)
//   mtu          the sender's MTU, 45..300 bytes
//   op 0 message (type, length, payload) through LinkSender::send (fragmented)
//   op 1 garbage bytes (a garbage datagram)
//   op 2 a crafted authentic frame: any header fields (type, flags, key id, sequence,
//        message id, fragment index / count) with a valid CRC and MAC (not clean)
//   op 3 flip bits of one queued byte (not clean)
//   op 4 cut queued bytes / drop the last datagram (not clean)
//   op 5 replay the last frame sent
//   op 6 deliver what is queued
//   op 7 advance the clock (reassembly timeout)
// Invariants, always: a delivered message fits the reassembly buffer, has a known type
// and lies at its start; messages_accepted <= frames_accepted; a rejection sets
// last_error(); the stream receiver never stalls (full buffer, no progress); the
// payload decoders hold their own invariants on every delivered message. Clean mode:
// the messages out are the messages in, and the counters are exactly garbage bytes /
// bad_magic / truncated and replayed as injected, nothing else rejected.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

#include "dreamchunk/hal/link/chunk_link.hpp"
#include "fuzz_util.hpp"

using namespace dc::hal;
using namespace dc::hal::link;
using dc::fuzz::FuzzInput;

namespace {

const std::uint8_t kKey[16] = {'f', 'u', 'z', 'z', '-', 'l', 'i', 'n', 'k', '-', 'k', 'e', 'y', '-', '0', '1'};
constexpr std::size_t kMaxMtu = 300;

// Collects what a LinkSender sends: one datagram per send() (a stream is their bytes in order).
class QueueTransport final : public LinkTransport {
 public:
  bool stream() const override { return false; }
  Status send(const std::uint8_t* data, std::size_t size) override {
    frames.emplace_back(data, data + size);
    return Status::kOk;
  }
  Status receive(std::uint8_t*, std::size_t, std::uint32_t, std::size_t* received) override {
    *received = 0;
    return Status::kTimeout;
  }
  std::vector<std::vector<std::uint8_t>> frames;
};

struct Expected {
  std::uint8_t type;
  std::vector<std::uint8_t> payload;
};

void check_payload(const LinkMessage& m) {
  BatchRequestView req;
  if (decode_batch_request(m.payload, m.size, &req) == LinkError::kOk) {
    FUZZ_CHECK(req.candidates >= 1 && req.chunk_length >= 1 && req.action_dim >= 1);
    FUZZ_CHECK(batch_request_size(req.obs_dim, req.prompt_length, req.noise_seed != 0) == m.size);
    FUZZ_CHECK(req.prompt + req.prompt_length == reinterpret_cast<const char*>(m.payload + m.size));
  }
  ChunkReplyView rep;
  if (decode_chunk_reply(m.payload, m.size, &rep) == LinkError::kOk)
    FUZZ_CHECK(chunk_reply_size(rep.candidates, rep.chunk_length, rep.action_dim) == m.size);
  ErrorReplyView err;
  if (decode_error_reply(m.payload, m.size, &err) == LinkError::kOk)
    FUZZ_CHECK(kErrorHeaderSize + err.text_length == m.size);
}

class Harness {
 public:
  Harness(bool stream, bool clean, std::size_t mtu, std::size_t message_capacity)
      : stream_(stream),
        clean_(clean),
        key_{1, kKey, sizeof kKey},
        sender_(key_, mtu, ByteSpan{tx_frame_, sizeof tx_frame_}),
        crafter_(key_, kFrameOverhead + 2048, ByteSpan{craft_frame_, sizeof craft_frame_}),
        message_(message_capacity),
        receiver_(key_, ByteSpan{message_.data(), message_.size()}, ByteSpan{rx_frame_, stream ? sizeof rx_frame_ : kMaxMtu},
                  &counters_) {
    FUZZ_CHECK(sender_.valid() && crafter_.valid() && receiver_.valid());
  }

  void run(FuzzInput& in) {
    while (in.left() > 0) {
      const std::uint8_t op = in.u8();
      switch (op & 7u) {
        case 0: send_message(in); break;
        case 1: garbage(in); break;
        case 2:
          if (!clean_) craft(in);
          break;
        case 3:
          if (!clean_) corrupt(in);
          break;
        case 4:
          if (!clean_) cut(in);
          break;
        case 5: replay(); break;
        case 6: deliver(); break;
        default: now_ += clean_ ? in.u8() : in.u32(); break;
      }
    }
    deliver();
    if (stream_) {
      if (clean_) FUZZ_CHECK(!receiver_.stream_pending());
      // Silence after the last byte: each gap abandons the candidate at the head.
      for (int guard = 0; receiver_.stream_pending(); ++guard) {
        FUZZ_CHECK(guard <= static_cast<int>(sizeof rx_frame_));
        receiver_.abandon_stream_candidate();
        while (receiver_.poll_stream(now_)) on_message();
      }
    }
    check_counters();
  }

 private:
  void send_message(FuzzInput& in) {
    const auto type = static_cast<MessageType>(1 + in.u8() % 3);
    const std::uint8_t* payload = nullptr;
    const std::size_t len = in.take(in.u16() % 700, &payload);
    QueueTransport t;
    FUZZ_CHECK(sender_.send(type, payload, len, t, nullptr) == LinkError::kOk);
    for (auto& f : t.frames) queue(f);
    frames_sent_ += t.frames.size();
    last_frame_ = t.frames.back();
    if (clean_) expected_.push_back(Expected{static_cast<std::uint8_t>(type), std::vector<std::uint8_t>(payload, payload + len)});
  }

  void garbage(FuzzInput& in) {
    const std::uint8_t* bytes = nullptr;
    const std::size_t len = in.take(in.u8() % 64, &bytes);
    std::vector<std::uint8_t> g(bytes, bytes + len);
    if (clean_) {
      for (auto& b : g)
        if (b == kSync0) b = 0x00;
    }
    if (stream_) {
      garbage_bytes_ += g.size();
    } else if (g.empty()) {
      ++empty_datagrams_;
    } else if (g[0] != kSync0) {
      ++bad_magic_datagrams_;
    }
    queue(g);
  }

  void craft(FuzzInput& in) {
    FrameHeader h;
    const std::uint8_t bits = in.u8();
    h.version = (bits & 1u) != 0 ? static_cast<std::uint8_t>(in.u8()) : kVersion;
    h.type = static_cast<std::uint8_t>((bits & 2u) != 0 ? in.u8() : 1 + in.u8() % 3);
    h.flags = (bits & 4u) != 0 ? in.u8() : 0;
    h.key_id = (bits & 8u) != 0 ? in.u8() : key_.id;
    // Sequence: absolute, or relative to the sender's (inside / just outside the window).
    h.sequence = (bits & 16u) != 0 ? in.u64() : sender_.next_sequence() + static_cast<std::int8_t>(in.u8());
    h.message_id = (bits & 32u) != 0 ? in.u32() : sender_.next_message_id() - 1 + in.u8() % 3;
    h.fragment_index = (bits & 64u) != 0 ? in.u16() : in.u8() % 4;
    h.fragment_count = (bits & 128u) != 0 ? in.u16() : in.u8() % 5;
    const std::uint8_t* payload = nullptr;
    h.payload_length = static_cast<std::uint16_t>(in.take(in.u16() % 1100, &payload));
    std::vector<std::uint8_t> f(kFrameOverhead + h.payload_length);
    std::size_t n = 0;
    FUZZ_CHECK(crafter_.encode_frame(h, payload, f.data(), f.size(), &n) == LinkError::kOk && n == f.size());
    last_frame_ = f;
    queue(f);
  }

  void corrupt(FuzzInput& in) {
    const std::uint16_t where = in.u16();
    const std::uint8_t mask = static_cast<std::uint8_t>(in.u8() | 1u);
    if (stream_) {
      if (!stream_bytes_.empty()) stream_bytes_[where % stream_bytes_.size()] ^= mask;
    } else if (!datagrams_.empty() && !datagrams_.back().empty()) {
      datagrams_.back()[where % datagrams_.back().size()] ^= mask;
    }
  }

  void cut(FuzzInput& in) {
    const std::size_t k = in.u8();
    if (stream_) {
      stream_bytes_.resize(stream_bytes_.size() > k ? stream_bytes_.size() - k : 0);
    } else if (!datagrams_.empty()) {
      if (k % 2 == 0 || datagrams_.back().empty())
        datagrams_.pop_back();
      else
        datagrams_.back().resize(datagrams_.back().size() - 1 - (k / 2) % datagrams_.back().size());
    }
  }

  void replay() {
    if (last_frame_.empty()) return;
    ++replays_;
    queue(last_frame_);
  }

  void queue(const std::vector<std::uint8_t>& f) {
    if (stream_)
      stream_bytes_.insert(stream_bytes_.end(), f.begin(), f.end());
    else
      datagrams_.push_back(f);
  }

  void deliver() {
    if (stream_) {
      const std::uint8_t* p = stream_bytes_.data();
      std::size_t n = stream_bytes_.size();
      while (n > 0) {
        const std::size_t k = receiver_.feed_stream(p, n);
        p += k;
        n -= k;
        bool got = false;
        while (receiver_.poll_stream(now_)) {
          got = true;
          on_message();
        }
        FUZZ_CHECK(k > 0 || got || receiver_.stream_pending());
        if (k == 0) {
          // A full buffer must make progress: poll_stream consumed or decided something.
          std::size_t room = 0;
          receiver_.stream_tail(&room);
          FUZZ_CHECK(room > 0);
        }
      }
      stream_bytes_.clear();
    } else {
      for (const auto& d : datagrams_) {
        // A rejected frame sets last_error() (abandoning a partial message is counted as
        // reassembly_dropped but rejects no frame).
        const std::uint32_t rejected_before = counters_.rejected() - counters_.reassembly_dropped;
        if (receiver_.on_datagram(d.data(), d.size(), now_)) on_message();
        if (counters_.rejected() - counters_.reassembly_dropped != rejected_before)
          FUZZ_CHECK(receiver_.last_error() != LinkError::kOk);
      }
      datagrams_.clear();
    }
    FUZZ_CHECK(counters_.messages_accepted <= counters_.frames_accepted);
  }

  void on_message() {
    const LinkMessage& m = receiver_.message();
    FUZZ_CHECK(m.size <= message_.size());
    FUZZ_CHECK(m.payload == message_.data());
    FUZZ_CHECK(m.type == MessageType::kBatchRequest || m.type == MessageType::kChunkReply ||
               m.type == MessageType::kErrorReply);
    check_payload(m);
    if (clean_) {
      FUZZ_CHECK(received_ < expected_.size());
      const Expected& e = expected_[received_];
      FUZZ_CHECK(static_cast<std::uint8_t>(m.type) == e.type && m.size == e.payload.size());
      FUZZ_CHECK(m.size == 0 || std::memcmp(m.payload, e.payload.data(), m.size) == 0);
    }
    ++received_;
  }

  void check_counters() {
    FUZZ_CHECK(counters_.messages_accepted == received_);
    if (!clean_) return;
    FUZZ_CHECK(received_ == expected_.size());
    FUZZ_CHECK(counters_.frames_accepted == frames_sent_);
    FUZZ_CHECK(counters_.replayed == replays_);
    FUZZ_CHECK(counters_.garbage_bytes == garbage_bytes_);
    FUZZ_CHECK(counters_.bad_magic == bad_magic_datagrams_);
    FUZZ_CHECK(counters_.truncated == empty_datagrams_);
    FUZZ_CHECK(counters_.rejected() == replays_ + bad_magic_datagrams_ + empty_datagrams_);
  }

  bool stream_, clean_;
  LinkKey key_;
  std::uint8_t tx_frame_[kMaxMtu] = {};
  std::uint8_t craft_frame_[kFrameOverhead + 2048] = {};
  std::uint8_t rx_frame_[2 * kMaxMtu] = {};
  LinkSender sender_;
  LinkSender crafter_;
  std::vector<std::uint8_t> message_;
  LinkCounters counters_;
  LinkReceiver receiver_;
  std::uint64_t now_ = 1000;
  std::vector<std::uint8_t> stream_bytes_;
  std::vector<std::vector<std::uint8_t>> datagrams_;
  std::vector<std::uint8_t> last_frame_;
  std::vector<Expected> expected_;
  std::size_t received_ = 0;
  std::uint32_t frames_sent_ = 0, replays_ = 0, garbage_bytes_ = 0, bad_magic_datagrams_ = 0, empty_datagrams_ = 0;
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  const std::uint8_t ctl = in.u8();
  const std::size_t mtu = 45 + in.u8() % (kMaxMtu - 44);
  const bool stream = (ctl & 1u) != 0, clean = (ctl & 2u) != 0;
  static const std::size_t kCapacities[] = {64, 300, 1200, 4096};
  const std::size_t capacity = clean ? 4096 : kCapacities[(ctl >> 2) & 3u];
  Harness h(stream, clean, mtu, capacity);
  h.run(in);
  return 0;
}
