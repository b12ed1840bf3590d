#include "can_emu/can_play_command.hpp"

#include <errno.h>
#include <signal.h>
#include <string.h>
#include <time.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>

#include <CLI/CLI.hpp>

#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/can/can_log.hpp"
#include "dreamchunk/hal/can/can_player.hpp"
#include "dreamchunk/hal/can/can_recorder.hpp"
#include "dreamchunk/hal/can/slcan.hpp"
#include "dreamchunk/hal/posix/file_can_log_sink.hpp"
#include "dreamchunk/hal/posix/posix_serial.hpp"
#include "dreamchunk/hal/posix/socketcan.hpp"

namespace dc {
namespace sim {

namespace {

namespace can = hal::can;
using hal::Status;

// Exit codes (the error's name is printed with it).
constexpr int kExitUsage = 2;
constexpr int kExitFileMissing = 3;
constexpr int kExitNothingToPlay = 4;
constexpr int kExitBusOpenFailed = 5;
constexpr int kExitSendFailed = 6;
constexpr int kExitRecordFailed = 7;
constexpr int kExitInterrupted = 130;

std::atomic<bool> g_stop{false};
void on_stop(int) { g_stop.store(true); }

struct Options {
  std::string file, slcan, socketcan, interface, direction, record;
  double speed = 1.0;
  bool fast = false;
  bool quiet = false;
  std::uint32_t loops = 1;
  std::uint32_t baud = 3000000;
  std::uint32_t bitrate = 1000000;
  std::uint32_t data_bitrate = 0;
};

int fail(const char* name, int code, const std::string& what) {
  std::fprintf(stderr, "can-play: error %s: %s\n", name, what.c_str());
  return code;
}

// Accepts everything: the dry run that counts what the log would send.
class NullBus final : public can::CanBus {
 public:
  Status send(const can::CanFrame&) override { return Status::kOk; }
  Status receive(can::CanFrame*, std::uint32_t) override { return Status::kTimeout; }
  Status set_filters(const can::CanFilter*, int) override { return Status::kOk; }
  bool fd() const override { return true; }
  const char* name() const override { return "null"; }
};

void sleep_us(std::uint64_t us) {
  timespec ts{static_cast<time_t>(us / 1000000u), static_cast<long>(us % 1000000u) * 1000L};
  while (nanosleep(&ts, &ts) != 0 && errno == EINTR && !g_stop.load()) {
  }
}

int run(const Options& o) {
  // ---- the log
  std::ifstream in(o.file, std::ios::binary);
  if (!in) return fail("file_missing", kExitFileMissing, "cannot read " + o.file + ": " + strerror(errno));
  std::ostringstream buf;
  buf << in.rdbuf();
  const std::string text = buf.str();

  can::CanPlayerConfig pc;
  pc.speed = o.speed;
  pc.fast = o.fast;
  pc.interface = o.interface.c_str();
  pc.direction = o.direction.empty() ? '\0' : o.direction[0];
  pc.loops = o.loops;
  // Fast: return to the bus between bursts (slcan replies are read by receive()).
  pc.max_sends_per_poll = o.fast ? 32u : 0u;

  // A dry pass: what one pass would send, and the log's time span.
  can::CanLogReader scan(text.data(), text.size());
  can::CanLogRecord r;
  std::uint64_t first_us = 0, last_us = 0;
  bool any = false;
  while (scan.next(&r)) {
    if (!any) first_us = r.timestamp_us;
    any = true;
    last_us = r.timestamp_us;
  }
  NullBus null_bus;
  can::CanPlayerConfig dry_cfg = pc;
  dry_cfg.fast = true;
  dry_cfg.loops = 1;
  dry_cfg.max_sends_per_poll = 0;
  can::CanLogPlayer dry(null_bus, can::CanLogReader(text.data(), text.size()), dry_cfg);
  while (dry.poll(0)) {
  }
  const can::CanPlayerCounters& d = dry.counters();
  char what[256];
  std::snprintf(what, sizeof what,
                "%s: %u records (%u to send, %u error frames, %u of another interface / direction), %u rejected lines",
                o.file.c_str(), d.records, d.sent, d.skipped_error_frames, d.skipped, d.rejected_lines);
  if (d.sent == 0) {
    std::string why = what;
    if (d.rejected_lines != 0) {
      why += std::string(" (last: line ") + std::to_string(scan.last_rejected_line()) + ", " +
             can::can_log_error_name(scan.last_error()) + ")";
    }
    return fail("nothing_to_play", kExitNothingToPlay, why);
  }

  // ---- the bus
  hal::posix::MonotonicClock clock;
  hal::posix::PosixSerial serial;
  can::SlcanBus slcan(serial, clock);
  hal::posix::SocketCanBus socketcan;
  can::CanBus* bus = nullptr;
  std::string where;
  if (!o.slcan.empty()) {
    if (serial.open(o.slcan.c_str(), o.baud) != Status::kOk) {
      return fail("bus_open_failed", kExitBusOpenFailed,
                  "--slcan " + o.slcan + ": cannot open the serial port: " + strerror(serial.last_errno()));
    }
    can::SlcanConfig sc;
    sc.bitrate = o.bitrate;
    sc.data_bitrate = o.data_bitrate;
    const Status s = slcan.open(sc);
    if (s != Status::kOk) {
      return fail("bus_open_failed", kExitBusOpenFailed,
                  "--slcan " + o.slcan + ": slcan set-up: " + hal::status_name(s) +
                      (s == Status::kTimeout ? " (no adapter answering on this port)" : ""));
    }
    bus = &slcan;
    where = "slcan " + o.slcan;
  } else {
    const Status s = socketcan.open(o.socketcan.c_str());
    if (s != Status::kOk) {
      return fail("bus_open_failed", kExitBusOpenFailed,
                  "--socketcan " + o.socketcan + ": " + hal::status_name(s) + " (" + strerror(socketcan.last_errno()) +
                      (s == Status::kNotReady ? "; no AF_CAN in this kernel or no such interface" : "") + ")");
    }
    bus = &socketcan;
    where = "SocketCAN " + o.socketcan;
  }

  // ---- optional recording of the session (both directions, marked T / R)
  hal::posix::FileCanLogSink sink;
  std::unique_ptr<can::RecordingCanBus> recorder;
  if (!o.record.empty()) {
    const Status s = sink.open(o.record.c_str());
    if (s != Status::kOk) {
      return fail("record_failed", kExitRecordFailed,
                  "--record " + o.record + ": " + hal::status_name(s) + " (" + strerror(sink.last_errno()) + ")");
    }
    can::RecordingConfig rc;
    rc.interface = o.interface.empty() ? "can0" : o.interface.c_str();
    rc.epoch_offset_us = hal::posix::realtime_offset_us();
    rc.frame_timestamps = true;  // both back ends stamp received frames on MonotonicClock
    rc.mark_direction = true;
    recorder = std::make_unique<can::RecordingCanBus>(*bus, sink, clock, rc);
    bus = recorder.get();
  }

  if (!o.quiet) {
    std::fprintf(stderr, "can-play: %s, span %.6f s; playing on %s%s, %s", what,
                 static_cast<double>(last_us - first_us) * 1e-6, where.c_str(), bus->fd() ? " (FD)" : "",
                 o.fast ? "as fast as possible" : "");
    if (!o.fast) std::fprintf(stderr, "speed %g", o.speed);
    if (o.loops != 1) std::fprintf(stderr, ", %u loops", o.loops);
    std::fprintf(stderr, "\n");
  }

  struct sigaction sa {};
  sa.sa_handler = on_stop;
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);

  // ---- the replay: poll, then wait in receive() (which also reads the adapter's replies)
  can::CanLogPlayer player(*bus, can::CanLogReader(text.data(), text.size()), pc);
  std::uint64_t received = 0, receive_errors = 0;
  const std::uint64_t t0 = clock.now_us();
  auto wait_on_bus = [&](std::uint64_t wait_us) {
    can::CanFrame f;
    const Status s = bus->receive(&f, static_cast<std::uint32_t>(wait_us));
    if (s == Status::kOk) {
      ++received;
    } else if (s != Status::kTimeout) {
      ++receive_errors;
      sleep_us(wait_us);  // a broken receive path must not spin
    }
  };
  while (!g_stop.load() && player.poll(clock.now_us())) {
    const std::uint64_t now = clock.now_us();
    const std::uint64_t due = player.next_due_us();
    wait_on_bus(due > now ? std::min<std::uint64_t>(due - now, 200000u) : 0u);
  }
  const bool interrupted = !player.done();
  // What the adapter still says about the last frames (acks, errors), briefly.
  for (int i = 0; i < 50 && !g_stop.load(); ++i) {
    can::CanFrame f;
    const Status s = bus->receive(&f, 2000);
    if (s == Status::kOk) {
      ++received;
    } else {
      break;
    }
  }
  const double wall_s = static_cast<double>(clock.now_us() - t0) * 1e-6;
  if (slcan.is_open()) slcan.close();
  Status record_status = Status::kOk;
  if (recorder) record_status = sink.close();

  const can::CanPlayerCounters& c = player.counters();
  std::printf(
      "can-play: sent=%u skipped=%u skipped_error_frames=%u send_failures=%u last_send_status=%s max_lateness_us=%llu "
      "mean_lateness_us=%.1f rejected_lines=%u passes=%u received=%llu receive_errors=%llu wall_s=%.6f",
      c.sent, c.skipped, c.skipped_error_frames, c.send_failures, hal::status_name(c.last_send_status),
      static_cast<unsigned long long>(c.max_lateness_us),
      c.sent != 0 ? static_cast<double>(c.total_lateness_us) / c.sent : 0.0, c.rejected_lines, c.passes,
      static_cast<unsigned long long>(received), static_cast<unsigned long long>(receive_errors), wall_s);
  if (recorder) {
    std::printf(" logged=%u sink_failures=%u", recorder->frames_logged(), recorder->sink_failures());
  }
  std::printf("\n");
  std::fflush(stdout);

  if (interrupted) return fail("interrupted", kExitInterrupted, "stopped by a signal");
  if (record_status != Status::kOk || (recorder && recorder->sink_failures() != 0)) {
    return fail("record_failed", kExitRecordFailed, "--record " + o.record + ": writing failed (" +
                                                        strerror(sink.last_errno()) + ")");
  }
  if (c.send_failures != 0) {
    char msg[128];
    std::snprintf(msg, sizeof msg, "%u frames refused by the bus (last: %s)", c.send_failures,
                  hal::status_name(c.last_send_status));
    return fail("send_failed", kExitSendFailed, msg);
  }
  return 0;
}

}  // namespace

void add_can_play_command(CLI::App& app) {
  auto o = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand(
      "can-play",
      "Replay a can-utils log (candump -l) onto a CAN bus at the recorded timing, as canplayer does: an slcan "
      "adapter (--slcan PATH) or SocketCAN (--socketcan IFACE); prints one summary line (docs/can-bus.md)");
  cmd->add_option("file", o->file, "The log: one `(sec.usec) iface frame` line per frame")->required();
  CLI::Option* slcan = cmd->add_option("--slcan", o->slcan, "Serial port of an slcan adapter (or can-emu's pty)");
  CLI::Option* socketcan = cmd->add_option("--socketcan", o->socketcan, "SocketCAN interface (can0, vcan0)");
  slcan->excludes(socketcan);
  socketcan->excludes(slcan);
  CLI::Option* speed = cmd->add_option("--speed", o->speed, "Time scale: 2 plays twice as fast")
                           ->capture_default_str()
                           ->check([](const std::string& v) -> std::string {
                             return std::strtod(v.c_str(), nullptr) > 0.0 ? std::string() : "--speed must be > 0";
                           });
  CLI::Option* fast = cmd->add_flag("--fast", o->fast, "As fast as possible (no timing)");
  speed->excludes(fast);
  fast->excludes(speed);
  cmd->add_option("--interface", o->interface, "Only records of this interface (default: every record)");
  cmd->add_option("--direction", o->direction, "Only records marked T (sent) or R (received), candump -l -x")
      ->check(CLI::IsMember({"T", "R"}));
  cmd->add_option("--loop", o->loops, "Passes over the log (0 = until interrupted)")->capture_default_str();
  cmd->add_option("--baud", o->baud, "With --slcan: serial baud rate (USB adapters and ptys ignore it)")
      ->capture_default_str();
  cmd->add_option("--bitrate", o->bitrate, "With --slcan: nominal CAN bit rate (S0..S8)")->capture_default_str();
  cmd->add_option("--data-bitrate", o->data_bitrate,
                  "With --slcan: CAN FD data bit rate (Yn extension; 0 = classic CAN, FD frames are refused)")
      ->capture_default_str();
  cmd->add_option("--record", o->record, "Also record the session (sent T and received R frames) to FILE");
  cmd->add_flag("--quiet", o->quiet, "Only the summary line (and errors)");
  cmd->callback([o]() {
    if (o->slcan.empty() && o->socketcan.empty()) {
      std::exit(fail("no_bus", kExitUsage, "give --slcan PATH or --socketcan IFACE"));
    }
    const int rc = run(*o);
    if (rc != 0) std::exit(rc);
  });
}

}  // namespace sim
}  // namespace dc
