// The openpi WebSocket policy-server messages (SPEC.md section 8, docs/openpi-protocol.md):
// msgpack maps whose ordinary keys are str and whose arrays are nested maps with four
// bin keys {__ndarray__: true, data: bin, dtype: str, shape: [ints]}, as openpi's
// msgpack_numpy packs them. Both sides of the wire: the robot-side client encodes the
// observation and decodes the metadata and the actions; the host-side server
// (sim_host/policy_server) decodes the observation and encodes the metadata and replies.
//
// How N candidates are asked for: a request carries `num_samples` (int) only when N > 1;
// the reply's `actions` is then (N, H, A). Without `num_samples` the reply is (H, A), the
// shape every openpi server returns. A server says in its metadata (`max_batch`) how many
// samples one request may ask for; 0 or absent means it does not batch, and the client
// sends N single requests instead.
//
// Reproducible sampling (an extension; openpi's own servers neither send nor read it): a
// server that says `noise_seed: true` in its metadata reseeds its sampling noise from a
// request's `noise_seed` (uint) whenever it changes, as the on-board policy does
// (hal::PolicyRequest::noise_seed). The client sends the key only to such a server, so a
// bench run through dreamchunk's policy-server draws the chunks `dreamchunk eval` draws.
//
// Host/Linux only (built with exceptions inside; msgpack stays out of this header). No
// function throws: malformed input is caught and returned as kProtocolError.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "dreamchunk/hal/policy_link.hpp"

namespace dc {
namespace hal {
namespace openpi {

// Map keys (str on the wire).
constexpr const char* kKeyState = "observation/state";
constexpr const char* kKeyPrompt = "prompt";
constexpr const char* kKeyNumSamples = "num_samples";
constexpr const char* kKeyNoiseSeed = "noise_seed";
constexpr const char* kKeyActions = "actions";
constexpr const char* kKeyServerTiming = "server_timing";
constexpr const char* kKeyInferMs = "infer_ms";

// Upper bounds a decoder accepts (a reply is checked against the request afterwards).
constexpr int kMaxNumSamples = 1024;
constexpr std::size_t kMaxMessageBytes = 64u << 20;

// What the server sends first. Keys: task (str), chunk_length (int; `action_horizon` is
// read as an alias), action_dim, obs_dim, max_batch (ints), noise_seed (bool). Absent keys
// stay 0 / empty / false, unknown keys are ignored (openpi servers send whatever their
// policy's config holds).
struct Metadata {
  std::string task;
  int chunk_length = 0;  // H
  int action_dim = 0;    // A
  int obs_dim = 0;
  int max_batch = 0;     // the largest num_samples one request may carry; 0 = no batching
  bool noise_seed = false;  // the server reseeds its sampling noise from a request's noise_seed
};

// ---------------------------------------------------------------- client side

// One observation request. num_samples <= 1 leaves the key out (reply (H, A)).
struct ObservationMessage {
  const float* state = nullptr;  // obs_dim floats, sent as ndarray <f4 of shape (obs_dim,)
  int obs_dim = 0;
  const char* prompt = nullptr;  // optional
  int num_samples = 1;
  std::uint64_t noise_seed = 0;  // 0 leaves the key out
};

// Clears *out and writes the msgpack bytes. kBadArgument for a negative obs_dim, a null
// state with obs_dim > 0 or num_samples > kMaxNumSamples.
PolicyStatus encode_observation(const ObservationMessage& msg, std::vector<std::uint8_t>* out);

// What decode_actions found besides the values.
struct ActionsInfo {
  int ndim = 0;          // 2: (H, A); 3: (N, H, A)
  int candidates = 0;    // N (1 for a 2-D reply)
  int chunk_length = 0;  // H
  int action_dim = 0;    // A
  bool has_infer_ms = false;
  double infer_ms = 0.0;  // server_timing.infer_ms (policy_timing.infer_ms as fallback)
};

// Decodes a reply map into candidates x H x A floats (resized *values, candidate-major).
// Checks, in this order: a map with `actions` (else kProtocolError); `actions` is an
// ndarray (__ndarray__ true, data bin, dtype str, shape ints; else kProtocolError);
// dtype `<f4` or `<f8` (converted to float; anything else kBadDtype); 2 or 3 dims, none 0
// (else kBadShape); data bytes == product(shape) x itemsize (else kProtocolError); every
// value finite after conversion (else kNonFiniteAction).
PolicyStatus decode_actions(const std::uint8_t* bytes, std::size_t size, std::vector<float>* values,
                            ActionsInfo* info);

// kProtocolError unless a map whose known keys have the documented types.
PolicyStatus decode_metadata(const std::uint8_t* bytes, std::size_t size, Metadata* out);

// ---------------------------------------------------------------- server side

struct RequestMessage {
  std::vector<float> state;  // `observation/state` (or `state`), <f4 or <f8, any shape, flattened
  std::string prompt;
  bool has_prompt = false;
  int num_samples = 1;
  bool has_num_samples = false;
  std::uint64_t noise_seed = 0;  // 0 when absent
};

// kProtocolError for a non-map, a missing or malformed state ndarray, a non-str prompt, a
// num_samples that is not an int in [1, kMaxNumSamples] or a noise_seed that is not a
// non-negative int; kBadDtype for another dtype;
// kNonFiniteAction never (the observation is passed on as sent).
PolicyStatus decode_request(const std::uint8_t* bytes, std::size_t size, RequestMessage* out);

// A reply {actions: ndarray <f4, server_timing: {infer_ms}}: shape (N, H, A) when
// batch_dim, else (H, A) with candidates == 1. infer_ms < 0 leaves server_timing out.
PolicyStatus encode_actions(const float* actions, int candidates, int chunk_length, int action_dim,
                            bool batch_dim, double infer_ms, std::vector<std::uint8_t>* out);

PolicyStatus encode_metadata(const Metadata& metadata, std::vector<std::uint8_t>* out);

}  // namespace openpi
}  // namespace hal
}  // namespace dc
