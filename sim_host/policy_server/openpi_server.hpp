// An openpi WebSocket policy server (SPEC.md section 8, docs/openpi-protocol.md) on
// 127.0.0.1: the metadata message on connect, then one reply per observation from a user
// callback. Replies are (H, A) when the request carried no num_samples and (N, H, A)
// otherwise, plus server_timing {infer_ms}; a failing callback's error goes out as a text
// frame and the connection is closed, as openpi does. With an api key configured, an
// upgrade without `Authorization: Api-Key <key>` gets HTTP 401.
//
// One thread per connection (plus the accept thread). Host tool: Boost.Beast behind a
// pimpl, exceptions inside; the interface does not throw.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "dreamchunk/hal/openpi/openpi_codec.hpp"

namespace dc {
namespace sim {

struct ServerRequest {
  std::vector<float> obs;       // observation/state
  std::string prompt;           // "" if none was sent
  bool has_prompt = false;
  int num_samples = 1;          // 1 if the key was absent
  bool has_num_samples = false;
  std::uint64_t noise_seed = 0;  // 0 if the key was absent
  int connection = 0;           // the server's id of the connection (0, 1, ... in accept order)
};

// Fills *actions with *n_out x H x A floats (H, A from the metadata; *n_out starts at
// num_samples and may be changed: the reply's shape follows it). false: *error goes to
// the client as a text frame, then the connection closes. Called from connection threads,
// possibly at the same time.
using PolicyCallback = std::function<bool(const ServerRequest& req, std::vector<float>* actions, int* n_out,
                                          std::string* error)>;

// Fault injection for tests and benches: sees every encoded reply before it is sent and
// may rewrite its bytes. Returning false drops the connection without a reply.
using ReplyFilter = std::function<bool(const ServerRequest& req, std::vector<std::uint8_t>* reply)>;

struct OpenpiServerConfig {
  int port = 0;                          // 0: a free port (see port())
  std::string api_key;                   // empty: no key needed
  hal::openpi::Metadata metadata;        // sent on connect; its H and A shape the replies
  PolicyCallback policy;
  ReplyFilter reply_filter;              // optional
};

struct OpenpiServerStats {
  std::uint32_t connections = 0;
  std::uint32_t requests = 0;
  std::uint32_t replies = 0;
  std::uint32_t errors_sent = 0;     // text frames
  std::uint32_t auth_refused = 0;
  std::uint32_t bad_requests = 0;    // undecodable or non-upgrade
  std::uint32_t dropped = 0;         // by the reply filter
};

class OpenpiServer {
 public:
  explicit OpenpiServer(OpenpiServerConfig config);
  ~OpenpiServer();
  OpenpiServer(const OpenpiServer&) = delete;
  OpenpiServer& operator=(const OpenpiServer&) = delete;

  // Binds 127.0.0.1:port and starts accepting. false (with *error) if it cannot.
  bool start(std::string* error = nullptr);
  // Closes the listening socket and every connection, joins the threads. Idempotent.
  void stop();
  int port() const;
  OpenpiServerStats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sim
}  // namespace dc
