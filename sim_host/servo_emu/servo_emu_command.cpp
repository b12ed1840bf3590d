#include "servo_emu/servo_emu_command.hpp"

#include <errno.h>
#include <sched.h>
#include <signal.h>
#include <string.h>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>

#include <CLI/CLI.hpp>

#include "servo_emu/pty_server.hpp"

namespace dc {
namespace sim {

namespace {

std::atomic<bool> g_stop{false};
std::atomic<bool> g_power_cycle{false};

void on_stop(int) { g_stop.store(true); }
void on_power_cycle(int) { g_power_cycle.store(true); }

// "ID" or "ID@seconds".
bool parse_id_at(const std::string& text, int* id, double* at_s) {
  const std::size_t at = text.find('@');
  try {
    *id = std::stoi(text.substr(0, at));
    *at_s = at == std::string::npos ? 0.0 : std::stod(text.substr(at + 1));
  } catch (...) {
    return false;
  }
  return *id >= 0 && *id <= 253 && *at_s >= 0.0;
}

struct Options {
  EmuConfig cfg;
  bool no_pace = false;
  bool realtime = false;
  std::string overload, vanish, calibration, stats;
};

int run(Options& o) {
  EmuConfig& c = o.cfg;
  c.pace = !o.no_pace;
  if (!o.overload.empty() && !parse_id_at(o.overload, &c.faults.overload_id, &c.faults.overload_at_s)) {
    std::cerr << "servo-emu: --fault-overload expects ID[@seconds]\n";
    return 2;
  }
  if (!o.vanish.empty() && !parse_id_at(o.vanish, &c.faults.vanish_id, &c.faults.vanish_at_s)) {
    std::cerr << "servo-emu: --fault-vanish expects ID[@seconds]\n";
    return 2;
  }
  if (!o.calibration.empty()) {
    std::ifstream f(o.calibration);
    std::stringstream ss;
    ss << f.rdbuf();
    const std::string text = ss.str();
    const boards::so101::CalibrationError e =
        boards::so101::parse_lerobot_calibration(text.data(), text.size(), &c.calibration);
    if (!f || e != boards::so101::CalibrationError::kOk) {
      std::cerr << "servo-emu: calibration " << o.calibration << ": "
                << (f ? boards::so101::calibration_error_name(e) : "cannot read") << "\n";
      return 2;
    }
    c.have_calibration = true;
  }
  if (o.realtime) {
    sched_param sp{};
    sp.sched_priority = 50;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0)
      std::cerr << "servo-emu: --realtime: " << strerror(errno) << " (running without)\n";
  }
  ServoEmulator emu(c);
  PtyServer pty;
  std::string error;
  if (!pty.open(&error)) {
    std::cerr << "servo-emu: " << error << "\n";
    return 1;
  }
  struct sigaction sa {};
  sa.sa_handler = on_stop;
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
  sa.sa_handler = on_power_cycle;
  sigaction(SIGUSR1, &sa, nullptr);
  // The interface other tools rely on: the pty path is the first line on stdout.
  std::printf("%s\n", pty.slave_path().c_str());
  std::fflush(stdout);
  std::fprintf(stderr, "servo-emu: %d servos (ids 1..%d) at %u baud%s on %s; SIGUSR1 = power cycle\n", c.servos,
               c.servos, c.baud, c.pace ? " (paced)" : " (unpaced)", pty.slave_path().c_str());
  pty.serve(emu, g_stop, g_power_cycle);
  const std::string stats = emu.stats_json();
  if (!o.stats.empty()) {
    std::ofstream out(o.stats);
    out << stats << "\n";
  }
  std::fprintf(stderr, "servo-emu: %s\n", stats.c_str());
  return 0;
}

}  // namespace

void add_servo_emu_command(CLI::App& app) {
  auto o = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand(
      "servo-emu", "Emulate Feetech STS3215 servos on a pseudo-terminal (prints its path first, serves until killed)");
  EmuConfig& c = o->cfg;
  cmd->add_option("--servos", c.servos, "Servos, ids 1..N")->capture_default_str()->check(CLI::Range(1, 16));
  cmd->add_option("--baud", c.baud, "Bus baud rate: replies are paced at 10 bit times per byte")
      ->capture_default_str()
      ->check(CLI::Range(1200u, 4000000u));
  cmd->add_flag("--no-pace", o->no_pace, "Release replies at once (no wire time)");
  cmd->add_option("--return-delay-us", c.return_delay_us, "Return delay at power-on (register 7, 2 us units)")
      ->capture_default_str()
      ->check(CLI::Range(0u, 508u));
  cmd->add_option("--fault-drop", c.faults.drop_probability, "Probability a reply is dropped")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--fault-corrupt", c.faults.corrupt_probability, "Probability a reply has a flipped bit")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--fault-overload", o->overload,
                  "ID[@seconds]: the servo trips overload (error bit 0x20, torque off) once it has a goal; latches "
                  "until a power cycle (SIGUSR1)");
  cmd->add_option("--fault-duplicate-id", c.faults.duplicate_id,
                  "A second servo answers to this id: its replies collide (wired AND)")
      ->check(CLI::Range(1, 253));
  cmd->add_option("--fault-vanish", o->vanish, "ID[@seconds]: the servo stops answering");
  cmd->add_option("--calibration", o->calibration,
                  "LeRobot calibration JSON: count goals outside its ranges; power on at the ranges' middles");
  cmd->add_option("--stats", o->stats, "Write the emulator's counters as JSON to FILE on exit");
  cmd->add_option("--seed", c.seed, "Seed of the fault injection")->capture_default_str();
  cmd->add_flag("--realtime", o->realtime, "Serve at SCHED_FIFO priority 50 (for timing measurements; needs the right)");
  cmd->callback([o]() {
    const int rc = run(*o);
    if (rc != 0) std::exit(rc);
  });
}

}  // namespace sim
}  // namespace dc
