#include "policy_server/policy_server_link.hpp"

#include <errno.h>
#include <poll.h>
#include <time.h>
#include <unistd.h>

#include <chrono>
#include <mutex>
#include <vector>

#include "dreamchunk/hal/link/chunk_link.hpp"
#include "dreamchunk/hal/posix/posix_serial.hpp"
#include "dreamchunk/hal/posix/udp_socket.hpp"
#include "servo_emu/pty_server.hpp"

namespace dc {
namespace sim {

namespace lk = hal::link;

namespace {

// The master side of a pty as the link's byte stream (the server's end of a "UART").
class PtyTransport final : public lk::LinkTransport {
 public:
  explicit PtyTransport(int fd) : fd_(fd) {}
  bool stream() const override { return true; }
  hal::Status send(const std::uint8_t* data, std::size_t size) override {
    std::size_t done = 0;
    while (done < size) {
      const ssize_t w = ::write(fd_, data + done, size - done);
      if (w > 0) {
        done += static_cast<std::size_t>(w);
      } else if (w < 0 && errno != EAGAIN && errno != EINTR) {
        return hal::Status::kIoError;
      } else {
        pollfd p{fd_, POLLOUT, 0};
        ::poll(&p, 1, 10);
      }
    }
    return hal::Status::kOk;
  }
  hal::Status receive(std::uint8_t* data, std::size_t capacity, std::uint32_t timeout_us,
                      std::size_t* received) override {
    *received = 0;
    pollfd p{fd_, POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>((timeout_us + 999) / 1000));
    if (r <= 0) return hal::Status::kTimeout;
    const ssize_t n = ::read(fd_, data, capacity);
    if (n > 0) {
      *received = static_cast<std::size_t>(n);
      return hal::Status::kOk;
    }
    return n < 0 && errno != EAGAIN && errno != EINTR && errno != EIO ? hal::Status::kIoError : hal::Status::kTimeout;
  }

 private:
  int fd_;
};

}  // namespace

const char* const kBenchLinkKeyHex = "647265616d6368756e6b2062656e6368206b65792c206e6f7420736563726574";

struct LinkServer::Impl {
  LinkServerConfig cfg;
  hal::posix::UdpSocket socket;
  PtyServer pty;
  std::unique_ptr<PtyTransport> pty_transport;
  hal::posix::MonotonicClock clock;
  std::uint8_t key_bytes[64] = {};
  lk::LinkKey key;
  std::vector<std::uint8_t> tx_frame, rx_frame, tx_message, rx_message;
  std::unique_ptr<lk::ChunkLinkServer> server;
  std::thread thread;
  std::atomic<bool> stop{false};
  mutable std::mutex mutex;  // counters, read by stats_json()
  std::uint32_t served = 0, errors = 0;

  void loop() {
    std::vector<float> obs, out;
    while (!stop.load()) {
      lk::BatchRequestView req;
      const lk::LinkError e = server->receive_request(&req, 50000);
      if (e != lk::LinkError::kOk) continue;  // time-outs; rejections are in the counters
      std::string error;
      bool ok = req.obs_dim == cfg.obs_dim && req.chunk_length == cfg.chunk_length && req.action_dim == cfg.action_dim &&
                req.candidates >= 1 && req.candidates <= cfg.max_candidates;
      if (!ok) {
        error = "request shape N " + std::to_string(req.candidates) + " H " + std::to_string(req.chunk_length) + " A " +
                std::to_string(req.action_dim) + " obs " + std::to_string(req.obs_dim) + " does not fit the policy (H " +
                std::to_string(cfg.chunk_length) + " A " + std::to_string(cfg.action_dim) + " obs " +
                std::to_string(cfg.obs_dim) + ")";
      }
      const std::uint32_t cycle = req.cycle;
      const int n = req.candidates;
      if (ok) {
        obs.resize(static_cast<std::size_t>(req.obs_dim));
        req.copy_obs(obs.data());
        out.resize(static_cast<std::size_t>(n * cfg.chunk_length * cfg.action_dim));
        const auto t0 = std::chrono::steady_clock::now();
        ok = cfg.policy(obs.data(), req.obs_dim, n, req.noise_seed, out.data(), &error);
        const auto us = std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - t0).count();
        if (ok) {
          std::lock_guard<std::mutex> lock(mutex);
          server->send_reply(cycle, n, cfg.chunk_length, cfg.action_dim, out.data(), static_cast<std::uint32_t>(us));
          ++served;
          continue;
        }
      }
      std::lock_guard<std::mutex> lock(mutex);
      server->send_error(cycle, hal::PolicyStatus::kBadShape, error.c_str());
      ++errors;
    }
  }
};

LinkServer::LinkServer(LinkServerConfig config) : impl_(std::make_unique<Impl>()) { impl_->cfg = std::move(config); }
LinkServer::~LinkServer() { stop(); }

bool LinkServer::start(std::string* error) {
  Impl& m = *impl_;
  std::size_t key_size = 0;
  const std::string hex = m.cfg.key_hex.empty() ? kBenchLinkKeyHex : m.cfg.key_hex;
  if (!lk::parse_hex_key(hex.c_str(), m.key_bytes, sizeof m.key_bytes, &key_size)) {
    *error = "--link-key: expected an even number of hex digits (at most 128)";
    return false;
  }
  m.key = lk::LinkKey{1, m.key_bytes, key_size};
  lk::LinkTransport* transport = &m.socket;
  if (m.cfg.pty) {
    if (!m.pty.open(error)) return false;
    m.pty_transport = std::make_unique<PtyTransport>(m.pty.master_fd());
    transport = m.pty_transport.get();
  } else if (m.socket.open("127.0.0.1", static_cast<std::uint16_t>(m.cfg.udp_port)) != hal::Status::kOk) {
    *error = "cannot bind udp 127.0.0.1:" + std::to_string(m.cfg.udp_port);
    return false;
  }
  const std::size_t mtu = m.cfg.pty ? lk::kMtuUart : lk::kMtuUdp;
  const std::size_t reply = lk::chunk_reply_size(m.cfg.max_candidates, m.cfg.chunk_length, m.cfg.action_dim);
  const std::size_t request = lk::batch_request_size(m.cfg.obs_dim, 256, true);
  m.tx_frame.resize(lk::kMtuUdp);  // room for either MTU
  m.rx_frame.resize(2 * lk::kMtuUdp);
  m.tx_message.resize(reply);
  m.rx_message.resize(request);
  lk::ChunkLinkConfig lc;
  lc.mtu = mtu;
  // A server that restarts must send above what its peers last saw: wall-clock microseconds.
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  lc.first_sequence = static_cast<std::uint64_t>(ts.tv_sec) * 1000000u + static_cast<std::uint64_t>(ts.tv_nsec / 1000);
  const lk::LinkBuffers b{{m.tx_frame.data(), m.tx_frame.size()},
                          {m.rx_frame.data(), m.rx_frame.size()},
                          {m.tx_message.data(), m.tx_message.size()},
                          {m.rx_message.data(), m.rx_message.size()}};
  m.server = std::make_unique<lk::ChunkLinkServer>(*transport, m.clock, m.key, lc, b);
  if (!m.server->valid()) {
    *error = "chunk link server buffers too small";
    return false;
  }
  m.thread = std::thread([&m]() { m.loop(); });
  return true;
}

void LinkServer::stop() {
  if (!impl_ || !impl_->thread.joinable()) return;
  impl_->stop.store(true);
  impl_->thread.join();
}

int LinkServer::port() const { return impl_->socket.local_port(); }
std::string LinkServer::pty_path() const { return impl_->pty.slave_path(); }

nlohmann::json LinkServer::stats_json() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  nlohmann::json j;
  j["served"] = impl_->served;
  j["error_replies"] = impl_->errors;
  if (impl_->server) {
    const lk::LinkCounters& c = impl_->server->counters();
    j["requests_accepted"] = c.requests_accepted;
    j["frames_sent"] = c.frames_sent;
    nlohmann::json rejected;
    for (int e = 1; e < lk::kLinkErrorCount; ++e) {
      const lk::LinkError le = static_cast<lk::LinkError>(e);
      if (le != lk::LinkError::kTimeout && c.of(le) > 0) rejected[lk::link_error_name(le)] = c.of(le);
    }
    j["rejected"] = rejected;
    j["garbage_bytes"] = c.garbage_bytes;
  }
  return j;
}

}  // namespace sim
}  // namespace dc
