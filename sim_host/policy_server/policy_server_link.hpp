// The policy server's compact chunk link (docs/chunk-link.md): ChunkLinkServer over a UDP
// socket on 127.0.0.1 (one peer: the last robot heard from) or over a pseudo-terminal (a
// UART's stand-in: the robot opens the slave path as its serial port), one thread each.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

namespace dc {
namespace sim {

// n chunks (n x H x A floats) for obs, with the request's noise seed (0: none sent); false
// with *error: an error reply goes back.
using LinkPolicy = std::function<bool(const float* obs, int obs_dim, int n, std::uint64_t noise_seed, float* out,
                                      std::string* error)>;

struct LinkServerConfig {
  bool pty = false;       // false: UDP on udp_port; true: a pty (pty_path() tells which)
  int udp_port = 0;       // 0: a free port
  std::string key_hex;    // empty: the bench key (kBenchLinkKeyHex)
  int chunk_length = 0, action_dim = 0, obs_dim = 0, max_candidates = 32;
  LinkPolicy policy;
};

// The key the bench scripts use when none is given. A real deployment passes its own.
extern const char* const kBenchLinkKeyHex;

class LinkServer {
 public:
  explicit LinkServer(LinkServerConfig config);
  ~LinkServer();
  bool start(std::string* error);
  void stop();
  int port() const;
  std::string pty_path() const;
  nlohmann::json stats_json() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sim
}  // namespace dc
