// The compact chunk link (docs/chunk-link.md): frames, the replay window, reassembly,
// the payload codecs and the two endpoints.
#include "dreamchunk/hal/link/chunk_link.hpp"

#include <cstring>

#include "dreamchunk/crc32.hpp"

namespace dc {
namespace hal {
namespace link {
namespace {

inline void put_u16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v);
  p[1] = static_cast<std::uint8_t>(v >> 8);
}
inline void put_u32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
inline void put_u64(std::uint8_t* p, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
inline std::uint16_t get_u16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] | (p[1] << 8)); }
inline std::uint32_t get_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
inline std::uint64_t get_u64(const std::uint8_t* p) {
  return static_cast<std::uint64_t>(get_u32(p)) | (static_cast<std::uint64_t>(get_u32(p + 4)) << 32);
}
inline void put_f32(std::uint8_t* p, float v) {
  std::uint32_t bits;
  std::memcpy(&bits, &v, sizeof bits);
  put_u32(p, bits);
}
inline std::uint32_t get_f32_bits(const std::uint8_t* p) { return get_u32(p); }
inline float bits_to_float(std::uint32_t bits) {
  float v;
  std::memcpy(&v, &bits, sizeof v);
  return v;
}
// Exponent all ones: infinity or NaN. A bit test, so -ffast-math cannot fold it away.
inline bool finite_bits(std::uint32_t bits) { return (bits & 0x7F800000u) != 0x7F800000u; }

inline bool fits_u16(int v) { return v >= 0 && v <= 0xFFFF; }

// Stream mode: no byte for this long while a frame is partial abandons the candidate.
constexpr std::uint32_t kStreamGapUs = 50000;
// Frames (datagrams or stream reads) taken after the deadline has passed.
constexpr std::uint32_t kMaxReceivesPastDeadline = 256;

}  // namespace

// ---- names --------------------------------------------------------------------------------

const char* message_type_name(std::uint8_t type) {
  switch (type) {
    case 1: return "batch_request";
    case 2: return "chunk_reply";
    case 3: return "error_reply";
    default: return "unknown";
  }
}

const char* link_error_name(LinkError e) {
  switch (e) {
    case LinkError::kOk: return "ok";
    case LinkError::kBadMagic: return "bad_magic";
    case LinkError::kBadVersion: return "bad_version";
    case LinkError::kBadLength: return "bad_length";
    case LinkError::kTruncated: return "truncated";
    case LinkError::kCrcMismatch: return "crc_mismatch";
    case LinkError::kMacMismatch: return "mac_mismatch";
    case LinkError::kUnknownKey: return "unknown_key";
    case LinkError::kReplayed: return "replayed";
    case LinkError::kStaleSequence: return "stale_sequence";
    case LinkError::kStaleCycle: return "stale_cycle";
    case LinkError::kBadFragment: return "bad_fragment";
    case LinkError::kReassemblyDropped: return "reassembly_dropped";
    case LinkError::kBadShape: return "bad_shape";
    case LinkError::kNonFinite: return "non_finite";
    case LinkError::kOutOfRange: return "out_of_range";
    case LinkError::kBadMessage: return "bad_message";
    case LinkError::kBufferTooSmall: return "buffer_too_small";
    case LinkError::kBadArgument: return "bad_argument";
    case LinkError::kIoError: return "io_error";
    case LinkError::kTimeout: return "timeout";
  }
  return "?";
}

std::uint32_t* LinkCounters::slot(LinkError e) {
  switch (e) {
    case LinkError::kOk: return nullptr;
    case LinkError::kBadMagic: return &bad_magic;
    case LinkError::kBadVersion: return &bad_version;
    case LinkError::kBadLength: return &bad_length;
    case LinkError::kTruncated: return &truncated;
    case LinkError::kCrcMismatch: return &crc_mismatch;
    case LinkError::kMacMismatch: return &mac_mismatch;
    case LinkError::kUnknownKey: return &unknown_key;
    case LinkError::kReplayed: return &replayed;
    case LinkError::kStaleSequence: return &stale_sequence;
    case LinkError::kStaleCycle: return &stale_cycle;
    case LinkError::kBadFragment: return &bad_fragment;
    case LinkError::kReassemblyDropped: return &reassembly_dropped;
    case LinkError::kBadShape: return &bad_shape;
    case LinkError::kNonFinite: return &non_finite;
    case LinkError::kOutOfRange: return &out_of_range;
    case LinkError::kBadMessage: return &bad_message;
    case LinkError::kBufferTooSmall: return &buffer_too_small;
    case LinkError::kBadArgument: return &bad_argument;
    case LinkError::kIoError: return &io_errors;
    case LinkError::kTimeout: return &timeouts;
  }
  return nullptr;
}

std::uint32_t LinkCounters::of(LinkError e) const {
  const std::uint32_t* c = const_cast<LinkCounters*>(this)->slot(e);
  return c ? *c : 0u;
}

std::uint32_t LinkCounters::rejected() const {
  std::uint32_t sum = 0;
  for (int i = 1; i < kLinkErrorCount; ++i) sum += of(static_cast<LinkError>(i));
  return sum;
}

// ---- header -------------------------------------------------------------------------------

void encode_header(const FrameHeader& h, std::uint8_t out[kHeaderSize]) {
  out[0] = kSync0;
  out[1] = kSync1;
  out[2] = h.version;
  out[3] = h.type;
  out[4] = h.flags;
  out[5] = h.key_id;
  put_u16(out + 6, h.payload_length);
  put_u64(out + 8, h.sequence);
  put_u32(out + 16, h.message_id);
  put_u16(out + 20, h.fragment_index);
  put_u16(out + 22, h.fragment_count);
}

FrameHeader decode_header(const std::uint8_t in[kHeaderSize]) {
  FrameHeader h;
  h.version = in[2];
  h.type = in[3];
  h.flags = in[4];
  h.key_id = in[5];
  h.payload_length = get_u16(in + 6);
  h.sequence = get_u64(in + 8);
  h.message_id = get_u32(in + 16);
  h.fragment_index = get_u16(in + 20);
  h.fragment_count = get_u16(in + 22);
  return h;
}

// ---- replay window ------------------------------------------------------------------------

LinkError ReplayWindow::check(std::uint64_t sequence) const {
  if (sequence == 0) return LinkError::kStaleSequence;
  if (sequence > top_) return LinkError::kOk;
  const std::uint64_t age = top_ - sequence;
  if (age >= 64) return LinkError::kStaleSequence;
  return (seen_ >> age) & 1u ? LinkError::kReplayed : LinkError::kOk;
}

void ReplayWindow::accept(std::uint64_t sequence) {
  if (sequence > top_) {
    const std::uint64_t shift = sequence - top_;
    seen_ = shift >= 64 ? 0 : seen_ << shift;
    seen_ |= 1u;
    top_ = sequence;
  } else {
    seen_ |= std::uint64_t{1} << (top_ - sequence);
  }
}

// ---- sender -------------------------------------------------------------------------------

LinkSender::LinkSender(const LinkKey& key, std::size_t mtu, ByteSpan frame, std::uint64_t first_sequence)
    : key_id_(key.id), mtu_(mtu), frame_(frame), next_sequence_(first_sequence == 0 ? 1 : first_sequence) {
  if (mtu_ > kFrameOverhead + kMaxPayloadField) mtu_ = kFrameOverhead + kMaxPayloadField;
  valid_ = key.bytes != nullptr && key.size > 0 && mtu_ > kFrameOverhead && frame_.data != nullptr &&
           frame_.size >= mtu_;
  if (key.bytes != nullptr) mac_.set_key(key.bytes, key.size);
}

std::size_t LinkSender::fragments_for(std::size_t size) const {
  const std::size_t stride = max_fragment_payload();
  const std::size_t count = size == 0 ? 1 : (size + stride - 1) / stride;
  return count > 0xFFFF ? 0 : count;
}

LinkError LinkSender::encode_frame(const FrameHeader& header, const std::uint8_t* payload, std::uint8_t* out,
                                   std::size_t capacity, std::size_t* frame_size) {
  const std::size_t total = kFrameOverhead + header.payload_length;
  if (capacity < total) return LinkError::kBufferTooSmall;
  encode_header(header, out);
  if (header.payload_length > 0) std::memcpy(out + kHeaderSize, payload, header.payload_length);
  const std::size_t covered = kHeaderSize + header.payload_length;
  put_u32(out + covered, dc::crc32(out, covered));
  std::uint8_t tag[kSha256DigestSize];
  mac_.begin();
  mac_.update(out, covered);
  mac_.finish(tag);
  std::memcpy(out + covered + kCrcSize, tag, kMacSize);
  *frame_size = total;
  return LinkError::kOk;
}

LinkError LinkSender::send(MessageType type, const std::uint8_t* payload, std::size_t size, LinkTransport& transport,
                           LinkCounters* counters) {
  if (!valid_) return LinkError::kBadArgument;
  const std::size_t count = fragments_for(size);
  if (count == 0) return LinkError::kBadArgument;
  const std::size_t stride = max_fragment_payload();
  FrameHeader h;
  h.type = static_cast<std::uint8_t>(type);
  h.key_id = key_id_;
  h.message_id = next_message_id_++;
  h.fragment_count = static_cast<std::uint16_t>(count);
  for (std::size_t i = 0; i < count; ++i) {
    const std::size_t offset = i * stride;
    const std::size_t len = size - offset < stride ? size - offset : stride;
    h.fragment_index = static_cast<std::uint16_t>(i);
    h.payload_length = static_cast<std::uint16_t>(len);
    h.sequence = next_sequence_++;
    std::size_t frame_size = 0;
    const LinkError e = encode_frame(h, payload + offset, frame_.data, frame_.size, &frame_size);
    if (e != LinkError::kOk) return e;
    if (transport.send(frame_.data, frame_size) != Status::kOk) {
      if (counters) ++counters->io_errors;
      return LinkError::kIoError;
    }
    if (counters) ++counters->frames_sent;
  }
  if (counters) ++counters->messages_sent;
  return LinkError::kOk;
}

// ---- receiver -----------------------------------------------------------------------------

LinkReceiver::LinkReceiver(const LinkKey& key, ByteSpan message, ByteSpan stream, LinkCounters* counters)
    : key_id_(key.id), message_buf_(message), stream_(stream), counters_(counters) {
  valid_ = key.bytes != nullptr && key.size > 0 && message_buf_.data != nullptr && message_buf_.size > 0 &&
           stream_.data != nullptr && stream_.size > kFrameOverhead && counters_ != nullptr;
  if (key.bytes != nullptr) mac_.set_key(key.bytes, key.size);
}

void LinkReceiver::reject(LinkError e) {
  last_error_ = e;
  counters_->count(e);
}

void LinkReceiver::drop_partial() {
  if (assembling_) {
    assembling_ = false;
    counters_->count(LinkError::kReassemblyDropped);
  }
}

void LinkReceiver::reset() {
  assembling_ = false;
  stream_size_ = 0;
  stream_consumed_ = 0;
}

bool LinkReceiver::on_datagram(const std::uint8_t* data, std::size_t size, std::uint64_t now_us) {
  if (!valid_) return false;
  if (size == 0) {
    reject(LinkError::kTruncated);
    return false;
  }
  if (data[0] != kSync0 || (size > 1 && data[1] != kSync1)) {
    reject(LinkError::kBadMagic);
    return false;
  }
  if ((size > 2 && data[2] != kVersion) || (size > 4 && data[4] != 0)) {
    reject(LinkError::kBadVersion);
    return false;
  }
  if (size < kHeaderSize) {
    reject(LinkError::kTruncated);
    return false;
  }
  const FrameHeader h = decode_header(data);
  if (h.payload_length > stream_.size - kFrameOverhead) {
    reject(LinkError::kBadLength);
    return false;
  }
  const std::size_t total = kFrameOverhead + h.payload_length;
  if (size < total) {
    reject(LinkError::kTruncated);
    return false;
  }
  if (size > total) {
    reject(LinkError::kBadLength);
    return false;
  }
  const std::size_t covered = kHeaderSize + h.payload_length;
  if (dc::crc32(data, covered) != get_u32(data + covered)) {
    reject(LinkError::kCrcMismatch);
    return false;
  }
  return on_checked_frame(data, h, now_us);
}

bool LinkReceiver::on_checked_frame(const std::uint8_t* data, const FrameHeader& h, std::uint64_t now_us) {
  if (h.key_id != key_id_) {
    reject(LinkError::kUnknownKey);
    return false;
  }
  // MAC before the window: a forged frame is counted as forged whatever sequence it
  // claims, and only authentic frames move the window.
  const std::size_t covered = kHeaderSize + h.payload_length;
  std::uint8_t tag[kSha256DigestSize];
  mac_.begin();
  mac_.update(data, covered);
  mac_.finish(tag);
  if (!equal_constant_time(tag, data + covered + kCrcSize, kMacSize)) {
    reject(LinkError::kMacMismatch);
    return false;
  }
  ++authentic_frames_;
  const LinkError w = window_.check(h.sequence);
  if (w != LinkError::kOk) {
    reject(w);
    return false;
  }
  window_.accept(h.sequence);
  if (h.type < static_cast<std::uint8_t>(MessageType::kBatchRequest) ||
      h.type > static_cast<std::uint8_t>(MessageType::kErrorReply)) {
    reject(LinkError::kBadMessage);
    return false;
  }

  if (assembling_ && now_us - started_us_ > reassembly_timeout_us_) drop_partial();
  const std::size_t len = h.payload_length;
  const bool last = h.fragment_index + 1u == h.fragment_count;
  if (h.fragment_count == 0 || h.fragment_index >= h.fragment_count) {
    reject(LinkError::kBadFragment);
    return false;
  }
  const std::uint8_t* payload = data + kHeaderSize;
  if (h.fragment_index == 0) {
    // A new message (whatever its id) abandons a half-assembled one.
    drop_partial();
    if (h.fragment_count > 1 && len == 0) {
      reject(LinkError::kBadFragment);
      return false;
    }
    // The whole message needs at least (count - 1) full fragments and one byte.
    const std::size_t least = h.fragment_count > 1 ? len * (h.fragment_count - 1u) + 1u : len;
    if (least > message_buf_.size) {
      reject(LinkError::kBadLength);
      return false;
    }
    if (len > 0) std::memcpy(message_buf_.data, payload, len);
    assembling_ = true;
    type_ = h.type;
    message_id_ = h.message_id;
    count_ = h.fragment_count;
    next_index_ = 1;
    stride_ = len;
    assembled_ = len;
    started_us_ = now_us;
  } else {
    if (!assembling_) {
      reject(LinkError::kBadFragment);
      return false;
    }
    const bool in_place = h.message_id == message_id_ && h.fragment_index == next_index_ &&
                          h.fragment_count == count_ && h.type == type_ && len > 0 &&
                          (last ? len <= stride_ : len == stride_);
    if (!in_place) {
      drop_partial();
      reject(LinkError::kBadFragment);
      return false;
    }
    if (assembled_ + len > message_buf_.size) {
      drop_partial();
      reject(LinkError::kBadLength);
      return false;
    }
    std::memcpy(message_buf_.data + assembled_, payload, len);
    assembled_ += len;
    ++next_index_;
  }
  ++counters_->frames_accepted;
  if (next_index_ < count_) return false;
  assembling_ = false;
  message_.type = static_cast<MessageType>(type_);
  message_.message_id = message_id_;
  message_.payload = message_buf_.data;
  message_.size = assembled_;
  ++counters_->messages_accepted;
  return true;
}

void LinkReceiver::stream_drop(std::size_t n) {
  stream_consumed_ += n;
  if (stream_consumed_ >= stream_size_) {
    stream_consumed_ = 0;
    stream_size_ = 0;
  }
}

std::uint8_t* LinkReceiver::stream_tail(std::size_t* room) {
  if (stream_consumed_ > 0) {
    std::memmove(stream_.data, stream_.data + stream_consumed_, stream_size_ - stream_consumed_);
    stream_size_ -= stream_consumed_;
    stream_consumed_ = 0;
  }
  *room = stream_.size - stream_size_;
  return stream_.data + stream_size_;
}

void LinkReceiver::commit_stream(std::size_t n) {
  stream_size_ += n;
  if (stream_size_ > stream_.size) stream_size_ = stream_.size;
}

std::size_t LinkReceiver::feed_stream(const std::uint8_t* data, std::size_t size) {
  if (!valid_) return size;
  std::size_t room = 0;
  std::uint8_t* tail = stream_tail(&room);
  const std::size_t take = size < room ? size : room;
  if (take > 0) std::memcpy(tail, data, take);
  stream_size_ += take;
  return take;
}

bool LinkReceiver::stream_pending() const { return stream_size_ > stream_consumed_; }

void LinkReceiver::abandon_stream_candidate() {
  if (!stream_pending()) return;
  stream_drop(1);
  reject(LinkError::kTruncated);
}

bool LinkReceiver::poll_stream(std::uint64_t now_us) {
  if (!valid_) return false;
  for (;;) {
    const std::size_t avail = stream_size_ - stream_consumed_;
    const std::uint8_t* p = stream_.data + stream_consumed_;
    if (avail == 0) return false;
    // Byte by byte until a plausible header: a real frame may start inside garbage or
    // inside a false frame, so a failure drops one byte, never the whole candidate.
    if (p[0] != kSync0 || (avail >= 2 && p[1] != kSync1)) {
      stream_drop(1);
      ++counters_->garbage_bytes;
      continue;
    }
    if (avail < 5) return false;
    if (p[2] != kVersion || p[4] != 0) {
      stream_drop(1);
      reject(LinkError::kBadVersion);
      continue;
    }
    if (avail < kHeaderSize) return false;
    const FrameHeader h = decode_header(p);
    if (h.payload_length > stream_.size - kFrameOverhead) {
      stream_drop(1);
      reject(LinkError::kBadLength);
      continue;
    }
    const std::size_t total = kFrameOverhead + h.payload_length;
    if (avail < total) return false;
    const std::size_t covered = kHeaderSize + h.payload_length;
    if (dc::crc32(p, covered) != get_u32(p + covered)) {
      stream_drop(1);
      reject(LinkError::kCrcMismatch);
      continue;
    }
    const std::uint32_t authentic_before = authentic_frames_;
    const bool complete = on_checked_frame(p, h, now_us);
    // An authentic frame is consumed whole (its payload is in the message buffer by now).
    // One that failed its key or MAC may be a frame cut inside its MAC, whose last
    // bytes are the start of the next frame: drop one byte and scan again.
    stream_drop(authentic_frames_ != authentic_before ? total : 1);
    if (complete) return true;
  }
}

// ---- payloads -----------------------------------------------------------------------------

float BatchRequestView::obs_at(int i) const { return bits_to_float(get_f32_bits(obs + 4 * i)); }

void BatchRequestView::copy_obs(float* out) const {
  for (int i = 0; i < obs_dim; ++i) out[i] = obs_at(i);
}

LinkError encode_batch_request(const PolicyRequest& request, std::uint8_t* out, std::size_t capacity,
                               std::size_t* size) {
  *size = 0;
  const std::size_t prompt_length = request.prompt ? std::strlen(request.prompt) : 0;
  if (request.candidates < 1 || request.chunk_length < 1 || request.action_dim < 1 || request.obs_dim < 0 ||
      !fits_u16(request.candidates) || !fits_u16(request.chunk_length) || !fits_u16(request.action_dim) ||
      !fits_u16(request.obs_dim) || prompt_length > 0xFFFF || (request.obs_dim > 0 && request.obs == nullptr)) {
    return LinkError::kBadArgument;
  }
  const bool seeded = request.noise_seed != 0;
  const std::size_t total = batch_request_size(request.obs_dim, prompt_length, seeded);
  if (capacity < total) return LinkError::kBufferTooSmall;
  put_u32(out, request.cycle);
  put_u16(out + 4, static_cast<std::uint16_t>(request.candidates));
  put_u16(out + 6, static_cast<std::uint16_t>(request.chunk_length));
  put_u16(out + 8, static_cast<std::uint16_t>(request.action_dim));
  put_u16(out + 10, static_cast<std::uint16_t>(request.obs_dim));
  put_u16(out + 12, static_cast<std::uint16_t>(prompt_length));
  put_u16(out + 14, seeded ? kRequestFlagNoiseSeed : 0);
  std::uint8_t* p = out + kRequestHeaderSize;
  if (seeded) {
    put_u32(p, static_cast<std::uint32_t>(request.noise_seed));
    put_u32(p + 4, static_cast<std::uint32_t>(request.noise_seed >> 32));
    p += kRequestNoiseSeedSize;
  }
  for (int i = 0; i < request.obs_dim; ++i) put_f32(p + 4 * i, request.obs[i]);
  if (prompt_length > 0) std::memcpy(p + 4 * request.obs_dim, request.prompt, prompt_length);
  *size = total;
  return LinkError::kOk;
}

LinkError decode_batch_request(const std::uint8_t* payload, std::size_t size, BatchRequestView* out) {
  if (size < kRequestHeaderSize) return LinkError::kBadMessage;
  const std::uint16_t flags = get_u16(payload + 14);
  if ((flags & ~kRequestFlagNoiseSeed) != 0) return LinkError::kBadMessage;  // reserved bits
  const bool seeded = (flags & kRequestFlagNoiseSeed) != 0;
  BatchRequestView v;
  v.cycle = get_u32(payload);
  v.candidates = get_u16(payload + 4);
  v.chunk_length = get_u16(payload + 6);
  v.action_dim = get_u16(payload + 8);
  v.obs_dim = get_u16(payload + 10);
  v.prompt_length = get_u16(payload + 12);
  if (v.candidates < 1 || v.chunk_length < 1 || v.action_dim < 1 ||
      size != batch_request_size(v.obs_dim, v.prompt_length, seeded)) {
    return LinkError::kBadMessage;
  }
  const std::uint8_t* p = payload + kRequestHeaderSize;
  if (seeded) {
    v.noise_seed = static_cast<std::uint64_t>(get_u32(p)) | (static_cast<std::uint64_t>(get_u32(p + 4)) << 32);
    if (v.noise_seed == 0) return LinkError::kBadMessage;  // the flag says a seed, 0 is none
    p += kRequestNoiseSeedSize;
  }
  v.obs = p;
  v.prompt = reinterpret_cast<const char*>(p + 4 * v.obs_dim);
  // The format's prompt is text without NUL (what encode_batch_request can send).
  if (v.prompt_length > 0 && std::memchr(v.prompt, 0, v.prompt_length) != nullptr) return LinkError::kBadMessage;
  *out = v;
  return LinkError::kOk;
}

LinkError encode_chunk_reply(std::uint32_t cycle, int candidates, int chunk_length, int action_dim,
                             const float* actions, std::uint32_t server_time_us, std::uint8_t* out,
                             std::size_t capacity, std::size_t* size) {
  *size = 0;
  if (candidates < 1 || chunk_length < 1 || action_dim < 1 || !fits_u16(candidates) || !fits_u16(chunk_length) ||
      !fits_u16(action_dim) || actions == nullptr) {
    return LinkError::kBadArgument;
  }
  const std::size_t total = chunk_reply_size(candidates, chunk_length, action_dim);
  if (capacity < total) return LinkError::kBufferTooSmall;
  put_u32(out, cycle);
  put_u16(out + 4, static_cast<std::uint16_t>(candidates));
  put_u16(out + 6, static_cast<std::uint16_t>(chunk_length));
  put_u16(out + 8, static_cast<std::uint16_t>(action_dim));
  put_u16(out + 10, 0);
  put_u32(out + 12, server_time_us);
  const std::size_t values = (total - kReplyHeaderSize) / 4;
  for (std::size_t i = 0; i < values; ++i) put_f32(out + kReplyHeaderSize + 4 * i, actions[i]);
  *size = total;
  return LinkError::kOk;
}

LinkError decode_chunk_reply(const std::uint8_t* payload, std::size_t size, ChunkReplyView* out) {
  if (size < kReplyHeaderSize || get_u16(payload + 10) != 0) return LinkError::kBadMessage;
  ChunkReplyView v;
  v.cycle = get_u32(payload);
  v.candidates = get_u16(payload + 4);
  v.chunk_length = get_u16(payload + 6);
  v.action_dim = get_u16(payload + 8);
  v.server_time_us = get_u32(payload + 12);
  if (size != chunk_reply_size(v.candidates, v.chunk_length, v.action_dim)) return LinkError::kBadMessage;
  v.actions = payload + kReplyHeaderSize;
  *out = v;
  return LinkError::kOk;
}

LinkError encode_error_reply(std::uint32_t cycle, std::uint16_t code, const char* text, std::uint8_t* out,
                             std::size_t capacity, std::size_t* size) {
  *size = 0;
  const std::size_t length = text ? std::strlen(text) : 0;
  if (length > 0xFFFF) return LinkError::kBadArgument;
  if (capacity < kErrorHeaderSize + length) return LinkError::kBufferTooSmall;
  put_u32(out, cycle);
  put_u16(out + 4, code);
  put_u16(out + 6, static_cast<std::uint16_t>(length));
  if (length > 0) std::memcpy(out + kErrorHeaderSize, text, length);
  *size = kErrorHeaderSize + length;
  return LinkError::kOk;
}

LinkError decode_error_reply(const std::uint8_t* payload, std::size_t size, ErrorReplyView* out) {
  if (size < kErrorHeaderSize) return LinkError::kBadMessage;
  ErrorReplyView v;
  v.cycle = get_u32(payload);
  v.code = get_u16(payload + 4);
  v.text_length = get_u16(payload + 6);
  if (size != kErrorHeaderSize + v.text_length) return LinkError::kBadMessage;
  v.text = reinterpret_cast<const char*>(payload + kErrorHeaderSize);
  *out = v;
  return LinkError::kOk;
}

LinkError validate_chunk_reply(const ChunkReplyView& reply, const PolicyRequest& request,
                               const ActionBounds* bounds, float* out, int out_capacity) {
  if (reply.candidates != request.candidates || reply.chunk_length != request.chunk_length ||
      reply.action_dim != request.action_dim) {
    return LinkError::kBadShape;
  }
  const std::size_t values = reply.values();
  if (out_capacity < 0 || static_cast<std::size_t>(out_capacity) < values) return LinkError::kBufferTooSmall;
  const bool bounded = bounds != nullptr && bounds->lo != nullptr && bounds->hi != nullptr;
  if (bounded && bounds->action_dim != reply.action_dim) return LinkError::kBadArgument;
  // Every value is checked before any is copied: a rejected reply leaves out untouched.
  const std::size_t a_dim = static_cast<std::size_t>(reply.action_dim);
  for (std::size_t i = 0; i < values; ++i) {
    if (!finite_bits(get_f32_bits(reply.actions + 4 * i))) return LinkError::kNonFinite;
  }
  if (bounded) {
    for (std::size_t i = 0; i < values; ++i) {
      const float v = bits_to_float(get_f32_bits(reply.actions + 4 * i));
      const std::size_t a = i % a_dim;
      if (!(v >= bounds->lo[a] && v <= bounds->hi[a])) return LinkError::kOutOfRange;
    }
  }
  for (std::size_t i = 0; i < values; ++i) out[i] = bits_to_float(get_f32_bits(reply.actions + 4 * i));
  return LinkError::kOk;
}

// ---- endpoints ----------------------------------------------------------------------------

LinkError receive_message(LinkTransport& transport, LinkReceiver& receiver, const Clock& clock,
                          std::uint64_t deadline_us, LinkCounters* counters) {
  const bool stream = transport.stream();
  std::uint32_t past_deadline = 0;
  for (;;) {
    if (stream && receiver.poll_stream(clock.now_us())) return LinkError::kOk;
    const std::uint64_t now = clock.now_us();
    const std::uint64_t left64 = now < deadline_us ? deadline_us - now : 0;
    const std::uint32_t left = left64 > 0xFFFFFFFFu ? 0xFFFFFFFFu : static_cast<std::uint32_t>(left64);
    // At the deadline only what has already arrived is read, and only so much of it
    // (a flood must not hold the caller).
    if (left == 0 && ++past_deadline > kMaxReceivesPastDeadline) return LinkError::kTimeout;
    std::size_t received = 0;
    if (stream) {
      const bool pending = receiver.stream_pending();
      const std::uint32_t slice = pending && left > kStreamGapUs ? kStreamGapUs : left;
      std::size_t room = 0;
      std::uint8_t* tail = receiver.stream_tail(&room);
      const Status s = transport.receive(tail, room, slice, &received);
      if (s == Status::kOk) {
        receiver.commit_stream(received);
      } else if (s == Status::kTimeout) {
        if (slice == left) return LinkError::kTimeout;
        // A frame cut short: nothing more came for a whole gap, so the candidate at the
        // head is no frame (its bytes are scanned again for the next sync word).
        receiver.abandon_stream_candidate();
      } else {
        if (counters) ++counters->io_errors;
        return LinkError::kIoError;
      }
    } else {
      const ByteSpan buf = receiver.datagram_buffer();
      const Status s = transport.receive(buf.data, buf.size, left, &received);
      if (s == Status::kOk) {
        if (receiver.on_datagram(buf.data, received, clock.now_us())) return LinkError::kOk;
      } else if (s == Status::kTimeout) {
        return LinkError::kTimeout;
      } else {
        if (counters) ++counters->io_errors;
        return LinkError::kIoError;
      }
    }
  }
}

ChunkLinkClient::ChunkLinkClient(LinkTransport& transport, const Clock& clock, const LinkKey& key,
                                 const ChunkLinkConfig& config, const LinkBuffers& buffers)
    : transport_(transport),
      clock_(clock),
      sender_(key, config.mtu, buffers.tx_frame, config.first_sequence),
      receiver_(key, buffers.rx_message, buffers.rx_frame, &counters_),
      tx_message_(buffers.tx_message) {
  receiver_.set_reassembly_timeout_us(config.reassembly_timeout_us);
}

LinkError ChunkLinkClient::on_message(const PolicyRequest& request, float* out, int out_capacity,
                                      PolicyStatus* status) {
  const LinkMessage& m = receiver_.message();
  if (m.type == MessageType::kChunkReply) {
    ChunkReplyView reply;
    if (decode_chunk_reply(m.payload, m.size, &reply) != LinkError::kOk) {
      counters_.count(LinkError::kBadMessage);
      return LinkError::kTimeout;
    }
    if (reply.cycle != request.cycle) {
      counters_.count(LinkError::kStaleCycle);
      return LinkError::kTimeout;
    }
    const LinkError e = validate_chunk_reply(reply, request, bounds_.lo ? &bounds_ : nullptr, out, out_capacity);
    counters_.count(e);
    switch (e) {
      case LinkError::kOk:
        ++counters_.replies_accepted;
        last_server_time_us_ = reply.server_time_us;
        *status = PolicyStatus::kOk;
        break;
      case LinkError::kBadShape: *status = PolicyStatus::kBadShape; break;
      case LinkError::kNonFinite: *status = PolicyStatus::kNonFiniteAction; break;
      case LinkError::kOutOfRange: *status = PolicyStatus::kOutOfRange; break;
      case LinkError::kBufferTooSmall: *status = PolicyStatus::kBufferTooSmall; break;
      default: *status = PolicyStatus::kBadArgument; break;
    }
    return e;
  }
  if (m.type == MessageType::kErrorReply) {
    ErrorReplyView err;
    if (decode_error_reply(m.payload, m.size, &err) != LinkError::kOk) {
      counters_.count(LinkError::kBadMessage);
      return LinkError::kTimeout;
    }
    if (err.cycle != request.cycle) {
      counters_.count(LinkError::kStaleCycle);
      return LinkError::kTimeout;
    }
    ++counters_.error_replies;
    server_error_code_ = err.code;
    const std::size_t n = err.text_length < sizeof server_error_ - 1 ? err.text_length : sizeof server_error_ - 1;
    std::memcpy(server_error_, err.text, n);
    server_error_[n] = '\0';
    *status = PolicyStatus::kServerError;
    return LinkError::kOk;
  }
  counters_.count(LinkError::kBadMessage);  // a request travelling the wrong way
  return LinkError::kTimeout;
}

PolicyStatus ChunkLinkClient::infer(const PolicyRequest& request, float* out, int out_capacity,
                                    std::uint32_t deadline_us) {
  const std::uint64_t deadline = clock_.now_us() + deadline_us;
  if (!valid()) {
    last_error_ = LinkError::kBadArgument;
    counters_.count(last_error_);
    return PolicyStatus::kBadArgument;
  }
  const long long values = static_cast<long long>(request.candidates) * request.chunk_length * request.action_dim;
  if (out == nullptr || out_capacity < 0 || values > out_capacity) {
    last_error_ = LinkError::kBufferTooSmall;
    counters_.count(last_error_);
    return PolicyStatus::kBufferTooSmall;
  }
  std::size_t size = 0;
  LinkError e = encode_batch_request(request, tx_message_.data, tx_message_.size, &size);
  if (e != LinkError::kOk) {
    last_error_ = e == LinkError::kBufferTooSmall ? LinkError::kBadArgument : e;
    counters_.count(last_error_);
    return PolicyStatus::kBadArgument;
  }
  // Nothing that arrived before this request can answer it: whatever a flood (or a late
  // reply of an earlier cycle) left queued is read and dropped unchecked, so the reply is not
  // kept waiting behind a backlog. Bounded: at most kMaxFlushReads reads that return at once.
  constexpr int kMaxFlushReads = 4096;
  for (int i = 0; i < kMaxFlushReads; ++i) {
    std::size_t n = 0;
    if (transport_.receive(receiver_.datagram_buffer().data, receiver_.datagram_buffer().size, 0, &n) != Status::kOk ||
        n == 0)
      break;
    ++counters_.flushed_before_request;
  }
  receiver_.reset();
  e = sender_.send(MessageType::kBatchRequest, tx_message_.data, size, transport_, &counters_);
  if (e != LinkError::kOk) {
    last_error_ = e;
    if (e != LinkError::kIoError) counters_.count(e);
    return e == LinkError::kIoError ? PolicyStatus::kNotConnected : PolicyStatus::kBadArgument;
  }
  const std::uint32_t auth_before = counters_.mac_mismatch + counters_.unknown_key;
  // Frame and message rejections, not the late replies of earlier cycles.
  const auto rejections = [this] { return counters_.rejected() - counters_.stale_cycle - counters_.timeouts; };
  const std::uint32_t rejected_before = rejections();
  for (;;) {
    e = receive_message(transport_, receiver_, clock_, deadline, &counters_);
    if (e == LinkError::kTimeout) {
      ++counters_.timeouts;
      last_error_ = LinkError::kTimeout;
      // Say why nothing usable came, if the link saw anything: forged frames first.
      if (counters_.mac_mismatch + counters_.unknown_key != auth_before) return PolicyStatus::kAuthFailed;
      if (rejections() != rejected_before) return PolicyStatus::kProtocolError;
      return PolicyStatus::kTimeout;
    }
    if (e != LinkError::kOk) {
      last_error_ = e;
      return PolicyStatus::kNotConnected;
    }
    PolicyStatus status = PolicyStatus::kOk;
    e = on_message(request, out, out_capacity, &status);
    if (e == LinkError::kTimeout) continue;  // stale or unexpected: keep waiting
    last_error_ = e;
    return status;
  }
}

ChunkLinkServer::ChunkLinkServer(LinkTransport& transport, const Clock& clock, const LinkKey& key,
                                 const ChunkLinkConfig& config, const LinkBuffers& buffers)
    : transport_(transport),
      clock_(clock),
      sender_(key, config.mtu, buffers.tx_frame, config.first_sequence),
      receiver_(key, buffers.rx_message, buffers.rx_frame, &counters_),
      tx_message_(buffers.tx_message) {
  receiver_.set_reassembly_timeout_us(config.reassembly_timeout_us);
}

LinkError ChunkLinkServer::receive_request(BatchRequestView* request, std::uint32_t timeout_us) {
  if (!valid()) return LinkError::kBadArgument;
  const std::uint64_t deadline = clock_.now_us() + timeout_us;
  for (;;) {
    const LinkError e = receive_message(transport_, receiver_, clock_, deadline, &counters_);
    if (e != LinkError::kOk) return e;
    const LinkMessage& m = receiver_.message();
    if (m.type != MessageType::kBatchRequest || decode_batch_request(m.payload, m.size, request) != LinkError::kOk) {
      counters_.count(LinkError::kBadMessage);
      continue;
    }
    ++counters_.requests_accepted;
    return LinkError::kOk;
  }
}

LinkError ChunkLinkServer::send_reply(std::uint32_t cycle, int candidates, int chunk_length, int action_dim,
                                      const float* actions, std::uint32_t server_time_us) {
  std::size_t size = 0;
  const LinkError e = encode_chunk_reply(cycle, candidates, chunk_length, action_dim, actions, server_time_us,
                                         tx_message_.data, tx_message_.size, &size);
  if (e != LinkError::kOk) return e;
  return sender_.send(MessageType::kChunkReply, tx_message_.data, size, transport_, &counters_);
}

LinkError ChunkLinkServer::send_error(std::uint32_t cycle, PolicyStatus code, const char* text) {
  std::size_t size = 0;
  const LinkError e = encode_error_reply(cycle, static_cast<std::uint16_t>(code), text, tx_message_.data,
                                         tx_message_.size, &size);
  if (e != LinkError::kOk) return e;
  return sender_.send(MessageType::kErrorReply, tx_message_.data, size, transport_, &counters_);
}

bool parse_hex_key(const char* hex, std::uint8_t* out, std::size_t capacity, std::size_t* size) {
  auto nibble = [](char c) -> int {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
  };
  if (hex == nullptr) return false;
  std::size_t n = 0;
  while (hex[2 * n] != '\0') {
    const int hi = nibble(hex[2 * n]);
    const int lo = hi < 0 ? -1 : nibble(hex[2 * n + 1]);
    if (lo < 0 || n >= capacity) return false;
    out[n++] = static_cast<std::uint8_t>(hi * 16 + lo);
  }
  *size = n;
  return n > 0;
}

}  // namespace link
}  // namespace hal
}  // namespace dc
