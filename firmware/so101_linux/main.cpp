// dreamchunk-so101: the SO-101 firmware for Linux boards (a Raspberry Pi, a Jetson, a
// PC with a USB-serial adapter). It opens the servo bus over the POSIX serial back end,
// imports the arm's LeRobot calibration, configures the six STS3215 servos and runs the
// DREAM-Chunk control tick (ControlLoop + So101Board over FeetechBus, an ExecutionCycle
// choosing among candidate chunks) for a fixed number of ticks at a fixed rate, paced by
// absolute deadlines. It prints one line per tick (bus cycle time, choice, counters)
// and a summary; every bus error is named.
//
// Stand-ins until the trained models of the policy issue exist (docs/feetech-bus.md):
// the world model is a seeded JEPA file written at start-up with the core's model
// writer (as tests/support/test_models.hpp does), and the candidate chunks come from a
// deterministic generator: N straight-line moves from the request's observation to
// random joint targets up to 1.2 rad away, far enough that the board must clamp some.
//
//   dreamchunk-so101 --port /dev/ttyACM0 --calibration so101.json [--ticks 300] [--rate-hz 30]
//   dreamchunk-so101 --port PTY --calibration FILE --measure 2000     (bus cycle figures)
//   --realtime: SCHED_FIFO priority 50 and mlockall, as on a real board (needs the right).
#include <errno.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include <algorithm>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/firmware/control_loop.hpp"
#include "dreamchunk/hal/feetech/feetech_bus.hpp"
#include "dreamchunk/hal/posix/posix_serial.hpp"
#include "dreamchunk/jepa_model.hpp"
#include "so101/lerobot_calibration.hpp"
#include "so101/so101_board.hpp"
#include "test_models.hpp"

namespace {

namespace fe = dc::hal::feetech;
namespace so101 = dc::boards::so101;
using dc::hal::Status;

using Caps = so101::Caps;
using Model = dc::JepaModel<Caps>;
using Cycle = dc::ExecutionCycle<Caps, Model>;

constexpr int kJ = so101::kServos;
constexpr int kMaxTicks = 200000;

enum ExitCode { kExitOk = 0, kExitUsage = 1, kExitCalibration = 2, kExitDeviceFault = 3, kExitBusLost = 4 };

struct Options {
  const char* port = nullptr;
  const char* calibration = nullptr;
  std::uint32_t baud = 1000000;
  int ticks = 300;
  double rate_hz = so101::kControlHz;
  int candidates = 10;
  int chunk = so101::kChunkLength;
  int horizon = 15;
  std::uint64_t seed = 1;
  int retries = 2;
  std::uint32_t margin_us = 3000;
  int measure = 0;
  bool quiet = false;
  bool configure = true;
  bool realtime = false;
};

void usage() {
  std::fprintf(stderr,
               "usage: dreamchunk-so101 --port PATH --calibration FILE [--baud B] [--ticks N] [--rate-hz R]\n"
               "       [--candidates N] [--chunk H] [--horizon S] [--seed S] [--retries K] [--timeout-margin-us U]\n"
               "       [--measure CYCLES] [--quiet] [--no-configure] [--realtime]\n");
}

bool parse_args(int argc, char** argv, Options* o) {
  for (int i = 1; i < argc; ++i) {
    const char* a = argv[i];
    auto value = [&]() -> const char* { return i + 1 < argc ? argv[++i] : nullptr; };
    const char* v = nullptr;
    if (std::strcmp(a, "--quiet") == 0) { o->quiet = true; continue; }
    if (std::strcmp(a, "--no-configure") == 0) { o->configure = false; continue; }
    if (std::strcmp(a, "--realtime") == 0) { o->realtime = true; continue; }
    if (std::strcmp(a, "--help") == 0) return false;
    if ((v = value()) == nullptr) return false;
    if (std::strcmp(a, "--port") == 0) o->port = v;
    else if (std::strcmp(a, "--calibration") == 0) o->calibration = v;
    else if (std::strcmp(a, "--baud") == 0) o->baud = static_cast<std::uint32_t>(std::strtoul(v, nullptr, 10));
    else if (std::strcmp(a, "--ticks") == 0) o->ticks = std::atoi(v);
    else if (std::strcmp(a, "--rate-hz") == 0) o->rate_hz = std::atof(v);
    else if (std::strcmp(a, "--candidates") == 0) o->candidates = std::atoi(v);
    else if (std::strcmp(a, "--chunk") == 0) o->chunk = std::atoi(v);
    else if (std::strcmp(a, "--horizon") == 0) o->horizon = std::atoi(v);
    else if (std::strcmp(a, "--seed") == 0) o->seed = std::strtoull(v, nullptr, 10);
    else if (std::strcmp(a, "--retries") == 0) o->retries = std::atoi(v);
    else if (std::strcmp(a, "--timeout-margin-us") == 0) o->margin_us = static_cast<std::uint32_t>(std::strtoul(v, nullptr, 10));
    else if (std::strcmp(a, "--measure") == 0) o->measure = std::atoi(v);
    else return false;
  }
  return o->port != nullptr && o->calibration != nullptr && o->ticks >= 1 && o->ticks <= kMaxTicks &&
         o->rate_hz > 0.0 && o->candidates >= 1 && o->candidates <= so101::kMaxCandidates && o->chunk >= 1 &&
         o->chunk <= so101::kChunkLength && o->horizon >= 1 && o->horizon <= o->chunk && o->retries >= 0 &&
         o->measure >= 0 && o->measure <= kMaxTicks && o->baud > 0;
}

// ServoBus decorator: the time each read and write takes (the bus part of a tick).
class TimedBus final : public dc::hal::ServoBus {
 public:
  TimedBus(fe::FeetechBus& bus, const dc::hal::Clock& clock) : bus_(bus), clock_(clock) {}
  Status read_positions(const std::uint8_t* ids, int n, std::uint16_t* counts) override {
    const std::uint64_t t0 = clock_.now_us();
    const Status s = bus_.read_positions(ids, n, counts);
    read_us = static_cast<std::uint32_t>(clock_.now_us() - t0);
    last_read = s;
    return s;
  }
  Status write_goal_positions(const std::uint8_t* ids, int n, const std::uint16_t* counts) override {
    const std::uint64_t t0 = clock_.now_us();
    const Status s = bus_.write_goal_positions(ids, n, counts);
    write_us = static_cast<std::uint32_t>(clock_.now_us() - t0);
    for (int i = 0; i < n; ++i) last_goal[i] = counts[i];
    return s;
  }
  std::uint32_t read_us = 0, write_us = 0;
  Status last_read = Status::kOk;
  std::uint16_t last_goal[kJ] = {};

 private:
  fe::FeetechBus& bus_;
  const dc::hal::Clock& clock_;
};

// Policy stand-in: N candidate chunks for a request (see the file comment).
class StandInChunks {
 public:
  void generate(const float* obs, int n, int h, std::uint32_t cycle, std::uint64_t seed, float* out) {
    dc::Pcg32 rng(seed * 1000003u + cycle);
    for (int c = 0; c < n; ++c) {
      float target[kJ];
      for (int j = 0; j < kJ; ++j) target[j] = obs[j] + 1.2f * (2.0f * rng.uniform() - 1.0f);
      for (int k = 0; k < h; ++k) {
        const float s = static_cast<float>(k + 1) / static_cast<float>(h);
        for (int j = 0; j < kJ; ++j) out[(c * h + k) * kJ + j] = obs[j] + s * (target[j] - obs[j]);
      }
    }
  }
};

class CycleSource final : public dc::firmware::ActionSource {
 public:
  CycleSource(Cycle& cycle, std::uint64_t seed) : cycle_(cycle), seed_(seed) {}
  bool act(const float* obs, int, float* action, int action_dim) override {
    cycle_.begin_tick(obs);
    if (cycle_.request_pending()) {
      const dc::CycleConfig& c = cycle_.config();
      chunks_.generate(cycle_.request().obs, c.candidates, c.chunk_length, cycle_.request().cycle, seed_, buf_);
      cycle_.submit(cycle_.request().cycle, buf_, c.candidates * c.chunk_length * kJ);
    }
    cycle_.end_tick();
    const float* a = cycle_.action();
    if (a == nullptr) return false;
    for (int i = 0; i < action_dim; ++i) action[i] = a[i];
    return true;
  }

 private:
  Cycle& cycle_;
  std::uint64_t seed_;
  StandInChunks chunks_;
  float buf_[so101::kMaxCandidates * so101::kChunkLength * kJ] = {};
};

// Static storage, as on a board.
alignas(16) std::uint8_t g_model_file[256 * 1024];
Model g_model;
Cycle g_cycle;
char g_calibration_text[16384];
std::uint32_t g_cycle_us[kMaxTicks];

void sleep_until_us(std::uint64_t t_us) {
  timespec ts{static_cast<time_t>(t_us / 1000000u), static_cast<long>(t_us % 1000000u) * 1000L};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

std::uint32_t percentile(std::uint32_t* v, int n, double p) {
  if (n == 0) return 0;
  std::sort(v, v + n);
  int k = static_cast<int>(std::ceil(p * n)) - 1;
  k = k < 0 ? 0 : (k >= n ? n - 1 : k);
  return v[k];
}

void print_bus_counters(const char* prefix, const fe::FeetechCounters& c) {
  std::printf("%s transactions=%u retries=%u failed=%u timeouts=%u bad_checksums=%u bad_lengths=%u "
              "garbage_bytes=%u bad_replies=%u device_faults=%u io_errors=%u late_bytes=%u tx_bytes=%" PRIu64 " rx_bytes=%" PRIu64,
              prefix, c.transactions, c.retries, c.failed, c.timeouts, c.bad_checksums, c.bad_lengths, c.garbage_bytes,
              c.bad_replies, c.device_faults, c.io_errors, c.late_bytes, c.tx_bytes, c.rx_bytes);
  for (int bit = 0; bit < 8; ++bit)
    if (c.fault_bits[bit] > 0) std::printf(" fault_%s=%u", fe::error_bit_name(bit), c.fault_bits[bit]);
}

// Names the faulted servos; true if any.
bool report_device_faults(const fe::FeetechBus& bus, const std::uint8_t* ids) {
  bool any = false;
  for (int i = 0; i < kJ; ++i) {
    const std::uint8_t e = bus.servo_error(ids[i]);
    if (e == 0) continue;
    char text[96];
    fe::describe_error_bits(e, text, sizeof text);
    std::printf("device_fault servo=%u error=0x%02x faults=%s\n", ids[i], e, text);
    any = true;
  }
  return any;
}

// After a failure: which servo is the problem, and what the bus sees from it.
void diagnose(fe::FeetechBus& bus, const so101::Calibration& cal) {
  for (int i = 0; i < kJ; ++i) {
    std::uint16_t v = 0;
    const Status s = bus.read_u16(cal.ids[i], fe::reg::kPresentPosition, &v);
    if (s == Status::kOk) continue;
    const char* hint = s == Status::kTimeout       ? "not answering (unplugged, wrong id or baud)"
                       : s == Status::kBadChecksum ? "corrupt replies (two servos with this id? noise?)"
                       : s == Status::kBadReply    ? "replies from another id or of the wrong size"
                       : s == Status::kDeviceFault ? "reports a fault"
                                                   : "";
    std::printf("diagnose servo=%u joint=%s status=%s %s\n", cal.ids[i], so101::kLerobotMotorNames[i],
                dc::hal::status_name(s), hint);
  }
}

int measure(fe::FeetechBus& bus, const dc::hal::Clock& clock, const so101::Calibration& cal, int cycles,
            std::uint32_t baud) {
  std::uint16_t pos[kJ] = {};
  if (bus.read_positions(cal.ids, kJ, pos) != Status::kOk) {
    std::printf("measure: first read failed: %s\n", dc::hal::status_name(bus.last_attempt_error()));
    return kExitBusLost;
  }
  const fe::FeetechCounters c0 = bus.counters();
  int failures = 0;
  for (int i = 0; i < cycles; ++i) {
    const std::uint64_t t0 = clock.now_us();
    const Status r = bus.read_positions(cal.ids, kJ, pos);
    std::uint16_t goal[kJ];
    for (int j = 0; j < kJ; ++j)  // hold where the arm is, inside the calibrated range
      goal[j] = std::min(std::max(pos[j], cal.joint[j].range_min), cal.joint[j].range_max);
    const Status w = bus.write_goal_positions(cal.ids, kJ, goal);
    g_cycle_us[i] = static_cast<std::uint32_t>(clock.now_us() - t0);
    failures += (r != Status::kOk) + (w != Status::kOk);
  }
  const fe::FeetechCounters& c1 = bus.counters();
  const double bytes = static_cast<double>((c1.tx_bytes - c0.tx_bytes) + (c1.rx_bytes - c0.rx_bytes)) / cycles;
  const std::uint32_t median = percentile(g_cycle_us, cycles, 0.5);
  const std::uint32_t p99 = percentile(g_cycle_us, cycles, 0.99);  // sorted: [0] is the minimum
  // The SPEC's minimum: sync read request + 6 replies + sync write = 88 bytes.
  const double min_wire = static_cast<double>(fe::wire_time_us(
      fe::sync_read_size(kJ) + kJ * fe::status_size(2) + fe::sync_write_size(2, kJ), baud));
  std::printf("measure cycles=%d bytes_per_cycle=%.1f cycle_us_median=%u cycle_us_p99=%u cycle_us_min=%u "
              "wire_us=%.0f ratio_median=%.2f ratio_p99=%.2f failures=%d\n",
              cycles, bytes, median, p99, g_cycle_us[0], min_wire, median / min_wire, p99 / min_wire, failures);
  print_bus_counters("bus", c1);
  std::printf("\n");
  return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  if (!parse_args(argc, argv, &o)) {
    usage();
    return kExitUsage;
  }
  if (o.realtime) {
    // What a Linux board runs the tick with: a real-time priority above everything that
    // is not a kernel thread, and no page faults on the hot path.
    sched_param sp{};
    sp.sched_priority = 50;
    const bool fifo = sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
    const bool locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
    std::printf("realtime SCHED_FIFO=%s mlockall=%s\n", fifo ? "ok" : std::strerror(errno), locked ? "ok" : "failed");
  }
  // ---- calibration
  std::FILE* f = std::fopen(o.calibration, "rb");
  if (f == nullptr) {
    std::printf("calibration: cannot read %s\n", o.calibration);
    return kExitCalibration;
  }
  const std::size_t text_size = std::fread(g_calibration_text, 1, sizeof g_calibration_text, f);
  std::fclose(f);
  so101::LerobotCalibration lerobot;
  const so101::CalibrationError ce = so101::parse_lerobot_calibration(g_calibration_text, text_size, &lerobot);
  if (ce != so101::CalibrationError::kOk) {
    std::printf("calibration: %s: %s\n", o.calibration, so101::calibration_error_name(ce));
    return kExitCalibration;
  }
  const so101::Calibration cal = so101::to_board_calibration(lerobot);

  // ---- bus
  dc::hal::posix::PosixSerial serial;
  dc::hal::posix::MonotonicClock clock;
  if (serial.open(o.port, o.baud) != Status::kOk) {
    std::printf("serial: cannot open %s at %u baud: %s\n", o.port, o.baud, std::strerror(serial.last_errno()));
    return kExitUsage;
  }
  fe::FeetechBusConfig bus_config;
  bus_config.max_retries = o.retries;
  bus_config.timeout_margin_us = o.margin_us;
  // Until configure() sets register 7 to 0 the servos may answer after their factory
  // return delay (500 us).
  bus_config.return_delay_us = o.configure ? 500 : 0;
  fe::FeetechBus bus(serial, clock, bus_config);
  std::printf("serial %s baud=%u low_latency=%d\n", o.port, o.baud, serial.low_latency() ? 1 : 0);

  for (int i = 0; i < kJ; ++i) {
    std::uint16_t model = 0;
    const Status s = bus.read_model_number(cal.ids[i], &model);
    if (s != Status::kOk && s != Status::kDeviceFault) {
      std::printf("servo %u (%s): no answer: %s\n", cal.ids[i], so101::kLerobotMotorNames[i],
                  dc::hal::status_name(s));
      return kExitBusLost;
    }
    if (model != fe::kSts3215ModelNumber) std::printf("servo %u: model %u, not an STS3215 (777)\n", cal.ids[i], model);
  }
  if (o.configure) {
    for (int i = 0; i < kJ; ++i) {
      fe::ServoSettings s;
      s.min_angle_limit = static_cast<std::uint16_t>(lerobot.motor[i].range_min);
      s.max_angle_limit = static_cast<std::uint16_t>(lerobot.motor[i].range_max);
      s.set_homing_offset = true;
      s.homing_offset = static_cast<std::int16_t>(lerobot.motor[i].homing_offset);
      const Status st = bus.configure(cal.ids[i], s);
      if (st != Status::kOk) {
        std::printf("servo %u: configure failed: %s\n", cal.ids[i], dc::hal::status_name(st));
        report_device_faults(bus, cal.ids);
        diagnose(bus, cal);
        return st == Status::kDeviceFault ? kExitDeviceFault : kExitBusLost;
      }
    }
    bus_config.return_delay_us = 0;
    bus.set_config(bus_config);
    std::printf("configured %d servos: return delay 0, P/I/D 16/0/32, acceleration 254, limits and homing "
                "offsets from %s\n", kJ, o.calibration);
  }
  // The goal register must hold the present position before the torque comes on.
  std::uint16_t start[kJ] = {};
  std::uint16_t hold[kJ] = {};
  Status rs = bus.read_positions(cal.ids, kJ, start);
  for (int i = 0; i < kJ && rs == Status::kOk; ++i) {
    // Never a goal outside the calibrated range, not even this first one.
    const so101::JointCalibration& j = cal.joint[i];
    hold[i] = std::min(std::max(start[i], j.range_min), j.range_max);
    if (hold[i] != start[i])
      std::printf("servo %u starts outside its calibrated range: present %u, range [%u, %u]; goal %u\n", cal.ids[i],
                  start[i], j.range_min, j.range_max, hold[i]);
  }
  if (rs != Status::kOk ||
      bus.write_goal_positions(cal.ids, kJ, hold) != Status::kOk ||
      bus.torque_enable(cal.ids, kJ, true) != Status::kOk) {
    std::printf("torque enable failed: %s\n", dc::hal::status_name(bus.last_attempt_error()));
    report_device_faults(bus, cal.ids);
    diagnose(bus, cal);
    return kExitBusLost;
  }
  if (o.measure > 0) return measure(bus, clock, cal, o.measure, o.baud);

  // ---- runtime: seeded stand-in world model, execution cycle, board, control loop
  const dc::ModelDims dims = dc::test::jepa_dims(kJ, kJ, 64, 32, 32, 32, 32, 64);
  const std::size_t model_size =
      dc::test::make_seeded_model(dc::ModelKind::kJepa, dims, o.seed, g_model_file, sizeof g_model_file);
  dc::ModelView view;
  dc::Error e = model_size > 0 ? dc::parse_model(dc::ByteSpan{g_model_file, model_size}, &view)
                               : dc::Error::kBadConfig;
  if (e == dc::Error::kOk) e = g_model.bind(view);
  dc::CycleConfig cc;
  cc.candidates = o.candidates;
  cc.chunk_length = o.chunk;
  cc.execution_horizon = o.horizon;
  cc.inference_delay = 1;
  cc.seed = o.seed;
  if (e == dc::Error::kOk) e = g_cycle.configure(cc, &g_model);
  if (e != dc::Error::kOk) {
    std::printf("runtime: %s\n", dc::error_name(e));
    return kExitUsage;
  }
  TimedBus timed(bus, clock);
  so101::So101Board board(timed, nullptr, cal);
  CycleSource source(g_cycle, o.seed);
  dc::firmware::ControlLoop<so101::So101Board, so101::kMaxObservation, kJ> loop(board, source, kJ);

  float q_min[kJ], q_max[kJ];
  for (int j = 0; j < kJ; ++j) q_min[j] = q_max[j] = so101::So101Board::counts_to_rad(cal.joint[j], start[j]);
  const std::uint64_t period_us = static_cast<std::uint64_t>(1e6 / o.rate_hz);
  std::uint64_t deadline = clock.now_us();
  int lost_in_a_row = 0, overruns = 0, exit_code = kExitOk;
  int ticks_run = 0;
  for (int t = 0; t < o.ticks; ++t) {
    const Status s = loop.tick();
    ++ticks_run;
    g_cycle_us[t] = timed.read_us + timed.write_us;
    const float* q = loop.observation();
    if (timed.last_read == Status::kOk)
      for (int j = 0; j < kJ; ++j) {
        q_min[j] = std::min(q_min[j], q[j]);
        q_max[j] = std::max(q_max[j], q[j]);
      }
    const fe::FeetechCounters& c = bus.counters();
    if (!o.quiet)
      std::printf("tick %d bus_us=%u read_us=%u write_us=%u status=%s chosen=%d dist=%.4f retries=%u timeouts=%u "
                  "bad_checksums=%u q0=%.4f goal0=%u\n",
                  t, timed.read_us + timed.write_us, timed.read_us, timed.write_us, dc::hal::status_name(s),
                  g_cycle.telemetry().chosen, static_cast<double>(g_cycle.telemetry().nearest_distance), c.retries,
                  c.timeouts, c.bad_checksums, static_cast<double>(q[0]), timed.last_goal[0]);
    if (s == Status::kDeviceFault) {
      // A servo reports a fault (an overload latches until a power cycle): stop here.
      report_device_faults(bus, cal.ids);
      bus.torque_enable(cal.ids, kJ, false);
      exit_code = kExitDeviceFault;
      break;
    }
    lost_in_a_row = timed.last_read == Status::kOk ? 0 : lost_in_a_row + 1;
    if (lost_in_a_row >= 10) {
      std::printf("bus_lost after %d failed reads in a row: %s\n", lost_in_a_row,
                  dc::hal::status_name(timed.last_read));
      diagnose(bus, cal);
      exit_code = kExitBusLost;
      break;
    }
    deadline += period_us;
    const std::uint64_t now = clock.now_us();
    if (now > deadline) {
      ++overruns;
      deadline = now;  // do not try to catch up: the next tick is one period from now
    } else {
      sleep_until_us(deadline);
    }
  }

  float motion = 0.0f;
  for (int j = 0; j < kJ; ++j) motion = std::max(motion, q_max[j] - q_min[j]);
  const dc::firmware::LoopCounters& lc = loop.counters();
  const so101::BoardCounters& bc = board.counters();
  const dc::CycleCounters& cyc = g_cycle.counters();
  std::printf("summary ticks=%d acted=%u hold=%u observe_errors=%u command_errors=%u clamped_commands=%u "
              "non_finite=%u switches=%u swaps=%u motion_rad=%.4f overruns=%d bus_us_median=%u bus_us_p99=%u ",
              ticks_run, lc.ticks - lc.hold_ticks, lc.hold_ticks, lc.observe_errors, lc.command_errors,
              bc.clamped_commands, lc.non_finite_actions + bc.non_finite_commands, cyc.switches, cyc.swaps,
              static_cast<double>(motion), overruns, percentile(g_cycle_us, ticks_run, 0.5),
              percentile(g_cycle_us, ticks_run, 0.99));
  print_bus_counters("", bus.counters());
  std::printf(" last_attempt_error=%s\n", dc::hal::status_name(bus.last_attempt_error()));
  if (exit_code == kExitOk) bus.torque_enable(cal.ids, kJ, false);
  return exit_code;
}
