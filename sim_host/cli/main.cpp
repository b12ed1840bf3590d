// dreamchunk: the host command line.
//   dreamchunk tasks                       list the simulated tasks
//   dreamchunk sim --task T --policy P ... run episodes, report success (--json)
//   dreamchunk collect --task T ...        record expert demonstrations
//   dreamchunk quantize --in F --calib D --out Q   integer world model, JEPA or RSSM (docs/quantization.md)
//   dreamchunk m7-record --int8 Q --demos D --out R  recording for the Cortex-M7 tick image
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <iostream>
#include <map>
#include <mutex>
#include <string>
#include <thread>

#include <CLI/CLI.hpp>
#include <mujoco/mujoco.h>
#include <nlohmann/json.hpp>

#include "demos/demo_file.hpp"
#include "run/episode.hpp"
#include "run/demo.hpp"
#include "train/export.hpp"
#include "quant/m7_record.hpp"
#include "quant/quantize.hpp"
#include "run/eval.hpp"
#include "run/plots.hpp"
#include "run/progress.hpp"
#include "policy_server/policy_server_command.hpp"
#include "can_emu/can_emu_command.hpp"
#include "can_emu/can_play_command.hpp"
#include "faults/faults_command.hpp"
#include "servo_emu/servo_emu_command.hpp"
#include "tasks/task.hpp"
#ifdef DC_HAVE_TORCH
#include "train/train_cli.hpp"
#endif

using namespace dc::sim;

namespace {

// Runs `episodes` episodes on `jobs` threads; results in episode order.
std::vector<EpisodeResult> run_all(const std::string& task_name, const EpisodeConfig& base, int episodes, int jobs,
                                   std::uint64_t seed, const std::string& what) {
  std::vector<EpisodeResult> results(static_cast<std::size_t>(episodes));
  std::atomic<int> next{0}, done{0}, successes{0};
  Progress progress(what, episodes);
  auto worker = [&]() {
    std::unique_ptr<SimTask> task = make_task(task_name);
    std::unique_ptr<Expert> expert = make_expert(task_name);
    for (int i = next++; i < episodes; i = next++) {
      EpisodeConfig c = base;
      c.seed = episode_seed(seed, static_cast<std::uint64_t>(i));
      results[static_cast<std::size_t>(i)] = run_episode(*task, *expert, c);
      successes += results[static_cast<std::size_t>(i)].success;
      progress.update(++done, "success " + std::to_string(successes.load()));
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < std::max(1, jobs); ++j) threads.emplace_back(worker);
  for (std::thread& t : threads) t.join();
  return results;
}

// MuJoCo's warnings: each distinct message printed once to stderr, counted, and the
// counts summarised at exit (a catch evaluation hits a non-convex line search dozens of
// times; one line each buried the progress lines).
std::mutex g_mujoco_warnings_mutex;
std::map<std::string, long> g_mujoco_warnings;

void mujoco_warning(const char* message) {
  std::lock_guard<std::mutex> lock(g_mujoco_warnings_mutex);
  if (g_mujoco_warnings[message]++ == 0) std::fprintf(stderr, "MuJoCo: %s (further ones counted)\n", message);
}

void mujoco_warning_summary() {
  std::lock_guard<std::mutex> lock(g_mujoco_warnings_mutex);
  for (const auto& w : g_mujoco_warnings) {
    if (w.second > 1) std::fprintf(stderr, "MuJoCo: %s: %ld times\n", w.first.c_str(), w.second);
  }
}

bool known_task(const std::string& name) {
  const std::vector<std::string> names = task_names();
  return std::find(names.begin(), names.end(), name) != names.end();
}

}  // namespace

int main(int argc, char** argv) {
  // MuJoCo's warnings (a non-convex line search now and then) go to stderr, not in front
  // of the JSON on stdout, and not into MUJOCO_LOG.TXT in the working directory.
  mju_user_warning = mujoco_warning;
  std::atexit(mujoco_warning_summary);
  CLI::App app{"dreamchunk: DREAM-Chunk runtime, host tools and simulation"};
  app.require_subcommand(1);

  app.add_subcommand("tasks", "List the simulated tasks")->callback([]() {
    for (const std::string& name : task_names()) {
      const TaskSpec s = make_task(name)->spec();
      std::printf("%-24s %d Hz, chunk %d, horizon %d, %d steps, obs %d, action %d\n", name.c_str(), s.control_hz,
                  s.chunk_length, s.execution_horizon, s.episode_steps, s.obs_dim, s.action_dim);
    }
  });

  // sim
  CLI::App* sim = app.add_subcommand("sim", "Run episodes of a task with a policy and report the success rate");
  std::string task_name, policy = "expert", plot_dir;
  int episodes = 20, horizon = 0, jobs = 2;
  std::uint64_t seed = 1;
  Stochasticity st;
  bool json = false;
  sim->add_option("--task", task_name, "Task name (see `dreamchunk tasks`)")->required();
  sim->add_option("--policy", policy, "expert | expert-open-loop")->capture_default_str();
  sim->add_option("--horizon", horizon, "Open loop: actions between replans (default: the task's execution horizon)");
  sim->add_option("--episodes", episodes, "Episodes")->capture_default_str()->check(CLI::PositiveNumber);
  sim->add_option("--seed", seed, "Seed; same seed, same result")->capture_default_str();
  sim->add_option("--sigma", st.sigma, "Executed-action noise, normalised action units")->capture_default_str()->check(CLI::NonNegativeNumber);
  sim->add_option("--backlash-deg", st.backlash_deg, "Servo gearbox backlash (deg)")->capture_default_str()->check(CLI::NonNegativeNumber);
  sim->add_option("--perturbation", st.perturbation, "Scale of the task's perturbation")->capture_default_str()->check(CLI::NonNegativeNumber);
  sim->add_option("--jobs", jobs, "Worker threads (results do not depend on it)")->capture_default_str()->check(CLI::PositiveNumber);
  sim->add_option("--plot", plot_dir, "Write trajectory plots (PNG, gnuplot) of the first episode to DIR");
  sim->add_flag("--json", json, "Print one JSON object");
  sim->callback([&]() {
    PolicyKind kind;
    if (!known_task(task_name)) throw CLI::ValidationError("--task", "unknown task " + task_name);
    if (!parse_policy(policy, &kind)) throw CLI::ValidationError("--policy", "expert | expert-open-loop");
    EpisodeConfig c;
    c.policy = kind;
    c.horizon = horizon;
    c.stochasticity = st;
    const TaskSpec spec = make_task(task_name)->spec();
    const std::clock_t cpu0 = std::clock();
    const auto wall0 = std::chrono::steady_clock::now();
    const std::vector<EpisodeResult> results = run_all(task_name, c, episodes, jobs, seed, task_name + " " + policy);
    const double cpu_s = static_cast<double>(std::clock() - cpu0) / CLOCKS_PER_SEC;
    const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    int successes = 0;
    double steps = 0;
    std::map<std::string, int> failures;
    for (const EpisodeResult& r : results) {
      successes += r.success;
      steps += r.steps;
      if (!r.success) ++failures[r.failure];
    }
    const Interval ci = wilson95(successes, episodes);
    // Speed on stderr, never in the JSON (same seed, same bytes): control ticks of the
    // episodes (an open-loop run also simulates its plans, which this does not count)
    // per second of process CPU time, i.e. per core.
    std::fprintf(stderr, "speed: %.0f control ticks in %.2f s CPU (%.2f s wall, %d jobs) = %.0f simulated ticks per second per core (%.1fx real time)\n",
                 steps, cpu_s, wall_s, jobs, cpu_s > 0 ? steps / cpu_s : 0.0, cpu_s > 0 ? steps / cpu_s / spec.control_hz : 0.0);
    if (!plot_dir.empty()) {
      std::unique_ptr<SimTask> task = make_task(task_name);
      std::unique_ptr<Expert> expert = make_expert(task_name);
      EpisodeConfig pc = c;
      pc.seed = episode_seed(seed, 0);
      pc.trace = true;
      const EpisodeResult traced = run_episode(*task, *expert, pc);
      std::string error;
      std::vector<std::string> files;
      if (!write_plots(plot_dir, spec, traced, &files, &error)) {
        std::fprintf(stderr, "plot: %s\n", error.c_str());
        throw CLI::RuntimeError(1);
      }
      for (const std::string& f : files) std::fprintf(stderr, "plot: %s\n", f.c_str());
    }
    nlohmann::json out;
    out["task"] = task_name;
    out["policy"] = policy;
    out["episodes"] = episodes;
    out["seed"] = seed;
    out["success_rate"] = static_cast<double>(successes) / episodes;
    out["successes"] = successes;
    out["ci_low"] = ci.low;
    out["ci_high"] = ci.high;
    out["sigma"] = st.sigma;
    out["backlash_deg"] = st.backlash_deg;
    out["perturbation"] = st.perturbation;
    out["horizon"] = kind == PolicyKind::kExpertOpenLoop ? (horizon > 0 ? horizon : spec.execution_horizon) : 1;
    out["mean_steps"] = steps / episodes;
    out["failures"] = failures;
    if (json) {
      std::cout << out.dump() << std::endl;
    } else {
      std::printf("%s, %s: success %d/%d = %.3f (95%% CI %.3f-%.3f), sigma %.2f, backlash %.2f deg, mean %.0f steps\n",
                  task_name.c_str(), policy.c_str(), successes, episodes, static_cast<double>(successes) / episodes,
                  ci.low, ci.high, st.sigma, st.backlash_deg, steps / episodes);
      for (const auto& f : failures) std::printf("  failed: %s x %d\n", f.first.c_str(), f.second);
    }
  });

  // collect
  CLI::App* collect = app.add_subcommand("collect", "Record demonstrations of the closed-loop expert");
  std::string out_path;
  double sigma_e = 0.0;
  bool keep_failures = false;
  collect->add_option("--task", task_name, "Task name")->required();
  collect->add_option("--episodes", episodes, "Episodes")->capture_default_str()->check(CLI::PositiveNumber);
  collect->add_option("--seed", seed, "Seed")->capture_default_str();
  collect->add_option("--sigma-e", sigma_e, "Noise the expert is exposed to (demonstrations with recoveries)")->capture_default_str()->check(CLI::NonNegativeNumber);
  collect->add_option("--backlash-deg", st.backlash_deg, "Servo gearbox backlash (deg)")->capture_default_str();
  collect->add_option("--jobs", jobs, "Worker threads")->capture_default_str()->check(CLI::PositiveNumber);
  collect->add_option("--out", out_path, "Output file (docs/demonstrations.md)")->required();
  collect->add_flag("--keep-failures", keep_failures, "Also keep unsuccessful episodes (flagged)");
  collect->add_flag("--json", json, "Print one JSON object");
  collect->callback([&]() {
    if (!known_task(task_name)) throw CLI::ValidationError("--task", "unknown task " + task_name);
    EpisodeConfig c;
    c.stochasticity = st;
    c.stochasticity.sigma = sigma_e;
    c.record = true;
    const TaskSpec spec = make_task(task_name)->spec();
    std::vector<EpisodeResult> results = run_all(task_name, c, episodes, jobs, seed, "collect " + task_name);
    DemoSet d;
    d.task = task_name;
    d.control_hz = spec.control_hz;
    d.obs_dim = spec.obs_dim;
    d.action_dim = spec.action_dim;
    d.sigma_exposure = sigma_e;
    d.backlash_deg = st.backlash_deg;
    d.seed = seed;
    d.observation_doc = spec.observation_doc;
    d.action_doc = spec.action_doc;
    int successes = 0;
    for (const EpisodeResult& r : results) {
      successes += r.success;
      if (!r.success && !keep_failures) continue;
      DemoEpisode e;
      e.seed = r.seed;
      e.start = d.actions.size() / static_cast<std::size_t>(spec.action_dim);
      e.length = static_cast<std::uint64_t>(r.steps);
      e.success = r.success;
      d.episodes.push_back(e);
      d.observations.insert(d.observations.end(), r.observations.begin(), r.observations.end());
      d.actions.insert(d.actions.end(), r.actions.begin(), r.actions.end());
    }
    std::string error;
    if (!write_demos(out_path, d, &error)) {
      std::fprintf(stderr, "collect: %s\n", error.c_str());
      throw CLI::RuntimeError(1);
    }
    nlohmann::json out;
    out["task"] = task_name;
    out["policy"] = "expert";
    out["episodes"] = episodes;
    out["seed"] = seed;
    out["success_rate"] = static_cast<double>(successes) / episodes;
    out["kept_episodes"] = d.episodes.size();
    out["steps"] = d.actions.size() / static_cast<std::size_t>(spec.action_dim);
    out["sigma_e"] = sigma_e;
    out["out"] = out_path;
    if (json) std::cout << out.dump() << std::endl;
    else std::printf("%s: %zu episodes (%d successful of %d) written to %s\n", task_name.c_str(), d.episodes.size(), successes, episodes, out_path.c_str());
  });

  // eval
  CLI::App* ev = app.add_subcommand("eval", "Run a task through the firmware tick with DREAM-Chunk, Random Switch, naive open loop "
                                            "or a baseline (RTC, BID, adaptive chunking; docs/baselines.md)");
  EvalConfig ec;
  std::string ev_task, ev_method = "dreamchunk", ev_wm = "lewm", ev_models = DC_SHIPPED_MODELS_DIR;
  bool ev_json = false;
  ev->add_option("--task", ev_task, "Task name (see `dreamchunk tasks`)")->required();
  ev->add_option("--method", ev_method, "naive | dreamchunk | random-switch | rtc | bid | bid-full | adaptive")->capture_default_str();
  ev->add_option("--n", ec.candidates, "Candidates N (naive: 1)")->capture_default_str()->check(CLI::Range(1, 32));
  ev->add_option("--horizon", ec.horizon, "Execution horizon s (default: the task's)");
  ev->add_option("--delay", ec.delay, "Inference delay d, ticks")->capture_default_str()->check(CLI::NonNegativeNumber);
  ev->add_option("--sigma", ec.stochasticity.sigma, "Executed-action noise, normalised action units")->capture_default_str()->check(CLI::NonNegativeNumber);
  ev->add_option("--backlash-deg", ec.stochasticity.backlash_deg, "Servo gearbox backlash (deg)")->capture_default_str()->check(CLI::NonNegativeNumber);
  ev->add_option("--perturbation", ec.stochasticity.perturbation, "Scale of the task's perturbation")->capture_default_str()->check(CLI::NonNegativeNumber);
  ev->add_option("--wm", ev_wm, "World model: rssm | lewm | ebjepa (MODELS/TASK/WM.dcm)")->capture_default_str();
  ev->add_option("--models", ev_models, "Folder of the shipped models")->capture_default_str();
  ev->add_option("--policy-file", ec.policy_file, "Policy model file (default MODELS/TASK/policy.dcm)");
  ev->add_option("--wm-file", ec.wm_file, "World model file (default MODELS/TASK/WM.dcm)");
  ev->add_option("--weak-policy-file", ec.weak_policy_file,
                 "bid-full's weak policy, an early checkpoint of the policy's run (default MODELS/TASK/policy_early.dcm)");
  ev->add_option("--episodes", ec.episodes, "Episodes")->capture_default_str()->check(CLI::PositiveNumber);
  ev->add_option("--seed", ec.seed, "Seed; same seed, same result")->capture_default_str();
  ev->add_option("--jobs", ec.jobs, "Worker threads (results do not depend on it)")->capture_default_str()->check(CLI::PositiveNumber);
  ev->add_flag("--json", ev_json, "Print one JSON object");
  ev->add_flag("--int8", ec.int8, "Run the int8 world model given by --wm-file (dreamchunk quantize)");
  ev->add_flag("--safety-filter", ec.safety_filter,
               "With the firmware's safety filter between action and board (the board's velocity / acceleration / jerk "
               "limits; core/include/dreamchunk/safety_filter.hpp)");
  ev->callback([&]() {
    if (!known_task(ev_task)) throw CLI::ValidationError("--task", "unknown task " + ev_task);
    if (!parse_eval_method(ev_method, &ec.method))
      throw CLI::ValidationError("--method", "naive | dreamchunk | random-switch | rtc | bid | bid-full | adaptive");
    if (ev_wm != "rssm" && ev_wm != "lewm" && ev_wm != "ebjepa") throw CLI::ValidationError("--wm", "rssm | lewm | ebjepa");
    if (ec.policy_file.empty()) ec.policy_file = ev_models + "/" + ev_task + "/policy.dcm";
    if (ec.weak_policy_file.empty()) ec.weak_policy_file = ev_models + "/" + ev_task + "/policy_early.dcm";
    // The JSON names the world model by the file it ran when --wm-file was given.
    const bool wm_named = ec.wm_file.empty();
    if (ec.wm_file.empty()) ec.wm_file = ev_models + "/" + ev_task + "/" + ev_wm + ".dcm";
    const std::string wm_label = wm_named ? ev_wm : ec.wm_file;
    EvalResult r;
    std::string error;
    if (!run_eval(ev_task, ec, &r, &error)) {
      std::fprintf(stderr, "dreamchunk eval: %s\n", error.c_str());
      throw CLI::RuntimeError(1);
    }
    // Timings go to stderr: the JSON is the same for the same seed, byte for byte.
    std::fprintf(stderr, "per tick: encode %.1f us, rollout + match %.1f us (match alone %.2f us), %.1f predictor steps; policy sample %.2f ms per cycle\n",
                 r.encode_us, r.rollout_match_us, r.match_us, r.predictor_steps, r.policy_ms);
    nlohmann::json out;
    out["task"] = ev_task;
    out["method"] = ev_method;
    out["n"] = r.candidates;
    out["horizon"] = r.horizon;
    out["delay"] = ec.delay;
    out["sigma"] = ec.stochasticity.sigma;
    out["backlash_deg"] = ec.stochasticity.backlash_deg;
    out["perturbation"] = ec.stochasticity.perturbation;
    out["wm"] = wm_label;
    out["int8"] = ec.int8;
    out["policy_file"] = ec.policy_file;
    out["episodes"] = r.episodes;
    out["seed"] = ec.seed;
    out["successes"] = r.successes;
    out["success_rate"] = static_cast<double>(r.successes) / r.episodes;
    out["ci_low"] = r.ci.low;
    out["ci_high"] = r.ci.high;
    out["nearest_dream_distance"] = r.nearest_dream_distance;
    out["switch_rate"] = r.switch_rate;
    out["late_rate"] = r.late_rate;
    out["hold_rate"] = r.hold_rate;
    out["predictor_steps_per_tick"] = r.predictor_steps;
    out["rejected_batches"] = r.rejected_batches;
    out["mean_steps"] = r.mean_steps;
    out["failures"] = r.failures;
    if (!r.failure_details.empty()) out["failure_details"] = r.failure_details;
    // Per episode, in the layout of the HIL emulators' --results (servo-emu / can-emu --task),
    // so a bench run and eval compare episode for episode (scripts/bench_hil.sh).
    nlohmann::json per_episode = nlohmann::json::array();
    for (const dc::sim::EvalEpisode& e : r.episode_results)
      per_episode.push_back({{"index", e.index}, {"seed", e.seed}, {"success", e.success}, {"failure", e.failure}, {"steps", e.steps}});
    out["episode_results"] = per_episode;
    out["safety_filter"] = ec.safety_filter;
    out["safety"] = {{"commands", r.safety.commands},
                     {"position_clamped", r.safety.position_clamped},
                     {"velocity_limited", r.safety.velocity_limited},
                     {"acceleration_limited", r.safety.acceleration_limited},
                     {"not_reached", r.safety.not_reached},
                     {"braking_ticks", r.safety.braking_ticks},
                     {"non_finite_actions", r.safety.non_finite_actions}};
    if (ev_json) {
      std::cout << out.dump() << std::endl;
    } else {
      std::printf("%s, %s N=%d s=%d d=%d (%s): success %d/%d = %.3f (95%% CI %.3f-%.3f), nearest dream %.3f, switch rate %.3f\n",
                  ev_task.c_str(), ev_method.c_str(), r.candidates, r.horizon, ec.delay, wm_label.c_str(), r.successes,
                  r.episodes, static_cast<double>(r.successes) / r.episodes, r.ci.low, r.ci.high,
                  r.nearest_dream_distance, r.switch_rate);
      for (const auto& f : r.failures) std::printf("  failed: %s x %d\n", f.first.c_str(), f.second);
      for (const auto& f : r.failure_details) std::printf("    %s x %d\n", f.first.c_str(), f.second);
    }
  });

  // info
  CLI::App* inf = app.add_subcommand("info", "Validate a model file and print its kind, sizes and training config");
  std::string info_file;
  inf->add_option("file", info_file, "Model file")->required();
  inf->callback([&]() {
    dc::train::LoadedModel m;
    std::string error;
    if (!dc::train::load_model_file(info_file, &m, &error)) {
      std::fprintf(stderr, "dreamchunk info: %s\n", error.c_str());
      throw CLI::RuntimeError(1);
    }
    const char* kinds[] = {"?", "jepa", "rssm", "flow_policy", "jepa_int8", "rssm_int8"};
    const auto k = static_cast<int>(m.view.kind);
    std::printf("%s: %zu bytes, kind %s, %d tensors, CRC ok\n", info_file.c_str(), m.size, k >= 1 && k <= 5 ? kinds[k] : "?",
                m.view.tensor_count);
    const char* dims[] = {"obs", "action", "hidden", "embed", "latent", "action_hidden", "action_embed", "pred_hidden",
                          "deter", "stoch_cats", "stoch_classes", "blocks", "chunk", "time_features", "relative", ""};
    std::printf("dims:");
    for (int i = 0; i < dc::kDimCount; ++i)
      if (m.view.dims[i] != 0) std::printf(" %s=%u", dims[i], m.view.dims[i]);
    std::printf("\n");
    if (m.view.metadata != nullptr) std::printf("metadata: %.*s\n", static_cast<int>(m.view.metadata_size), m.view.metadata);
  });

  // quantize
  CLI::App* qz = app.add_subcommand("quantize", "Quantize a float JEPA or RSSM world model to integers, calibrated on demonstrations");
  std::string qz_in, qz_calib, qz_out, qz_heldout;
  std::string qz_policy;  // default: policy.dcm next to --in (the model's own task)
  int qz_candidates = 10;
  dc::quant::QuantizeOptions qz_opt;
  qz->add_option("--in", qz_in, "Float JEPA (kind 1) or RSSM (kind 2) model file")->required();
  qz->add_option("--calib", qz_calib, "Calibration demonstrations (dreamchunk collect)")->required();
  qz->add_option("--out", qz_out, "Integer model file to write (kind 4 from a JEPA, kind 5 from an RSSM)")->required();
  qz->add_option("--heldout", qz_heldout, "Held-out demonstrations: measure float vs int8 selection agreement");
  qz->add_option("--policy", qz_policy,
                 "Flow policy that samples the candidates of the agreement check (default: policy.dcm next to --in)");
  qz->add_option("--latent-headroom", qz_opt.latent_headroom, "Latent step = headroom x max |z| / 127")
      ->capture_default_str()->check(CLI::Range(0.05, 4.0));
  qz->add_option("--activation-bits", qz_opt.activation_bits, "Hidden activations: 8 or 16 (the latent stays int8)")
      ->capture_default_str()->check(CLI::IsMember({8, 16}));
  qz->add_option("--latent-bits", qz_opt.latent_bits, "Latent (pools, matcher) and action embedding: 8 or 16")
      ->capture_default_str()->check(CLI::IsMember({8, 16}));
  qz->add_option("--weight-bits", qz_opt.weight_bits, "Weights: 8 or 16 (per output channel; int16 accumulates in int64)")
      ->capture_default_str()->check(CLI::IsMember({8, 16}));
  qz->add_option("--calib-percentile", qz_opt.calib_percentile,
                 "Activation ranges from this percentile of |value| instead of the maximum (100 = max)")
      ->capture_default_str()->check(CLI::Range(90.0, 100.0));
  std::string qz_input_steps = "element";
  qz->add_option("--input-steps", qz_input_steps,
                 "Observation / action input steps: element (an offset and a step per element) or tensor (one step)")
      ->capture_default_str()->check(CLI::IsMember({"element", "tensor"}));
  std::string qz_norm_bits = "auto";
  qz->add_option("--norm-bits", qz_norm_bits,
                 "Normalised values in the norms: 15 (Q15, 64-bit x gamma), 11, or auto (15 with 16-bit activations or latent)")
      ->capture_default_str()->check(CLI::IsMember({"auto", "11", "15"}));
  std::string qz_residual = "auto";
  qz->add_option("--residual", qz_residual,
                 "Predictor residual pred(.) + z: wide (int32, 4x finer than pred's own step, where it fits), narrow "
                 "(int16), or auto (wide with a 16-bit latent)")
      ->capture_default_str()->check(CLI::IsMember({"auto", "wide", "narrow"}));
  std::string qz_input_layer_bits = "auto";
  qz->add_option("--input-layer-bits", qz_input_layer_bits,
                 "Weights of the input layers (fed by the observation and the action: enc.w0 and act.w0, the "
                 "RSSM's enc.w0 and gru.in_a.w) with --weight-bits 8: 16, 8, or auto (16 with a 16-bit latent)")
      ->capture_default_str()->check(CLI::IsMember({"auto", "8", "16"}));
  std::string qz_rounding = "auto";
  qz->add_option("--weight-rounding", qz_rounding,
                 "How weights become integers: nearest (each to its nearest step), gptq (GPTQ on the calibration "
                 "inputs, with bias correction), or auto (gptq with 8-bit weights)")
      ->capture_default_str()->check(CLI::IsMember({"auto", "nearest", "gptq"}));
  qz->add_option("--gptq-damp", qz_opt.gptq_damp, "GPTQ's dampening, x the input covariance's mean diagonal")
      ->capture_default_str()->check(CLI::Range(1e-6, 10.0));
  int qz_diag_bits = 0;
  std::string qz_diag_layers = "all";
  qz->add_option("--diagnose-weights", qz_diag_bits,
                 "Diagnostic: also measure the float model with only its weights rounded to 8 or 16 bits (needs --heldout)")
      ->check(CLI::IsMember({0, 8, 16}));
  qz->add_option("--diagnose-layers", qz_diag_layers, "Layers --diagnose-weights rounds: all or e.g. enc0,pred1")
      ->capture_default_str();
  qz->add_option("--candidates", qz_candidates, "N of the agreement check")->capture_default_str()->check(CLI::Range(1, 32));
  qz->callback([&]() {
    auto fail = [](const std::string& what) {
      std::fprintf(stderr, "dreamchunk quantize: %s\n", what.c_str());
      throw CLI::RuntimeError(1);
    };
    dc::train::LoadedModel fm, qm, pm;
    DemoSet calib;
    std::string error;
    qz_opt.element_inputs = qz_input_steps == "element";
    using Choice = dc::quant::QuantizeOptions::Choice;
    qz_opt.wide_input_layers =
        qz_input_layer_bits == "auto" ? Choice::kAuto : (qz_input_layer_bits == "16" ? Choice::kOn : Choice::kOff);
    using Rounding = dc::quant::QuantizeOptions::Rounding;
    qz_opt.weight_rounding =
        qz_rounding == "auto" ? Rounding::kAuto : (qz_rounding == "gptq" ? Rounding::kGptq : Rounding::kNearest);
    qz_opt.norm_q15 = qz_norm_bits == "auto" ? Choice::kAuto : (qz_norm_bits == "15" ? Choice::kOn : Choice::kOff);
    qz_opt.wide_residual = qz_residual == "auto" ? Choice::kAuto : (qz_residual == "wide" ? Choice::kOn : Choice::kOff);
    if (!dc::train::load_model_file(qz_in, &fm, &error)) fail(qz_in + ": " + error);
    if (!read_demos(qz_calib, &calib, &error)) fail(qz_calib + ": " + error);
    nlohmann::json meta = {{"quantized_from", qz_in}, {"calibration", qz_calib}, {"calibration_steps", calib.observations.size() / static_cast<std::size_t>(std::max(1, calib.obs_dim))}};
    std::vector<std::uint8_t> bytes;
    dc::quant::QuantizeReport rep;
    // The input file's kind decides: a float RSSM (kind 2) becomes kind 5, a JEPA kind 4.
    const bool rssm = fm.view.kind == dc::ModelKind::kRssm;
    if (rssm ? !dc::quant::quantize_rssm(fm.view, calib, qz_opt, meta.dump(), &bytes, &rep, &error)
             : !dc::quant::quantize_jepa(fm.view, calib, qz_opt, meta.dump(), &bytes, &rep, &error))
      fail(error);
    FILE* f = std::fopen(qz_out.c_str(), "wb");
    if (f == nullptr || std::fwrite(bytes.data(), 1, bytes.size(), f) != bytes.size() || std::fclose(f) != 0) fail("cannot write " + qz_out);
    if (!dc::train::load_model_file(qz_out, &qm, &error)) fail(qz_out + " does not load back: " + error);
    std::printf("%s: %zu bytes (float model %zu bytes), latent step %.6g, %zu encode + %zu dream calibration samples, %d saturated multipliers, %d coarsened weight channels, %s%s weight rounding%s\n",
                qz_out.c_str(), bytes.size(), fm.size, rep.latent_scale, rep.encode_samples, rep.predict_samples,
                rep.saturated_multipliers, rep.coarsened_channels,
                rssm ? "" : (rep.wide_residual ? "wide residual, "
                                               : (rep.wide_residual_refused ? "narrow residual (the wide sum would not fit), "
                                                                            : "narrow residual, ")),
                rep.gptq ? "GPTQ" : "nearest", rep.int16_input_layers ? ", int16 input layers" : "");
    if (rep.gptq_refused > 0)
      std::printf("GPTQ: %d layer block(s) kept nearest rounding (covariance not positive definite)\n", rep.gptq_refused);
    if (!qz_heldout.empty()) {
      DemoSet held;
      if (!read_demos(qz_heldout, &held, &error)) fail(qz_heldout + ": " + error);
      if (qz_policy.empty()) {
        const std::size_t slash = qz_in.find_last_of('/');
        qz_policy = (slash == std::string::npos ? std::string(".") : qz_in.substr(0, slash)) + "/policy.dcm";
      }
      if (!dc::train::load_model_file(qz_policy, &pm, &error)) fail(qz_policy + ": " + error);
      dc::quant::AgreementReport ar;
      if (!dc::quant::measure_agreement(fm.view, qm.view, pm.view, held, qz_candidates, 1, &ar, &error)) fail(error);
      std::printf("held-out agreement (N = %d): %zu of %zu ticks choose the same candidate (%.2f %%); "
                  "float with its latents on the latent grid %.2f %%; clear-margin ticks %zu of %zu (%.2f %%); latent relative error: encode %.4f, dreams %.4f (1 step %.4f, %d steps %.4f)\n",
                  qz_candidates, ar.agreeing, ar.ticks, 100.0 * static_cast<double>(ar.agreeing) / static_cast<double>(std::max<std::size_t>(ar.ticks, 1)),
                  100.0 * static_cast<double>(ar.grid_agreeing) / static_cast<double>(std::max<std::size_t>(ar.ticks, 1)),
                  ar.clear_agreeing, ar.clear_ticks,
                  100.0 * static_cast<double>(ar.clear_agreeing) / static_cast<double>(std::max<std::size_t>(ar.clear_ticks, 1)),
                  ar.encode_rel_error, ar.dream_rel_error, ar.dream_rel_error_first, ar.chunk - 1, ar.dream_rel_error_last);
      std::printf("%s", dc::quant::gap_histogram(ar).c_str());
      if (qz_diag_bits != 0 && rssm) fail("--diagnose-weights is for JEPA models only");
      if (qz_diag_bits != 0) {
        std::vector<std::uint8_t> rounded;
        dc::ModelView rv;
        if (!dc::quant::round_weights(fm.view, qz_diag_bits, qz_diag_layers, &rounded, &error)) fail(error);
        if (dc::parse_model(dc::ByteSpan{rounded.data(), rounded.size()}, &rv) != dc::Error::kOk) fail("rounded model");
        if (!dc::quant::measure_agreement(fm.view, rv, pm.view, held, qz_candidates, 1, &ar, &error)) fail(error);
        std::printf("diagnostic: float model with %s weights rounded to %d bits (rest float): %zu of %zu ticks (%.2f %%); encode %.5f, dreams 1 step %.5f, %d steps %.5f\n",
                    qz_diag_layers.c_str(), qz_diag_bits, ar.agreeing, ar.ticks,
                    100.0 * static_cast<double>(ar.agreeing) / static_cast<double>(std::max<std::size_t>(ar.ticks, 1)),
                    ar.encode_rel_error, ar.dream_rel_error_first, ar.chunk - 1, ar.dream_rel_error_last);
        std::printf("%s", dc::quant::gap_histogram(ar).c_str());
      }
    }
  });

  // m7-record
  CLI::App* m7 = app.add_subcommand("m7-record", "Record observations and policy chunks for the Cortex-M7 tick image (scripts/m7_tick.sh)");
  std::string m7_int8, m7_demos, m7_out;
  std::string m7_policy = std::string(DC_SHIPPED_MODELS_DIR) + "/so101_pick_insert/policy.dcm";
  dc::quant::RecordOptions m7_opt;
  m7->add_option("--int8", m7_int8, "int8 world model (dreamchunk quantize)")->required();
  m7->add_option("--demos", m7_demos, "Demonstrations whose observations are replayed")->required();
  m7->add_option("--out", m7_out, "Recording to write")->required();
  m7->add_option("--policy", m7_policy, "Flow policy that samples each cycle's chunks")->capture_default_str();
  m7->add_option("--ticks", m7_opt.ticks, "Control ticks")->capture_default_str()->check(CLI::PositiveNumber);
  m7->add_option("--candidates", m7_opt.candidates, "N")->capture_default_str()->check(CLI::Range(1, 32));
  m7->callback([&]() {
    dc::train::LoadedModel qm, pm;
    DemoSet demos;
    std::string error;
    std::uint32_t hash = 0;
    if (!dc::train::load_model_file(m7_int8, &qm, &error) || !dc::train::load_model_file(m7_policy, &pm, &error) ||
        !read_demos(m7_demos, &demos, &error) ||
        !dc::quant::write_tick_recording(qm.view, pm.view, demos, m7_opt, m7_out, &hash, &error)) {
      std::fprintf(stderr, "dreamchunk m7-record: %s\n", error.c_str());
      throw CLI::RuntimeError(1);
    }
    std::printf("%s: %d ticks, N = %d, host replay hash 0x%08x\n", m7_out.c_str(), m7_opt.ticks, m7_opt.candidates,
                static_cast<unsigned>(hash));
  });

  // demo (the README's first command)
  CLI::App* dm = app.add_subcommand("demo", "DREAM-Chunk vs Random Switch vs naive open loop on the SO-101 insertion task (shipped models)");
  DemoOptions dopt;
  dopt.models_dir = DC_SHIPPED_MODELS_DIR;
  dm->add_option("--task", dopt.task, "Task")->capture_default_str();
  dm->add_option("--models", dopt.models_dir, "Folder of the shipped models")->capture_default_str();
  dm->add_option("--wm", dopt.wm, "World model: rssm | lewm | ebjepa")->capture_default_str();
  dm->add_option("--episodes", dopt.episodes, "Episodes per setting")->capture_default_str()->check(CLI::PositiveNumber);
  dm->add_option("--seed", dopt.seed, "Seed; same seed, same table")->capture_default_str();
  dm->add_option("--jobs", dopt.jobs, "Worker threads (results do not depend on it)")->capture_default_str()->check(CLI::PositiveNumber);
  dm->add_flag("!--no-baselines", dopt.baselines, "DREAM-Chunk rows only (to add another world model)");
  dm->add_option("--out", dopt.out_dir, "Output folder (results.json, success_vs_n.png)")->capture_default_str();
  dm->callback([&]() {
    if (run_demo(dopt) != 0) throw CLI::RuntimeError(1);
  });

  dc::sim::add_servo_emu_command(app);
  dc::sim::add_can_emu_command(app);
  dc::sim::add_can_play_command(app);
  dc::sim::add_faults_command(app);
  dc::sim::add_policy_server_command(app);
#ifdef DC_HAVE_TORCH
  dc::train::add_train_commands(app);
#endif
  CLI11_PARSE(app, argc, argv);
  return 0;
}
