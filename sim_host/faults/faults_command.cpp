#include "faults/faults_command.hpp"

#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "faults/fault_study.hpp"
#include "faults/injectors.hpp"

namespace dc {
namespace sim {

void add_faults_command(CLI::App& app) {
  struct Options {
    FaultStudyConfig c;
    bool quick = false;
    bool list = false;
    std::string csv, out;
  };
  auto o = std::make_shared<Options>();
  o->c.models_dir = DC_SHIPPED_MODELS_DIR;
  CLI::App* f = app.add_subcommand(
      "faults", "Fault-injection study: the firmware tick path over the emulated buses with faults injected (docs/faults.md)");
  f->add_option("--episodes", o->c.episodes, "Episodes per (task, scenario) cell")->capture_default_str()->check(CLI::PositiveNumber);
  f->add_flag("--quick", o->quick, "3 episodes per cell (CI size)");
  f->add_option("--seed", o->c.seed, "Seed; same seed, same table")->capture_default_str();
  f->add_option("--jobs", o->c.jobs, "Worker threads, one cell each (results do not depend on it)")->capture_default_str()->check(CLI::PositiveNumber);
  f->add_option("--task", o->c.tasks, "Only these tasks (repeatable; default all four)");
  f->add_option("--scenario", o->c.scenarios, "Only these scenarios (repeatable; default all; --list names them)");
  f->add_option("--n", o->c.candidates, "Candidates N")->capture_default_str()->check(CLI::Range(1, 32));
  f->add_option("--delay", o->c.delay, "Inference delay d, ticks")->capture_default_str()->check(CLI::Range(0, 8));
  f->add_option("--wm", o->c.wm, "World model: lewm | ebjepa | rssm (MODELS/TASK/WM.dcm)")->capture_default_str();
  f->add_option("--models", o->c.models_dir, "Folder of the shipped models")->capture_default_str();
  f->add_option("--csv", o->csv, "Write the table as CSV");
  f->add_option("--out", o->out, "Folder for the plot (faults.png, its data and gnuplot script)");
  f->add_flag("--list", o->list, "List the scenarios and exit");
  f->callback([o]() {
    if (o->list) {
      for (const FaultScenario& s : fault_scenarios())
        std::printf("%-22s %-8s %s\n", s.name.c_str(),
                    s.bus == FaultBus::kAny ? "all" : s.bus == FaultBus::kFeetech ? "so101" : "panda", s.what.c_str());
      return;
    }
    FaultStudyConfig c = o->c;
    if (o->quick) c.episodes = 3;
    FaultStudyResult r;
    std::string error;
    if (!run_fault_study(c, &r, &error)) {
      std::fprintf(stderr, "dreamchunk faults: %s\n", error.c_str());
      throw CLI::RuntimeError(2);
    }
    std::cout << "dreamchunk faults: " << c.episodes << " episodes per cell, seed " << c.seed << ", N = " << c.candidates
              << ", d = " << c.delay << ", wm " << c.wm << ", safety filter on\n\n";
    std::cout << fault_table_markdown(r) << "\nscenarios:\n";
    for (const FaultScenario& s : fault_scenarios()) std::cout << "- " << s.name << ": " << s.what << "\n";
    if (!o->csv.empty() && !write_fault_csv(o->csv, r, &error)) {
      std::fprintf(stderr, "dreamchunk faults: %s\n", error.c_str());
      throw CLI::RuntimeError(2);
    }
    if (!o->out.empty()) {
      std::vector<std::string> files;
      if (!write_fault_plot(o->out, r, &files, &error)) {
        std::fprintf(stderr, "dreamchunk faults: %s\n", error.c_str());
        throw CLI::RuntimeError(2);
      }
      for (const std::string& p : files) std::fprintf(stderr, "wrote %s\n", p.c_str());
    }
    if (r.violations() > 0 || r.missed_ticks() > 0) {
      std::fprintf(stderr, "dreamchunk faults: %llu limit violations, %llu missed ticks (must be 0)\n",
                   static_cast<unsigned long long>(r.violations()), static_cast<unsigned long long>(r.missed_ticks()));
      throw CLI::RuntimeError(1);
    }
  });
}

}  // namespace sim
}  // namespace dc
