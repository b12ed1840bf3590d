// openpi WebSocket protocol: the codec against SPEC section 8's bytes and malformed input,
// then OpenpiClient against fake servers (OpenpiServer on 127.0.0.1 with fault injection):
// handshake, (H, A) and (N, H, A) replies, N requests over K connections, error frames,
// dtype / shape / NaN rejections, disconnects, reconnect with back-off, api keys, deadlines.
// Host only; loopback only; every wait is bounded.
#include <doctest/doctest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "dreamchunk/hal/openpi/openpi_client.hpp"
#include "dreamchunk/hal/openpi/openpi_codec.hpp"
#include "openpi_server.hpp"

using namespace dc::hal;
using namespace dc::hal::openpi;
using dc::sim::OpenpiServer;
using dc::sim::OpenpiServerConfig;
using dc::sim::ServerRequest;

namespace {

using Bytes = std::vector<std::uint8_t>;
using Ms = std::chrono::milliseconds;

// A minimal msgpack writer for hand-made (and deliberately wrong) messages.
struct Mp {
  Bytes b;
  void map(unsigned n) { b.push_back(static_cast<std::uint8_t>(0x80 | n)); }
  void arr(unsigned n) { b.push_back(static_cast<std::uint8_t>(0x90 | n)); }
  void str(const std::string& s) {
    b.push_back(static_cast<std::uint8_t>(0xa0 | s.size()));
    b.insert(b.end(), s.begin(), s.end());
  }
  void bin(const void* p, std::size_t n) {
    if (n < 256) {
      b.push_back(0xc4);
      b.push_back(static_cast<std::uint8_t>(n));
    } else {
      b.push_back(0xc5);
      b.push_back(static_cast<std::uint8_t>(n >> 8));
      b.push_back(static_cast<std::uint8_t>(n & 0xff));
    }
    const auto* q = static_cast<const std::uint8_t*>(p);
    b.insert(b.end(), q, q + n);
  }
  void bin_key(const std::string& s) { bin(s.data(), s.size()); }
  void uint(unsigned v) {
    if (v < 128) {
      b.push_back(static_cast<std::uint8_t>(v));
    } else {
      b.push_back(0xcd);
      b.push_back(static_cast<std::uint8_t>(v >> 8));
      b.push_back(static_cast<std::uint8_t>(v & 0xff));
    }
  }
  void ndarray(const std::string& dtype, const std::vector<unsigned>& shape, const void* data, std::size_t n) {
    map(4);
    bin_key("__ndarray__");
    b.push_back(0xc3);
    bin_key("data");
    bin(data, n);
    bin_key("dtype");
    str(dtype);
    bin_key("shape");
    arr(static_cast<unsigned>(shape.size()));
    for (unsigned s : shape) uint(s);
  }
};

Bytes actions_reply(const std::string& dtype, const std::vector<unsigned>& shape, const void* data, std::size_t n) {
  Mp m;
  m.map(1);
  m.str("actions");
  m.ndarray(dtype, shape, data, n);
  return m.b;
}

// The fake policy: candidate c of a request, step t, dimension a -> obs[0] + 100 c + 10 t + a.
float expected_value(float obs0, int c, int t, int a) {
  return obs0 + 100.0f * static_cast<float>(c) + 10.0f * static_cast<float>(t) + static_cast<float>(a);
}

struct Fake {
  static constexpr int kH = 4;
  static constexpr int kA = 3;
  static constexpr int kObs = 5;

  std::atomic<int> sleep_ms{0};
  std::atomic<bool> fail{false};
  std::atomic<bool> nan{false};
  std::atomic<int> extra_candidates{0};  // the reply's N differs from the request's
  std::atomic<int> drop_next{0};         // connections to drop instead of replying
  std::atomic<bool> rewrite{false};
  Bytes rewrite_bytes;                   // set before `rewrite`
  std::mutex mu;
  std::vector<ServerRequest> seen;
  std::unique_ptr<OpenpiServer> server;

  OpenpiServerConfig config(int port = 0, int max_batch = 0, int h = kH, const std::string& key = "") {
    OpenpiServerConfig c;
    c.port = port;
    c.api_key = key;
    c.metadata.task = "fake_task";
    c.metadata.chunk_length = h;
    c.metadata.action_dim = kA;
    c.metadata.obs_dim = kObs;
    c.metadata.max_batch = max_batch;
    c.policy = [this, h](const ServerRequest& req, std::vector<float>* actions, int* n_out, std::string* error) {
      {
        std::lock_guard<std::mutex> lock(mu);
        seen.push_back(req);
      }
      if (sleep_ms.load() > 0) std::this_thread::sleep_for(Ms(sleep_ms.load()));
      if (fail.load()) {
        *error = "policy exploded: boom";
        return false;
      }
      *n_out += extra_candidates.load();
      const float obs0 = req.obs.empty() ? 0.0f : req.obs[0];
      for (int c2 = 0; c2 < *n_out; ++c2) {
        for (int t = 0; t < h; ++t) {
          for (int a = 0; a < kA; ++a) actions->push_back(expected_value(obs0, c2, t, a));
        }
      }
      if (nan.load()) (*actions)[1] = std::numeric_limits<float>::quiet_NaN();
      return true;
    };
    c.reply_filter = [this](const ServerRequest&, Bytes* reply) {
      if (drop_next.load() > 0) {
        drop_next.fetch_sub(1);
        return false;
      }
      if (rewrite.load()) *reply = rewrite_bytes;
      return true;
    };
    return c;
  }

  void start(OpenpiServerConfig c) {
    server = std::make_unique<OpenpiServer>(std::move(c));
    std::string err;
    REQUIRE_MESSAGE(server->start(&err), err);
  }
  int port() const { return server->port(); }
  std::vector<ServerRequest> requests() {
    std::lock_guard<std::mutex> lock(mu);
    return seen;
  }
};

OpenpiClientConfig client_config(int port, int k = 1, const std::string& key = "") {
  OpenpiClientConfig c;
  c.url = "ws://127.0.0.1:" + std::to_string(port);
  c.api_key = key;
  c.connections = k;
  c.connect_timeout_us = 500000;
  c.backoff_min_us = 100000;
  c.backoff_max_us = 400000;
  return c;
}

struct Batch {
  float obs[Fake::kObs] = {7.0f, 1.0f, 2.0f, 3.0f, 4.0f};
  std::vector<float> out;
  PolicyRequest req;
  explicit Batch(int n, int h = Fake::kH) : out(static_cast<std::size_t>(n * h * Fake::kA), -1.0f) {
    req.cycle = 1;
    req.candidates = n;
    req.chunk_length = h;
    req.action_dim = Fake::kA;
    req.obs_dim = Fake::kObs;
    req.obs = obs;
    req.prompt = "pick the peg";
  }
  PolicyStatus run(OpenpiClient& c, std::uint32_t deadline_us = 1000000) {
    return c.infer(req, out.data(), static_cast<int>(out.size()), deadline_us);
  }
  float at(int n, int t, int a) const { return out[static_cast<std::size_t>((n * req.chunk_length + t) * Fake::kA + a)]; }
};

std::int64_t elapsed_ms(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration_cast<Ms>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

// ------------------------------------------------------------------------- codec

TEST_CASE("codec: SPEC section 8 byte example {actions: zeros((2, 2), f4)}") {
  const float zeros[4] = {};
  Bytes got;
  REQUIRE(encode_actions(zeros, 1, 2, 2, false, -1.0, &got) == PolicyStatus::kOk);
  Bytes want = {0x81, 0xa7};
  for (char ch : std::string("actions")) want.push_back(static_cast<std::uint8_t>(ch));
  auto bin_key = [&want](const std::string& k) {
    want.push_back(0xc4);
    want.push_back(static_cast<std::uint8_t>(k.size()));
    for (char ch : k) want.push_back(static_cast<std::uint8_t>(ch));
  };
  want.push_back(0x84);
  bin_key("__ndarray__");
  want.push_back(0xc3);
  bin_key("data");
  want.push_back(0xc4);
  want.push_back(0x10);
  want.insert(want.end(), 16, 0x00);
  bin_key("dtype");
  want.push_back(0xa3);
  for (char ch : std::string("<f4")) want.push_back(static_cast<std::uint8_t>(ch));
  bin_key("shape");
  want.push_back(0x92);
  want.push_back(0x02);
  want.push_back(0x02);
  CHECK(got == want);
  CHECK(got.size() == 69u);

  std::vector<float> values;
  ActionsInfo info;
  REQUIRE(decode_actions(want.data(), want.size(), &values, &info) == PolicyStatus::kOk);
  CHECK(info.ndim == 2);
  CHECK(info.candidates == 1);
  CHECK(info.chunk_length == 2);
  CHECK(info.action_dim == 2);
  CHECK_FALSE(info.has_infer_ms);
  CHECK(values == std::vector<float>(4, 0.0f));
}

TEST_CASE("codec: observation round trip, num_samples only when N > 1") {
  const float state[3] = {0.5f, -1.0f, 2.25f};
  Bytes b;
  ObservationMessage m;
  m.state = state;
  m.obs_dim = 3;
  m.prompt = "insert";
  m.num_samples = 1;
  REQUIRE(encode_observation(m, &b) == PolicyStatus::kOk);
  RequestMessage r;
  REQUIRE(decode_request(b.data(), b.size(), &r) == PolicyStatus::kOk);
  CHECK(r.state == std::vector<float>(state, state + 3));
  CHECK(r.has_prompt);
  CHECK(r.prompt == "insert");
  CHECK_FALSE(r.has_num_samples);
  CHECK(r.num_samples == 1);

  m.num_samples = 7;
  m.prompt = nullptr;
  REQUIRE(encode_observation(m, &b) == PolicyStatus::kOk);
  REQUIRE(decode_request(b.data(), b.size(), &r) == PolicyStatus::kOk);
  CHECK_FALSE(r.has_prompt);
  CHECK(r.has_num_samples);
  CHECK(r.num_samples == 7);
  m.num_samples = kMaxNumSamples + 1;
  CHECK(encode_observation(m, &b) == PolicyStatus::kBadArgument);
}

TEST_CASE("codec: (N, H, A) replies, timing, metadata") {
  std::vector<float> a(2 * 3 * 4);
  for (std::size_t i = 0; i < a.size(); ++i) a[i] = static_cast<float>(i) * 0.5f;
  Bytes b;
  REQUIRE(encode_actions(a.data(), 2, 3, 4, true, 12.5, &b) == PolicyStatus::kOk);
  std::vector<float> v;
  ActionsInfo info;
  REQUIRE(decode_actions(b.data(), b.size(), &v, &info) == PolicyStatus::kOk);
  CHECK(info.ndim == 3);
  CHECK(info.candidates == 2);
  CHECK(info.chunk_length == 3);
  CHECK(info.action_dim == 4);
  CHECK(info.has_infer_ms);
  CHECK(info.infer_ms == doctest::Approx(12.5));
  CHECK(v == a);

  Metadata md;
  md.task = "so101_pick_insert";
  md.chunk_length = 16;
  md.action_dim = 6;
  md.obs_dim = 24;
  md.max_batch = 20;
  REQUIRE(encode_metadata(md, &b) == PolicyStatus::kOk);
  Metadata back;
  REQUIRE(decode_metadata(b.data(), b.size(), &back) == PolicyStatus::kOk);
  CHECK(back.task == md.task);
  CHECK(back.chunk_length == 16);
  CHECK(back.action_dim == 6);
  CHECK(back.obs_dim == 24);
  CHECK(back.max_batch == 20);
  CHECK_FALSE(back.noise_seed);
  md.noise_seed = true;
  REQUIRE(encode_metadata(md, &b) == PolicyStatus::kOk);
  REQUIRE(decode_metadata(b.data(), b.size(), &back) == PolicyStatus::kOk);
  CHECK(back.noise_seed);
  const Bytes empty_map = {0x80};  // an openpi policy without metadata
  REQUIRE(decode_metadata(empty_map.data(), empty_map.size(), &back) == PolicyStatus::kOk);
  CHECK(back.max_batch == 0);
  CHECK_FALSE(back.noise_seed);
  Mp seed_str;  // noise_seed must be a bool
  seed_str.map(1);
  seed_str.str("noise_seed");
  seed_str.str("yes");
  CHECK(decode_metadata(seed_str.b.data(), seed_str.b.size(), &back) == PolicyStatus::kProtocolError);

  // A request's noise_seed: the full 64 bits; absent when 0; anything but a uint refused.
  const float st[3] = {1.0f, 2.0f, 3.0f};
  ObservationMessage om;
  om.state = st;
  om.obs_dim = 3;
  om.noise_seed = 0xfedcba9876543210ull;
  REQUIRE(encode_observation(om, &b) == PolicyStatus::kOk);
  RequestMessage rm;
  REQUIRE(decode_request(b.data(), b.size(), &rm) == PolicyStatus::kOk);
  CHECK(rm.noise_seed == 0xfedcba9876543210ull);
  om.noise_seed = 0;
  REQUIRE(encode_observation(om, &b) == PolicyStatus::kOk);
  REQUIRE(decode_request(b.data(), b.size(), &rm) == PolicyStatus::kOk);
  CHECK(rm.noise_seed == 0u);
  Mp bad_seed;
  bad_seed.map(2);
  bad_seed.str("observation/state");
  bad_seed.ndarray("<f4", {3}, st, sizeof st);
  bad_seed.str("noise_seed");
  bad_seed.b.push_back(0xff);  // negative fixint -1
  CHECK(decode_request(bad_seed.b.data(), bad_seed.b.size(), &rm) == PolicyStatus::kProtocolError);
  const Bytes not_a_map = {0x93, 0x01, 0x02, 0x03};
  CHECK(decode_metadata(not_a_map.data(), not_a_map.size(), &back) == PolicyStatus::kProtocolError);
}

TEST_CASE("codec: dtype, shape, size and finiteness checks") {
  std::vector<float> v;
  ActionsInfo info;
  const std::int32_t ints[4] = {1, 2, 3, 4};
  Bytes b = actions_reply("<i4", {2, 2}, ints, sizeof ints);
  CHECK(decode_actions(b.data(), b.size(), &v, &info) == PolicyStatus::kBadDtype);
  b = actions_reply(">f4", {2, 2}, ints, sizeof ints);
  CHECK(decode_actions(b.data(), b.size(), &v, &info) == PolicyStatus::kBadDtype);
  b = actions_reply("<f2", {2, 2}, ints, 8);
  CHECK(decode_actions(b.data(), b.size(), &v, &info) == PolicyStatus::kBadDtype);

  const double d[4] = {0.25, -1.5, 3.0, 1e3};
  b = actions_reply("<f8", {2, 2}, d, sizeof d);
  REQUIRE(decode_actions(b.data(), b.size(), &v, &info) == PolicyStatus::kOk);
  CHECK(v == std::vector<float>{0.25f, -1.5f, 3.0f, 1000.0f});
  const double huge[4] = {1e300, 0, 0, 0};  // not a float: non-finite after conversion
  b = actions_reply("<f8", {2, 2}, huge, sizeof huge);
  CHECK(decode_actions(b.data(), b.size(), &v, &info) == PolicyStatus::kNonFiniteAction);

  const float f[8] = {};
  b = actions_reply("<f4", {8}, f, sizeof f);
  CHECK(decode_actions(b.data(), b.size(), &v, &info) == PolicyStatus::kBadShape);
  b = actions_reply("<f4", {1, 1, 2, 4}, f, sizeof f);
  CHECK(decode_actions(b.data(), b.size(), &v, &info) == PolicyStatus::kBadShape);
  b = actions_reply("<f4", {0, 2}, f, 0);
  CHECK(decode_actions(b.data(), b.size(), &v, &info) == PolicyStatus::kBadShape);
  b = actions_reply("<f4", {2, 2}, f, 12);  // 3 floats for 4
  CHECK(decode_actions(b.data(), b.size(), &v, &info) == PolicyStatus::kProtocolError);

  float nanv[4] = {0, 0, 0, 0};
  nanv[2] = std::numeric_limits<float>::quiet_NaN();
  b = actions_reply("<f4", {2, 2}, nanv, sizeof nanv);
  CHECK(decode_actions(b.data(), b.size(), &v, &info) == PolicyStatus::kNonFiniteAction);
  nanv[2] = std::numeric_limits<float>::infinity();
  b = actions_reply("<f4", {2, 2}, nanv, sizeof nanv);
  CHECK(decode_actions(b.data(), b.size(), &v, &info) == PolicyStatus::kNonFiniteAction);

  // Not an ndarray, no actions key, not a map.
  Mp m;
  m.map(1);
  m.str("actions");
  m.arr(2);
  m.uint(1);
  m.uint(2);
  CHECK(decode_actions(m.b.data(), m.b.size(), &v, &info) == PolicyStatus::kProtocolError);
  Mp m2;
  m2.map(1);
  m2.str("action");
  m2.ndarray("<f4", {2, 2}, f, 16);
  CHECK(decode_actions(m2.b.data(), m2.b.size(), &v, &info) == PolicyStatus::kProtocolError);
}

TEST_CASE("codec: malformed msgpack never crashes: every truncation and byte flip") {
  std::vector<float> a(2 * 3 * 4, 1.0f);
  Bytes good;
  REQUIRE(encode_actions(a.data(), 2, 3, 4, true, 1.0, &good) == PolicyStatus::kOk);
  std::vector<float> v;
  ActionsInfo info;
  for (std::size_t n = 0; n < good.size(); ++n) {
    CHECK(decode_actions(good.data(), n, &v, &info) != PolicyStatus::kOk);
  }
  Bytes trailing = good;
  trailing.push_back(0xc0);
  CHECK(decode_actions(trailing.data(), trailing.size(), &v, &info) == PolicyStatus::kProtocolError);
  int ok = 0;
  for (std::size_t i = 0; i < good.size(); ++i) {
    for (unsigned flip : {0x01u, 0x80u, 0xffu}) {
      Bytes bad = good;
      bad[i] = static_cast<std::uint8_t>(bad[i] ^ flip);
      ok += decode_actions(bad.data(), bad.size(), &v, &info) == PolicyStatus::kOk ? 1 : 0;
      RequestMessage r;
      (void)decode_request(bad.data(), bad.size(), &r);
      Metadata md;
      (void)decode_metadata(bad.data(), bad.size(), &md);
    }
  }
  CHECK(ok > 0);  // flips inside the float data still decode (finite values)
  const Bytes junk = {0xdf, 0xff, 0xff, 0xff, 0xff};  // a map claiming 4G entries
  CHECK(decode_actions(junk.data(), junk.size(), &v, &info) == PolicyStatus::kProtocolError);
  CHECK(decode_actions(nullptr, 0, &v, &info) == PolicyStatus::kProtocolError);
}

// Found by fuzzing (fuzz/fuzz_openpi_codec.cpp, this very input): a decoded task holding a
// NUL was cut there by encode_metadata (it packed task.c_str()), so decode -> encode ->
// decode changed the task.
TEST_CASE("codec: a metadata task with NUL bytes survives encode / decode") {
  const Bytes crash = {0x86, 0xa4, 0x74, 0x61, 0x73, 0x6b, 0xb1, 0x73, 0x6d, 0x61, 0x78, 0x1c, 0x00, 0x00, 0x00, 0x63,
                       0x68, 0x5f, 0x69, 0x6e, 0x73, 0x65, 0x72, 0x74, 0xac, 0x63, 0x68, 0x75, 0x6e, 0x6b, 0x5f, 0x6c,
                       0x65, 0x6e, 0x67, 0x74, 0x68, 0x1e, 0xaa, 0x61, 0x63, 0x74, 0x69, 0x6f, 0x6e, 0x5f, 0x64, 0x69,
                       0x6d, 0x06, 0xa7, 0x6f, 0x62, 0x73, 0x5f, 0x64, 0x69, 0x6d, 0x0c, 0xa9, 0x6d, 0x61, 0x78, 0x5f,
                       0x62, 0x61, 0x74, 0x63, 0x68, 0x10, 0xaa, 0x6e, 0x6f, 0x69, 0x73, 0x65, 0x5f, 0x73, 0x65, 0x65,
                       0x64, 0xc3};
  Metadata md;
  REQUIRE(decode_metadata(crash.data(), crash.size(), &md) == PolicyStatus::kOk);
  CHECK(md.task == std::string("smax\x1c\0\0\0ch_insert", 17));
  CHECK(md.chunk_length == 30);
  Bytes b;
  REQUIRE(encode_metadata(md, &b) == PolicyStatus::kOk);
  Metadata back;
  REQUIRE(decode_metadata(b.data(), b.size(), &back) == PolicyStatus::kOk);
  CHECK(back.task == md.task);
  CHECK(back.task.size() == 17);
  CHECK(back.chunk_length == 30);
  CHECK(back.noise_seed);
}

// Found by fuzzing (the openpi target ran at 300 executions/s): msgpack allocates an array's
// or a map's elements when it reads the header, before their bytes, so 16 nested 5-byte
// headers each claiming 2^20 - 1 elements took 530 MB of address space (24 MB per header)
// before the decoders said protocol_error. Counts above what the message's bytes can hold
// are now refused at the header.
TEST_CASE("codec: element counts the message cannot hold are refused before allocation") {
  const auto vm_peak_kb = [] {
    long kb = -1;
    if (std::FILE* f = std::fopen("/proc/self/status", "r")) {
      char line[256];
      while (std::fgets(line, sizeof line, f) != nullptr)
        if (std::strncmp(line, "VmPeak:", 7) == 0) kb = std::atol(line + 7);
      std::fclose(f);
    }
    return kb;
  };
  Bytes nested_arrays, nested_maps;
  for (int i = 0; i < 16; ++i) nested_arrays.insert(nested_arrays.end(), {0xdd, 0x00, 0x0f, 0xff, 0xff});
  for (int i = 0; i < 16; ++i) nested_maps.insert(nested_maps.end(), {0xde, 0xff, 0xff, 0xa1, 'k'});
  const long before = vm_peak_kb();
  for (const Bytes* m : {&nested_arrays, &nested_maps}) {
    std::vector<float> v;
    ActionsInfo info;
    CHECK(decode_actions(m->data(), m->size(), &v, &info) == PolicyStatus::kProtocolError);
    RequestMessage r;
    CHECK(decode_request(m->data(), m->size(), &r) == PolicyStatus::kProtocolError);
    Metadata md;
    CHECK(decode_metadata(m->data(), m->size(), &md) == PolicyStatus::kProtocolError);
  }
  const long after = vm_peak_kb();
  if (before > 0 && after > 0) CHECK(after - before < 64 * 1024);  // was about 530 MB
  // A message with as many elements as bytes allow still decodes (the limit is not lower).
  Mp ok;
  ok.map(1);
  ok.str("task");
  ok.str("pick");
  Metadata md;
  CHECK(decode_metadata(ok.b.data(), ok.b.size(), &md) == PolicyStatus::kOk);
  CHECK(md.task == "pick");
}

// ------------------------------------------------------------------------- client vs fake servers

TEST_CASE("client: handshake reads the metadata; (H, A) reply for one candidate") {
  Fake fake;
  fake.start(fake.config());
  OpenpiClient client(client_config(fake.port()));
  REQUIRE(client.config_status() == PolicyStatus::kOk);
  REQUIRE(client.connect() == PolicyStatus::kOk);
  const Metadata md = client.metadata();
  CHECK(md.task == "fake_task");
  CHECK(md.chunk_length == Fake::kH);
  CHECK(md.action_dim == Fake::kA);
  CHECK(md.obs_dim == Fake::kObs);
  CHECK(md.max_batch == 0);

  Batch b(1);
  REQUIRE(b.run(client) == PolicyStatus::kOk);
  for (int t = 0; t < Fake::kH; ++t) {
    for (int a = 0; a < Fake::kA; ++a) CHECK(b.at(0, t, a) == expected_value(7.0f, 0, t, a));
  }
  const auto reqs = fake.requests();
  REQUIRE(reqs.size() == 1u);
  CHECK_FALSE(reqs[0].has_num_samples);
  CHECK(reqs[0].prompt == "pick the peg");
  CHECK(reqs[0].obs == std::vector<float>(b.obs, b.obs + Fake::kObs));
  const OpenpiCounters c = client.counters();
  CHECK(c.connects == 1);
  CHECK(c.requests == 1);
  CHECK(c.replies == 1);
  CHECK(c.batches_ok == 1);
  CHECK(c.last_server_infer_ms >= 0.0);
  CHECK(c.last_round_trip_us > 0);
}

TEST_CASE("client: a batching server gets one request with num_samples; (N, H, A) reply") {
  Fake fake;
  fake.start(fake.config(0, /*max_batch=*/20));
  OpenpiClient client(client_config(fake.port()));
  Batch b(5);
  REQUIRE(b.run(client) == PolicyStatus::kOk);  // connects on first use
  const auto reqs = fake.requests();
  REQUIRE(reqs.size() == 1u);
  CHECK(reqs[0].has_num_samples);
  CHECK(reqs[0].num_samples == 5);
  for (int n = 0; n < 5; ++n) {
    for (int t = 0; t < Fake::kH; ++t) CHECK(b.at(n, t, 2) == expected_value(7.0f, n, t, 2));
  }

  // N above max_batch: ceil(N / max_batch) requests, filled in order.
  Fake small;
  small.start(small.config(0, /*max_batch=*/4));
  OpenpiClient c2(client_config(small.port()));
  Batch b10(10);
  REQUIRE(b10.run(c2) == PolicyStatus::kOk);
  const auto r2 = small.requests();
  REQUIRE(r2.size() == 3u);
  CHECK(r2[0].num_samples == 4);
  CHECK(r2[1].num_samples == 4);
  CHECK(r2[2].num_samples == 2);
  for (int n = 0; n < 10; ++n) CHECK(b10.at(n, 1, 0) == expected_value(7.0f, n % 4, 1, 0));
}

TEST_CASE("client: the noise seed goes only to a server whose metadata says it reads it") {
  Fake plain;  // an openpi server: never sees the key
  plain.start(plain.config(0, /*max_batch=*/20));
  OpenpiClient c1(client_config(plain.port()));
  Batch b1(3);
  b1.req.noise_seed = 1234;
  REQUIRE(b1.run(c1) == PolicyStatus::kOk);
  REQUIRE(plain.requests().size() == 1u);
  CHECK(plain.requests()[0].noise_seed == 0u);

  Fake seeded;
  OpenpiServerConfig sc = seeded.config(0, /*max_batch=*/20);
  sc.metadata.noise_seed = true;
  seeded.start(sc);
  OpenpiClient c2(client_config(seeded.port()));
  REQUIRE(c2.connect() == PolicyStatus::kOk);
  CHECK(c2.metadata().noise_seed);
  Batch b2(3);
  b2.req.noise_seed = 0x123456789abcull;
  REQUIRE(b2.run(c2) == PolicyStatus::kOk);
  b2.req.noise_seed = 0;  // the source draws its own noise: no key
  REQUIRE(b2.run(c2) == PolicyStatus::kOk);
  const auto r = seeded.requests();
  REQUIRE(r.size() == 2u);
  CHECK(r[0].noise_seed == 0x123456789abcull);
  CHECK(r[1].noise_seed == 0u);
}

TEST_CASE("client: without batching, N single requests over K connections at once") {
  Fake fake;
  fake.start(fake.config());
  OpenpiClient client(client_config(fake.port(), /*k=*/3));
  REQUIRE(client.connect() == PolicyStatus::kOk);
  CHECK(client.open_connections() == 3);
  Batch b(7);
  REQUIRE(b.run(client) == PolicyStatus::kOk);
  auto reqs = fake.requests();
  REQUIRE(reqs.size() == 7u);
  std::set<int> conns;
  for (const auto& r : reqs) {
    CHECK_FALSE(r.has_num_samples);
    conns.insert(r.connection);
  }
  CHECK(conns.size() == 3u);
  for (int n = 0; n < 7; ++n) CHECK(b.at(n, 3, 1) == expected_value(7.0f, 0, 3, 1));
  CHECK(client.counters().requests == 7);
  CHECK(client.counters().replies == 7);

  // Concurrency: 3 requests of 60 ms each over 3 connections take about 60 ms, not 180.
  fake.sleep_ms = 60;
  Batch b3(3);
  const auto t0 = std::chrono::steady_clock::now();
  REQUIRE(b3.run(client) == PolicyStatus::kOk);
  CHECK(elapsed_ms(t0) < 150);
}

TEST_CASE("client: the server's error text frame -> kServerError, text kept, then reconnect") {
  Fake fake;
  fake.start(fake.config());
  OpenpiClient client(client_config(fake.port()));
  fake.fail = true;
  Batch b(1);
  CHECK(b.run(client) == PolicyStatus::kServerError);
  CHECK(client.last_error().find("boom") != std::string::npos);
  CHECK(client.counters().server_errors == 1);
  CHECK(client.open_connections() == 0);  // openpi closes after the error
  fake.fail = false;
  CHECK(b.run(client) == PolicyStatus::kOk);
  CHECK(client.counters().reconnects == 1);
}

TEST_CASE("client: wrong dtype, wrong shape, NaN are rejected and counted; the link stays up") {
  Fake fake;
  fake.start(fake.config());
  OpenpiClient client(client_config(fake.port()));
  Batch b(1);
  REQUIRE(b.run(client) == PolicyStatus::kOk);

  const std::int32_t ints[Fake::kH * Fake::kA] = {};
  fake.rewrite_bytes = actions_reply("<i4", {Fake::kH, Fake::kA}, ints, sizeof ints);
  fake.rewrite = true;
  CHECK(b.run(client) == PolicyStatus::kBadDtype);
  CHECK(client.counters().bad_dtype == 1);

  const float f[Fake::kH * Fake::kA] = {};
  fake.rewrite_bytes = actions_reply("<f4", {Fake::kH * Fake::kA}, f, sizeof f);  // 1-D
  CHECK(b.run(client) == PolicyStatus::kBadShape);
  fake.rewrite_bytes = actions_reply("<f4", {Fake::kA, Fake::kH}, f, sizeof f);   // transposed
  CHECK(b.run(client) == PolicyStatus::kBadShape);
  fake.rewrite_bytes = actions_reply("<f4", {Fake::kH, Fake::kA}, f, 8);           // short data
  CHECK(b.run(client) == PolicyStatus::kProtocolError);
  const double d[Fake::kH * Fake::kA] = {};
  fake.rewrite_bytes = actions_reply("<f8", {Fake::kH, Fake::kA}, d, sizeof d);    // float64: converted
  CHECK(b.run(client) == PolicyStatus::kOk);
  CHECK(b.at(0, 0, 0) == 0.0f);
  fake.rewrite = false;

  fake.extra_candidates = 1;  // (2, H, A) for a request without num_samples
  CHECK(b.run(client) == PolicyStatus::kBadShape);
  fake.extra_candidates = 0;
  fake.nan = true;
  CHECK(b.run(client) == PolicyStatus::kNonFiniteAction);
  fake.nan = false;
  Batch wrong_h(1, Fake::kH + 1);  // the server's H is not the one asked for
  CHECK(wrong_h.run(client) == PolicyStatus::kBadShape);

  const OpenpiCounters c = client.counters();
  CHECK(c.bad_shape == 4);
  CHECK(c.non_finite == 1);
  CHECK(c.protocol_errors == 1);
  CHECK(c.disconnects == 0);
  CHECK(c.connects == 1);  // none of these needed a new connection
  CHECK(b.run(client) == PolicyStatus::kOk);
}

TEST_CASE("client: a longer chunk is cut to H only when allowed") {
  Fake fake;
  fake.start(fake.config(0, 0, /*h=*/Fake::kH + 2));
  OpenpiClientConfig cfg = client_config(fake.port());
  OpenpiClient strict(cfg);
  Batch b(1);
  CHECK(b.run(strict) == PolicyStatus::kBadShape);
  cfg.accept_longer_chunks = true;
  OpenpiClient lenient(cfg);
  REQUIRE(b.run(lenient) == PolicyStatus::kOk);
  for (int t = 0; t < Fake::kH; ++t) CHECK(b.at(0, t, 1) == expected_value(7.0f, 0, t, 1));
}

TEST_CASE("client: a disconnect mid-cycle fails that batch; the next one reconnects") {
  Fake fake;
  fake.start(fake.config());
  OpenpiClient client(client_config(fake.port(), 2));
  Batch b(4);
  REQUIRE(b.run(client) == PolicyStatus::kOk);
  fake.drop_next = 1;
  CHECK(b.run(client) == PolicyStatus::kNotConnected);
  CHECK(client.counters().disconnects == 1);
  CHECK(client.open_connections() == 1);
  CHECK(b.run(client) == PolicyStatus::kOk);  // first re-attempt goes at once
  CHECK(client.open_connections() == 2);
  CHECK(client.counters().reconnects == 1);

  // A server restarted between two batches costs no batch: the idle connection's FIN is
  // seen before sending, and the connection is re-opened at once.
  const int port = fake.port();
  fake.server->stop();
  fake.start(fake.config(port));
  CHECK(b.run(client) == PolicyStatus::kOk);
  CHECK(client.counters().disconnects == 3);
  CHECK(client.counters().reconnects == 3);
}

TEST_CASE("client: server gone and back; reconnect attempts respect the back-off") {
  Fake fake;
  fake.start(fake.config());
  const int port = fake.port();
  OpenpiClient client(client_config(port));  // back-off 100 ms .. 400 ms
  Batch b(1);
  REQUIRE(b.run(client) == PolicyStatus::kOk);
  fake.server->stop();

  // The closed connection is noticed before sending; attempt 1 goes at once: refused.
  CHECK(b.run(client) == PolicyStatus::kNotConnected);
  OpenpiCounters c = client.counters();
  CHECK(c.disconnects == 1);
  CHECK(c.connect_attempts == 2);  // the first connect + this one
  CHECK(c.connect_failures == 1);

  auto t0 = std::chrono::steady_clock::now();
  CHECK(b.run(client) == PolicyStatus::kNotConnected);  // backing off: no attempt
  CHECK(elapsed_ms(t0) < 20);
  CHECK(client.counters().connect_attempts == 2);
  CHECK(client.counters().backoff_skips == 1);

  std::this_thread::sleep_for(Ms(110));
  CHECK(b.run(client) == PolicyStatus::kNotConnected);  // attempt 2 after 100 ms: refused
  CHECK(client.counters().connect_attempts == 3);
  std::this_thread::sleep_for(Ms(110));                 // now 200 ms back-off: still waiting
  CHECK(b.run(client) == PolicyStatus::kNotConnected);
  CHECK(client.counters().connect_attempts == 3);
  CHECK(client.counters().backoff_skips == 2);

  fake.start(fake.config(port));  // the server comes back on the same port
  CHECK(b.run(client) == PolicyStatus::kNotConnected);  // still inside the back-off
  CHECK(client.counters().connect_attempts == 3);
  std::this_thread::sleep_for(Ms(110));
  REQUIRE(b.run(client) == PolicyStatus::kOk);
  c = client.counters();
  CHECK(c.connect_attempts == 4);
  CHECK(c.reconnects == 1);
  CHECK(b.at(0, 1, 1) == expected_value(7.0f, 0, 1, 1));
}

TEST_CASE("client: api key accepted, wrong or missing key refused with 401") {
  Fake fake;
  fake.start(fake.config(0, 0, Fake::kH, "s3cret"));
  OpenpiClient good(client_config(fake.port(), 1, "s3cret"));
  REQUIRE(good.connect() == PolicyStatus::kOk);
  Batch b(1);
  CHECK(b.run(good) == PolicyStatus::kOk);

  OpenpiClient wrong(client_config(fake.port(), 1, "guess"));
  CHECK(wrong.connect() == PolicyStatus::kAuthFailed);
  CHECK(wrong.counters().auth_failures == 1);
  CHECK(wrong.last_error().find("401") != std::string::npos);
  OpenpiClient none(client_config(fake.port()));
  CHECK(b.run(none) == PolicyStatus::kAuthFailed);
  CHECK(b.run(none) == PolicyStatus::kNotConnected);  // backing off, no hammering
  CHECK(none.counters().connect_attempts == 1);
  CHECK(fake.server->stats().auth_refused == 2);
}

TEST_CASE("client: infer returns by its deadline; the late connection is replaced") {
  Fake fake;
  fake.start(fake.config());
  OpenpiClient client(client_config(fake.port()));
  REQUIRE(client.connect() == PolicyStatus::kOk);
  fake.sleep_ms = 300;
  Batch b(1);
  const auto t0 = std::chrono::steady_clock::now();
  CHECK(b.run(client, 50000) == PolicyStatus::kTimeout);
  const auto ms = elapsed_ms(t0);
  CHECK(ms >= 45);
  CHECK(ms < 120);
  CHECK(client.counters().timeouts == 1);
  fake.sleep_ms = 0;
  CHECK(b.run(client) == PolicyStatus::kOk);
  CHECK(client.counters().reconnects == 1);
  CHECK(b.run(client, 0) == PolicyStatus::kTimeout);
}

TEST_CASE("client: arguments the client cannot serve") {
  OpenpiClientConfig bad;
  bad.url = "http://127.0.0.1:8000";
  OpenpiClient c1(bad);
  CHECK(c1.config_status() == PolicyStatus::kBadArgument);
  Batch b(1);
  CHECK(b.run(c1) == PolicyStatus::kBadArgument);
  bad.url = "ws://127.0.0.1:99999";
  CHECK(OpenpiClient(bad).config_status() == PolicyStatus::kBadArgument);
  bad.url = "ws://localhost/ws/path";
  CHECK(OpenpiClient(bad).config_status() == PolicyStatus::kOk);

  OpenpiClient c2(client_config(1));  // nothing is contacted: the arguments fail first
  Batch two(2);
  CHECK(c2.infer(two.req, two.out.data(), 3, 100000) == PolicyStatus::kBufferTooSmall);
  two.req.candidates = 0;
  CHECK(two.run(c2) == PolicyStatus::kBadArgument);
  CHECK(c2.counters().connect_attempts == 0);
  CHECK(c2.counters().buffer_too_small == 1);
  CHECK(c2.counters().bad_arguments == 1);
}
