#include "run/demo.hpp"

#include <sys/stat.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <vector>

#include <nlohmann/json.hpp>

#include "run/eval.hpp"
#include "run/plots.hpp"

namespace dc {
namespace sim {
namespace {

struct Row {
  EvalMethod method;
  int n;
  EvalResult r;
};

const Row* find_row(const std::vector<Row>& rows, EvalMethod m, int n) {
  for (const Row& r : rows)
    if (r.method == m && r.n == n) return &r;
  return nullptr;
}

double rate_of(const Row& r) { return static_cast<double>(r.r.successes) / r.r.episodes; }

// results.md: the table in Markdown, and the claims checked on it. "Beats" means
// non-overlapping 95% intervals (a's low end above b's high end); "non-decreasing within
// the intervals" means no setting's interval lies wholly below the point estimate of a
// smaller N (naive counts as N = 1).
void write_markdown(const DemoOptions& o, const std::vector<Row>& rows) {
  std::ofstream md(o.out_dir + "/results.md");
  md << "| " << o.task << " (" << o.wm << ") | N | success | 95% interval | nearest dream | switch rate | failures |\n"
     << "|---|---|---|---|---|---|---|\n";
  char buf[256];
  for (const Row& row : rows) {
    std::string fails;
    for (const auto& f : row.r.failures) fails += (fails.empty() ? "" : ", ") + f.first + " " + std::to_string(f.second);
    std::snprintf(buf, sizeof buf, "| %s | %d | %.3f | [%.3f, %.3f] | %.3f | %.3f | %s |\n", eval_method_name(row.method), row.n,
                  rate_of(row), row.r.ci.low, row.r.ci.high, row.r.nearest_dream_distance, row.r.switch_rate, fails.c_str());
    md << buf;
  }
  const Row* naive = find_row(rows, EvalMethod::kNaive, 1);
  const Row* rs = find_row(rows, EvalMethod::kRandomSwitch, 20);
  const Row* dc20 = find_row(rows, EvalMethod::kDreamChunk, 20);
  const auto yes = [](bool b) { return b ? "yes" : "no"; };
  md << "\n";
  if (naive && rs && dc20) {
    md << "- DREAM-Chunk N = 20 beats naive (intervals apart): " << yes(dc20->r.ci.low > naive->r.ci.high) << "\n"
       << "- DREAM-Chunk N = 20 beats Random Switch N = 20 (intervals apart): " << yes(dc20->r.ci.low > rs->r.ci.high) << "\n";
  }
  std::vector<const Row*> seq;
  if (naive) seq.push_back(naive);
  for (int n : {5, 10, 20})
    if (const Row* r = find_row(rows, EvalMethod::kDreamChunk, n)) seq.push_back(r);
  bool monotone = true, falls = true;
  for (std::size_t j = 1; j < seq.size(); ++j)
    for (std::size_t i = 0; i < j; ++i) monotone = monotone && seq[j]->r.ci.high >= rate_of(*seq[i]);
  for (std::size_t j = 1; j < seq.size(); ++j)
    if (seq[j - 1]->method == EvalMethod::kDreamChunk)
      falls = falls && seq[j]->r.nearest_dream_distance < seq[j - 1]->r.nearest_dream_distance;
  md << "- DREAM-Chunk success non-decreasing in N within the intervals: " << yes(monotone) << "\n"
     << "- nearest-dream distance falls with N: " << yes(falls) << "\n";
}

}  // namespace

int run_demo(const DemoOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<Row> rows;
  if (o.baselines)
    rows = {{EvalMethod::kNaive, 1, {}}, {EvalMethod::kRandomSwitch, 5, {}}, {EvalMethod::kRandomSwitch, 10, {}},
            {EvalMethod::kRandomSwitch, 20, {}}};
  for (int n : {5, 10, 20}) rows.push_back({EvalMethod::kDreamChunk, n, {}});
  EvalConfig base;
  base.policy_file = o.models_dir + "/" + o.task + "/policy.dcm";
  base.wm_file = o.models_dir + "/" + o.task + "/" + o.wm + ".dcm";
  base.stochasticity.sigma = o.sigma;
  base.stochasticity.backlash_deg = o.backlash_deg;
  base.delay = o.delay;
  base.episodes = o.episodes;
  base.seed = o.seed;
  base.jobs = o.jobs;
  std::fprintf(stderr, "dreamchunk demo: %s, sigma %.2f, backlash %.1f deg, d = %d, %d episodes per setting, models %s\n",
               o.task.c_str(), o.sigma, o.backlash_deg, o.delay, o.episodes, o.models_dir.c_str());
  for (Row& row : rows) {
    EvalConfig c = base;
    c.method = row.method;
    c.candidates = row.n;
    std::string error;
    if (!run_eval(o.task, c, &row.r, &error)) {
      std::fprintf(stderr, "dreamchunk demo: %s\n", error.c_str());
      return 1;
    }
  }
  ::mkdir(o.out_dir.c_str(), 0755);
  nlohmann::json all = nlohmann::json::array();
  const std::string dat = o.out_dir + "/success_vs_n.dat";
  std::ofstream d(dat);
  std::printf("%-14s %3s %9s %17s %14s %11s\n", "method", "N", "success", "95% CI", "nearest dream", "switch rate");
  for (const Row& row : rows) {
    const double rate = static_cast<double>(row.r.successes) / row.r.episodes;
    std::printf("%-14s %3d %9.3f   [%.3f, %.3f] %14.3f %11.3f\n", eval_method_name(row.method), row.n, rate,
                row.r.ci.low, row.r.ci.high, row.r.nearest_dream_distance, row.r.switch_rate);
    d << eval_method_name(row.method) << " " << row.n << " " << rate << " " << row.r.ci.low << " " << row.r.ci.high << "\n";
    all.push_back({{"method", eval_method_name(row.method)}, {"n", row.n}, {"success_rate", rate},
                   {"ci_low", row.r.ci.low}, {"ci_high", row.r.ci.high}, {"episodes", row.r.episodes},
                   {"nearest_dream_distance", row.r.nearest_dream_distance}, {"switch_rate", row.r.switch_rate},
                   {"failures", row.r.failures}});
  }
  d.close();
  {
    std::ofstream j(o.out_dir + "/results.json");
    j << nlohmann::json{{"task", o.task}, {"sigma", o.sigma}, {"backlash_deg", o.backlash_deg}, {"delay", o.delay},
                        {"episodes", o.episodes}, {"seed", o.seed}, {"wm", o.wm}, {"rows", all}}
             .dump(1)
      << "\n";
  }
  write_markdown(o, rows);
  const std::string png = o.out_dir + "/success_vs_n.png", gp = o.out_dir + "/success_vs_n.gp";
  {
    std::ofstream g(gp);
    g << "set terminal png noenhanced size 900,600\nset output '" << png << "'\n"
      << "set title '" << o.task << ": success vs N (sigma " << o.sigma << ", backlash " << o.backlash_deg
      << " deg, " << o.episodes << " episodes, 95% Wilson intervals)'\n"
      << "set xlabel 'candidates N'\nset ylabel 'success rate'\nset yrange [0:1]\nset xrange [0:22]\nset grid\n"
      << "set key bottom right\n"
      << "plot '" << dat << "' using ($2):(strcol(1) eq 'dreamchunk' ? $3 : 1/0):4:5 with yerrorlines lw 2 title 'DREAM-Chunk (" << o.wm << ")'";
    if (o.baselines)
      g << ", '' using ($2+0.3):(strcol(1) eq 'random-switch' ? $3 : 1/0):4:5 with yerrorlines lw 2 title 'Random Switch', "
        << "'' using ($2):(strcol(1) eq 'naive' ? $3 : 1/0):4:5 with yerrorbars pt 7 ps 1.5 title 'naive open loop (N = 1)'";
    g << "\n";
  }
  std::string plot_error;
  const bool plotted = run_gnuplot(gp, true, &plot_error);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("%.0f s; results %s/results.json\n", secs, o.out_dir.c_str());
  if (plotted) std::printf("plot: %s\n", png.c_str());
  else std::printf("plot: not drawn (%s)\n", plot_error.c_str());
  return 0;
}

}  // namespace sim
}  // namespace dc
