#include "faults/fault_study.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>
#include <thread>

#include "dreamchunk/jepa_model.hpp"
#include "dreamchunk/rssm_model.hpp"
#include "faults/fault_rigs.hpp"
#include "run/plots.hpp"
#include "run/progress.hpp"
#include "tasks/task.hpp"
#include "train/export.hpp"

namespace dc {
namespace sim {

double FaultCell::recovery_ms_mean() const {
  return recovered > 0 ? static_cast<double>(recovery_ticks_sum) / recovered * period_us / 1000.0 : 0.0;
}
double FaultCell::recovery_ms_max() const { return static_cast<double>(recovery_ticks_max) * period_us / 1000.0; }

std::uint64_t FaultStudyResult::violations() const {
  std::uint64_t v = 0;
  for (const FaultCell& c : cells) v += c.limits.total();
  return v;
}
std::uint64_t FaultStudyResult::missed_ticks() const {
  std::uint64_t v = 0;
  for (const FaultCell& c : cells) v += c.missed_ticks;
  return v;
}

const std::vector<std::string>& fault_study_tasks() {
  static const std::vector<std::string> t = {"so101_pick_insert", "so101_catch_rolling", "so101_usb_insert",
                                             "panda_insert_perturbed"};
  return t;
}

namespace {

bool feetech_task(const std::string& task) { return task.rfind("so101_", 0) == 0; }

struct TaskModels {
  train::LoadedModel wm, policy;
  CycleConfig cycle;
};

bool load_task_models(const FaultStudyConfig& cfg, const std::string& task, TaskModels* m, std::string* error) {
  std::unique_ptr<SimTask> probe = make_task(task);
  if (!probe) {
    *error = "unknown task " + task;
    return false;
  }
  const TaskSpec spec = probe->spec();
  const std::string dir = cfg.models_dir + "/" + task + "/";
  if (!train::load_model_file(dir + cfg.wm + ".dcm", &m->wm, error) ||
      !train::load_model_file(dir + "policy.dcm", &m->policy, error))
    return false;
  if (m->policy.view.kind != ModelKind::kFlowPolicy ||
      (m->wm.view.kind != ModelKind::kJepa && m->wm.view.kind != ModelKind::kRssm)) {
    *error = task + ": needs a flow policy and a float JEPA or RSSM world model (wrong_model_kind)";
    return false;
  }
  const ModelDims& pd = m->policy.view.dims;
  if (static_cast<int>(pd[kDimObs]) != spec.obs_dim || static_cast<int>(pd[kDimAction]) != spec.action_dim ||
      static_cast<int>(m->wm.view.dims[kDimObs]) != spec.obs_dim ||
      static_cast<int>(m->wm.view.dims[kDimAction]) != spec.action_dim) {
    *error = "model dimensions do not match task " + task + " (bad_dimensions)";
    return false;
  }
  // As dreamchunk eval --method dreamchunk: N, H = the policy's chunk, s = min(task's, H), d.
  const int chunk = static_cast<int>(pd[kDimChunk]);
  m->cycle.candidates = cfg.candidates;
  m->cycle.chunk_length = chunk;
  m->cycle.execution_horizon = std::min(spec.execution_horizon, chunk);
  m->cycle.inference_delay = cfg.delay;
  m->cycle.selection = Selection::kNearestL2;
  return true;
}

template <class Model>
bool run_cell(const std::string& task, const FaultScenario& sc, const FaultStudyConfig& cfg, const TaskModels& tm,
              const std::function<void()>& done, FaultCell* out, std::string* error) {
  CellModels cm;
  cm.wm = &tm.wm.view;
  cm.policy = &tm.policy.view;
  cm.cycle = tm.cycle;
  return feetech_task(task) ? run_so101_cell<Model>(task, sc, cfg, cm, done, out, error)
                            : run_panda_cell<Model>(task, sc, cfg, cm, done, out, error);
}

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

std::string join_map(const std::map<std::string, std::uint64_t>& m) {
  std::string s;
  for (const auto& kv : m) {
    if (kv.second == 0) continue;
    if (!s.empty()) s += " ";
    s += kv.first + "=" + std::to_string(kv.second);
  }
  return s;
}

std::string failures_text(const FaultCell& c) {
  std::string s;
  for (const auto& f : c.failures) s += (s.empty() ? "" : ", ") + f.first + " " + std::to_string(f.second);
  return s.empty() ? "-" : s;
}

// Violations that involve a target that never arrived, by kind, and the lost samples.
std::string lost_text(const FaultCell& c) {
  if (c.limits.lost_samples == 0) return "-";
  std::string s = std::to_string(c.limits.lost_total()) + " (";
  bool first = true;
  for (int k = 0; k < static_cast<int>(LimitKind::kCount); ++k) {
    if (c.limits.lost_write[k] == 0) continue;
    s += std::string(first ? "" : ", ") + limit_kind_name(static_cast<LimitKind>(k)) + " " + std::to_string(c.limits.lost_write[k]);
    first = false;
  }
  return s + (first ? "" : "; ") + std::to_string(c.limits.lost_samples) + " lost samples)";
}

std::string recovery_text(const FaultCell& c) {
  if (!c.transient) return "-";
  if (c.fault_hit == 0) return "not reached";
  std::string s = std::to_string(c.recovered) + "/" + std::to_string(c.fault_hit);
  if (c.recovered > 0) s += ": " + fmt("%.0f", c.recovery_ms_mean()) + " ms mean, " + fmt("%.0f", c.recovery_ms_max()) + " max";
  return s;
}

}  // namespace

bool run_fault_study(const FaultStudyConfig& cfg, FaultStudyResult* result, std::string* error) {
  const auto t0 = std::chrono::steady_clock::now();
  const std::vector<std::string> tasks = cfg.tasks.empty() ? fault_study_tasks() : cfg.tasks;
  std::vector<const FaultScenario*> scenarios;
  if (cfg.scenarios.empty()) {
    for (const FaultScenario& s : fault_scenarios()) scenarios.push_back(&s);
  } else {
    for (const std::string& n : cfg.scenarios) {
      const FaultScenario* s = find_fault_scenario(n);
      if (s == nullptr) {
        *error = "unknown scenario " + n;
        return false;
      }
      scenarios.push_back(s);
    }
  }
  std::map<std::string, std::unique_ptr<TaskModels>> models;
  for (const std::string& t : tasks) {
    auto m = std::make_unique<TaskModels>();
    if (!load_task_models(cfg, t, m.get(), error)) return false;
    models[t] = std::move(m);
  }
  struct Job {
    std::string task;
    const FaultScenario* sc;
  };
  std::vector<Job> jobs;
  for (const std::string& t : tasks)
    for (const FaultScenario* s : scenarios)
      if (s->applies(feetech_task(t))) jobs.push_back(Job{t, s});
  result->cells.assign(jobs.size(), FaultCell{});
  std::atomic<int> next{0}, episodes_done{0};
  std::mutex mutex;
  std::string first_error;
  std::unique_ptr<Progress> progress =
      cfg.progress ? std::make_unique<Progress>("faults", static_cast<int>(jobs.size()) * cfg.episodes) : nullptr;
  auto worker = [&]() {
    for (int i = next++; i < static_cast<int>(jobs.size()); i = next++) {
      const Job& j = jobs[static_cast<std::size_t>(i)];
      FaultCell& c = result->cells[static_cast<std::size_t>(i)];
      c.task = j.task;
      c.scenario = j.sc->name;
      c.transient = j.sc->transient();
      const TaskModels& tm = *models[j.task];
      auto done = [&]() {
        const int d = ++episodes_done;
        if (progress) progress->update(d, j.task + " " + j.sc->name);
      };
      std::string e;
      const bool ok = tm.wm.view.kind == ModelKind::kRssm
                          ? run_cell<RssmModel<EvalCaps>>(j.task, *j.sc, cfg, tm, done, &c, &e)
                          : run_cell<JepaModel<EvalCaps>>(j.task, *j.sc, cfg, tm, done, &c, &e);
      if (!ok) {
        std::lock_guard<std::mutex> lock(mutex);
        if (first_error.empty()) first_error = j.task + " / " + j.sc->name + ": " + e;
        return;
      }
    }
  };
  std::vector<std::thread> threads;
  const int n = std::max(1, std::min<int>(cfg.jobs, static_cast<int>(jobs.size())));
  for (int k = 0; k < n; ++k) threads.emplace_back(worker);
  for (std::thread& t : threads) t.join();
  if (!first_error.empty()) {
    *error = first_error;
    return false;
  }
  result->wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return true;
}

std::string fault_table_markdown(const FaultStudyResult& r) {
  std::ostringstream o;
  o << "| task | scenario | success | 95% CI | failures | limit violations (samples) | after a lost write | missed ticks | "
       "max tick bus time | recovery (recovered/hit: ms) | injected | firmware saw | supervisor |\n"
    << "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const FaultCell& c : r.cells) {
    o << "| " << c.task << " | " << c.scenario << " | " << c.successes << "/" << c.episodes << " | "
      << fmt("%.2f", c.ci.low) << "-" << fmt("%.2f", c.ci.high) << " | " << failures_text(c) << " | " << c.limits.total()
      << " (" << c.limits.samples << ") | " << lost_text(c) << " | " << c.missed_ticks << " / " << c.ticks << " | "
      << fmt("%.1f", c.max_tick_us / 1000.0) << " of " << fmt("%.1f", c.period_us / 1000.0) << " ms | "
      << recovery_text(c) << " | " << (c.injected.empty() ? "-" : join_map(c.injected)) << " | " << join_map(c.firmware)
      << " | " << (c.transitions.empty() ? "-" : join_map(c.transitions)) << " |\n";
  }
  o << "\nviolations " << r.violations() << ", missed ticks " << r.missed_ticks() << ", wall "
    << fmt("%.1f", r.wall_s) << " s\n";
  for (const FaultCell& c : r.cells)
    for (const std::string& v : c.first_violations) o << "violation " << c.task << " / " << c.scenario << ": " << v << "\n";
  return o.str();
}

bool write_fault_csv(const std::string& path, const FaultStudyResult& r, std::string* error) {
  std::ofstream f(path);
  if (!f) {
    *error = "cannot write " + path;
    return false;
  }
  f << "task,scenario,episodes,successes,success_rate,ci_low,ci_high,violations,samples,position_violations,"
       "velocity_violations,acceleration_violations,jerk_violations,non_finite_violations,lost_write_violations,"
       "lost_samples,ticks,missed_ticks,"
       "max_tick_us,period_us,fault_hit,recovered,recovery_ms_mean,recovery_ms_max,failures,injected,firmware,"
       "transitions,wall_s\n";
  for (const FaultCell& c : r.cells) {
    f << c.task << "," << c.scenario << "," << c.episodes << "," << c.successes << ","
      << (c.episodes ? static_cast<double>(c.successes) / c.episodes : 0.0) << "," << c.ci.low << "," << c.ci.high << ","
      << c.limits.total() << "," << c.limits.samples;
    for (int k = 0; k < static_cast<int>(LimitKind::kCount); ++k) f << "," << c.limits.violations[k];
    f << "," << c.limits.lost_total() << "," << c.limits.lost_samples;
    f << "," << c.ticks << "," << c.missed_ticks << "," << c.max_tick_us << "," << c.period_us << "," << c.fault_hit << ","
      << c.recovered << "," << c.recovery_ms_mean() << "," << c.recovery_ms_max() << ",\"" << failures_text(c)
      << "\",\"" << join_map(c.injected) << "\",\"" << join_map(c.firmware) << "\",\"" << join_map(c.transitions)
      << "\"," << c.wall_s << "\n";
  }
  return true;
}

bool write_fault_plot(const std::string& dir, const FaultStudyResult& r, std::vector<std::string>* files,
                      std::string* error) {
  ::mkdir(dir.c_str(), 0755);
  const std::string data = dir + "/faults_plot.dat";
  {
    std::ofstream f(data);
    if (!f) {
      *error = "cannot write " + data;
      return false;
    }
    // One block per task: x, success, low, high, recovery ms (mean; -1: none), scenario.
    const std::vector<std::string>& tasks = fault_study_tasks();
    for (const std::string& t : tasks) {
      f << "# " << t << "\n";
      int x = 0;
      for (const FaultCell& c : r.cells) {
        ++x;
        if (c.task != t) continue;
        const double rate = c.episodes ? static_cast<double>(c.successes) / c.episodes : 0.0;
        f << x << " " << rate << " " << c.ci.low << " " << c.ci.high << " "
          << (c.recovered > 0 ? c.recovery_ms_mean() : -1.0) << " \"" << c.task << " " << c.scenario << "\"\n";
      }
      f << "\n\n";
    }
  }
  files->push_back(data);
  const std::string png = dir + "/faults.png";
  const std::string gp = dir + "/faults.gp";
  {
    std::ofstream g(gp);
    g << "set terminal png noenhanced size 1400,900\nset output '" << png << "'\n"
      << "tasks = 'so101_pick_insert so101_catch_rolling so101_usb_insert panda_insert_perturbed'\n"
      << "set multiplot layout 2,1\nset grid ytics\nset key outside right\n"
      << "set title 'dreamchunk faults: success rate (95 % Wilson interval) per task and scenario'\n"
      << "set ylabel 'success rate'\nset yrange [0:1.05]\nset xtics rotate by 60 right font ',8'\nset bmargin 12\n"
      << "plot for [i=0:3] '" << data << "' index i using 1:2:3:4:xtic(6) with yerrorbars pt 7 title word(tasks, i+1)";
    g << "\nset title 'recovery time after the fault ends (mean over episodes that recovered)'\n"
      << "set ylabel 'ms'\nset yrange [0:*]\n"
      << "plot for [i=0:3] '" << data << "' index i using 1:($5 >= 0 ? $5 : 1/0):xtic(6) with points pt 5 ps 1.5 "
         "title word(tasks, i+1)\nunset multiplot\n";
  }
  files->push_back(gp);
  if (!run_gnuplot(gp, true, error)) return false;
  files->push_back(png);
  return true;
}

}  // namespace sim
}  // namespace dc
