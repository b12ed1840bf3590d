// dreamchunk policy-server --task T [--port P] [--api-key K] [--link-udp PORT] ...
//
// Serves the task's flow policy (models/TASK/policy.dcm, run by the runtime's own
// dc::FlowPolicy at host capacities) as a remote VLA would: openpi's WebSocket protocol
// on 127.0.0.1:P (metadata: task, H, A, obs size, max_batch), and the compact authenticated
// chunk link. It can add latency as a real VLA's grows: a fixed part plus a part per
// candidate (--latency-ms, --latency-per-candidate-ms), to study remote inference on the
// bench. What it serves on is printed on stdout, one line each:
//   openpi ws://127.0.0.1:PORT
//   link udp 127.0.0.1:PORT      (--link-udp)
//   link pty /dev/pts/N          (--link-pty)
// and, per request on stderr unless --quiet: the connection, N, the inference time and the
// latency added. SIGINT / SIGTERM stop it; the totals go to stderr (and --stats FILE, JSON).
#include "policy_server/policy_server_command.hpp"

#include <signal.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "dreamchunk/rng.hpp"
#include "policy/flow_policy.hpp"
#include "policy_server/openpi_server.hpp"
#include "policy_server/policy_server_link.hpp"
#include "tasks/task.hpp"
#include "train/export.hpp"

namespace dc {
namespace sim {
namespace {

std::atomic<bool> g_stop{false};
void on_stop(int) { g_stop.store(true); }

struct Options {
  std::string task;
  std::string policy_file;
  int port = 8000;
  std::string api_key;
  int max_batch = 32;
  int link_udp = -1;  // -1: off; 0: a free port
  bool link_pty = false;
  std::string link_key;
  double latency_ms = 0.0;
  double latency_per_candidate_ms = 0.0;
  std::uint64_t seed = 1;
  bool quiet = false;
  std::string stats;
};

// The policy and its statistics, shared by every connection (one request at a time, as a
// single GPU serves them).
class Served {
 public:
  Served(const Options& o, const ModelView& view) : o_(o), rng_(o.seed) { error_ = policy_.bind(view); }
  Error bind_error() const { return error_; }
  const policy::FlowPolicy& policy() const { return policy_; }

  // n chunks for obs into out (n x H x A): false with *error when the request cannot be served.
  // A nonzero noise_seed that differs from the last one reseeds the sampling noise, as the
  // on-board policy does (firmware/onboard_policy.hpp): one batched request per cycle then
  // draws what `dreamchunk eval` draws for the episode.
  bool infer(const float* obs, int obs_dim, int n, std::uint64_t noise_seed, int connection, const char* via,
             float* out, std::string* error) {
    if (obs_dim != policy_.obs_dim()) {
      *error = "observation/state has " + std::to_string(obs_dim) + " values, the policy of " + o_.task + " takes " +
               std::to_string(policy_.obs_dim());
      return false;
    }
    if (n < 1 || n > policy::HostPolicyCaps::kMaxCandidates) {
      *error = "num_samples " + std::to_string(n) + " outside 1.." + std::to_string(policy::HostPolicyCaps::kMaxCandidates);
      return false;
    }
    double infer_ms = 0.0;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      const auto t0 = std::chrono::steady_clock::now();
      if (noise_seed != 0 && noise_seed != noise_seed_) {
        noise_seed_ = noise_seed;
        rng_.reseed(noise_seed);
        ++reseeds_;
      }
      policy_.sample(obs, n, rng_, out);
      infer_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      ++requests_;
      candidates_ += n;
      infer_ms_sum_ += infer_ms;
      if (infer_ms > infer_ms_max_) infer_ms_max_ = infer_ms;
    }
    const double added = o_.latency_ms + o_.latency_per_candidate_ms * n;
    if (added > 0.0) std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(added));
    if (!o_.quiet)
      std::fprintf(stderr, "request via=%s conn=%d n=%d infer_ms=%.2f added_latency_ms=%.1f\n", via, connection, n,
                   infer_ms, added);
    return true;
  }

  nlohmann::json stats() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return {{"requests", requests_},
            {"candidates", candidates_},
            {"noise_reseeds", reseeds_},
            {"infer_ms_mean", requests_ ? infer_ms_sum_ / static_cast<double>(requests_) : 0.0},
            {"infer_ms_max", infer_ms_max_}};
  }

 private:
  const Options& o_;
  policy::FlowPolicy policy_;
  Pcg32 rng_;
  std::uint64_t noise_seed_ = 0;
  Error error_ = Error::kOk;
  mutable std::mutex mutex_;
  std::uint64_t requests_ = 0, candidates_ = 0, reseeds_ = 0;
  double infer_ms_sum_ = 0.0, infer_ms_max_ = 0.0;
};

int run(Options& o) {
  std::unique_ptr<SimTask> task = make_task(o.task);
  if (!task) {
    std::cerr << "policy-server: unknown task " << o.task << "\n";
    return 2;
  }
  if (o.policy_file.empty()) o.policy_file = std::string(DC_SHIPPED_MODELS_DIR) + "/" + o.task + "/policy.dcm";
  train::LoadedModel model;
  std::string error;
  if (!train::load_model_file(o.policy_file, &model, &error)) {
    std::cerr << "policy-server: " << error << "\n";
    return 2;
  }
  auto served = std::make_unique<Served>(o, model.view);
  if (served->bind_error() != Error::kOk) {
    std::cerr << "policy-server: " << o.policy_file << ": " << error_name(served->bind_error()) << "\n";
    return 2;
  }
  const policy::FlowPolicy& pol = served->policy();
  if (pol.obs_dim() != task->spec().obs_dim || pol.action_dim() != task->spec().action_dim) {
    std::cerr << "policy-server: " << o.policy_file << " does not fit task " << o.task << " (bad_dimensions)\n";
    return 2;
  }
  const int h = pol.chunk_length(), a = pol.action_dim();

  OpenpiServerConfig sc;
  sc.port = o.port;
  sc.api_key = o.api_key;
  sc.metadata.task = o.task;
  sc.metadata.chunk_length = h;
  sc.metadata.action_dim = a;
  sc.metadata.obs_dim = pol.obs_dim();
  sc.metadata.max_batch = o.max_batch;
  sc.metadata.noise_seed = true;  // requests may carry the episode's noise seed (docs/openpi-protocol.md)
  Served* s = served.get();
  sc.policy = [s, h, a](const ServerRequest& req, std::vector<float>* actions, int* n_out, std::string* err) {
    actions->resize(static_cast<std::size_t>(*n_out * h * a));
    return s->infer(req.obs.data(), static_cast<int>(req.obs.size()), *n_out, req.noise_seed, req.connection,
                    "openpi", actions->data(), err);
  };
  OpenpiServer server(sc);
  if (!server.start(&error)) {
    std::cerr << "policy-server: openpi: " << error << "\n";
    return 1;
  }
  std::printf("openpi ws://127.0.0.1:%d\n", server.port());

  // The chunk link: over UDP and / or a pty, one LinkServer (and thread) each.
  std::vector<std::unique_ptr<LinkServer>> links;
  for (const bool pty : {false, true}) {
    if (pty ? !o.link_pty : o.link_udp < 0) continue;
    LinkServerConfig lc;
    lc.pty = pty;
    lc.udp_port = o.link_udp < 0 ? 0 : o.link_udp;
    lc.key_hex = o.link_key;
    lc.chunk_length = h;
    lc.action_dim = a;
    lc.obs_dim = pol.obs_dim();
    lc.max_candidates = policy::HostPolicyCaps::kMaxCandidates;
    const char* via = pty ? "link-pty" : "link-udp";
    lc.policy = [s, via](const float* obs, int obs_dim, int n, std::uint64_t noise_seed, float* out, std::string* err) {
      return s->infer(obs, obs_dim, n, noise_seed, 0, via, out, err);
    };
    links.push_back(std::make_unique<LinkServer>(lc));
    if (!links.back()->start(&error)) {
      std::cerr << "policy-server: link: " << error << "\n";
      return 1;
    }
    if (pty) {
      std::printf("link pty %s\n", links.back()->pty_path().c_str());
    } else {
      std::printf("link udp 127.0.0.1:%d\n", links.back()->port());
    }
  }
  std::fflush(stdout);
  std::fprintf(stderr, "policy-server: %s (%s, H %d, A %d, obs %d), openpi on %d, %zu chunk link(s), added latency %.1f ms + %.1f ms x N\n",
               o.task.c_str(), o.policy_file.c_str(), h, a, pol.obs_dim(), server.port(), links.size(), o.latency_ms,
               o.latency_per_candidate_ms);

  struct sigaction sa {};
  sa.sa_handler = on_stop;
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
  while (!g_stop.load()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  server.stop();
  for (auto& l : links) l->stop();

  nlohmann::json j = served->stats();
  const OpenpiServerStats st = server.stats();
  j["openpi"] = {{"connections", st.connections}, {"requests", st.requests}, {"replies", st.replies},
                 {"errors_sent", st.errors_sent}, {"auth_refused", st.auth_refused}, {"bad_requests", st.bad_requests}};
  for (std::size_t i = 0; i < links.size(); ++i) j[links[i]->pty_path().empty() ? "link_udp" : "link_pty"] = links[i]->stats_json();
  std::fprintf(stderr, "policy-server: %s\n", j.dump().c_str());
  if (!o.stats.empty()) std::ofstream(o.stats) << j.dump() << "\n";
  return 0;
}

}  // namespace

void add_policy_server_command(CLI::App& app) {
  auto o = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand(
      "policy-server",
      "Serve a task's flow policy over the openpi WebSocket protocol and the chunk link (prints where, serves until killed)");
  cmd->add_option("--task", o->task, "Task whose policy is served (dreamchunk tasks)")->required();
  cmd->add_option("--policy", o->policy_file, "Policy file (kind 3); default models/TASK/policy.dcm");
  cmd->add_option("--port", o->port, "openpi WebSocket port on 127.0.0.1 (0: a free one)")
      ->capture_default_str()
      ->check(CLI::Range(0, 65535));
  cmd->add_option("--api-key", o->api_key, "Require 'Authorization: Api-Key KEY' on the upgrade");
  cmd->add_option("--max-batch", o->max_batch,
                  "Largest num_samples one request may ask for (the metadata's max_batch; 0: no batching, N requests)")
      ->capture_default_str()
      ->check(CLI::Range(0, 32));
  cmd->add_option("--link-udp", o->link_udp, "Also serve the chunk link on this UDP port of 127.0.0.1 (0: a free one)")
      ->check(CLI::Range(0, 65535));
  cmd->add_flag("--link-pty", o->link_pty, "Also serve the chunk link on a pseudo-terminal (a UART's stand-in; prints its path)");
  cmd->add_option("--link-key", o->link_key, "Chunk link pre-shared key, 64 hex digits (default: the bench key)");
  cmd->add_option("--latency-ms", o->latency_ms, "Latency added to every request, ms (a remote VLA's)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 10000.0));
  cmd->add_option("--latency-per-candidate-ms", o->latency_per_candidate_ms,
                  "Latency added per requested candidate, ms (a VLA's grows with N)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1000.0));
  cmd->add_option("--seed", o->seed, "Seed of the policy's sampling noise")->capture_default_str();
  cmd->add_flag("--quiet", o->quiet, "No line per request");
  cmd->add_option("--stats", o->stats, "Write the totals as JSON to FILE on exit");
  cmd->callback([o]() {
    const int rc = run(*o);
    if (rc != 0) std::exit(rc);
  });
}

}  // namespace sim
}  // namespace dc
