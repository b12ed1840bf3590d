// The compact binary chunk link (docs/chunk-link.md): batch requests from the robot,
// chunk replies and error replies from the policy server, over links without TCP (a
// UART or pty, UDP, CAN FD). One frame:
//
//   header (24 B: sync DC 5A, version, type, flags, key id, payload length, 64-bit
//   sequence, message id, fragment index, fragment count) | payload | CRC32 | MAC (16 B)
//
// all little-endian. CRC32 (dc::crc32) over header + payload separates line noise from
// forgery and lets a byte-stream receiver resynchronise cheaply; the MAC is HMAC-SHA256
// with a pre-shared key over header + payload, truncated to its first 16 bytes (RFC 2104
// section 5, as RFC 4868 does for IPsec). Messages larger than one frame are fragmented
// by the link's MTU and reassembled in a caller-provided buffer; each sender numbers its
// frames 1, 2, ... and each receiver keeps a 64-frame sliding replay window (RFC 4303
// section 3.4.3) that only advances after the MAC has verified.
//
// Portable: no heap, no exceptions, no OS; every buffer is a caller-provided span
// (LinkStorage<> holds them with compile-time capacities).
#pragma once

#include <cstddef>
#include <cstdint>

#include "dreamchunk/hal/clock.hpp"
#include "dreamchunk/hal/link/sha256.hpp"
#include "dreamchunk/hal/policy_link.hpp"
#include "dreamchunk/hal/status.hpp"
#include "dreamchunk/hal/uart.hpp"

namespace dc {
namespace hal {
namespace link {

// ---- frame layout ------------------------------------------------------------------------

constexpr std::uint8_t kSync0 = 0xDC;
constexpr std::uint8_t kSync1 = 0x5A;
constexpr std::uint8_t kVersion = 1;
constexpr std::size_t kHeaderSize = 24;
constexpr std::size_t kCrcSize = 4;
constexpr std::size_t kMacSize = 16;  // HMAC-SHA256 truncated to 128 bits
constexpr std::size_t kFrameOverhead = kHeaderSize + kCrcSize + kMacSize;  // 44
constexpr std::size_t kMaxPayloadField = 0xFFFF;

// The intended MTUs (bytes per frame / datagram).
constexpr std::size_t kMtuCanFd = 64;
constexpr std::size_t kMtuUart = 256;
constexpr std::size_t kMtuUdp = 1200;

enum class MessageType : std::uint8_t {
  kBatchRequest = 1,  // robot -> server
  kChunkReply = 2,    // server -> robot
  kErrorReply = 3,    // server -> robot
};
const char* message_type_name(std::uint8_t type);

struct FrameHeader {
  std::uint8_t version = kVersion;
  std::uint8_t type = 0;
  std::uint8_t flags = 0;  // none defined in version 1: must be 0
  std::uint8_t key_id = 0;
  std::uint16_t payload_length = 0;
  std::uint64_t sequence = 0;  // per sender, from 1, +1 per frame
  std::uint32_t message_id = 0;  // per sender, +1 per message
  std::uint16_t fragment_index = 0;
  std::uint16_t fragment_count = 1;
};
void encode_header(const FrameHeader& h, std::uint8_t out[kHeaderSize]);  // writes the sync word too
FrameHeader decode_header(const std::uint8_t in[kHeaderSize]);

// ---- errors and counters -------------------------------------------------------------------

enum class LinkError : std::uint8_t {
  kOk = 0,
  kBadMagic,           // a datagram that does not start with the sync word
  kBadVersion,         // unknown version or flags
  kBadLength,          // payload length above the receiver's bound, bytes after the frame,
                       // a message larger than the reassembly buffer
  kTruncated,          // fewer bytes than the header / the header's length says
  kCrcMismatch,
  kMacMismatch,        // forged or corrupted behind an intact CRC
  kUnknownKey,         // a key id this endpoint does not hold
  kReplayed,           // an authentic frame whose sequence number was already seen
  kStaleSequence,      // an authentic frame older than the 64-frame window
  kStaleCycle,         // a reply for another cycle than the outstanding request
  kBadFragment,        // index >= count, out of order, unequal fragment sizes
  kReassemblyDropped,  // a half-assembled message abandoned (new message id, timeout)
  kBadShape,           // reply (N, H, A) differs from the request
  kNonFinite,          // NaN or infinity in a reply's actions
  kOutOfRange,         // an action outside the caller's [lo, hi] for its dimension
  kBadMessage,         // unknown / unexpected message type, malformed payload
  kBufferTooSmall,     // a caller buffer cannot hold the message or the reply
  kBadArgument,        // a request the format cannot express
  kIoError,            // the transport failed
  kTimeout,            // nothing complete before the deadline
};
const char* link_error_name(LinkError e);

// A pre-shared key written as hex digits (the command lines' --link-key): true with *size
// bytes in out when hex is an even number (2 .. 2 x capacity) of hex digits and nothing else.
bool parse_hex_key(const char* hex, std::uint8_t* out, std::size_t capacity, std::size_t* size);
constexpr int kLinkErrorCount = static_cast<int>(LinkError::kTimeout) + 1;

struct LinkCounters {
  // accepted
  std::uint32_t frames_sent = 0;
  std::uint32_t messages_sent = 0;
  std::uint32_t frames_accepted = 0;    // authentic, in the window, fragment in place
  std::uint32_t messages_accepted = 0;  // reassembled
  std::uint32_t requests_accepted = 0;  // server: decoded batch requests
  std::uint32_t replies_accepted = 0;   // client: validated chunk replies for the cycle
  std::uint32_t error_replies = 0;      // client: the server's error replies for the cycle
  // Stream mode: bytes skipped while looking for the sync word (not messages, so not in
  // rejected(); a datagram without the sync word is bad_magic).
  std::uint32_t garbage_bytes = 0;
  // Client: reads (datagrams, stream chunks) dropped unchecked because they were queued
  // before a request was sent (they cannot answer it); not in rejected().
  std::uint32_t flushed_before_request = 0;
  // rejected: one counter per LinkError
  std::uint32_t bad_magic = 0;
  std::uint32_t bad_version = 0;
  std::uint32_t bad_length = 0;
  std::uint32_t truncated = 0;
  std::uint32_t crc_mismatch = 0;
  std::uint32_t mac_mismatch = 0;
  std::uint32_t unknown_key = 0;
  std::uint32_t replayed = 0;
  std::uint32_t stale_sequence = 0;
  std::uint32_t stale_cycle = 0;
  std::uint32_t bad_fragment = 0;
  std::uint32_t reassembly_dropped = 0;
  std::uint32_t bad_shape = 0;
  std::uint32_t non_finite = 0;
  std::uint32_t out_of_range = 0;
  std::uint32_t bad_message = 0;
  std::uint32_t buffer_too_small = 0;
  std::uint32_t bad_argument = 0;
  std::uint32_t io_errors = 0;
  std::uint32_t timeouts = 0;

  // The counter of a rejection reason (nullptr for kOk).
  std::uint32_t* slot(LinkError e);
  std::uint32_t of(LinkError e) const;
  void count(LinkError e) {
    if (std::uint32_t* c = slot(e)) ++*c;
  }
  // Sum over every rejection counter (kBadMagic .. kTimeout).
  std::uint32_t rejected() const;
};

// ---- keys and the sender / receiver halves ---------------------------------------------------

// A pre-shared key; `bytes` must outlive the endpoint only until its constructor returns
// (the HMAC keeps the padded key states, not the key).
struct LinkKey {
  std::uint8_t id = 0;
  const std::uint8_t* bytes = nullptr;
  std::size_t size = 0;
};

// The 64-frame sliding window over a sender's sequence numbers (RFC 4303 section 3.4.3).
class ReplayWindow {
 public:
  // kOk, kReplayed or kStaleSequence; does not change the window.
  LinkError check(std::uint64_t sequence) const;
  // Records a sequence that check() accepted and whose MAC verified.
  void accept(std::uint64_t sequence);
  void reset() {
    top_ = 0;
    seen_ = 0;
  }
  std::uint64_t top() const { return top_; }

 private:
  std::uint64_t top_ = 0;   // highest accepted sequence (0: none yet; 0 is never valid)
  std::uint64_t seen_ = 0;  // bit i: top_ - i accepted
};

// A buffer given by the caller (ETL style: the capacity is in LinkStorage's type).
struct ByteSpan {
  std::uint8_t* data = nullptr;
  std::size_t size = 0;
};

// Where frames go and come from. A datagram transport (UDP, CAN FD) carries one frame
// per datagram; a stream transport (UART, pty) carries frames back to back and the
// receiver finds them by the sync word, the length bound and the CRC.
class LinkTransport {
 public:
  virtual bool stream() const = 0;
  // Sends one frame (datagram) / appends the bytes to the stream. kOk or kIoError.
  virtual Status send(const std::uint8_t* data, std::size_t size) = 0;
  // Waits up to timeout_us. Datagram: one datagram (cut to capacity). Stream: what has
  // arrived (>= 1 byte). kOk (*received >= 1), kTimeout (*received = 0) or kIoError.
  virtual Status receive(std::uint8_t* data, std::size_t capacity, std::uint32_t timeout_us,
                         std::size_t* received) = 0;

 protected:
  ~LinkTransport() = default;
};

// Builds frames: numbers them, CRCs and MACs them, and fragments a message by the MTU.
class LinkSender {
 public:
  // frame: scratch of at least mtu bytes; mtu >= kFrameOverhead + 1. first_sequence: the
  // first frame's sequence number; a sender that restarts must start above its last one
  // (a persisted boot count << 32, or the wall-clock microseconds), or the peer's replay
  // window rejects it until it is reset.
  LinkSender(const LinkKey& key, std::size_t mtu, ByteSpan frame, std::uint64_t first_sequence = 1);
  bool valid() const { return valid_; }
  std::size_t mtu() const { return mtu_; }
  std::size_t max_fragment_payload() const { return mtu_ - kFrameOverhead; }
  // Fragments needed for a payload of `size` bytes (0 if more than 65535 fragments).
  std::size_t fragments_for(std::size_t size) const;
  // Sends one message as fragment_count frames through the transport.
  LinkError send(MessageType type, const std::uint8_t* payload, std::size_t size, LinkTransport& transport,
                 LinkCounters* counters);
  // Encodes one frame into out (capacity >= kFrameOverhead + size), without sending:
  // what send() does per fragment, exposed for tests and for foreign transports.
  LinkError encode_frame(const FrameHeader& header, const std::uint8_t* payload, std::uint8_t* out,
                         std::size_t capacity, std::size_t* frame_size);
  std::uint64_t next_sequence() const { return next_sequence_; }
  std::uint32_t next_message_id() const { return next_message_id_; }
  std::uint8_t key_id() const { return key_id_; }

 private:
  HmacSha256 mac_;
  std::uint8_t key_id_ = 0;
  std::size_t mtu_ = 0;
  ByteSpan frame_;
  std::uint64_t next_sequence_ = 1;
  std::uint32_t next_message_id_ = 1;
  bool valid_ = false;
};

// A reassembled, authenticated message; payload points into the receiver's message
// buffer and stays valid until the next on_datagram() / poll_stream() / feed_stream().
struct LinkMessage {
  MessageType type = MessageType::kBatchRequest;
  std::uint32_t message_id = 0;
  const std::uint8_t* payload = nullptr;
  std::size_t size = 0;
};

// Checks frames (framing, CRC, key, MAC, replay window) and reassembles messages.
// Every rejection is counted in the LinkCounters given.
class LinkReceiver {
 public:
  // message: reassembly buffer (the largest message expected). stream: frame buffer of at
  // least the peer's MTU (twice that lets a stream receiver read ahead); frames with a
  // payload above stream.size - kFrameOverhead are rejected as bad_length.
  LinkReceiver(const LinkKey& key, ByteSpan message, ByteSpan stream, LinkCounters* counters);
  bool valid() const { return valid_; }
  // Half-assembled messages older than this are dropped when the next frame arrives.
  void set_reassembly_timeout_us(std::uint32_t us) { reassembly_timeout_us_ = us; }

  // Datagram mode: one frame. true when it completed a message (then message()).
  bool on_datagram(const std::uint8_t* data, std::size_t size, std::uint64_t now_us);

  // Stream mode: feed_stream() copies as many bytes as fit into the stream buffer and
  // returns how many it took; poll_stream() parses them and returns true at each completed
  // message. Use: while (n > 0) { k = feed_stream(p, n); p += k; n -= k;
  // while (poll_stream(now)) use(message()); }
  std::size_t feed_stream(const std::uint8_t* data, std::size_t size);
  bool poll_stream(std::uint64_t now_us);
  // Stream buffer for a transport to receive into directly (then commit_stream(n)).
  std::uint8_t* stream_tail(std::size_t* room);
  void commit_stream(std::size_t n);
  // Datagram mode: the frame buffer to receive a datagram into (then on_datagram()).
  ByteSpan datagram_buffer() const { return stream_; }
  // Stream mode: bytes of a partial frame wait in the buffer.
  bool stream_pending() const;
  // Stream mode, after a silent gap: the candidate at the head was cut short (counted
  // truncated); its first byte is dropped and the rest scanned again.
  void abandon_stream_candidate();

  const LinkMessage& message() const { return message_; }
  // Why the last rejected frame was rejected (kOk if none yet).
  LinkError last_error() const { return last_error_; }
  void reset();  // forgets partial frames and messages (not the replay window)
  void reset_replay_window() { window_.reset(); }
  const ReplayWindow& window() const { return window_; }
  std::size_t max_frame() const { return stream_.size; }

 private:
  // The frame at data passed framing and CRC: key, MAC, window, reassembly.
  bool on_checked_frame(const std::uint8_t* data, const FrameHeader& h, std::uint64_t now_us);
  void reject(LinkError e);
  void drop_partial();
  void stream_drop(std::size_t n);

  HmacSha256 mac_;
  std::uint8_t key_id_ = 0;
  ByteSpan message_buf_;
  ByteSpan stream_;
  LinkCounters* counters_ = nullptr;
  ReplayWindow window_;
  std::size_t stream_size_ = 0;
  std::size_t stream_consumed_ = 0;
  // reassembly
  bool assembling_ = false;
  std::uint8_t type_ = 0;
  std::uint32_t message_id_ = 0;
  std::uint16_t count_ = 0;
  std::uint16_t next_index_ = 0;
  std::size_t stride_ = 0;
  std::size_t assembled_ = 0;
  std::uint64_t started_us_ = 0;
  std::uint32_t reassembly_timeout_us_ = 200000;
  LinkMessage message_;
  LinkError last_error_ = LinkError::kOk;
  std::uint32_t authentic_frames_ = 0;  // frames whose MAC verified
  bool valid_ = false;
};

// ---- message payloads ---------------------------------------------------------------------------
//
//   batch request: cycle u32, N u16, H u16, A u16, obs_dim u16, prompt_length u16,
//                  flags u16, [noise_seed u64 if flags bit 0], obs_dim x f32,
//                  prompt_length bytes (UTF-8, no NUL). Flags bit 0: the request carries
//                  the episode's noise seed (hal::PolicyRequest::noise_seed, nonzero); the
//                  other bits are reserved (0).
//   chunk reply:   cycle u32, N u16, H u16, A u16, reserved u16 (0), server_time_us u32,
//                  N x H x A x f32 (candidate-major)
//   error reply:   cycle u32, code u16 (a PolicyStatus), text_length u16, text bytes

constexpr std::size_t kRequestHeaderSize = 16;
constexpr std::uint16_t kRequestFlagNoiseSeed = 1;
constexpr std::size_t kRequestNoiseSeedSize = 8;
constexpr std::size_t kReplyHeaderSize = 16;
constexpr std::size_t kErrorHeaderSize = 8;

constexpr std::size_t batch_request_size(int obs_dim, std::size_t prompt_length, bool noise_seed = false) {
  return kRequestHeaderSize + (noise_seed ? kRequestNoiseSeedSize : 0u) + 4u * static_cast<std::size_t>(obs_dim) +
         prompt_length;
}
constexpr std::size_t chunk_reply_size(int n, int h, int a) {
  return kReplyHeaderSize + 4u * static_cast<std::size_t>(n) * static_cast<std::size_t>(h) * static_cast<std::size_t>(a);
}

struct BatchRequestView {
  std::uint32_t cycle = 0;
  int candidates = 0;
  int chunk_length = 0;
  int action_dim = 0;
  int obs_dim = 0;
  const std::uint8_t* obs = nullptr;  // obs_dim little-endian float32 (maybe unaligned)
  const char* prompt = nullptr;       // prompt_length bytes, not NUL-terminated
  std::size_t prompt_length = 0;
  std::uint64_t noise_seed = 0;       // 0: not sent
  float obs_at(int i) const;
  void copy_obs(float* out) const;
};

struct ChunkReplyView {
  std::uint32_t cycle = 0;
  int candidates = 0;
  int chunk_length = 0;
  int action_dim = 0;
  std::uint32_t server_time_us = 0;
  const std::uint8_t* actions = nullptr;  // N*H*A little-endian float32
  std::size_t values() const {
    return static_cast<std::size_t>(candidates) * static_cast<std::size_t>(chunk_length) *
           static_cast<std::size_t>(action_dim);
  }
};

struct ErrorReplyView {
  std::uint32_t cycle = 0;
  std::uint16_t code = 0;
  const char* text = nullptr;
  std::size_t text_length = 0;
};

// Encoders: kOk and *size, kBadArgument (a size the u16 fields cannot hold, N/H/A < 1,
// null obs) or kBufferTooSmall.
LinkError encode_batch_request(const PolicyRequest& request, std::uint8_t* out, std::size_t capacity,
                               std::size_t* size);
LinkError encode_chunk_reply(std::uint32_t cycle, int candidates, int chunk_length, int action_dim,
                             const float* actions, std::uint32_t server_time_us, std::uint8_t* out,
                             std::size_t capacity, std::size_t* size);
LinkError encode_error_reply(std::uint32_t cycle, std::uint16_t code, const char* text, std::uint8_t* out,
                             std::size_t capacity, std::size_t* size);
// Decoders: kOk or kBadMessage (sizes disagree with the fields, reserved bits set, a NUL
// in a request's prompt).
LinkError decode_batch_request(const std::uint8_t* payload, std::size_t size, BatchRequestView* out);
LinkError decode_chunk_reply(const std::uint8_t* payload, std::size_t size, ChunkReplyView* out);
LinkError decode_error_reply(const std::uint8_t* payload, std::size_t size, ErrorReplyView* out);

// Per-dimension action limits: lo[a] <= value <= hi[a] for every step and candidate.
struct ActionBounds {
  const float* lo = nullptr;
  const float* hi = nullptr;
  int action_dim = 0;
};

// Checks a reply against the request it answers and copies the actions to out:
// kBadShape (N, H, A differ), kBufferTooSmall (out_capacity < N*H*A), kNonFinite,
// kOutOfRange (bounds given and a value outside them), kBadArgument (bounds of another
// A). out is written only when every value passed. The
// cycle is not checked here (the client counts stale cycles before validating).
LinkError validate_chunk_reply(const ChunkReplyView& reply, const PolicyRequest& request,
                               const ActionBounds* bounds, float* out, int out_capacity);

// ---- endpoints ---------------------------------------------------------------------------------

struct ChunkLinkConfig {
  std::size_t mtu = kMtuUdp;              // frame size this endpoint sends
  std::uint64_t first_sequence = 1;       // see LinkSender
  std::uint32_t reassembly_timeout_us = 200000;
};

// All buffers an endpoint needs, as spans: tx_frame >= mtu; rx_frame >= the peer's MTU
// (2 x for a stream); tx_message / rx_message >= the largest message each way.
struct LinkBuffers {
  ByteSpan tx_frame;
  ByteSpan rx_frame;
  ByteSpan tx_message;
  ByteSpan rx_message;
};

// Static storage with the capacities in the type: a board declares one per endpoint.
template <std::size_t kMaxFrame, std::size_t kMaxTxMessage, std::size_t kMaxRxMessage>
struct LinkStorage {
  static_assert(kMaxFrame > kFrameOverhead, "a frame must carry payload");
  std::uint8_t tx_frame[kMaxFrame];
  std::uint8_t rx_frame[2 * kMaxFrame];
  std::uint8_t tx_message[kMaxTxMessage];
  std::uint8_t rx_message[kMaxRxMessage];
  LinkBuffers buffers() {
    return LinkBuffers{{tx_frame, sizeof tx_frame}, {rx_frame, sizeof rx_frame}, {tx_message, sizeof tx_message},
                       {rx_message, sizeof rx_message}};
  }
};

// Sizes for a robot client: a request of obs_dim floats and prompt bytes out, a reply of
// N*H*A floats in. (A server swaps tx and rx.)
template <std::size_t kMaxFrame, int kMaxObs, std::size_t kMaxPrompt, int kMaxN, int kMaxH, int kMaxA>
using ClientLinkStorage =
    LinkStorage<kMaxFrame, batch_request_size(kMaxObs, kMaxPrompt, true), chunk_reply_size(kMaxN, kMaxH, kMaxA)>;
template <std::size_t kMaxFrame, int kMaxObs, std::size_t kMaxPrompt, int kMaxN, int kMaxH, int kMaxA>
using ServerLinkStorage =
    LinkStorage<kMaxFrame, chunk_reply_size(kMaxN, kMaxH, kMaxA), batch_request_size(kMaxObs, kMaxPrompt, true)>;

// The robot's side: implements PolicyLink. infer() sends one batch request (fragmented)
// and waits until deadline_us (a budget in microseconds from the call, on the clock
// given) for the chunk reply of that cycle; replies of other cycles are counted stale
// and skipped; the reply is validated (shape, finite, bounds) before it is copied out.
class ChunkLinkClient final : public PolicyLink {
 public:
  ChunkLinkClient(LinkTransport& transport, const Clock& clock, const LinkKey& key, const ChunkLinkConfig& config,
                  const LinkBuffers& buffers);
  bool valid() const { return sender_.valid() && receiver_.valid(); }

  PolicyStatus infer(const PolicyRequest& request, float* out, int out_capacity, std::uint32_t deadline_us) override;
  const char* name() const override { return "chunk_link"; }

  // Per-dimension limits checked on every reply (lo, hi must outlive the client).
  void set_action_bounds(const float* lo, const float* hi, int action_dim) { bounds_ = ActionBounds{lo, hi, action_dim}; }
  void clear_action_bounds() { bounds_ = ActionBounds{}; }

  const LinkCounters& counters() const { return counters_; }
  // Why the last infer() did not return kOk, in the link's own words.
  LinkError last_error() const { return last_error_; }
  std::uint32_t last_server_time_us() const { return last_server_time_us_; }
  // The server's text of the last error reply (NUL-terminated, cut to 63 bytes).
  const char* last_server_error() const { return server_error_; }
  std::uint16_t last_server_error_code() const { return server_error_code_; }
  LinkReceiver& receiver() { return receiver_; }

 private:
  // One complete message for the outstanding cycle: kOk (reply copied), or a terminal
  // error; kTimeout means "keep waiting" (stale or unexpected message).
  LinkError on_message(const PolicyRequest& request, float* out, int out_capacity, PolicyStatus* status);

  LinkTransport& transport_;
  const Clock& clock_;
  LinkCounters counters_;
  LinkSender sender_;
  LinkReceiver receiver_;
  ByteSpan tx_message_;
  ActionBounds bounds_;
  LinkError last_error_ = LinkError::kOk;
  std::uint32_t last_server_time_us_ = 0;
  std::uint16_t server_error_code_ = 0;
  char server_error_[64] = {};
};

// The policy server's side: waits for an authenticated batch request and answers it with
// a fragmented chunk reply or an error reply. One peer per server (one replay window).
class ChunkLinkServer {
 public:
  ChunkLinkServer(LinkTransport& transport, const Clock& clock, const LinkKey& key, const ChunkLinkConfig& config,
                  const LinkBuffers& buffers);
  bool valid() const { return sender_.valid() && receiver_.valid(); }

  // kOk: *request points into the receive buffer until the next call; kTimeout; kIoError.
  // Messages that are not well-formed requests are counted (bad_message) and skipped.
  LinkError receive_request(BatchRequestView* request, std::uint32_t timeout_us);
  LinkError send_reply(std::uint32_t cycle, int candidates, int chunk_length, int action_dim, const float* actions,
                       std::uint32_t server_time_us);
  LinkError send_error(std::uint32_t cycle, PolicyStatus code, const char* text);

  const LinkCounters& counters() const { return counters_; }
  LinkReceiver& receiver() { return receiver_; }
  LinkSender& sender() { return sender_; }

 private:
  LinkTransport& transport_;
  const Clock& clock_;
  LinkCounters counters_;
  LinkSender sender_;
  LinkReceiver receiver_;
  ByteSpan tx_message_;
};

// Waits until deadline (absolute, on clock) for one complete message on the transport
// into the receiver: kOk (receiver.message()), kTimeout or kIoError. Once the deadline
// has passed it still takes what has already arrived (a deadline of "now" drains the
// transport without waiting), at most 256 reads. In stream mode a partial frame followed
// by 50 ms of silence is abandoned (truncated). Shared by both endpoints.
// Frames are read into the receiver's own frame buffer.
LinkError receive_message(LinkTransport& transport, LinkReceiver& receiver, const Clock& clock,
                          std::uint64_t deadline_us, LinkCounters* counters);

// A LinkTransport over hal::Uart (a board's UART, PosixSerial on a tty or a pty): stream
// mode. Portable: it only uses the Uart interface.
class UartLinkTransport final : public LinkTransport {
 public:
  explicit UartLinkTransport(Uart& uart) : uart_(uart) {}
  bool stream() const override { return true; }
  Status send(const std::uint8_t* data, std::size_t size) override { return uart_.write(data, size); }
  Status receive(std::uint8_t* data, std::size_t capacity, std::uint32_t timeout_us, std::size_t* received) override {
    return uart_.read(data, capacity, timeout_us, received);
  }

 private:
  Uart& uart_;
};

}  // namespace link
}  // namespace hal
}  // namespace dc
