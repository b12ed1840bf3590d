// OpenpiServer: blocking Beast I/O, one thread per connection. stop() wakes the blocked
// threads with shutdown(2) on their sockets (the sockets are closed only by their own
// thread, after it has unregistered the descriptor, so stop() never touches a reused fd).
#include "openpi_server.hpp"

#include <sys/socket.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <list>
#include <mutex>
#include <thread>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

namespace dc {
namespace sim {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace http = beast::http;
using tcp = asio::ip::tcp;
namespace op = hal::openpi;

}  // namespace

struct OpenpiServer::Impl {
  struct Session {
    std::thread thread;
    int fd = -1;
    bool done = false;
  };

  explicit Impl(OpenpiServerConfig c) : cfg(std::move(c)) {}

  OpenpiServerConfig cfg;
  asio::io_context ioc;  // never run: the sockets are used synchronously
  std::unique_ptr<tcp::acceptor> acceptor;
  std::thread accept_thread;
  std::atomic<bool> stopping{false};
  bool started = false;
  int bound_port = 0;
  std::vector<std::uint8_t> metadata_bytes;

  mutable std::mutex mu;  // sessions, stats, next_id
  std::list<Session> sessions;
  OpenpiServerStats st;
  int next_id = 0;

  void bump(std::uint32_t OpenpiServerStats::*field) {
    std::lock_guard<std::mutex> lock(mu);
    ++(st.*field);
  }

  void reap_locked() {
    for (auto it = sessions.begin(); it != sessions.end();) {
      if (it->done) {
        it->thread.join();
        it = sessions.erase(it);
      } else {
        ++it;
      }
    }
  }

  void accept_loop() {
    while (!stopping.load()) {
      tcp::socket sock(ioc);
      beast::error_code ec;
      acceptor->accept(sock, ec);
      if (stopping.load()) break;
      if (ec) {
        std::this_thread::sleep_for(std::chrono::milliseconds(5));  // e.g. EMFILE
        continue;
      }
      std::lock_guard<std::mutex> lock(mu);
      reap_locked();
      sessions.emplace_back();
      Session& s = sessions.back();
      s.fd = sock.native_handle();
      const int id = next_id++;
      s.thread = std::thread([this, &s, id, sk = std::move(sock)]() mutable { session_main(std::move(sk), s, id); });
    }
  }

  void session_main(tcp::socket sock, Session& s, int id) {
    try {
      serve(sock, id);
    } catch (...) {
      // A closed or reset connection ends the session (Beast reports it by throwing).
    }
    {
      std::lock_guard<std::mutex> lock(mu);
      s.fd = -1;
      s.done = true;
    }
    beast::error_code ec;
    sock.close(ec);
  }

  void refuse(tcp::socket& sock, unsigned version, http::status status, const std::string& text) {
    http::response<http::string_body> res{status, version};
    res.set(http::field::content_type, "text/plain");
    res.set(http::field::connection, "close");
    res.body() = text;
    res.prepare_payload();
    http::write(sock, res);
    beast::error_code ec;
    sock.shutdown(tcp::socket::shutdown_both, ec);
  }

  // openpi: the error text in a text frame, then close (internal error).
  void send_error(websocket::stream<tcp::socket&>& ws, const std::string& text) {
    bump(&OpenpiServerStats::errors_sent);
    ws.text(true);
    ws.write(asio::buffer(text));
    ws.close(websocket::close_reason(websocket::close_code::internal_error, "error in previous frame"));
  }

  void serve(tcp::socket& sock, int id) {
    sock.set_option(tcp::no_delay(true));
    beast::flat_buffer buf;
    http::request<http::string_body> upgrade;
    http::read(sock, buf, upgrade);
    if (!websocket::is_upgrade(upgrade)) {
      bump(&OpenpiServerStats::bad_requests);
      return refuse(sock, upgrade.version(), http::status::upgrade_required, "websocket only\n");
    }
    if (!cfg.api_key.empty()) {
      const auto it = upgrade.find(http::field::authorization);
      if (it == upgrade.end() || it->value() != "Api-Key " + cfg.api_key) {
        bump(&OpenpiServerStats::auth_refused);
        return refuse(sock, upgrade.version(), http::status::unauthorized, "invalid api key\n");
      }
    }
    websocket::stream<tcp::socket&> ws(sock);
    ws.read_message_max(op::kMaxMessageBytes);
    ws.accept(upgrade);
    bump(&OpenpiServerStats::connections);
    ws.binary(true);
    ws.write(asio::buffer(metadata_bytes));

    const op::Metadata& md = cfg.metadata;
    const std::size_t step = static_cast<std::size_t>(md.chunk_length) * static_cast<std::size_t>(md.action_dim);
    op::RequestMessage msg;
    ServerRequest req;
    std::vector<float> actions;
    std::vector<std::uint8_t> reply;
    beast::flat_buffer in;
    for (;;) {
      in.clear();
      ws.read(in);
      bump(&OpenpiServerStats::requests);
      const hal::PolicyStatus ds =
          ws.got_text() ? hal::PolicyStatus::kProtocolError
                        : op::decode_request(static_cast<const std::uint8_t*>(in.data().data()), in.size(), &msg);
      if (ds != hal::PolicyStatus::kOk) {
        bump(&OpenpiServerStats::bad_requests);
        return send_error(ws, std::string("bad request: ") + hal::policy_status_name(ds));
      }
      req.obs.swap(msg.state);
      req.prompt = msg.prompt;
      req.has_prompt = msg.has_prompt;
      req.num_samples = msg.num_samples;
      req.has_num_samples = msg.has_num_samples;
      req.noise_seed = msg.noise_seed;
      req.connection = id;
      if (req.num_samples > std::max(1, md.max_batch)) {
        return send_error(ws, "num_samples " + std::to_string(req.num_samples) + " exceeds max_batch " +
                                  std::to_string(md.max_batch));
      }
      int n = req.num_samples;
      std::string error;
      actions.clear();
      const auto t0 = std::chrono::steady_clock::now();
      const bool ok = cfg.policy ? cfg.policy(req, &actions, &n, &error) : (error = "no policy", false);
      const double infer_ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (!ok) return send_error(ws, error.empty() ? std::string("policy failed") : error);
      if (n < 1 || n > op::kMaxNumSamples || step == 0 || actions.size() != static_cast<std::size_t>(n) * step) {
        return send_error(ws, "policy returned " + std::to_string(actions.size()) + " floats for " +
                                  std::to_string(n) + " x " + std::to_string(md.chunk_length) + " x " +
                                  std::to_string(md.action_dim));
      }
      const bool batch_dim = req.has_num_samples || n != 1;
      if (op::encode_actions(actions.data(), n, md.chunk_length, md.action_dim, batch_dim, infer_ms, &reply) !=
          hal::PolicyStatus::kOk) {
        return send_error(ws, "cannot encode the reply");
      }
      if (cfg.reply_filter && !cfg.reply_filter(req, &reply)) {
        bump(&OpenpiServerStats::dropped);
        beast::error_code ec;
        sock.shutdown(tcp::socket::shutdown_both, ec);  // abrupt: no close frame
        return;
      }
      ws.binary(true);
      ws.write(asio::buffer(reply));
      bump(&OpenpiServerStats::replies);
    }
  }
};

OpenpiServer::OpenpiServer(OpenpiServerConfig config) : impl_(std::make_unique<Impl>(std::move(config))) {}

OpenpiServer::~OpenpiServer() { stop(); }

bool OpenpiServer::start(std::string* error) {
  Impl& m = *impl_;
  if (m.started) return true;
  auto fail = [error](const std::string& why) {
    if (error != nullptr) *error = why;
    return false;
  };
  if (m.cfg.port < 0 || m.cfg.port > 65535) return fail("bad port");
  if (op::encode_metadata(m.cfg.metadata, &m.metadata_bytes) != hal::PolicyStatus::kOk) return fail("metadata");
  try {
    m.acceptor = std::make_unique<tcp::acceptor>(m.ioc);
    const tcp::endpoint ep(asio::ip::make_address_v4("127.0.0.1"), static_cast<unsigned short>(m.cfg.port));
    beast::error_code ec;
    m.acceptor->open(ep.protocol(), ec);
    if (!ec) m.acceptor->set_option(asio::socket_base::reuse_address(true), ec);
    if (!ec) m.acceptor->bind(ep, ec);
    if (!ec) m.acceptor->listen(asio::socket_base::max_listen_connections, ec);
    if (ec) {
      m.acceptor.reset();
      return fail("127.0.0.1:" + std::to_string(m.cfg.port) + ": " + ec.message());
    }
    m.bound_port = m.acceptor->local_endpoint().port();
    m.stopping = false;
    m.accept_thread = std::thread([&m] { m.accept_loop(); });
    m.started = true;
    return true;
  } catch (const std::exception& e) {
    m.acceptor.reset();
    return fail(e.what());
  }
}

void OpenpiServer::stop() {
  Impl& m = *impl_;
  if (!m.started) return;
  m.stopping = true;
  ::shutdown(m.acceptor->native_handle(), SHUT_RDWR);  // wakes accept()
  if (m.accept_thread.joinable()) m.accept_thread.join();
  beast::error_code ec;
  m.acceptor->close(ec);
  {
    std::lock_guard<std::mutex> lock(m.mu);
    for (auto& s : m.sessions) {
      if (s.fd >= 0) ::shutdown(s.fd, SHUT_RDWR);
    }
  }
  // The accept thread is gone: nothing adds sessions any more.
  for (auto& s : m.sessions) {
    if (s.thread.joinable()) s.thread.join();
  }
  m.sessions.clear();
  m.acceptor.reset();
  m.started = false;
}

int OpenpiServer::port() const { return impl_->bound_port; }

OpenpiServerStats OpenpiServer::stats() const {
  std::lock_guard<std::mutex> lock(impl_->mu);
  return impl_->st;
}

}  // namespace sim
}  // namespace dc
