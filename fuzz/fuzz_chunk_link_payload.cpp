// The chunk link's message decoders (hal/src/link/chunk_link.cpp): decode_batch_request
// (server side), decode_chunk_reply and decode_error_reply (robot side), and
// validate_chunk_reply, the check a reply passes before its actions are used.
//
// Input: [N][H][A][bounds][lo][hi] then one message payload (what reassembly delivers).
// Every payload goes to all three decoders.
// Invariants:
//   - batch request kOk: N, H, A >= 1; the size is batch_request_size() of its fields;
//     encode_batch_request() of the view gives the same bytes;
//   - chunk reply kOk: the size is chunk_reply_size(N, H, A); encode_chunk_reply() of the
//     view gives the same bytes; a reply with N, H or A = 0 (the format can carry it, the
//     encoder cannot) is refused by validate_chunk_reply as bad_shape for any request;
//   - error reply kOk: size = 8 + text length; encode_error_reply() of a text without NUL
//     gives the same bytes;
//   - validate_chunk_reply against a request (N, H, A) and per-dimension bounds from the
//     prefix: kOk only if the shape matches, every value is finite and inside the bounds,
//     and then out holds the values bit for bit; any other result leaves out untouched.
#include <cmath>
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

std::uint32_t load_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | (static_cast<std::uint32_t>(p[1]) << 8) |
         (static_cast<std::uint32_t>(p[2]) << 16) | (static_cast<std::uint32_t>(p[3]) << 24);
}
float load_f32(const std::uint8_t* p) {
  const std::uint32_t bits = load_u32(p);
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}

void check_request(const std::uint8_t* p, std::size_t n) {
  BatchRequestView v;
  if (decode_batch_request(p, n, &v) != LinkError::kOk) return;
  FUZZ_CHECK(v.candidates >= 1 && v.chunk_length >= 1 && v.action_dim >= 1 && v.obs_dim >= 0);
  FUZZ_CHECK(batch_request_size(v.obs_dim, v.prompt_length, v.noise_seed != 0) == n);
  std::vector<float> obs(static_cast<std::size_t>(v.obs_dim));
  v.copy_obs(obs.data());
  std::vector<char> prompt(v.prompt, v.prompt + v.prompt_length);
  prompt.push_back('\0');
  FUZZ_CHECK(std::strlen(prompt.data()) == v.prompt_length);  // the format: no NUL in the prompt
  PolicyRequest r;
  r.cycle = v.cycle;
  r.candidates = v.candidates;
  r.chunk_length = v.chunk_length;
  r.action_dim = v.action_dim;
  r.obs_dim = v.obs_dim;
  r.obs = obs.data();
  r.prompt = v.prompt_length > 0 ? prompt.data() : nullptr;
  r.noise_seed = v.noise_seed;
  std::vector<std::uint8_t> out(n);
  std::size_t size = 0;
  FUZZ_CHECK(encode_batch_request(r, out.data(), out.size(), &size) == LinkError::kOk);
  FUZZ_CHECK(size == n && std::memcmp(out.data(), p, n) == 0);
}

void check_reply(const std::uint8_t* p, std::size_t n, FuzzInput& params) {
  ChunkReplyView v;
  if (decode_chunk_reply(p, n, &v) != LinkError::kOk) return;
  FUZZ_CHECK(chunk_reply_size(v.candidates, v.chunk_length, v.action_dim) == n);
  FUZZ_CHECK(v.actions == p + kReplyHeaderSize);
  const std::size_t values = v.values();
  std::vector<float> actions(values);
  for (std::size_t i = 0; i < values; ++i) actions[i] = load_f32(v.actions + 4 * i);
  if (values == 0) {
    // The format can carry N, H or A = 0 (the encoder cannot): the reply answers no request.
    PolicyRequest any;
    any.candidates = 1 + (v.candidates & 3);
    any.chunk_length = 1 + (v.chunk_length & 3);
    any.action_dim = 1 + (v.action_dim & 3);
    float dst[64];
    FUZZ_CHECK(validate_chunk_reply(v, any, nullptr, dst, 64) == LinkError::kBadShape);
    return;
  }
  std::vector<std::uint8_t> out(n);
  std::size_t size = 0;
  FUZZ_CHECK(encode_chunk_reply(v.cycle, v.candidates, v.chunk_length, v.action_dim, actions.data(), v.server_time_us,
                                out.data(), out.size(), &size) == LinkError::kOk);
  FUZZ_CHECK(size == n && std::memcmp(out.data(), p, n) == 0);

  // validate_chunk_reply against a request from the prefix (or the reply's own shape).
  const std::uint8_t qn = params.u8(), qh = params.u8(), qa = params.u8(), qb = params.u8();
  PolicyRequest req;
  req.candidates = (qn & 0x80u) != 0 ? qn & 0x7F : v.candidates;
  req.chunk_length = (qh & 0x80u) != 0 ? qh & 0x7F : v.chunk_length;
  req.action_dim = (qa & 0x80u) != 0 ? qa & 0x7F : v.action_dim;
  std::vector<float> lo(static_cast<std::size_t>(v.action_dim) + 1), hi(lo.size());
  const float l = params.f32(), h = params.f32();
  for (std::size_t i = 0; i < lo.size(); ++i) {
    lo[i] = l - static_cast<float>(i);
    hi[i] = h + static_cast<float>(i);
  }
  ActionBounds bounds{lo.data(), hi.data(), (qb & 2u) != 0 ? v.action_dim + 1 : v.action_dim};
  const bool bounded = (qb & 1u) != 0;
  const int capacity = (qb & 4u) != 0 ? static_cast<int>(values) - 1 : static_cast<int>(values);
  std::vector<float> dst(values + 1);
  const float kSentinel = -12345.5f;
  for (auto& x : dst) x = kSentinel;
  const LinkError e = validate_chunk_reply(v, req, bounded ? &bounds : nullptr, dst.data(), capacity);
  const bool shape = req.candidates == v.candidates && req.chunk_length == v.chunk_length && req.action_dim == v.action_dim;
  if (e == LinkError::kOk) {
    FUZZ_CHECK(shape && capacity >= 0 && static_cast<std::size_t>(capacity) >= values);
    FUZZ_CHECK(!bounded || bounds.action_dim == v.action_dim);
    for (std::size_t i = 0; i < values; ++i) {
      FUZZ_CHECK(std::isfinite(actions[i]));
      FUZZ_CHECK(dc::fuzz::same_bits(dst[i], actions[i]));
      if (bounded) {
        const std::size_t a = i % static_cast<std::size_t>(v.action_dim);
        FUZZ_CHECK(actions[i] >= lo[a] && actions[i] <= hi[a]);
      }
    }
    FUZZ_CHECK(dc::fuzz::same_bits(dst[values], kSentinel));
  } else {
    FUZZ_CHECK(e == LinkError::kBadShape || e == LinkError::kBufferTooSmall || e == LinkError::kBadArgument ||
               e == LinkError::kNonFinite || e == LinkError::kOutOfRange);
    if (e == LinkError::kBadShape) FUZZ_CHECK(!shape);
    for (const float x : dst) FUZZ_CHECK(dc::fuzz::same_bits(x, kSentinel));
  }
}

void check_error(const std::uint8_t* p, std::size_t n) {
  ErrorReplyView v;
  if (decode_error_reply(p, n, &v) != LinkError::kOk) return;
  FUZZ_CHECK(kErrorHeaderSize + v.text_length == n);
  FUZZ_CHECK(v.text == reinterpret_cast<const char*>(p + kErrorHeaderSize));
  std::vector<char> text(v.text, v.text + v.text_length);
  text.push_back('\0');
  if (std::strlen(text.data()) != v.text_length) return;  // a NUL inside: the encoder takes a C string
  std::vector<std::uint8_t> out(n);
  std::size_t size = 0;
  FUZZ_CHECK(encode_error_reply(v.cycle, v.code, text.data(), out.data(), out.size(), &size) == LinkError::kOk);
  FUZZ_CHECK(size == n && std::memcmp(out.data(), p, n) == 0);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzInput in(data, size);
  const std::uint8_t* prefix = nullptr;
  const std::size_t np = in.take(12, &prefix);
  FuzzInput params(prefix, np);
  const std::uint8_t* payload = nullptr;
  const std::size_t n = in.rest(&payload);
  check_request(payload, n);
  check_reply(payload, n, params);
  check_error(payload, n);
  return 0;
}
