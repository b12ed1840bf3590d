// dreamchunk-so101: the SO-101 firmware for Linux boards (a Raspberry Pi, a Jetson, a PC
// with a USB-serial adapter). It opens the servo bus over the POSIX serial back end,
// imports the arm's LeRobot calibration, configures the six STS3215 servos and runs
// DREAM-Chunk (docs/deployment.md):
//
//   bus (FeetechBus) + object sensor -> So101Board -> observation
//   ExecutionCycle<Caps, world model from --wm>  (encode, dream rollout, latent matcher)
//   batch requests -> PolicyChannel (lock-free mailboxes) -> policy thread -> PolicyLink:
//       --policy FILE            the flow policy on the board
//       --policy-server ws://..  an openpi WebSocket policy server
//       --link udp:HOST:PORT     the compact authenticated chunk link
//       --stand-in               bus bring-up only: straight-line chunks, seeded JEPA
//   action -> So101Board (calibrated range) -> sync write of goal positions
//
// Ticks are paced by absolute deadlines (--rate-hz), or by the emulator in --lockstep
// (hardware in the loop: the simulator owns time, policy latency included). One line per
// tick (bus cycle time, choice, counters) unless --quiet, and a summary; every bus and
// policy error is named. The supervisor (firmware/supervisor.hpp, docs/supervisor.md)
// decides what the arm does when the bus, a servo, the policy link or a batch fails: one
// line per transition (`supervisor run -> safe_hold cause=policy_link_lost tick=123`); after
// --fault-exit-s seconds in its fault state the firmware exits (3 device fault, 4 bus lost). `dreamchunk-so101 --help` documents the real-arm command line.
#include <errno.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include <pthread.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <thread>

#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/firmware/control_loop.hpp"
#include "dreamchunk/firmware/world_model_kind.hpp"
#include "dreamchunk/firmware/linux/cycle_options.hpp"
#include "dreamchunk/firmware/linux/policy_sources.hpp"
#include "dreamchunk/firmware/linux/policy_thread.hpp"
#include "dreamchunk/firmware/linux/rt_runner.hpp"
#include "dreamchunk/firmware/onboard_policy.hpp"
#include "dreamchunk/firmware/policy_service.hpp"
#include "dreamchunk/firmware/supervisor.hpp"
#include "dreamchunk/hal/feetech/feetech_bus.hpp"
#include "dreamchunk/hal/link/chunk_link.hpp"
#include "dreamchunk/hal/posix/posix_serial.hpp"
#include "dreamchunk/hal/posix/udp_object_sensor.hpp"
#include "dreamchunk/hal/posix/udp_socket.hpp"
#if DC_HAVE_OPENPI
#include "dreamchunk/hal/openpi/openpi_client.hpp"
#endif
#include "dreamchunk/jepa_model.hpp"
#include "dreamchunk/quant/jepa_int8_model.hpp"
#include "dreamchunk/quant/rssm_int8_model.hpp"
#include "dreamchunk/rssm_model.hpp"
#include "so101/lerobot_calibration.hpp"
#include "so101/so101_board.hpp"
#include "test_models.hpp"

namespace {

namespace fe = dc::hal::feetech;
namespace so101 = dc::boards::so101;
namespace lfw = dc::firmware::linux_fw;
using dc::hal::Status;

using Caps = so101::Caps;
using Channel = dc::firmware::PolicyChannel<Caps>;
namespace sensor_wire = dc::hal::posix::sensor_wire;

constexpr int kJ = so101::kServos;
constexpr int kMaxTicks = 2000000;

enum ExitCode {
  kExitOk = 0,
  kExitUsage = 1,
  kExitCalibration = 2,
  kExitDeviceFault = 3,
  kExitBusLost = 4,
  kExitModel = 5,
  kExitPolicy = 6
};

using lfw::Method;

struct Options : dc::firmware::linux_fw::PolicySourceOptions {
  const char* port = nullptr;
  const char* calibration = nullptr;
  std::uint32_t baud = 1000000;
  int ticks = 300;  // 0: until the object sensor reports that the bench's episodes are done
  double rate_hz = so101::kControlHz;
  bool lockstep = false;
  bool safety_filter = false;  // --safety-filter: the board's motion limits between action and bus
  bool simulated_latency = false;
  int candidates = 10;
  int chunk = so101::kChunkLength;
  int horizon = so101::kExecutionHorizon;
  int delay = 1;
  Method method = Method::kDreamChunk;
  const char* wm = nullptr;
  const char* object_sensor = nullptr;
  int retries = 2;
  std::uint32_t margin_us = 3000;
  int measure = 0;
  bool quiet = false;
  bool configure = true;
  bool realtime = false;
  double fault_exit_s = 1.0;  // --fault-exit-s: seconds in the supervisor's fault before exiting (0: never)
};

void usage(std::FILE* out) {
  std::fprintf(out,
      "dreamchunk-so101: DREAM-Chunk on an SO-101 arm (6 x Feetech STS3215) from a Linux board.\n"
      "\n"
      "usage: dreamchunk-so101 --port PATH --calibration FILE --wm FILE POLICY-SOURCE [options]\n"
      "\n"
      "A real arm (LeRobot's calibration file, the shipped models, the policy on the board):\n"
      "  dreamchunk-so101 --port /dev/ttyACM0 \\\n"
      "      --calibration ~/.cache/huggingface/lerobot/calibration/robots/so101_follower/<id>.json \\\n"
      "      --wm models/so101_pick_insert/lewm.int8.dcm --policy models/so101_pick_insert/policy.dcm \\\n"
      "      --object-sensor udp:127.0.0.1:9870 --candidates 10 --realtime\n"
      "  (the object sensor is the tracker's UDP feed of the task's object features, docs/hil.md)\n"
      "\n"
      "Bus:\n"
      "  --port PATH              serial port of the servo bus (a USB-serial adapter, or servo-emu's pty)\n"
      "  --calibration FILE       LeRobot calibration JSON (ids, homing offsets, ranges): goals never leave its ranges\n"
      "  --baud B                 bus baud rate (default 1000000)\n"
      "  --retries K              retries of a failed bus transaction (default 2)\n"
      "  --timeout-margin-us U    reply timeout beyond the wire time (default 3000)\n"
      "  --no-configure           do not write the servos' settings (return delay, gains, limits, homing offsets)\n"
      "World model (float or integer, any kind `dreamchunk info` names a world model):\n"
      "  --wm FILE                JEPA / RSSM float (kinds 1, 2) or int8 (kinds 4, 5, dreamchunk quantize)\n");
  dc::firmware::linux_fw::print_policy_source_usage(out);
  std::fprintf(out,
      "Observation:\n"
      "  --object-sensor udp:HOST:PORT  object features from a tracker or from servo-emu --task (docs/hil.md);\n"
      "                           without it the observation is the six joints\n"
      "DREAM-Chunk:\n"
      "  --method M               dreamchunk (default), naive (N = 1 open loop), random-switch\n"
      "  --candidates N           N (default 10, at most 20)\n"
      "  --horizon S              execution horizon s (default 30)\n"
      "  --delay D                inference delay d in ticks (default 1)\n"
      "  --chunk H                chunk length of remote sources (default 30; --policy takes the file's)\n"
      "  --seed S                 on-board policy / Random Switch seed\n"
      "Safety:\n"
      "  --safety-filter          every goal within the calibrated range, the servo's speed (4.71 rad/s) and profile\n"
      "                           acceleration (39 rad/s^2) as a sequence, whatever the policy sends (off by default for\n"
      "                           now; dreamchunk eval --safety-filter runs the same filter)\n"
      "  --fault-exit-s S         exit after S seconds (ticks at --rate-hz) in the supervisor's fault state: a servo\n"
      "                           silent for 1/3 s (exit 4), a servo error bit (latched, torque off; exit 3); default 1,\n"
      "                           0 = wait for the cause to clear (docs/supervisor.md)\n"
      "Time:\n"
      "  --ticks N                ticks to run (default 300; 0 = until the object sensor reports the episodes done)\n"
      "  --rate-hz R              tick rate, absolute deadlines (default 30); in --lockstep the simulated rate\n"
      "  --lockstep               no pacing: the emulator owns time; a tick that needs the outstanding batch waits\n"
      "                           for it before it starts (the tick itself never waits): the batch is used from\n"
      "                           phase d, as `dreamchunk eval` hands it over\n"
      "  --simulated-latency      with --lockstep: a batch is handed over max(d, ceil(round trip / period)) ticks\n"
      "                           after its request, the policy's wall-clock latency as simulated time (remote\n"
      "                           inference studies: scripts/bench_remote.sh)\n"
      "  --realtime               SCHED_FIFO priority 50, mlockall, the stack pre-faulted (each refusal named)\n"
      "Other:\n"
      "  --measure CYCLES         bus read + write cycle figures instead of running\n"
      "  --quiet                  no per-tick lines\n"
      "Exit: 0 ok, 1 usage, 2 calibration, 3 device fault, 4 bus lost (at bring-up, or --fault-exit-s in the\n"
      "supervisor's fault), 5 model, 6 policy source.\n");
}

// Returns 0 to run, 1 for --help, -1 for a usage error (with a message).
int parse_args(int argc, char** argv, Options* o) {
  for (int i = 1; i < argc; ++i) {
    const char* a = argv[i];
    auto value = [&]() -> const char* { return i + 1 < argc ? argv[++i] : nullptr; };
    const char* v = nullptr;
    if (std::strcmp(a, "--help") == 0 || std::strcmp(a, "-h") == 0) return 1;
    if (std::strcmp(a, "--quiet") == 0) { o->quiet = true; continue; }
    if (std::strcmp(a, "--no-configure") == 0) { o->configure = false; continue; }
    if (std::strcmp(a, "--realtime") == 0) { o->realtime = true; continue; }
    if (std::strcmp(a, "--lockstep") == 0) { o->lockstep = true; continue; }
    if (std::strcmp(a, "--safety-filter") == 0) { o->safety_filter = true; continue; }
    if (std::strcmp(a, "--simulated-latency") == 0) { o->simulated_latency = true; continue; }
    if (std::strcmp(a, "--stand-in") == 0) { o->stand_in = true; continue; }
    if ((v = value()) == nullptr) {
      std::fprintf(stderr, "%s needs a value\n", a);
      return -1;
    }
    if (std::strcmp(a, "--port") == 0) o->port = v;
    else if (std::strcmp(a, "--calibration") == 0) o->calibration = v;
    else if (std::strcmp(a, "--baud") == 0) o->baud = static_cast<std::uint32_t>(std::strtoul(v, nullptr, 10));
    else if (std::strcmp(a, "--ticks") == 0) o->ticks = std::atoi(v);
    else if (std::strcmp(a, "--rate-hz") == 0) o->rate_hz = std::atof(v);
    else if (std::strcmp(a, "--candidates") == 0) o->candidates = std::atoi(v);
    else if (std::strcmp(a, "--chunk") == 0) o->chunk = std::atoi(v);
    else if (std::strcmp(a, "--horizon") == 0) o->horizon = std::atoi(v);
    else if (std::strcmp(a, "--delay") == 0) o->delay = std::atoi(v);
    else if (std::strcmp(a, "--method") == 0) { if (!lfw::parse_method(v, &o->method)) { std::fprintf(stderr, "unknown method %s\n", v); return -1; } }
    else if (std::strcmp(a, "--wm") == 0) o->wm = v;
    else if (std::strcmp(a, "--object-sensor") == 0) o->object_sensor = v;
    else if (dc::firmware::linux_fw::parse_policy_source_option(a, v, o)) {}
    else if (std::strcmp(a, "--retries") == 0) o->retries = std::atoi(v);
    else if (std::strcmp(a, "--timeout-margin-us") == 0) o->margin_us = static_cast<std::uint32_t>(std::strtoul(v, nullptr, 10));
    else if (std::strcmp(a, "--measure") == 0) o->measure = std::atoi(v);
    else if (std::strcmp(a, "--fault-exit-s") == 0) o->fault_exit_s = std::atof(v);
    else {
      std::fprintf(stderr, "unknown option %s\n", a);
      return -1;
    }
  }
  const int sources = o->sources();
  const char* why = o->port == nullptr || o->calibration == nullptr ? "--port and --calibration are required"
                    : o->measure == 0 && sources != 1 ? "exactly one policy source: --policy, --policy-server, --link or --stand-in"
                    : o->measure == 0 && o->wm == nullptr && !o->stand_in ? "--wm FILE is required (a world model)"
                    : o->ticks < 0 || o->ticks > kMaxTicks ? "--ticks out of range"
                    : !(o->rate_hz > 0.0) ? "--rate-hz must be positive"
                    : o->candidates < 1 || o->candidates > so101::kMaxCandidates ? "--candidates out of range (1..20)"
                    : o->chunk < 1 || o->chunk > so101::kChunkLength ? "--chunk out of range (1..30)"
                    : o->horizon < 1 || o->horizon > o->chunk ? "--horizon out of range (1..chunk)"
                    : o->delay < 0 || o->delay >= o->horizon ? "--delay out of range (0..horizon-1)"
                    : o->retries < 0 || o->measure < 0 || o->measure > kMaxTicks || o->baud == 0 ? "bad bus option"
                    : o->connections < 1 || o->connections > 16 ? "--connections out of range (1..16)"
                    : o->simulated_latency && !o->lockstep ? "--simulated-latency needs --lockstep"
                    : !(o->fault_exit_s >= 0.0 && o->fault_exit_s <= 86400.0) ? "--fault-exit-s out of range (0..86400)"
                    : nullptr;
  if (why != nullptr) {
    std::fprintf(stderr, "dreamchunk-so101: %s (--help)\n", why);
    return -1;
  }
  return 0;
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
  Status read_goal_positions(const std::uint8_t* ids, int n, std::uint16_t* counts) override {
    return bus_.read_goal_positions(ids, n, counts);
  }
  std::uint32_t read_us = 0, write_us = 0;
  Status last_read = Status::kOk;
  std::uint16_t last_goal[kJ] = {};

 private:
  fe::FeetechBus& bus_;
  const dc::hal::Clock& clock_;
};

// Static storage, as on a board: model files, the calibration text, the tick figures.
alignas(64) std::uint8_t g_wm_file[4 << 20];
char g_calibration_text[16384];
std::uint32_t g_cycle_us[kMaxTicks];
dc::firmware::linux_fw::PeriodicTimer g_timer;  // the real-time pacing (static: its histograms are 160 KB)
Channel g_channel;
// The policy sources (--policy, --policy-server, --link, --stand-in), shared with dreamchunk-arm7.
dc::firmware::linux_fw::PolicySources<Caps> g_sources;
using dc::firmware::linux_fw::load_file;
using dc::firmware::linux_fw::percentile;
using dc::firmware::linux_fw::sleep_until_us;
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

// The board as the control loop sees it: observe()'s status is the bus read's (the joints'),
// not the object sensor's, because the supervisor takes it as the joints' evidence (a late
// tracker frame is no joint timeout).
struct JointStatusBoard {
  so101::So101Board& board;
  const TimedBus& bus;
  int observation_dim() const { return board.observation_dim(); }
  Status observe(float* obs) {
    board.observe(obs);
    return bus.last_read;
  }
  Status command(const float* q) { return board.command(q); }
};

using Sensor = dc::firmware::linux_fw::Sensor;
using dc::firmware::linux_fw::all_episodes_done;
using dc::firmware::linux_fw::print_policy_counters;
using dc::firmware::linux_fw::print_supervisor_counters;

// Everything the run needs besides the world model, set up once in main().
struct Rig {
  const Options* o = nullptr;
  fe::FeetechBus* bus = nullptr;
  const dc::hal::Clock* clock = nullptr;
  const so101::Calibration* cal = nullptr;
  Sensor* sensor = nullptr;  // null: the observation is the six joints
  dc::hal::PolicyLink* link = nullptr;
  int chunk = so101::kChunkLength;          // H of the policy source
  const std::uint16_t* start = nullptr;     // positions at start-up (counts)
};

template <class Model>
int run(const Rig& rig, const dc::ModelView& wm_view) {
  static Model model;  // static storage, as on a board: one instance per model kind
  static dc::ExecutionCycle<Caps, Model> cycle;
  const Options& o = *rig.o;
  fe::FeetechBus& bus = *rig.bus;
  const dc::hal::Clock& clock = *rig.clock;
  const so101::Calibration& cal = *rig.cal;

  dc::Error e = model.bind(wm_view);
  if (e != dc::Error::kOk) {
    std::printf("world model: %s\n", dc::error_name(e));
    return kExitModel;
  }
  TimedBus timed(bus, clock);
  so101::So101Board board(timed, rig.sensor, cal);
  if (model.obs_dim() != board.observation_dim() || model.action_dim() != kJ) {
    std::printf("world model: observation %d / action %d, the board gives %d (6 joints + %d object features) / %d "
                "(bad_dimensions)\n",
                model.obs_dim(), model.action_dim(), board.observation_dim(), board.feature_count(), kJ);
    return kExitModel;
  }
  const dc::CycleConfig cc = lfw::cycle_config(o.method, o.candidates, rig.chunk, o.horizon, o.delay, o.seed);
  dc::firmware::CycleActionSource<Caps, dc::ExecutionCycle<Caps, Model>> source(cycle, g_channel, clock);
  e = source.restart(cc, &model);
  if (e != dc::Error::kOk) {
    std::printf("execution cycle: %s (N %d, H %d, s %d, d %d)\n", dc::error_name(e), cc.candidates, cc.chunk_length,
                cc.execution_horizon, cc.inference_delay);
    return kExitUsage;
  }
  const std::uint64_t period_us = static_cast<std::uint64_t>(1e6 / o.rate_hz);
  if (o.lockstep && o.simulated_latency) source.set_lockstep_period_us(static_cast<std::uint32_t>(period_us));
  dc::firmware::linux_fw::EpisodeGate<Caps, Model> gate(source, &model, cc, rig.sensor);
  JointStatusBoard joint_board{board, timed};
  dc::firmware::ControlLoop<JointStatusBoard, so101::kMaxObservation, kJ> loop(joint_board, gate, kJ);
  // The supervisor (docs/supervisor.md): the SO-101's thresholds at the tick rate.
  namespace fw = dc::firmware;
  fw::Supervisor supervisor;
  supervisor.configure(fw::so101_supervisor_config(static_cast<float>(o.rate_hz)));
  // Each transition as one line; a fault's diagnosis and action; the task restarted from
  // the arm's pose when run resumes (the cycle's plan predates the hold).
  struct Listener final : fw::SupervisorListener {
    fe::FeetechBus* bus;
    const so101::Calibration* cal;
    using Gate = decltype(gate);
    Gate* episodes;
    so101::So101Board* arm;
    decltype(loop)* control;
    bool ran = false, torque_off = false;
    void supervisor_changed(const fw::Supervisor& s) override {
      for (int i = 0; i < s.transitions(); ++i) {
        const fw::SupervisorTransition& t = s.transition(i);
        std::printf("supervisor %s -> %s cause=%s tick=%u\n", fw::supervisor_state_name(t.from),
                    fw::supervisor_state_name(t.to), fw::fault_cause_name(t.cause), t.tick);
        if (t.to == fw::SupervisorState::kFault) {
          if (t.cause == fw::FaultCause::kDeviceError) report_device_faults(*bus, cal->ids);
          if (t.cause == fw::FaultCause::kJointTimeout) diagnose(*bus, *cal);
        }
        if (t.to == fw::SupervisorState::kHoming && torque_off) {
          torque_off = bus->torque_enable(cal->ids, kJ, true) != Status::kOk;
        }
        if (t.to == fw::SupervisorState::kHoming && t.from == fw::SupervisorState::kFault) {
          // Back from a fault: the filter restarts at the goals the servos hold, read back,
          // so that a servo that missed writes while it did not answer gets no goal step.
          float held[kJ];
          if (arm->read_goals(held) == Status::kOk) control->resume_at(held);
        }
        if (t.to == fw::SupervisorState::kRun) {
          if (ran) {
            episodes->set_paused(true);  // a pause of no ticks: the cycle restarts at its next act
            episodes->set_paused(false);
          }
          ran = true;
        }
      }
      if (s.fault_action() == fw::FaultAction::kTorqueOff && !torque_off) {
        bus->torque_enable(cal->ids, kJ, false);
        torque_off = true;
        std::printf("supervisor torque_off cause=%s\n", fw::fault_cause_name(s.cause()));
      }
      std::fflush(stdout);
    }
  } listener;
  listener.bus = &bus;
  listener.cal = &cal;
  listener.episodes = &gate;
  listener.arm = &board;
  listener.control = &loop;
  loop.set_supervisor(&supervisor, &listener);
  fw::PolicyLinkWatch link_watch(static_cast<std::uint32_t>(0.5 * o.rate_hz + 0.5));
  const std::uint32_t fault_exit_ticks = static_cast<std::uint32_t>(o.fault_exit_s * o.rate_hz + 0.5);
  if (o.safety_filter) {
    // The calibrated range, the servo's speed and profile acceleration at the tick rate
    // (So101Board::safety_config; core/include/dreamchunk/safety_filter.hpp).
    if (loop.enable_safety(board.safety_config(static_cast<float>(1.0 / o.rate_hz))) != dc::Error::kOk) {
      std::printf("safety filter: the calibration gives no usable limits (bad_config)\n");
      return kExitUsage;
    }
    gate.set_listener(&loop);
    // The servos hold their last goal through a hold or a fault: the filter continues from
    // it when the task resumes (not from the measurement: no goal step, docs/faults.md).
    loop.set_resume_from_command(true);
  }
  std::printf("runtime wm=%s obs=%d latent=%d policy=%s N=%d H=%d s=%d d=%d method=%s pacing=%s\n",
              o.wm ? o.wm : "stand-in", model.obs_dim(), model.latent_dim(), rig.link->name(), cc.candidates,
              cc.chunk_length, cc.execution_horizon, cc.inference_delay,
              lfw::method_name(o.method),
              o.lockstep ? "lockstep" : "deadline");
  std::fflush(stdout);

  // The policy thread: all policy I/O and inference runs here, outside the tick, at
  // normal priority even when the tick runs at SCHED_FIFO.
  g_channel.set_prompt(o.prompt);
  const std::uint32_t deadline_us = o.policy_timeout_ms * 1000u;
  dc::firmware::linux_fw::PolicyThread<Caps> worker(g_channel, *rig.link, deadline_us, clock);

  float q_min[kJ], q_max[kJ];
  for (int j = 0; j < kJ; ++j) q_min[j] = q_max[j] = so101::So101Board::counts_to_rad(cal.joint[j], rig.start[j]);
  // Real time: absolute deadlines on CLOCK_MONOTONIC; an overrun skips the periods it
  // took and counts them (firmware/linux/rt_runner.hpp). Lockstep: the emulator's clock.
  if (!o.lockstep) g_timer.start(period_us * 1000u);
  int overruns = 0, exit_code = kExitOk, ticks_run = 0;
  bool overran = false;  // the last tick missed its deadline (the supervisor's tick_overrun)
  std::uint32_t lockstep_waits = 0, lockstep_timeouts = 0, hold_writes = 0, hold_locks = 0, resets_seen = 0;
  const int max_ticks = o.ticks > 0 ? o.ticks : kMaxTicks;
  for (int t = 0; t < max_ticks; ++t) {
    if (o.ticks == 0 && rig.sensor != nullptr && all_episodes_done(*rig.sensor)) break;
    // The simulator owns time: the batch due at this phase is waited for before the tick
    // starts (bounded), as `dreamchunk eval` hands it over d ticks after its request.
    if (o.lockstep) dc::firmware::linux_fw::lockstep_wait(source, clock, deadline_us, &lockstep_waits, &lockstep_timeouts);
    // The tick's evidence: bring-up is done and the SO-101 has no homing of its own (the
    // operator, or the bench's emulator, puts the arm at the task's start pose: homing passes
    // at once); the link and late batches as the last tick left them; the last overrun.
    fw::SupervisorInputs evidence;
    evidence.started = true;
    evidence.homed = true;
    {
      const dc::firmware::PolicyCounters& pc = g_channel.counters();
      std::uint32_t failed = 0;
      for (int i = 1; i < dc::firmware::kPolicyStatusCount; ++i) failed += pc.failed[i];
      const std::uint32_t age =
          cycle.request_pending() ? cycle.telemetry().tick - cycle.request().tick : 0;
      evidence.policy_link_ok = link_watch.update(age, pc.batches_submitted, failed);
    }
    evidence.batch_late = cycle.telemetry().late;
    evidence.tick_overrun = overran;
    Status s = loop.tick(evidence);
    if (gate.resets() != resets_seen) {
      // A new episode: the scene was reset, the last command was the old scene's.
      resets_seen = gate.resets();
      board.forget_command();
    }
    if (!loop.commanded()) {
      // No command this tick: the servos keep their goal, and every tick still ends with one
      // sync write. In real time the goal is re-sent (a servo that rebooted gets it back).
      // In lockstep the goals are left as they are, as dreamchunk eval's board writes
      // nothing: the write is the EEPROM lock, already set (a no-op on a servo), which ends
      // the emulator's tick without new goals (docs/hil.md, "Time").
      Status h;
      if (o.lockstep) {
        static const std::uint8_t kLocked[kJ] = {1, 1, 1, 1, 1, 1};
        h = bus.sync_write(fe::reg::kLock, 1, cal.ids, kJ, kLocked);
        ++hold_locks;
      } else {
        h = board.hold();
        ++hold_writes;
      }
      if (s == Status::kOk) s = h;
    }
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
                  cycle.telemetry().chosen, static_cast<double>(cycle.telemetry().nearest_distance), c.retries,
                  c.timeouts, c.bad_checksums, static_cast<double>(q[0]), timed.last_goal[0]);
    if (supervisor.fault_persists(fault_exit_ticks)) {
      // In the fault for --fault-exit-s: a servo error bit (latched: an overload holds until
      // the servo's torque is re-enabled) or a bus that stopped answering.
      const bool device = supervisor.cause() == fw::FaultCause::kDeviceError;
      std::printf("%s after %u ticks in fault: cause=%s last_read=%s\n", device ? "device_fault" : "bus_lost",
                  supervisor.fault_ticks(), fw::fault_cause_name(supervisor.cause()),
                  dc::hal::status_name(timed.last_read));
      exit_code = device ? kExitDeviceFault : kExitBusLost;
      break;
    }
    overran = false;
    if (o.lockstep) continue;
    if (g_timer.wait() > 0) {  // the tick ended past its deadline: the missed periods are skipped, never caught up
      ++overruns;
      overran = true;
    }
  }
  worker.stop();

  float motion = 0.0f;
  for (int j = 0; j < kJ; ++j) motion = std::max(motion, q_max[j] - q_min[j]);
  const dc::firmware::LoopCounters& lc = loop.counters();
  const so101::BoardCounters& bc = board.counters();
  const dc::CycleCounters& cyc = cycle.counters();
  std::printf("summary ticks=%d acted=%u hold=%u hold_writes=%u hold_locks=%u observe_errors=%u command_errors=%u clamped_commands=%u "
              "non_finite=%u switches=%u swaps=%u late_ticks=%u expired_requests=%u dropped_batches=%u "
              "coverage=%.4f episodes_reset=%u lockstep_waits=%u lockstep_timeouts=%u motion_rad=%.4f overruns=%d "
              "bus_us_median=%u bus_us_p99=%u",
              ticks_run, lc.ticks - lc.hold_ticks, lc.hold_ticks, hold_writes, hold_locks, lc.observe_errors, lc.command_errors,
              bc.clamped_commands, lc.non_finite_actions + bc.non_finite_commands, cyc.switches, cyc.swaps,
              cyc.late_ticks, cyc.expired_requests, cyc.dropped_batches,
              cyc.coverage_ticks ? cyc.coverage_sum / cyc.coverage_ticks : 0.0, gate.resets(), lockstep_waits,
              lockstep_timeouts, static_cast<double>(motion), overruns, percentile(g_cycle_us, ticks_run, 0.5),
              percentile(g_cycle_us, ticks_run, 0.99));
  print_policy_counters(g_channel.counters(), g_channel.requests_served());
  print_supervisor_counters(supervisor);
  std::printf(" gated_actions=%u", lc.gated_actions);
  if (!o.lockstep) dc::firmware::linux_fw::print_jitter(g_timer, stdout);
  if (loop.safety_on()) {
    const dc::SafetyCounters& sf = loop.safety().counters();
    std::printf(" safety_commands=%u safety_position_clamped=%u safety_velocity_limited=%u "
                "safety_acceleration_limited=%u safety_braking_ticks=%u safety_non_finite=%u",
                sf.commands, sf.position_clamped, sf.velocity_limited, sf.acceleration_limited, sf.braking_ticks,
                sf.non_finite_actions);
  }
  g_sources.print_counters();
  if (rig.sensor != nullptr) {
    const dc::hal::posix::UdpSensorCounters& sc = rig.sensor->counters();
    std::printf(" sensor_frames=%u sensor_stale=%u sensor_malformed=%u sensor_wrong_count=%u sensor_timeouts=%u",
                sc.frames, sc.stale, sc.malformed, sc.wrong_count, sc.timeouts);
  }
  print_bus_counters("", bus.counters());
  std::printf(" last_attempt_error=%s\n", dc::hal::status_name(bus.last_attempt_error()));
  if (exit_code == kExitOk) bus.torque_enable(cal.ids, kJ, false);
  return exit_code;
}

// Binds the world model file to the model type of its kind and runs.
int run_kind(const Rig& rig, const dc::ModelView& v) {
  constexpr int kNotAWorldModel = -1;
  const int rc = dc::firmware::with_world_model_type<Caps>(
      v, kNotAWorldModel, [&](auto tag) { return run<typename decltype(tag)::type>(rig, v); });
  if (rc != kNotAWorldModel) return rc;
  std::printf("world model: not a world model (wrong_model_kind)\n");
  return kExitModel;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  const int pa = parse_args(argc, argv, &o);
  if (pa != 0) {
    usage(pa > 0 ? stdout : stderr);
    return pa > 0 ? kExitOk : kExitUsage;
  }
  if (o.realtime) {
    // What a Linux board runs the tick with: a real-time priority above everything that
    // is not a kernel thread, memory locked and the stack pre-faulted, so no page faults on
    // the hot path; each refusal is named with what grants it (docs/realtime.md).
    dc::firmware::linux_fw::RtOptions rt;
    rt.fifo_priority = 50;
    rt.lock_memory = true;
    dc::firmware::linux_fw::print_rt_status(rt, dc::firmware::linux_fw::rt_setup(rt), stdout);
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

  // ---- models and the policy source, before the bus: a bad file never powers the arm
  dc::ModelView wm_view;
  dc::Error e = dc::Error::kOk;
  if (o.wm != nullptr) {
    const std::size_t n = load_file("world model", o.wm, g_wm_file, sizeof g_wm_file);
    if (n == 0) return kExitModel;
    e = dc::parse_model(dc::ByteSpan{g_wm_file, n}, &wm_view);
  } else if (o.measure == 0) {
    // --stand-in without --wm: a seeded JEPA of the board's sizes (joints only), as the
    // tests write them, for bus bring-up.
    const dc::ModelDims dims = dc::test::jepa_dims(kJ, kJ, 64, 32, 32, 32, 32, 64);
    const std::size_t n = dc::test::make_seeded_model(dc::ModelKind::kJepa, dims, o.seed, g_wm_file, sizeof g_wm_file);
    e = n > 0 ? dc::parse_model(dc::ByteSpan{g_wm_file, n}, &wm_view) : dc::Error::kBufferTooSmall;
  }
  if (e != dc::Error::kOk) {
    std::printf("world model: %s: %s\n", o.wm ? o.wm : "stand-in", dc::error_name(e));
    return kExitModel;
  }
  Rig rig;
  rig.o = &o;
  rig.chunk = o.chunk;
  const dc::firmware::linux_fw::SourceSetup ss = g_sources.setup(o, &rig.link, &rig.chunk);
  if (ss != dc::firmware::linux_fw::SourceSetup::kOk)
    return ss == dc::firmware::linux_fw::SourceSetup::kModel   ? kExitModel
           : ss == dc::firmware::linux_fw::SourceSetup::kUsage ? kExitUsage
                                                                : kExitPolicy;
  if (rig.link == nullptr && o.measure == 0) {
    std::printf("policy source: none could be set up\n");
    return kExitPolicy;
  }
  if (rig.chunk > so101::kChunkLength || o.horizon > rig.chunk) {
    std::printf("policy: chunk length %d does not fit the board (H <= %d, s <= H)\n", rig.chunk, so101::kChunkLength);
    return kExitModel;
  }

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


  rig.bus = &bus;
  rig.clock = &clock;
  rig.cal = &cal;
  rig.start = start;
  // The object sensor: the features the world model takes beyond the six joints.
  std::unique_ptr<Sensor> sensor;
  if (o.object_sensor != nullptr) {
    const int features = static_cast<int>(wm_view.dims[dc::kDimObs]) - kJ;
    char host[64];
    const char* colon = std::strrchr(o.object_sensor, ':');
    const long port = colon ? std::strtol(colon + 1, nullptr, 10) : 0;
    const std::size_t n = colon && std::strncmp(o.object_sensor, "udp:", 4) == 0
                              ? static_cast<std::size_t>(colon - (o.object_sensor + 4)) : 0;
    if (features < 1 || n == 0 || n >= sizeof host || port <= 0 || port > 65535) {
      std::printf("object sensor: expected udp:IPV4:PORT and a world model with features beyond the joints (%s)\n",
                  o.object_sensor);
      return kExitUsage;
    }
    std::memcpy(host, o.object_sensor + 4, n);
    host[n] = '\0';
    sensor = std::make_unique<Sensor>(features, 2000);
    if (sensor->open(host, static_cast<std::uint16_t>(port)) != Status::kOk) {
      std::printf("object sensor: cannot open udp %s:%ld\n", host, port);
      return kExitUsage;
    }
    rig.sensor = sensor.get();
  }
  return run_kind(rig, wm_view);
}
