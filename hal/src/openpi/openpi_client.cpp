// OpenpiClient on Boost.Beast, asynchronous on a private io_context that runs only inside
// connect() and infer(), on the caller's thread, until the work is done or the deadline
// passes (then the sockets still in use are closed and their handlers drained before
// returning, so nothing runs behind the caller's back). Exceptions stay inside this file.
#include "dreamchunk/hal/openpi/openpi_client.hpp"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <vector>

#include <poll.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

namespace dc {
namespace hal {
namespace openpi {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace http = beast::http;
using tcp = asio::ip::tcp;
using SteadyClock = std::chrono::steady_clock;
using Ws = websocket::stream<tcp::socket>;

constexpr int kMaxConnections = 64;

struct Url {
  std::string host;
  std::string port = "8000";
  std::string host_header;  // HOST[:PORT] as written
  std::string target = "/";
};

bool parse_url(const std::string& s, Url* u) {
  const std::string scheme = "ws://";
  if (s.compare(0, scheme.size(), scheme) != 0) return false;
  const std::string rest = s.substr(scheme.size());
  const std::size_t slash = rest.find('/');
  const std::string hostport = rest.substr(0, slash);
  if (slash != std::string::npos) u->target = rest.substr(slash);
  if (hostport.empty()) return false;
  std::string port;
  if (hostport[0] == '[') {  // [v6]:port
    const std::size_t close = hostport.find(']');
    if (close == std::string::npos) return false;
    u->host = hostport.substr(1, close - 1);
    const std::string after = hostport.substr(close + 1);
    if (!after.empty()) {
      if (after[0] != ':') return false;
      port = after.substr(1);
    }
  } else {
    const std::size_t colon = hostport.rfind(':');
    u->host = hostport.substr(0, colon);
    if (colon != std::string::npos) port = hostport.substr(colon + 1);
  }
  if (u->host.empty()) return false;
  if (!port.empty()) {
    if (port.size() > 5 || port.find_first_not_of("0123456789") != std::string::npos) return false;
    const long p = std::strtol(port.c_str(), nullptr, 10);
    if (p < 1 || p > 65535) return false;
    u->port = port;
  }
  u->host_header = hostport;
  return true;
}

// One request of a batch: candidates [first, first + count).
struct Job {
  int first = 0;
  int count = 1;
};

struct Conn {
  explicit Conn(asio::io_context& ioc) : resolver(ioc) {}
  std::unique_ptr<Ws> ws;
  tcp::resolver resolver;
  websocket::response_type upgrade;
  beast::flat_buffer rx;
  std::vector<std::uint8_t> tx;
  bool open = false;
  bool ever_open = false;
  bool busy = false;             // an operation chain is in flight
  PolicyStatus connect_status = PolicyStatus::kNotConnected;
  std::vector<int> queue;        // jobs of the current batch
  std::size_t next = 0;
};

}  // namespace

struct OpenpiClient::Impl {
  explicit Impl(const OpenpiClientConfig& c) : cfg(c) {
    config_status = PolicyStatus::kOk;
    if (!parse_url(cfg.url, &url) || cfg.connections < 1 || cfg.connections > kMaxConnections ||
        cfg.backoff_min_us == 0 || cfg.backoff_max_us < cfg.backoff_min_us || cfg.connect_timeout_us == 0) {
      config_status = PolicyStatus::kBadArgument;
      last_error_ = "bad configuration (url must be ws://HOST[:PORT][/path], 1 <= K <= 64)";
      return;
    }
    for (int i = 0; i < cfg.connections; ++i) conns.push_back(std::make_unique<Conn>(ioc));
  }

  OpenpiClientConfig cfg;
  Url url;
  PolicyStatus config_status = PolicyStatus::kBadArgument;
  asio::io_context ioc;                       // declared before conns: destroyed after them
  std::vector<std::unique_ptr<Conn>> conns;

  mutable std::mutex mu;                      // counters_, last_error_, metadata_
  OpenpiCounters counters_;
  std::string last_error_;
  Metadata metadata_;
  std::uint64_t seed_to_send = 0;              // this batch's noise_seed, 0: not sent

  // Back-off: 0 while the last attempt succeeded (the next one may go at once).
  std::uint64_t backoff_us = 0;
  SteadyClock::time_point next_attempt{};

  // In-flight state (the io_context runs on the caller's thread only).
  int pending = 0;         // chains in flight
  bool aborting = false;   // the deadline passed: handlers only wind down
  const PolicyRequest* req = nullptr;
  float* out = nullptr;
  std::vector<Job> jobs;
  bool batch_failed = false;
  PolicyStatus batch_status = PolicyStatus::kOk;
  std::vector<float> scratch;

  void bump(std::uint32_t OpenpiCounters::*field) {
    std::lock_guard<std::mutex> lock(mu);
    ++(counters_.*field);
  }
  void set_error(const std::string& text) {
    std::lock_guard<std::mutex> lock(mu);
    last_error_ = text;
  }
  int open_count() const {
    int n = 0;
    for (const auto& c : conns) n += c->open ? 1 : 0;
    return n;
  }

  static void close_socket(Conn& c) {
    c.open = false;
    if (c.ws) {
      beast::error_code ec;
      c.ws->next_layer().shutdown(tcp::socket::shutdown_both, ec);
      c.ws->next_layer().close(ec);
    }
    c.resolver.cancel();
  }

  // Runs the io_context until every chain is done or `until`; then closes the sockets of
  // the chains still in flight and drains their handlers. true if all finished in time.
  bool run_until(SteadyClock::time_point until) {
    if (pending == 0) return true;
    ioc.restart();
    while (pending > 0 && SteadyClock::now() < until) {
      if (ioc.run_one_until(until) == 0 && ioc.stopped()) break;
    }
    if (pending == 0) return true;
    aborting = true;
    for (auto& c : conns) {
      if (c->busy) close_socket(*c);
    }
    ioc.restart();
    while (pending > 0 && ioc.run_one() > 0) {
    }
    aborting = false;
    return false;
  }

  // ---------------------------------------------------------------- connecting

  void connect_done(Conn& c, PolicyStatus st, const std::string& why) {
    c.busy = false;
    --pending;
    if (aborting && st != PolicyStatus::kOk) st = PolicyStatus::kTimeout;
    c.connect_status = st;
    if (st == PolicyStatus::kOk) {
      c.open = true;
      bump(&OpenpiCounters::connects);
      if (c.ever_open) bump(&OpenpiCounters::reconnects);
      c.ever_open = true;
      return;
    }
    close_socket(c);
    bump(&OpenpiCounters::connect_failures);
    if (st == PolicyStatus::kAuthFailed) bump(&OpenpiCounters::auth_failures);
    if (st == PolicyStatus::kProtocolError) bump(&OpenpiCounters::protocol_errors);
    if (st == PolicyStatus::kServerError) bump(&OpenpiCounters::server_errors);
    set_error(st == PolicyStatus::kTimeout ? std::string("connect: timed out") : why);
  }

  void on_tcp_connected(Conn& c) {
    beast::error_code ignored;
    c.ws->next_layer().set_option(tcp::no_delay(true), ignored);
    c.ws->read_message_max(kMaxMessageBytes);
    const std::string key = cfg.api_key;
    c.ws->set_option(websocket::stream_base::decorator([key](websocket::request_type& r) {
      r.set(http::field::user_agent, "dreamchunk-openpi");
      if (!key.empty()) r.set(http::field::authorization, "Api-Key " + key);
    }));
    c.upgrade = {};
    c.ws->async_handshake(c.upgrade, url.host_header, url.target, [this, &c](beast::error_code ec) {
      if (ec) {
        const unsigned code = c.upgrade.result_int();
        if (code == 401 || code == 403) {
          connect_done(c, PolicyStatus::kAuthFailed, "upgrade refused: HTTP " + std::to_string(code));
        } else {
          connect_done(c, PolicyStatus::kNotConnected,
                       "handshake: " + ec.message() + (code ? " (HTTP " + std::to_string(code) + ")" : ""));
        }
        return;
      }
      c.rx.clear();
      c.ws->async_read(c.rx, [this, &c](beast::error_code ec2, std::size_t) {
        if (ec2) return connect_done(c, PolicyStatus::kNotConnected, "metadata: " + ec2.message());
        if (c.ws->got_text()) {
          return connect_done(c, PolicyStatus::kServerError, beast::buffers_to_string(c.rx.data()));
        }
        Metadata m;
        const auto* p = static_cast<const std::uint8_t*>(c.rx.data().data());
        if (decode_metadata(p, c.rx.size(), &m) != PolicyStatus::kOk) {
          return connect_done(c, PolicyStatus::kProtocolError, "metadata: not a valid msgpack map");
        }
        {
          std::lock_guard<std::mutex> lock(mu);
          metadata_ = m;
        }
        connect_done(c, PolicyStatus::kOk, "");
      });
    });
  }

  void start_connect(Conn& c) {
    c.busy = true;
    ++pending;
    c.open = false;
    c.ws = std::make_unique<Ws>(ioc);
    bump(&OpenpiCounters::connect_attempts);
    beast::error_code ec;
    const asio::ip::address addr = asio::ip::make_address(url.host, ec);
    const auto port = static_cast<unsigned short>(std::strtoul(url.port.c_str(), nullptr, 10));
    if (!ec) {
      c.ws->next_layer().async_connect(tcp::endpoint(addr, port), [this, &c](beast::error_code ec2) {
        if (ec2) return connect_done(c, PolicyStatus::kNotConnected, "connect: " + ec2.message());
        on_tcp_connected(c);
      });
      return;
    }
    c.resolver.async_resolve(url.host, url.port,
                             [this, &c](beast::error_code ec2, tcp::resolver::results_type results) {
                               if (ec2) return connect_done(c, PolicyStatus::kNotConnected, "resolve: " + ec2.message());
                               asio::async_connect(c.ws->next_layer(), results,
                                                   [this, &c](beast::error_code ec3, const tcp::endpoint&) {
                                                     if (ec3) {
                                                       return connect_done(c, PolicyStatus::kNotConnected,
                                                                           "connect: " + ec3.message());
                                                     }
                                                     on_tcp_connected(c);
                                                   });
                             });
  }

  // Opens the closed connections (all at once) until `until`; updates the back-off.
  PolicyStatus open_closed(SteadyClock::time_point until) {
    std::vector<Conn*> tried;
    for (auto& c : conns) {
      if (!c->open) {
        start_connect(*c);
        tried.push_back(c.get());
      }
    }
    run_until(until);
    PolicyStatus first_failure = PolicyStatus::kOk;
    for (Conn* c : tried) {
      if (c->connect_status != PolicyStatus::kOk && first_failure == PolicyStatus::kOk) first_failure = c->connect_status;
    }
    if (first_failure == PolicyStatus::kOk) {
      backoff_us = 0;
    } else {
      backoff_us = backoff_us == 0 ? cfg.backoff_min_us : std::min<std::uint64_t>(2 * backoff_us, cfg.backoff_max_us);
      next_attempt = SteadyClock::now() + std::chrono::microseconds(backoff_us);
    }
    if (open_count() > 0) return PolicyStatus::kOk;
    return first_failure == PolicyStatus::kTimeout ? PolicyStatus::kNotConnected : first_failure;
  }

  // Between batches nothing may arrive (strictly request/response): a readable idle
  // socket holds the peer's FIN, reset or close frame. Such a connection is dropped here,
  // so that a server restarted between two batches costs no batch.
  void drop_dead_idle() {
    for (auto& c : conns) {
      if (!c->open || !c->ws) continue;
      pollfd p{};
      p.fd = c->ws->next_layer().native_handle();
      p.events = POLLIN | POLLRDHUP;
      if (::poll(&p, 1, 0) > 0 && (p.revents & (POLLIN | POLLRDHUP | POLLHUP | POLLERR | POLLNVAL)) != 0) {
        close_socket(*c);
        bump(&OpenpiCounters::disconnects);
        set_error("connection closed by the server between batches");
      }
    }
  }

  PolicyStatus ensure_connected(SteadyClock::time_point deadline) {
    drop_dead_idle();
    const int open_now = open_count();
    if (open_now == static_cast<int>(conns.size())) return PolicyStatus::kOk;
    const auto now = SteadyClock::now();
    if (now < next_attempt) {
      if (open_now > 0) return PolicyStatus::kOk;
      bump(&OpenpiCounters::backoff_skips);
      return PolicyStatus::kNotConnected;
    }
    auto until = std::min(now + std::chrono::microseconds(cfg.connect_timeout_us), deadline);
    if (open_now > 0) {
      // The batch can go over the open connections: re-opening the others may take a
      // quarter of its budget at most (a loopback or LAN handshake takes well under 1 ms).
      until = std::min(until, now + (deadline - now) / 4);
    }
    return open_closed(until);
  }

  // ---------------------------------------------------------------- one batch

  void chain_done(Conn& c) {
    c.busy = false;
    --pending;
  }

  void fail(Conn& c, PolicyStatus st) {
    if (!batch_failed) batch_status = st;
    batch_failed = true;
    chain_done(c);
  }

  void conn_lost(Conn& c, const std::string& why) {
    close_socket(c);
    if (aborting) return chain_done(c);
    bump(&OpenpiCounters::disconnects);
    set_error(why);
    fail(c, PolicyStatus::kNotConnected);
  }

  PolicyStatus check_shape(const Job& j, const ActionsInfo& info) const {
    if (j.count > 1 ? (info.ndim != 3 || info.candidates != j.count) : info.candidates != 1) {
      return PolicyStatus::kBadShape;
    }
    if (info.action_dim != req->action_dim) return PolicyStatus::kBadShape;
    if (info.chunk_length != req->chunk_length &&
        !(cfg.accept_longer_chunks && info.chunk_length > req->chunk_length)) {
      return PolicyStatus::kBadShape;
    }
    return PolicyStatus::kOk;
  }

  void count_rejection(PolicyStatus st) {
    switch (st) {
      case PolicyStatus::kBadDtype: bump(&OpenpiCounters::bad_dtype); break;
      case PolicyStatus::kBadShape: bump(&OpenpiCounters::bad_shape); break;
      case PolicyStatus::kNonFiniteAction: bump(&OpenpiCounters::non_finite); break;
      default: bump(&OpenpiCounters::protocol_errors); break;
    }
  }

  void on_reply(Conn& c, const Job& j) {
    if (c.ws->got_text()) {
      // openpi sends the error text, then closes.
      bump(&OpenpiCounters::server_errors);
      set_error(beast::buffers_to_string(c.rx.data()));
      close_socket(c);
      return fail(c, PolicyStatus::kServerError);
    }
    ActionsInfo info;
    const auto* p = static_cast<const std::uint8_t*>(c.rx.data().data());
    PolicyStatus st = decode_actions(p, c.rx.size(), &scratch, &info);
    if (st == PolicyStatus::kOk) st = check_shape(j, info);
    if (st != PolicyStatus::kOk) {
      // The framing is intact: the connection stays usable.
      count_rejection(st);
      set_error(std::string("reply rejected: ") + policy_status_name(st));
      return fail(c, st);
    }
    const int h = req->chunk_length;
    const int a = req->action_dim;
    const int hr = info.chunk_length;
    for (int n = 0; n < j.count; ++n) {
      for (int t = 0; t < h; ++t) {
        std::memcpy(out + (static_cast<std::size_t>(j.first + n) * h + t) * a,
                    scratch.data() + (static_cast<std::size_t>(n) * hr + t) * a, sizeof(float) * a);
      }
    }
    {
      std::lock_guard<std::mutex> lock(mu);
      ++counters_.replies;
      if (info.has_infer_ms) counters_.last_server_infer_ms = info.infer_ms;
    }
    ++c.next;
    send_next(c);
  }

  void send_next(Conn& c) {
    if (batch_failed || c.next == c.queue.size()) return chain_done(c);
    const Job& j = jobs[c.queue[c.next]];
    ObservationMessage m;
    m.state = req->obs;
    m.obs_dim = req->obs_dim;
    m.prompt = req->prompt;
    m.num_samples = j.count;
    m.noise_seed = seed_to_send;
    const PolicyStatus st = encode_observation(m, &c.tx);
    if (st != PolicyStatus::kOk) {
      bump(&OpenpiCounters::bad_arguments);
      return fail(c, st);
    }
    c.ws->binary(true);
    bump(&OpenpiCounters::requests);
    c.ws->async_write(asio::buffer(c.tx), [this, &c](beast::error_code ec, std::size_t) {
      if (ec) return conn_lost(c, "send: " + ec.message());
      c.rx.clear();
      c.ws->async_read(c.rx, [this, &c](beast::error_code ec2, std::size_t) {
        if (ec2) return conn_lost(c, "receive: " + ec2.message());
        on_reply(c, jobs[c.queue[c.next]]);
      });
    });
  }

  PolicyStatus infer(const PolicyRequest& r, float* dst, int capacity, std::uint32_t deadline_us) {
    const auto t0 = SteadyClock::now();
    bump(&OpenpiCounters::batches);
    if (config_status != PolicyStatus::kOk) return config_status;
    if (r.candidates < 1 || r.candidates > kMaxNumSamples || r.chunk_length < 1 || r.action_dim < 1 ||
        r.obs_dim < 0 || (r.obs_dim > 0 && r.obs == nullptr) || dst == nullptr) {
      bump(&OpenpiCounters::bad_arguments);
      return PolicyStatus::kBadArgument;
    }
    const std::uint64_t need = static_cast<std::uint64_t>(r.candidates) * r.chunk_length * r.action_dim;
    if (capacity < 0 || need > static_cast<std::uint64_t>(capacity)) {
      bump(&OpenpiCounters::buffer_too_small);
      return PolicyStatus::kBufferTooSmall;
    }
    if (deadline_us == 0) {
      bump(&OpenpiCounters::timeouts);
      return PolicyStatus::kTimeout;
    }
    const auto deadline = t0 + std::chrono::microseconds(deadline_us);
    const PolicyStatus cs = ensure_connected(deadline);
    if (cs != PolicyStatus::kOk) return cs;

    int max_batch = 0;
    {
      std::lock_guard<std::mutex> lock(mu);
      max_batch = metadata_.max_batch;
      seed_to_send = metadata_.noise_seed ? r.noise_seed : 0;  // only to a server that reads it
    }
    const int per = max_batch > 1 ? std::min(max_batch, r.candidates) : 1;
    jobs.clear();
    for (int first = 0; first < r.candidates; first += per) jobs.push_back({first, std::min(per, r.candidates - first)});
    std::vector<Conn*> open;
    for (auto& c : conns) {
      c->queue.clear();
      c->next = 0;
      if (c->open) open.push_back(c.get());
    }
    for (std::size_t i = 0; i < jobs.size(); ++i) open[i % open.size()]->queue.push_back(static_cast<int>(i));

    req = &r;
    out = dst;
    batch_failed = false;
    batch_status = PolicyStatus::kOk;
    for (Conn* c : open) {
      if (c->queue.empty()) continue;
      c->busy = true;
      ++pending;
      send_next(*c);
    }
    const bool in_time = run_until(deadline);
    req = nullptr;
    out = nullptr;
    if (!in_time) {
      bump(&OpenpiCounters::timeouts);
      set_error("batch: no reply before the deadline");
      return PolicyStatus::kTimeout;
    }
    if (batch_failed) return batch_status;
    const auto rt = static_cast<std::uint64_t>(
        std::chrono::duration_cast<std::chrono::microseconds>(SteadyClock::now() - t0).count());
    std::lock_guard<std::mutex> lock(mu);
    ++counters_.batches_ok;
    counters_.last_round_trip_us = rt;
    counters_.max_round_trip_us = std::max(counters_.max_round_trip_us, rt);
    return PolicyStatus::kOk;
  }
};

OpenpiClient::OpenpiClient(const OpenpiClientConfig& config) {
  try {
    impl_ = std::make_unique<Impl>(config);
  } catch (...) {
    impl_.reset();
  }
}

OpenpiClient::~OpenpiClient() { close(); }

PolicyStatus OpenpiClient::config_status() const {
  return impl_ ? impl_->config_status : PolicyStatus::kBadArgument;
}

PolicyStatus OpenpiClient::connect() {
  if (!impl_ || impl_->config_status != PolicyStatus::kOk) return PolicyStatus::kBadArgument;
  try {
    if (impl_->open_count() == static_cast<int>(impl_->conns.size())) return PolicyStatus::kOk;
    return impl_->open_closed(SteadyClock::now() + std::chrono::microseconds(impl_->cfg.connect_timeout_us));
  } catch (...) {
    return PolicyStatus::kProtocolError;
  }
}

void OpenpiClient::close() {
  if (!impl_) return;
  try {
    for (auto& c : impl_->conns) Impl::close_socket(*c);
  } catch (...) {
  }
}

int OpenpiClient::open_connections() const { return impl_ ? impl_->open_count() : 0; }

PolicyStatus OpenpiClient::infer(const PolicyRequest& request, float* out, int out_capacity,
                                 std::uint32_t deadline_us) {
  if (!impl_) return PolicyStatus::kBadArgument;
  try {
    return impl_->infer(request, out, out_capacity, deadline_us);
  } catch (...) {
    // Nothing here is expected to throw (Beast reports through error codes); an
    // allocation failure leaves the connections in an unknown state: drop them.
    close();
    impl_->pending = 0;
    impl_->aborting = false;
    impl_->bump(&OpenpiCounters::protocol_errors);
    return PolicyStatus::kProtocolError;
  }
}

Metadata OpenpiClient::metadata() const {
  if (!impl_) return Metadata{};
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->metadata_;
}

OpenpiCounters OpenpiClient::counters() const {
  if (!impl_) return OpenpiCounters{};
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->counters_;
}

std::string OpenpiClient::last_error() const {
  if (!impl_) return "out of memory";
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->last_error_;
}

}  // namespace openpi
}  // namespace hal
}  // namespace dc
