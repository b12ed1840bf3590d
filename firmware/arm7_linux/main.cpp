// dreamchunk-arm7: the 7-joint CAN arm firmware for Linux boards (a PC or an SBC with a
// USB-CAN adapter or a SocketCAN controller). It opens the CAN bus (slcan over the POSIX
// serial back end, or SocketCAN), starts the Damiao motors of the arm (boards/arm7) and runs
// DREAM-Chunk with the same control loop, policy sources and policy thread as
// dreamchunk-so101 (firmware/include/dreamchunk/firmware/linux/, docs/deployment.md):
//
//   CAN (SlcanBus | SocketCanBus) -> DamiaoArm -> Arm7CanBoard -> observation [q(7); width; features]
//   ExecutionCycle<Caps, world model from --wm>  (encode, dream rollout, latent matcher)
//   batch requests -> PolicyChannel -> policy thread -> PolicyLink (--policy / --policy-server / --link / --stand-in)
//   action [q(7); width] -> Arm7CanBoard::command -> interpolator -> service() at the motors' rate
//
// Two rates: the task ticks at --rate-hz (10 Hz, the Panda models'), and between ticks the
// board's service() streams interpolated MIT commands at its stream rate (sub_steps_per_tick()
// calls per tick). In --lockstep the emulator owns time: exactly sub_steps_per_tick()
// services per tick, as fast as the emulator answers. The host closes extra damping through
// tau_ff (Arm7CanConfig::damping, docs/can-emu.md). Gravity: on --board panda the board
// adds the Panda's gravity torque at the commanded q to tau_ff (boards/arm7/panda_gravity.hpp,
// the simulation's model; Arm7CanConfig::gravity), so the emulator runs without its
// --gravity-comp aid; --no-gravity turns it off (then run can-emu with --gravity-comp).
// --board openarm has no model: no gravity torque.
//
// Faults: the board detects and holds at the motors' rate (boards/arm7/arm7_can_board.hpp:
// `fault NAME joint=J` / `resumed after NAME` lines); the supervisor (firmware/supervisor.hpp,
// docs/supervisor.md) takes the board's faults as its evidence at every task tick and
// decides the task's state: one line per transition (`supervisor run -> fault
// cause=joint_timeout tick=12`); the task restarts from the arm's pose when run resumes;
// after --fault-exit-s seconds in the fault state the firmware exits (3 device, 4 bus).
#include <errno.h>
#include <sched.h>
#include <sys/mman.h>

#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>

#include "arm7/arm7_board.hpp"
#include "arm7/arm7_can_board.hpp"
#include "dreamchunk/capacity.hpp"
#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/firmware/control_loop.hpp"
#include "dreamchunk/firmware/world_model_kind.hpp"
#include "dreamchunk/firmware/linux/cycle_options.hpp"
#include "dreamchunk/firmware/linux/policy_sources.hpp"
#include "dreamchunk/firmware/linux/policy_thread.hpp"
#include "dreamchunk/firmware/linux/rt_runner.hpp"
#include "dreamchunk/firmware/policy_service.hpp"
#include "dreamchunk/firmware/supervisor.hpp"
#include "dreamchunk/hal/can/can_recorder.hpp"
#include "dreamchunk/hal/can/slcan.hpp"
#include "dreamchunk/hal/posix/file_can_log_sink.hpp"
#include "dreamchunk/hal/posix/posix_serial.hpp"
#include "dreamchunk/hal/posix/socketcan.hpp"
#include "dreamchunk/hal/posix/udp_object_sensor.hpp"
#include "dreamchunk/jepa_model.hpp"
#include "dreamchunk/quant/jepa_int8_model.hpp"
#include "dreamchunk/quant/rssm_int8_model.hpp"
#include "dreamchunk/rssm_model.hpp"
#include "test_models.hpp"

namespace {

namespace arm7 = dc::boards::arm7;
namespace damiao = dc::hal::damiao;
namespace lfw = dc::firmware::linux_fw;
using dc::hal::Status;

// The Panda task's capacities: N <= 20, H <= 16, 8 actions, 32 observations, latent 256,
// width 512 (the shipped policy's hidden layer is 384).
constexpr int kMaxCandidates = 20;
constexpr int kMaxChunk = 16;
constexpr int kAct = arm7::kCanActionDim;
constexpr int kMaxObs = 32;
using Caps = dc::Capacity<kMaxCandidates, kMaxChunk, kAct, kMaxObs, 256, 512>;
using Channel = dc::firmware::PolicyChannel<Caps>;
constexpr int kMaxTicks = 2000000;

enum ExitCode { kExitOk = 0, kExitUsage = 1, kExitDeviceFault = 3, kExitBus = 4, kExitModel = 5, kExitPolicy = 6 };
using lfw::Method;

struct Options : lfw::PolicySourceOptions {
  const char* can = nullptr;
  const char* board = "panda";
  const char* wm = nullptr;
  const char* object_sensor = nullptr;
  int ticks = 300;  // 0: until the object sensor reports the bench's episodes done
  double rate_hz = 10.0;
  bool lockstep = false;
  int stream_hz = 0;  // 0: the board's choice for the bus (stream_period_for)
  int reply_margin_us = -1;  // -1: the board's (ArmTiming::margin_us, 1000 us)
  bool damping = true;
  bool gravity = true;  // the board's gravity feed-forward (where it has a model)
  int candidates = 10;
  int chunk = 10;
  int horizon = 10;
  int delay = 1;
  Method method = Method::kDreamChunk;
  bool quiet = false;
  bool realtime = false;
  bool safety_filter = false;  // --safety-filter: the arm's SPEC limits between action and board
  const char* record = nullptr;  // can-utils log of every frame sent and received
  double fault_exit_s = 10.0;    // --fault-exit-s: seconds in the supervisor's fault before exiting (0: never)
};

void usage(std::FILE* out) {
  std::fprintf(out,
      "dreamchunk-arm7: DREAM-Chunk on a 7-joint arm of Damiao motors (MIT mode) over CAN, from a Linux board.\n"
      "\n"
      "usage: dreamchunk-arm7 --can BUS --wm FILE POLICY-SOURCE [options]\n"
      "\n"
      "The bench (dreamchunk can-emu, docs/can-emu.md; scripts/bench_can.sh):\n"
      "  dreamchunk can-emu --task panda_insert_perturbed --episodes 5   # prints PTY, PORT\n"
      "  dreamchunk-arm7 --can slcan:PTY --wm models/panda_insert_perturbed/lewm.dcm \\\n"
      "      --policy models/panda_insert_perturbed/policy.dcm --object-sensor udp:127.0.0.1:PORT \\\n"
      "      --lockstep --ticks 0 --stream-hz 500\n"
      "A real arm: --can socketcan:can0 (ip link set can0 up type can bitrate 1000000 [dbitrate 5000000 fd on])\n"
      "or --can slcan:/dev/ttyACM0 (a LAWICEL USB-CAN adapter), --board openarm, --realtime.\n"
      "\n"
      "Bus and board:\n"
      "  --can slcan:PATH[@BAUD]  slcan adapter (or can-emu's pty) over the POSIX serial back end (default 3000000 baud)\n"
      "  --can socketcan:IFACE    a SocketCAN interface (CAN FD where the interface is)\n"
      "  --board panda|openarm    the arm (boards/arm7): panda = the simulated Panda + gripper motor, classic 1 Mbit/s;\n"
      "                           openarm = OpenArm v10, CAN FD 1/5 Mbit/s (default panda)\n"
      "  --stream-hz F            motor command rate (default: the board's choice for the bus, 500 or 400 Hz)\n"
      "  --reply-margin-us U      a motor reply's deadline beyond its wire time and turnaround (default 1000; an\n"
      "                           emulator on a loaded host needs more: the bench uses 60000)\n"
      "  --no-damping             no extra damping through tau_ff (default: D = 25 Nm s/rad on joints 1-4, 2 on 5-7)\n"
      "  --safety-filter          every task target within SPEC's range, velocity, acceleration and jerk limits as a\n"
      "                           sequence (docs/safety.md; off by default for now)\n"
      "  --no-gravity             no gravity torque in tau_ff (default on --board panda: the Panda's model; the\n"
      "                           emulator then needs --gravity-comp)\n"
      "  --record FILE            every frame sent and received, in can-utils' log format with wall-clock times and\n"
      "                           T / R marks (`candump -l -x`'s lines: log2asc, canplayer and dreamchunk can-play read it)\n"
      "World model:\n"
      "  --wm FILE                JEPA / RSSM float (kinds 1, 2) or int8 (kinds 4, 5)\n");
  lfw::print_policy_source_usage(out);
  std::fprintf(out,
      "Observation:\n"
      "  --object-sensor udp:HOST:PORT  object features (can-emu --task's side channel, or a tracker);\n"
      "                           without it the observation is the joints and the gripper width\n"
      "DREAM-Chunk:\n"
      "  --method M               dreamchunk (default), naive (N = 1 open loop), random-switch\n"
      "  --candidates N           N (default 10, at most 20)\n"
      "  --horizon S              execution horizon s (default 10)\n"
      "  --delay D                inference delay d in ticks (default 1)\n"
      "  --chunk H                chunk length of remote sources (default 10; --policy takes the file's)\n"
      "  --seed S                 on-board policy / Random Switch seed\n"
      "Time:\n"
      "  --ticks N                task ticks (default 300; 0 = until the object sensor reports the episodes done)\n"
      "  --rate-hz R              task rate (default 10)\n"
      "  --lockstep               the emulator owns time: sub_steps_per_tick() services per tick, unpaced\n"
      "  --realtime               SCHED_FIFO priority 50, mlockall, the stack pre-faulted (each refusal named)\n"
      "Other:\n"
      "  --quiet                  no per-tick lines\n"
      "  --fault-exit-s S         exit after S seconds in the supervisor's fault state (the board holds and retries\n"
      "                           meanwhile; a hot motor needs time to cool): 3 device fault, 4 bus; default 10, 0 = never\n"
      "Gravity: --board panda feeds the Panda's gravity torque (the simulation's MJCF model, arm and hand) at the\n"
      "commanded q in tau_ff, clamped to tau_max; --board openarm has no model and feeds none.\n"
      "Exit: 0 ok, 1 usage, 3 device fault (--fault-exit-s), 4 bus, 5 model, 6 policy source.\n");
}

int parse_args(int argc, char** argv, Options* o) {
  for (int i = 1; i < argc; ++i) {
    const char* a = argv[i];
    if (std::strcmp(a, "--help") == 0 || std::strcmp(a, "-h") == 0) return 1;
    if (std::strcmp(a, "--quiet") == 0) { o->quiet = true; continue; }
    if (std::strcmp(a, "--realtime") == 0) { o->realtime = true; continue; }
    if (std::strcmp(a, "--lockstep") == 0) { o->lockstep = true; continue; }
    if (std::strcmp(a, "--stand-in") == 0) { o->stand_in = true; continue; }
    if (std::strcmp(a, "--no-damping") == 0) { o->damping = false; continue; }
    if (std::strcmp(a, "--safety-filter") == 0) { o->safety_filter = true; continue; }
    if (std::strcmp(a, "--no-gravity") == 0) { o->gravity = false; continue; }
    const char* v = i + 1 < argc ? argv[++i] : nullptr;
    if (v == nullptr) {
      std::fprintf(stderr, "%s needs a value\n", a);
      return -1;
    }
    if (std::strcmp(a, "--can") == 0) o->can = v;
    else if (std::strcmp(a, "--board") == 0) o->board = v;
    else if (std::strcmp(a, "--record") == 0) o->record = v;
    else if (std::strcmp(a, "--wm") == 0) o->wm = v;
    else if (std::strcmp(a, "--object-sensor") == 0) o->object_sensor = v;
    else if (std::strcmp(a, "--ticks") == 0) o->ticks = std::atoi(v);
    else if (std::strcmp(a, "--rate-hz") == 0) o->rate_hz = std::atof(v);
    else if (std::strcmp(a, "--stream-hz") == 0) o->stream_hz = std::atoi(v);
    else if (std::strcmp(a, "--reply-margin-us") == 0) o->reply_margin_us = std::atoi(v);
    else if (std::strcmp(a, "--candidates") == 0) o->candidates = std::atoi(v);
    else if (std::strcmp(a, "--chunk") == 0) o->chunk = std::atoi(v);
    else if (std::strcmp(a, "--horizon") == 0) o->horizon = std::atoi(v);
    else if (std::strcmp(a, "--delay") == 0) o->delay = std::atoi(v);
    else if (std::strcmp(a, "--fault-exit-s") == 0) o->fault_exit_s = std::atof(v);
    else if (std::strcmp(a, "--method") == 0) {
      if (!lfw::parse_method(v, &o->method)) { std::fprintf(stderr, "unknown method %s\n", v); return -1; }
    } else if (lfw::parse_policy_source_option(a, v, o)) {
    } else {
      std::fprintf(stderr, "unknown option %s\n", a);
      return -1;
    }
  }
  const bool board_ok = std::strcmp(o->board, "panda") == 0 || std::strcmp(o->board, "openarm") == 0;
  const char* why = o->can == nullptr ? "--can slcan:PATH or --can socketcan:IFACE is required"
                    : !board_ok ? "--board is panda or openarm"
                    : o->sources() != 1 ? "exactly one policy source: --policy, --policy-server, --link or --stand-in"
                    : o->wm == nullptr && !o->stand_in ? "--wm FILE is required (a world model)"
                    : o->ticks < 0 || o->ticks > kMaxTicks ? "--ticks out of range"
                    : !(o->rate_hz > 0.0 && o->rate_hz <= 100.0) ? "--rate-hz out of range (0..100]"
                    : o->stream_hz < 0 || o->stream_hz > 2000 ? "--stream-hz out of range (0..2000)"
                    : o->reply_margin_us < -1 || o->reply_margin_us > 1000000 ? "--reply-margin-us out of range (0..1000000)"
                    : o->candidates < 1 || o->candidates > kMaxCandidates ? "--candidates out of range (1..20)"
                    : o->chunk < 1 || o->chunk > kMaxChunk ? "--chunk out of range (1..16)"
                    : o->horizon < 1 || o->horizon > o->chunk ? "--horizon out of range (1..chunk)"
                    : o->delay < 0 || o->delay >= o->horizon ? "--delay out of range (0..horizon-1)"
                    : o->connections < 1 || o->connections > 16 ? "--connections out of range (1..16)"
                    : !(o->fault_exit_s >= 0.0 && o->fault_exit_s <= 86400.0) ? "--fault-exit-s out of range (0..86400)"
                    : nullptr;
  if (why != nullptr) {
    std::fprintf(stderr, "dreamchunk-arm7: %s (--help)\n", why);
    return -1;
  }
  return 0;
}

Channel g_channel;
lfw::PolicySources<Caps> g_sources;
alignas(64) std::uint8_t g_wm_file[4 << 20];
std::uint32_t g_tick_us[kMaxTicks];  // wall time of each tick's services (the CAN part)
lfw::PeriodicTimer g_timer;          // the real-time pacing of the motor-rate stream (static: 160 KB of histograms)

struct Rig {
  const Options* o = nullptr;
  dc::hal::can::CanBus* bus = nullptr;
  dc::hal::can::SlcanBus* slcan = nullptr;  // for its counters
  dc::hal::can::RecordingCanBus* recorder = nullptr;  // --record
  const dc::hal::Clock* clock = nullptr;
  arm7::Arm7CanConfig config;
  lfw::Sensor* sensor = nullptr;
  dc::hal::PolicyLink* link = nullptr;
  int chunk = 10;
};

// The board as the control loop sees it: observe()'s status is the board's fault
// (board_fault_status), not a single missed reply or a late sensor frame, because the
// supervisor takes it as evidence: the board debounces its faults at the motors' rate.
struct FaultStatusBoard {
  arm7::Arm7CanBoard& board;
  int observation_dim() const { return board.observation_dim(); }
  Status observe(float* obs) {
    board.observe(obs);
    return arm7::board_fault_status(board.fault());
  }
  Status command(const float* a) { return board.command(a); }
};

void print_arm_counters(const arm7::Arm7CanBoard& board) {
  const arm7::CanBoardCounters& b = board.counters();
  std::printf(" board_faults=%u board_recoveries=%u board_retries=%u board_disables=%u stream_cycles=%u hold_cycles=%u "
              "missed_reply_cycles=%u cycle_errors=%u clamped_commands=%u non_finite_commands=%u faulted_commands=%u "
              "observe_errors=%u service_overruns=%u max_cycle_us=%u gravity_cycles=%u gravity_clamped=%u "
              "gravity_errors=%u",
              b.faults, b.recoveries, b.retries, b.disables, b.stream_cycles, b.hold_cycles, b.missed_reply_cycles,
              b.cycle_errors, b.clamped_commands, b.non_finite_commands, b.faulted_commands, b.observe_errors,
              b.overruns, b.max_cycle_us, b.gravity_cycles, b.gravity_clamped, b.gravity_errors);
  for (int f = 2; f < arm7::kBoardFaultCount; ++f)
    std::printf(" fault_%s=%u", arm7::board_fault_name(static_cast<arm7::BoardFault>(f)), b.fault_counts[f]);
  const damiao::ArmCounters& a = board.arm().counters();
  std::printf(" can_frames_sent=%u can_frames_received=%u can_tx_bytes=%" PRIu64 " can_rx_bytes=%" PRIu64
              " can_timeouts=%u can_late_replies=%u can_stale_frames=%u can_unknown_id_frames=%u can_error_frames=%u "
              "can_send_errors=%u can_receive_errors=%u motor_fault_replies=%u silent_events=%u silent_recoveries=%u "
              "motor_range_clamps=%u",
              a.frames_sent, a.frames_received, a.tx_data_bytes, a.rx_data_bytes, a.timeouts, a.late_replies,
              a.stale_frames, a.unknown_id_frames, a.error_frames, a.send_errors, a.receive_errors, a.fault_replies,
              a.silent_events, a.recoveries, a.motor_range_clamps);
  const arm7::BusWatchCounters& w = board.bus_watch().counters();
  std::printf(" bus_off_events=%u bus_restarts=%u", w.bus_off_events, w.restarts);
}

template <class Model>
int run(Rig& rig, const dc::ModelView& wm_view) {
  static Model model;
  static dc::ExecutionCycle<Caps, Model> cycle;
  const Options& o = *rig.o;
  const dc::hal::Clock& clock = *rig.clock;
  dc::Error e = model.bind(wm_view);
  if (e != dc::Error::kOk) {
    std::printf("world model: %s\n", dc::error_name(e));
    return kExitModel;
  }
  static arm7::Arm7CanBoard board(*rig.bus, clock, rig.config, rig.sensor);
  if (board.config_status() != Status::kOk) {
    std::printf("board: bad configuration (%s)\n", damiao::damiao_error_name(board.arm().config_error()));
    return kExitUsage;
  }
  if (model.obs_dim() != board.observation_dim() || model.action_dim() != kAct) {
    std::printf("world model: observation %d / action %d, the board gives %d (7 joints + width + %d object features) / "
                "%d (bad_dimensions)\n",
                model.obs_dim(), model.action_dim(), board.observation_dim(), board.feature_count(), kAct);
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
  lfw::EpisodeGate<Caps, Model> gate(source, &model, cc, rig.sensor);
  FaultStatusBoard fault_board{board};
  dc::firmware::ControlLoop<FaultStatusBoard, kMaxObs, kAct> loop(fault_board, gate, kAct);
  namespace fw = dc::firmware;
  fw::Supervisor supervisor;
  supervisor.configure(fw::arm7_supervisor_config(static_cast<float>(o.rate_hz)));
  // Each transition as one line; the task restarted from the arm's pose when run resumes
  // (EpisodeGate: a pause of no ticks restarts the cycle at its next act).
  struct Listener final : fw::SupervisorListener {
    using Gate = decltype(gate);
    Gate* episodes;
    bool ran = false;
    void supervisor_changed(const fw::Supervisor& s) override {
      for (int i = 0; i < s.transitions(); ++i) {
        const fw::SupervisorTransition& t = s.transition(i);
        std::printf("supervisor %s -> %s cause=%s tick=%u\n", fw::supervisor_state_name(t.from),
                    fw::supervisor_state_name(t.to), fw::fault_cause_name(t.cause), t.tick);
        if (t.to == fw::SupervisorState::kRun) {
          if (ran) {
            episodes->set_paused(true);
            episodes->set_paused(false);
          }
          ran = true;
        }
      }
      std::fflush(stdout);
    }
  } listener;
  listener.episodes = &gate;
  loop.set_supervisor(&supervisor, &listener);
  fw::PolicyLinkWatch link_watch(static_cast<std::uint32_t>(0.5 * o.rate_hz + 0.5));
  const std::uint32_t fault_exit_ticks = static_cast<std::uint32_t>(o.fault_exit_s * o.rate_hz + 0.5);
  if (o.safety_filter) {
    // SPEC section 6's range (minus the margin), velocity, acceleration and jerk limits and
    // the gripper's width rate, at the task rate (panda::safety_config; docs/safety.md).
    if (std::strcmp(o.board, "panda") != 0 ||
        loop.enable_safety(dc::boards::panda::safety_config(static_cast<float>(1.0 / o.rate_hz))) != dc::Error::kOk) {
      std::printf("safety filter: only --board panda has its limits here (bad_config)\n");
      return kExitUsage;
    }
    gate.set_listener(&loop);
  }

  const Status st = board.start();
  std::printf("board %s motors=%d bus=%s fd=%d stream_us=%u sub_steps=%d damping=%s gravity=%s start=%s fault=%s\n",
              o.board, board.motors(), rig.bus->name(), board.arm().fd_frames() ? 1 : 0, rig.config.stream_period_us,
              board.sub_steps_per_tick(), o.damping ? "on" : "off", arm7::gravity_model_name(rig.config.gravity),
              dc::hal::status_name(st), board.fault_name());
  std::printf("runtime wm=%s obs=%d latent=%d policy=%s N=%d H=%d s=%d d=%d pacing=%s\n", o.wm ? o.wm : "stand-in",
              model.obs_dim(), model.latent_dim(), rig.link->name(), cc.candidates, cc.chunk_length,
              cc.execution_horizon, cc.inference_delay, o.lockstep ? "lockstep" : "deadline");
  std::fflush(stdout);

  g_channel.set_prompt(o.prompt);
  const std::uint32_t deadline_us = o.policy_timeout_ms * 1000u;
  lfw::PolicyThread<Caps> worker(g_channel, *rig.link, deadline_us, clock);

  const int sub_steps = board.sub_steps_per_tick();
  const std::uint64_t stream_us = rig.config.stream_period_us;
  // Real time: the motor-rate stream paced by absolute deadlines on CLOCK_MONOTONIC; an
  // overrun skips the periods it took and counts them (firmware/linux/rt_runner.hpp).
  if (!o.lockstep) g_timer.start(stream_us * 1000u);
  std::uint32_t lockstep_waits = 0, lockstep_timeouts = 0, service_errors = 0, episode_restarts = 0, fault_events = 0;
  std::uint32_t resets_seen = 0, status_polls = 0, missed_seen = 0, cycles_since_poll = 5;
  int ticks_run = 0, overruns = 0, exit_code = kExitOk;
  arm7::BoardFault last_fault = board.fault();
  bool overran = false;  // a motor-rate cycle of the last tick missed its deadline
  std::uint32_t faults_seen[arm7::kBoardFaultCount] = {};  // the board's fault counts at the last tick
  const int max_ticks = o.ticks > 0 ? o.ticks : kMaxTicks;
  for (int t = 0; t < max_ticks; ++t) {
    if (o.ticks == 0 && rig.sensor != nullptr && lfw::all_episodes_done(*rig.sensor)) break;
    if (o.lockstep) lfw::lockstep_wait(source, clock, deadline_us, &lockstep_waits, &lockstep_timeouts);
    // The tick's evidence: the board's fault now, or one that began and ended within the
    // last tick's motor cycles (a 50 ms bus-off burst); the link and late batches as the
    // last tick left them; the last tick's overrun. Homing passes at once: the board starts
    // its stream at the measured pose, and the bench's episodes put the arm at the start pose.
    fw::SupervisorInputs evidence;
    evidence.started = board.state() != arm7::BoardState::kIdle;
    evidence.homed = true;
    {
      bool began[arm7::kBoardFaultCount] = {};
      for (int f = 0; f < arm7::kBoardFaultCount; ++f) {
        began[f] = board.counters().fault_counts[f] != faults_seen[f];
        faults_seen[f] = board.counters().fault_counts[f];
      }
      auto seen = [&](arm7::BoardFault f) { return board.fault() == f || began[static_cast<int>(f)]; };
      evidence.bus_off = seen(arm7::BoardFault::kBusOff) || seen(arm7::BoardFault::kBusError);
      evidence.joints_ok = !seen(arm7::BoardFault::kSilentJoint);
      evidence.device_error = seen(arm7::BoardFault::kMotorFault) || seen(arm7::BoardFault::kMotorDisabled) ||
                              seen(arm7::BoardFault::kOverTemperature);
      const dc::firmware::PolicyCounters& pc = g_channel.counters();
      std::uint32_t failed = 0;
      for (int i = 1; i < dc::firmware::kPolicyStatusCount; ++i) failed += pc.failed[i];
      const std::uint32_t age = cycle.request_pending() ? cycle.telemetry().tick - cycle.request().tick : 0;
      evidence.policy_link_ok = link_watch.update(age, pc.batches_submitted, failed);
    }
    evidence.batch_late = cycle.telemetry().late;
    evidence.tick_overrun = overran;
    overran = false;
    const Status s = loop.tick(evidence);
    if (!loop.commanded()) board.hold();  // no command: brake along the interpolator and stay
    if (gate.resets() != resets_seen) {
      // A new episode (the scene was reset): the arm is at the task's start pose, so the
      // stream restarts from the measured positions (the emulator starts an episode only
      // when the targets are near the arm), then towards this tick's action.
      resets_seen = gate.resets();
      if (t > 0) {
        board.reset();
        board.start();
        ++episode_restarts;
        if (loop.commanded()) board.command(loop.command());
      }
    }
    const std::uint64_t t0 = clock.now_us();
    Status cs = Status::kOk;
    for (int k = 0; k < sub_steps; ++k) {
      // slcan cannot push its adapter's state: when a motor's reply goes missing, and while
      // the board holds, ask for it (F, at most every 5 cycles). The reply comes back through
      // receive() as an error frame the board decodes, so a bus that refuses frames is named
      // bus_error rather than a silent joint.
      if (rig.slcan != nullptr && (board.counters().missed_reply_cycles != missed_seen ||
                                   board.state() != arm7::BoardState::kRunning)) {
        missed_seen = board.counters().missed_reply_cycles;
        if (cycles_since_poll >= 5) {
          rig.slcan->request_status();
          ++status_polls;
          cycles_since_poll = 0;
        }
      }
      ++cycles_since_poll;
      const Status r = board.service();
      if (r != Status::kOk) {
        ++service_errors;
        cs = r;
      }
      if (board.fault() != last_fault) {
        if (board.fault() != arm7::BoardFault::kNone) {
          ++fault_events;
          std::printf("fault %s joint=%d tick=%d state=%s\n", board.fault_name(), board.fault_joint() + 1, t,
                      arm7::board_state_name(board.state()));
        } else {
          std::printf("resumed after %s tick=%d\n", arm7::board_fault_name(last_fault), t);
        }
        std::fflush(stdout);
        last_fault = board.fault();
      }
      if (!o.lockstep && g_timer.wait() > 0) {  // past its deadline: the missed periods are skipped
        ++overruns;
        overran = true;
      }
    }
    g_tick_us[t] = static_cast<std::uint32_t>(clock.now_us() - t0);
    ++ticks_run;
    if (!o.quiet)
      std::printf("tick %d status=%s service=%s state=%s chosen=%d dist=%.4f q0=%.4f width=%.4f episode=%u\n", t,
                  dc::hal::status_name(s), dc::hal::status_name(cs), arm7::board_state_name(board.state()),
                  cycle.telemetry().chosen, static_cast<double>(cycle.telemetry().nearest_distance),
                  static_cast<double>(loop.observation()[0]), static_cast<double>(loop.observation()[arm7::kJoints]),
                  gate.episode());
    if (supervisor.fault_persists(fault_exit_ticks)) {
      const bool device = supervisor.cause() == fw::FaultCause::kDeviceError;
      std::printf("%s after %u ticks in fault: cause=%s board=%s\n", device ? "device_fault" : "bus_lost",
                  supervisor.fault_ticks(), fw::fault_cause_name(supervisor.cause()), board.fault_name());
      exit_code = device ? kExitDeviceFault : kExitBus;
      break;
    }
  }
  worker.stop();
  const arm7::BoardFault final_fault = board.fault();
  board.disable();

  const dc::firmware::LoopCounters& lc = loop.counters();
  const dc::CycleCounters& cyc = cycle.counters();
  std::printf("summary ticks=%d acted=%u hold=%u observe_errors=%u command_errors=%u non_finite=%u switches=%u "
              "swaps=%u late_ticks=%u expired_requests=%u dropped_batches=%u coverage=%.4f episodes_reset=%u "
              "episode_restarts=%u lockstep_waits=%u lockstep_timeouts=%u overruns=%d service_errors=%u "
              "fault_events=%u paused_ticks=%u task_resumes=%u status_polls=%u final_fault=%s tick_can_us_median=%u tick_can_us_p99=%u",
              ticks_run, lc.ticks - lc.hold_ticks, lc.hold_ticks, lc.observe_errors, lc.command_errors,
              lc.non_finite_actions, cyc.switches, cyc.swaps, cyc.late_ticks, cyc.expired_requests, cyc.dropped_batches,
              cyc.coverage_ticks ? cyc.coverage_sum / cyc.coverage_ticks : 0.0, gate.resets(), episode_restarts,
              lockstep_waits, lockstep_timeouts, overruns, service_errors, fault_events, gate.paused_ticks(), gate.resumes(),
              status_polls, arm7::board_fault_name(final_fault),
              lfw::percentile(g_tick_us, ticks_run, 0.5), lfw::percentile(g_tick_us, ticks_run, 0.99));
  lfw::print_policy_counters(g_channel.counters(), g_channel.requests_served());
  lfw::print_supervisor_counters(supervisor);
  std::printf(" gated_actions=%u", lc.gated_actions);
  if (!o.lockstep) lfw::print_jitter(g_timer, stdout);  // per motor-rate cycle
  g_sources.print_counters();
  print_arm_counters(board);
  if (rig.recorder != nullptr) {
    const dc::hal::can::RecordingCounters& rec = rig.recorder->counters();
    std::printf(" record_lines=%u record_sent=%u record_received=%u record_sink_failures=%u", rec.frames_logged,
                rec.sent_logged, rec.received_logged, rec.sink_failures);
  }
  if (rig.slcan != nullptr) {
    const dc::hal::can::SlcanCounters& sc = rig.slcan->slcan_counters();
    std::printf(" slcan_garbage_bytes=%u", sc.garbage_bytes);
  }
  if (rig.sensor != nullptr) {
    const dc::hal::posix::UdpSensorCounters& sc = rig.sensor->counters();
    std::printf(" sensor_frames=%u sensor_stale=%u sensor_malformed=%u sensor_timeouts=%u", sc.frames, sc.stale,
                sc.malformed, sc.timeouts);
  }
  std::printf("\n");
  return exit_code;
}

int run_kind(Rig& rig, const dc::ModelView& v) {
  constexpr int kNotAWorldModel = -1;
  const int rc = dc::firmware::with_world_model_type<Caps>(
      v, kNotAWorldModel, [&](auto tag) { return run<typename decltype(tag)::type>(rig, v); });
  if (rc != kNotAWorldModel) return rc;
  std::printf("world model: not a world model (wrong_model_kind)\n");
  return kExitModel;
}

}  // namespace

int main(int argc, char** argv) {
  static Options o;
  const int pa = parse_args(argc, argv, &o);
  if (pa != 0) {
    usage(pa > 0 ? stdout : stderr);
    return pa > 0 ? kExitOk : kExitUsage;
  }
  if (o.realtime) {
    // SCHED_FIFO, memory locked, the stack pre-faulted; each refusal named (docs/realtime.md).
    lfw::RtOptions rt;
    rt.fifo_priority = 50;
    rt.lock_memory = true;
    lfw::print_rt_status(rt, lfw::rt_setup(rt), stdout);
  }
  // ---- models and the policy source, before the bus: a bad file never powers the arm
  dc::ModelView wm_view;
  dc::Error e = dc::Error::kOk;
  if (o.wm != nullptr) {
    const std::size_t n = lfw::load_file("world model", o.wm, g_wm_file, sizeof g_wm_file);
    if (n == 0) return kExitModel;
    e = dc::parse_model(dc::ByteSpan{g_wm_file, n}, &wm_view);
  } else {
    const dc::ModelDims dims = dc::test::jepa_dims(arm7::kJoints + 1, kAct, 64, 32, 32, 32, 32, 64);
    const std::size_t n = dc::test::make_seeded_model(dc::ModelKind::kJepa, dims, o.seed, g_wm_file, sizeof g_wm_file);
    e = n > 0 ? dc::parse_model(dc::ByteSpan{g_wm_file, n}, &wm_view) : dc::Error::kBufferTooSmall;
  }
  if (e != dc::Error::kOk) {
    std::printf("world model: %s: %s\n", o.wm ? o.wm : "stand-in", dc::error_name(e));
    return kExitModel;
  }
  static Rig rig;
  rig.o = &o;
  rig.chunk = o.chunk;
  const lfw::SourceSetup ss = g_sources.setup(o, &rig.link, &rig.chunk);
  if (ss != lfw::SourceSetup::kOk)
    return ss == lfw::SourceSetup::kModel ? kExitModel : ss == lfw::SourceSetup::kUsage ? kExitUsage : kExitPolicy;
  if (rig.link == nullptr) {
    std::printf("policy source: none could be set up\n");
    return kExitPolicy;
  }
  if (rig.chunk > kMaxChunk || o.horizon > rig.chunk) {
    std::printf("policy: chunk length %d does not fit the board (H <= %d, s <= H)\n", rig.chunk, kMaxChunk);
    return kExitModel;
  }

  // ---- the bus
  static dc::hal::posix::MonotonicClock clock;
  static dc::hal::posix::PosixSerial serial;
  static dc::hal::can::SlcanBus slcan(serial, clock);
  static dc::hal::posix::SocketCanBus socketcan;
  const bool openarm = std::strcmp(o.board, "openarm") == 0;
  damiao::ArmTiming timing = openarm ? arm7::can_fd_1m_5m() : arm7::classic_1m();
  if (std::strncmp(o.can, "slcan:", 6) == 0) {
    static char path[256];
    std::snprintf(path, sizeof path, "%s", o.can + 6);
    std::uint32_t baud = 3000000;
    if (char* at = std::strrchr(path, '@')) {
      *at = '\0';
      baud = static_cast<std::uint32_t>(std::strtoul(at + 1, nullptr, 10));
    }
    if (serial.open(path, baud) != Status::kOk) {
      std::printf("can: cannot open %s at %u baud: %s\n", path, baud, std::strerror(serial.last_errno()));
      return kExitBus;
    }
    dc::hal::can::SlcanConfig sc;
    sc.bitrate = timing.nominal_bps;
    sc.data_bitrate = timing.use_fd ? timing.data_bps : 0;
    const Status s = slcan.open(sc);
    if (s != Status::kOk) {
      std::printf("can: slcan %s: %s\n", path, dc::hal::status_name(s));
      return kExitBus;
    }
    rig.bus = &slcan;
    rig.slcan = &slcan;
  } else if (std::strncmp(o.can, "socketcan:", 10) == 0) {
    const Status s = socketcan.open(o.can + 10);
    if (s != Status::kOk) {
      std::printf("can: socketcan %s: %s (errno %s)\n", o.can + 10, dc::hal::status_name(s),
                  std::strerror(socketcan.last_errno()));
      return kExitBus;
    }
    rig.bus = &socketcan;
  } else {
    std::printf("can: expected slcan:PATH[@BAUD] or socketcan:IFACE, got %s\n", o.can);
    return kExitUsage;
  }
  // --record: the recorder sits between the bus and the board, so the log holds exactly
  // what the board sent and received (error frames and slcan status reports included).
  static dc::hal::posix::FileCanLogSink record_sink;
  static std::unique_ptr<dc::hal::can::RecordingCanBus> recorder;
  if (o.record != nullptr) {
    if (record_sink.open(o.record) != Status::kOk) {
      std::printf("can: --record %s: %s\n", o.record, std::strerror(record_sink.last_errno()));
      return kExitUsage;
    }
    dc::hal::can::RecordingConfig rc;
    rc.epoch_offset_us = dc::hal::posix::realtime_offset_us();
    rc.mark_direction = true;
    recorder = std::make_unique<dc::hal::can::RecordingCanBus>(*rig.bus, record_sink, clock, rc);
    rig.bus = recorder.get();
    rig.recorder = recorder.get();
  }
  if (timing.use_fd && !rig.bus->fd()) timing.use_fd = false;
  if (o.reply_margin_us >= 0) timing.margin_us = static_cast<std::uint32_t>(o.reply_margin_us);  // the adapter cannot: classic frames
  rig.config = openarm ? arm7::openarm_can_board(timing) : arm7::panda_can_board(timing);
  if (o.stream_hz > 0) {
    rig.config.stream_period_us = static_cast<std::uint32_t>(1000000 / o.stream_hz);
    rig.config.arm.state_max_age_us = 3 * rig.config.stream_period_us;
  }
  rig.config.task_period_us = static_cast<std::uint32_t>(1e6 / o.rate_hz);
  if (o.damping)
    for (int i = 0; i < arm7::kJoints; ++i) rig.config.damping[i] = i < 4 ? 25.0f : 2.0f;
  if (!o.gravity) rig.config.gravity = arm7::GravityModel::kNone;
  rig.clock = &clock;

  std::unique_ptr<lfw::Sensor> sensor;
  if (o.object_sensor != nullptr) {
    const int features = static_cast<int>(wm_view.dims[dc::kDimObs]) - (arm7::kJoints + 1);
    char host[64];
    std::uint16_t port = 0;
    if (features < 1 || !lfw::parse_udp_spec(o.object_sensor, host, sizeof host, &port)) {
      std::printf("object sensor: expected udp:IPV4:PORT and a world model with features beyond the joints (%s)\n",
                  o.object_sensor);
      return kExitUsage;
    }
    sensor = std::make_unique<lfw::Sensor>(features, 2000);
    if (sensor->open(host, port) != Status::kOk) {
      std::printf("object sensor: cannot open udp %s:%u\n", host, port);
      return kExitUsage;
    }
    rig.sensor = sensor.get();
  }
  return run_kind(rig, wm_view);
}
