// The openpi message decoders (hal/src/openpi/openpi_codec.cpp, msgpack-cxx): the
// robot side's decode_actions and decode_metadata, the server side's decode_request.
// Every input goes to all three (one byte string may be a valid message of several).
//
// Input: one msgpack message (no prefix).
// Invariants:
//   - no decoder throws (the codec promises to turn what msgpack throws into a status);
//     each returns only the statuses its header documents;
//   - decode_actions kOk: 2 or 3 dims, N in 1..kMaxNumSamples, H, A >= 1, N x H x A
//     values, all finite; encode_actions() of them decodes to the same values (bit for
//     bit), shape and infer_ms;
//   - decode_request kOk: num_samples in 1..kMaxNumSamples; encode_observation() of the
//     state, prompt, num_samples and noise seed decodes to the same request (the prompt
//     up to its first NUL: the encoder takes a C string);
//   - decode_metadata kOk: no negative integer; encode_metadata() decodes to the same
//     metadata.
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "dreamchunk/hal/openpi/openpi_codec.hpp"
#include "fuzz_util.hpp"

using namespace dc::hal;
using namespace dc::hal::openpi;

namespace {

bool same_floats(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0);
}

void check_actions(const std::uint8_t* data, std::size_t size) {
  std::vector<float> values;
  ActionsInfo info;
  const PolicyStatus s = decode_actions(data, size, &values, &info);
  FUZZ_CHECK(s == PolicyStatus::kOk || s == PolicyStatus::kProtocolError || s == PolicyStatus::kBadDtype ||
             s == PolicyStatus::kBadShape || s == PolicyStatus::kNonFiniteAction);
  if (s != PolicyStatus::kOk) return;
  FUZZ_CHECK(info.ndim == 2 || info.ndim == 3);
  FUZZ_CHECK(info.candidates >= 1 && info.candidates <= kMaxNumSamples);
  FUZZ_CHECK(info.ndim == 3 || info.candidates == 1);
  FUZZ_CHECK(info.chunk_length >= 1 && info.action_dim >= 1);
  FUZZ_CHECK(values.size() == static_cast<std::size_t>(info.candidates) * static_cast<std::size_t>(info.chunk_length) *
                                  static_cast<std::size_t>(info.action_dim));
  for (const float v : values) FUZZ_CHECK(v - v == 0.0f);  // finite
  const bool timing = info.has_infer_ms && info.infer_ms >= 0.0;
  std::vector<std::uint8_t> msg;
  FUZZ_CHECK(encode_actions(values.data(), info.candidates, info.chunk_length, info.action_dim, info.ndim == 3,
                            timing ? info.infer_ms : -1.0, &msg) == PolicyStatus::kOk);
  std::vector<float> back;
  ActionsInfo again;
  FUZZ_CHECK(decode_actions(msg.data(), msg.size(), &back, &again) == PolicyStatus::kOk);
  FUZZ_CHECK(same_floats(values, back));
  FUZZ_CHECK(again.ndim == info.ndim && again.candidates == info.candidates &&
             again.chunk_length == info.chunk_length && again.action_dim == info.action_dim);
  FUZZ_CHECK(again.has_infer_ms == timing);
  if (timing) FUZZ_CHECK(again.infer_ms == info.infer_ms);
}

void check_request(const std::uint8_t* data, std::size_t size) {
  RequestMessage r;
  const PolicyStatus s = decode_request(data, size, &r);
  FUZZ_CHECK(s == PolicyStatus::kOk || s == PolicyStatus::kProtocolError || s == PolicyStatus::kBadDtype);
  if (s != PolicyStatus::kOk) return;
  FUZZ_CHECK(r.num_samples >= 1 && r.num_samples <= kMaxNumSamples);
  FUZZ_CHECK(r.has_num_samples || r.num_samples == 1);
  FUZZ_CHECK(r.has_prompt || r.prompt.empty());
  ObservationMessage m;
  m.state = r.state.data();
  m.obs_dim = static_cast<int>(r.state.size());
  m.prompt = r.has_prompt ? r.prompt.c_str() : nullptr;
  m.num_samples = r.num_samples;
  m.noise_seed = r.noise_seed;
  std::vector<std::uint8_t> msg;
  FUZZ_CHECK(encode_observation(m, &msg) == PolicyStatus::kOk);
  RequestMessage b;
  FUZZ_CHECK(decode_request(msg.data(), msg.size(), &b) == PolicyStatus::kOk);
  FUZZ_CHECK(same_floats(r.state, b.state));
  FUZZ_CHECK(b.has_prompt == r.has_prompt);
  FUZZ_CHECK(b.prompt == std::string(r.prompt.c_str()));
  FUZZ_CHECK(b.num_samples == r.num_samples && b.has_num_samples == (r.num_samples > 1));
  FUZZ_CHECK(b.noise_seed == r.noise_seed);
}

void check_metadata(const std::uint8_t* data, std::size_t size) {
  Metadata md;
  const PolicyStatus s = decode_metadata(data, size, &md);
  FUZZ_CHECK(s == PolicyStatus::kOk || s == PolicyStatus::kProtocolError);
  if (s != PolicyStatus::kOk) return;
  FUZZ_CHECK(md.chunk_length >= 0 && md.action_dim >= 0 && md.obs_dim >= 0 && md.max_batch >= 0);
  std::vector<std::uint8_t> msg;
  FUZZ_CHECK(encode_metadata(md, &msg) == PolicyStatus::kOk);
  Metadata b;
  FUZZ_CHECK(decode_metadata(msg.data(), msg.size(), &b) == PolicyStatus::kOk);
  FUZZ_CHECK(b.task == md.task && b.chunk_length == md.chunk_length && b.action_dim == md.action_dim &&
             b.obs_dim == md.obs_dim && b.max_batch == md.max_batch && b.noise_seed == md.noise_seed);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  check_actions(data, size);
  check_request(data, size);
  check_metadata(data, size);
  return 0;
}
