// dreamchunk-soak: the SO-101 firmware tick for a million ticks with faults injected,
// counting every heap allocation the firmware makes after start-up and sampling the
// process's memory (issue 17 item 6, docs/realtime.md, "Soak").
//
// The tick is the firmware's: So101Board over the real FeetechBus, the ControlLoop with
// the safety filter and the supervisor at the SO-101's thresholds (stepped with the same
// evidence as dreamchunk-so101's), the CycleActionSource and PolicyChannel of the Linux firmwares, the
// DREAM-Chunk execution cycle (N = 10, H = s = 30, d = 1) over a seeded JEPA world model
// at the SO-101 latent. Its hardware is emulated in this process: the ServoEmulator
// (rigid links) behind an in-memory UART on a simulated clock (wire time at 1 Mbaud,
// timeouts in full), and the policy side is StandInPolicy served in the same thread one
// tick after each request (the policy thread's job). Single-threaded and deterministic.
//
// Faults, on a 60 s schedule repeated over the run (simulated time, 30 Hz):
//   10-20 s  every reply lost with probability 0.1
//   20-25 s  every reply byte with one bit flipped with probability 1e-3
//   25-26 s  the bus silent (no reply at all: a cable off)
//   30-35 s  servo 4 silent (vanished), the others answer
//   40-41 s  policy link lost: every request answered with a timeout
//   always   every 13th batch carries a NaN, every 17th values of +-1000 rad, every 11th is
//            served 2 d ticks late
//
// Allocation counting: this executable interposes malloc, calloc, realloc, free and the
// aligned allocators (glibc's __libc_* underneath; operator new comes through malloc).
// Every allocation from the first tick on is counted, as the firmware's unless it happens
// inside the emulated hardware (the UART's calls into the emulator) or the harness's own
// bookkeeping, which are marked. Memory: VmRSS and malloc's bytes in use (mallinfo2) at
// every tenth of the run.
//
// Independent checks on the wire (the sync writes of goal positions the emulator
// receives): every goal inside its joint's calibrated range, and the goals' first and
// second differences within the servo speed and profile acceleration (So101Board::
// safety_config at 30 Hz) plus one and two counts of rounding. Missed ticks: ticks whose
// bus work on the simulated clock exceeds the 33.3 ms period.
//
// Exit 0 when the firmware made no allocation after start-up, no goal broke a limit and
// no tick was missed; 1 otherwise; 2 on a usage or set-up error.
#include <errno.h>
#include <fcntl.h>
#include <malloc.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "dreamchunk/execution_cycle.hpp"
#include "dreamchunk/firmware/control_loop.hpp"
#include "dreamchunk/firmware/onboard_policy.hpp"
#include "dreamchunk/firmware/policy_service.hpp"
#include "dreamchunk/firmware/supervisor.hpp"
#include "dreamchunk/hal/feetech/feetech_bus.hpp"
#include "dreamchunk/hal/feetech/protocol.hpp"
#include "dreamchunk/hal/feetech/sts3215_registers.hpp"
#include "dreamchunk/jepa_model.hpp"
#include "dreamchunk/rng.hpp"
#include "servo_emu/servo_emulator.hpp"
#include "so101/so101_board.hpp"
#include "so101/so101_caps.hpp"
#include "test_models.hpp"

// ---- allocation counting ---------------------------------------------------------------

namespace {
bool g_counting = false;
int g_outside = 0;  // > 0: inside the emulated hardware or the harness
std::uint64_t g_firmware_allocs = 0, g_outside_allocs = 0;
inline void note_alloc() {
  if (!g_counting) return;
  if (g_outside > 0) ++g_outside_allocs;
  else ++g_firmware_allocs;
}
// Marks a scope as not the firmware's.
struct Outside {
  Outside() { ++g_outside; }
  ~Outside() { --g_outside; }
  Outside(const Outside&) = delete;
  Outside& operator=(const Outside&) = delete;
};
}  // namespace

extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void __libc_free(void*);
void* __libc_memalign(std::size_t, std::size_t);

void* malloc(std::size_t n) {
  note_alloc();
  return __libc_malloc(n);
}
void* calloc(std::size_t n, std::size_t size) {
  note_alloc();
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t n) {
  note_alloc();
  return __libc_realloc(p, n);
}
void free(void* p) { __libc_free(p); }
void* memalign(std::size_t alignment, std::size_t n) {
  note_alloc();
  return __libc_memalign(alignment, n);
}
void* aligned_alloc(std::size_t alignment, std::size_t n) {
  note_alloc();
  return __libc_memalign(alignment, n);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t n) {
  note_alloc();
  void* p = __libc_memalign(alignment, n);
  if (p == nullptr) return ENOMEM;
  *out = p;
  return 0;
}
}

namespace {

using namespace dc;
namespace fe = dc::hal::feetech;
namespace so101 = dc::boards::so101;
using Caps = so101::Caps;
using Model = JepaModel<Caps>;
using Cycle = ExecutionCycle<Caps, Model>;
using Source = firmware::CycleActionSource<Caps, Cycle>;

constexpr int kJ = so101::kServos;
constexpr std::uint64_t kPeriodUs = 1000000 / so101::kControlHz;  // 33333 us
constexpr int kTicksPerSchedule = 60 * so101::kControlHz;          // the 60 s fault schedule

// Simulated time.
struct SimClock final : hal::Clock {
  std::uint64_t t = 0;
  std::uint64_t now_us() const override { return t; }
};

enum class BusFault { kNone, kDrop, kCorrupt, kSilent, kServoSilent };
BusFault bus_fault_at(int tick) {
  const int s = (tick % kTicksPerSchedule) / so101::kControlHz;  // second of the schedule
  if (s >= 10 && s < 20) return BusFault::kDrop;
  if (s >= 20 && s < 25) return BusFault::kCorrupt;
  if (s == 25) return BusFault::kSilent;
  if (s >= 30 && s < 35) return BusFault::kServoSilent;
  return BusFault::kNone;
}
bool link_lost_at(int tick) { return (tick % kTicksPerSchedule) / so101::kControlHz == 40; }

struct WireCheck {
  std::uint64_t goal_writes = 0;
  std::uint64_t position_violations = 0, velocity_violations = 0, acceleration_violations = 0;
  int max_step_counts = 0, max_accel_counts = 0;
};

// The wire: host bytes into the emulator at the simulated time (10 us a byte at 1 Mbaud),
// replies out with the tick's faults; a read that finds nothing lets its timeout pass.
// Every goal-position sync write is checked against the limits on the way.
class FaultyWire final : public hal::Uart {
 public:
  FaultyWire(sim::ServoEmulator& emu, SimClock& clock, const so101::Calibration& cal, double max_step_counts,
             double max_accel_counts)
      : emu_(emu), clock_(clock), cal_(cal), max_step_(max_step_counts), max_accel_(max_accel_counts) {
    pending_.reserve(4096);
    burst_.reserve(4096);
  }
  void set_fault(BusFault f) { fault_ = f; }

  hal::Status write(const std::uint8_t* data, std::size_t n) override {
    Outside o;
    check_goals(data, n);
    clock_.t += 10 * n;
    emu_.receive(data, n, clock_.t);
    return hal::Status::kOk;
  }
  hal::Status read(std::uint8_t* data, std::size_t capacity, std::uint32_t timeout_us, std::size_t* received) override {
    Outside o;
    if (pos_ >= pending_.size()) {
      pending_.clear();
      pos_ = 0;
      burst_.clear();
      emu_.take_due(~0ull, &burst_);
      inject(burst_, &pending_);
    }
    *received = 0;
    if (pos_ >= pending_.size()) {
      clock_.t += timeout_us;
      return hal::Status::kTimeout;
    }
    const std::size_t n = std::min(capacity, pending_.size() - pos_);
    std::memcpy(data, pending_.data() + pos_, n);
    pos_ += n;
    clock_.t += 10 * n;
    *received = n;
    return hal::Status::kOk;
  }
  void flush_input() override {
    Outside o;
    pending_.clear();
    pos_ = 0;
    burst_.clear();
    emu_.take_due(~0ull, &burst_);
  }
  hal::Status set_baud(std::uint32_t) override { return hal::Status::kOk; }
  std::uint32_t baud() const override { return 1000000; }

  const WireCheck& check() const { return check_; }
  std::uint64_t dropped_replies = 0, flipped_bytes = 0, silenced_packets = 0;

 private:
  void inject(const std::vector<std::uint8_t>& in, std::vector<std::uint8_t>* out) {
    if (in.empty()) return;
    switch (fault_) {
      case BusFault::kNone:
        out->insert(out->end(), in.begin(), in.end());
        return;
      case BusFault::kSilent:
        ++dropped_replies;
        return;
      case BusFault::kDrop:
        if (rng_.uniform() < 0.1f) {
          ++dropped_replies;
          return;
        }
        out->insert(out->end(), in.begin(), in.end());
        return;
      case BusFault::kCorrupt:
        for (std::uint8_t b : in) {
          if (rng_.uniform() < 1e-3f) {
            b ^= static_cast<std::uint8_t>(1u << (rng_.next() % 8));
            ++flipped_bytes;
          }
          out->push_back(b);
        }
        return;
      case BusFault::kServoSilent: {
        // Status packets FF FF ID LEN ...: servo 4's are left out.
        std::size_t i = 0;
        while (i < in.size()) {
          if (i + 3 < in.size() && in[i] == 0xFF && in[i + 1] == 0xFF) {
            const std::size_t size = static_cast<std::size_t>(in[i + 3]) + 4;
            const std::size_t end = std::min(in.size(), i + size);
            if (in[i + 2] == cal_.ids[3]) {
              ++silenced_packets;
            } else {
              out->insert(out->end(), in.begin() + static_cast<long>(i), in.begin() + static_cast<long>(end));
            }
            i = end;
          } else {
            out->push_back(in[i++]);
          }
        }
        return;
      }
    }
  }
  // SYNC WRITE (FF FF FE LEN 83 ADDR L [ID D0..DL-1]... CHK) of the goal position (42).
  void check_goals(const std::uint8_t* d, std::size_t n) {
    if (n < 8 || d[0] != 0xFF || d[1] != 0xFF || d[2] != fe::kBroadcastId ||
        d[4] != static_cast<std::uint8_t>(fe::Instruction::kSyncWrite) || d[5] != fe::reg::kGoalPosition)
      return;
    const int len = d[6];
    if (len < 2) return;
    ++check_.goal_writes;
    for (std::size_t p = 7; p + static_cast<std::size_t>(len) < n; p += static_cast<std::size_t>(len) + 1) {
      const int id = d[p];
      int j = -1;
      for (int k = 0; k < kJ; ++k)
        if (cal_.ids[k] == id) j = k;
      if (j < 0) continue;
      const int goal = d[p + 1] | (d[p + 2] << 8);
      if (goal < cal_.joint[j].range_min || goal > cal_.joint[j].range_max) ++check_.position_violations;
      if (have_[j] >= 1) {
        const int step = goal - last_[j];
        check_.max_step_counts = std::max(check_.max_step_counts, std::abs(step));
        if (std::abs(step) > max_step_ + 1.0) ++check_.velocity_violations;
        if (have_[j] >= 2) {
          const int accel = step - (last_[j] - prev_[j]);
          check_.max_accel_counts = std::max(check_.max_accel_counts, std::abs(accel));
          if (std::abs(accel) > max_accel_ + 2.0) ++check_.acceleration_violations;
        }
      }
      prev_[j] = last_[j];
      last_[j] = goal;
      if (have_[j] < 2) ++have_[j];
    }
  }

  sim::ServoEmulator& emu_;
  SimClock& clock_;
  const so101::Calibration& cal_;
  double max_step_, max_accel_;
  BusFault fault_ = BusFault::kNone;
  Pcg32 rng_{20261221};
  std::vector<std::uint8_t> pending_, burst_;
  std::size_t pos_ = 0;
  WireCheck check_;
  int last_[kJ] = {}, prev_[kJ] = {}, have_[kJ] = {};
};

// The policy side: StandInPolicy behind the tick's faults (NaN, out of range, a lost link).
class FaultyPolicy final : public hal::PolicyLink {
 public:
  explicit FaultyPolicy(std::uint64_t seed) : inner_(seed) {}
  hal::PolicyStatus infer(const hal::PolicyRequest& r, float* out, int capacity, std::uint32_t deadline_us) override {
    if (link_lost) {
      ++lost;
      return hal::PolicyStatus::kTimeout;
    }
    const hal::PolicyStatus s = inner_.infer(r, out, capacity, deadline_us);
    if (s != hal::PolicyStatus::kOk) return s;
    const int count = r.candidates * r.chunk_length * r.action_dim;
    if (r.cycle % 13 == 5) {
      out[(r.cycle * 7919u) % static_cast<unsigned>(count)] = std::nanf("");
      ++nan_batches;
    } else if (r.cycle % 17 == 7) {
      for (int i = 0; i < count; i += 3) out[i] = (i / 3) % 2 ? 1000.0f : -1000.0f;
      ++out_of_range_batches;
    }
    return hal::PolicyStatus::kOk;
  }
  const char* name() const override { return "stand-in (faulty)"; }
  bool link_lost = false;
  std::uint64_t lost = 0, nan_batches = 0, out_of_range_batches = 0;

 private:
  firmware::StandInPolicy inner_;
};

struct MemorySample {
  long tick = 0;
  long rss_kib = 0;
  long heap_in_use = 0;  // mallinfo2 uordblks
};

long rss_kib() {
  static char buf[256];
  const int fd = open("/proc/self/statm", O_RDONLY);
  if (fd < 0) return -1;
  const ssize_t n = read(fd, buf, sizeof buf - 1);
  close(fd);
  if (n <= 0) return -1;
  buf[n] = 0;
  long size = 0, resident = 0;
  if (std::sscanf(buf, "%ld %ld", &size, &resident) != 2) return -1;
  return resident * (sysconf(_SC_PAGESIZE) / 1024);
}

// Static storage, as on a board.
alignas(16) std::uint8_t g_model_file[640 * 1024];
Model g_model;
Cycle g_cycle;
firmware::PolicyChannel<Caps> g_channel;

int usage() {
  std::fprintf(stderr,
               "usage: dreamchunk-soak [--ticks N] [--candidates N] [--seed S] [--quiet]\n"
               "  --ticks N       ticks to run (default 1000000: 9.3 h of the arm's time at 30 Hz)\n"
               "  --candidates N  N (default 10, at most %d)\n"
               "  --seed S        the policy stand-in's seed (default 1)\n"
               "Exit: 0 no allocation after start-up, no limit broken, no tick missed; 1 otherwise; 2 usage.\n",
               so101::kMaxCandidates);
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  long ticks = 1000000;
  int candidates = 10;
  std::uint64_t seed = 1;
  bool quiet = false;
  for (int i = 1; i < argc; ++i) {
    const bool has = i + 1 < argc;
    if (std::strcmp(argv[i], "--quiet") == 0) quiet = true;
    else if (has && std::strcmp(argv[i], "--ticks") == 0) ticks = std::atol(argv[++i]);
    else if (has && std::strcmp(argv[i], "--candidates") == 0) candidates = std::atoi(argv[++i]);
    else if (has && std::strcmp(argv[i], "--seed") == 0) seed = std::strtoull(argv[++i], nullptr, 10);
    else return usage();
  }
  if (ticks < kTicksPerSchedule || candidates < 1 || candidates > so101::kMaxCandidates) return usage();

  // ---- start-up: allocations allowed ----
  so101::Calibration cal;
  for (int j = 0; j < kJ; ++j) {
    cal.joint[j].range_min = 1024;
    cal.joint[j].range_max = 3072;
  }
  sim::EmuConfig ec;
  ec.pace = false;
  ec.seed = seed;
  sim::ServoEmulator emu(ec);
  SimClock clock;
  const float dt = 1.0f / static_cast<float>(so101::kControlHz);
  const double counts_per_rad = 4096.0 / (2.0 * 3.14159265358979323846);
  const double max_step = so101::kServoMaxSpeedRadS * dt * counts_per_rad;
  const double max_accel = so101::kServoMaxAccelRadS2 * dt * dt * counts_per_rad;
  FaultyWire wire(emu, clock, cal, max_step, max_accel);
  fe::FeetechBus bus(wire, clock);
  so101::So101Board board(bus, nullptr, cal);
  for (int j = 0; j < kJ; ++j) {
    fe::ServoSettings s;
    s.min_angle_limit = cal.joint[j].range_min;
    s.max_angle_limit = cal.joint[j].range_max;
    if (bus.configure(cal.ids[j], s) != hal::Status::kOk) {
      std::printf("dreamchunk-soak: servo %d does not configure\n", cal.ids[j]);
      return 2;
    }
  }
  std::uint16_t start[kJ];
  if (bus.read_positions(cal.ids, kJ, start) != hal::Status::kOk ||
      bus.write_goal_positions(cal.ids, kJ, start) != hal::Status::kOk ||
      bus.torque_enable(cal.ids, kJ, true) != hal::Status::kOk) {
    std::printf("dreamchunk-soak: bring-up failed\n");
    return 2;
  }
  const ModelDims dims = test::jepa_dims(board.observation_dim(), kJ, 128, 64, so101::kLatent, 64, 64, 128);
  const std::size_t size = test::make_seeded_model(ModelKind::kJepa, dims, 3, g_model_file, sizeof g_model_file);
  ModelView view;
  Error e = parse_model(ByteSpan{g_model_file, size}, &view);
  if (e == Error::kOk) e = g_model.bind(view);
  CycleConfig cc;
  cc.candidates = candidates;
  cc.chunk_length = so101::kChunkLength;
  cc.execution_horizon = so101::kExecutionHorizon;
  cc.inference_delay = 1;
  Source source(g_cycle, g_channel, clock);
  if (e == Error::kOk) e = source.restart(cc, &g_model);
  firmware::ControlLoop<so101::So101Board, so101::kMaxObservation, kJ> loop(board, source, kJ);
  if (e == Error::kOk) e = loop.enable_safety(board.safety_config(dt));
  firmware::Supervisor supervisor;
  if (e == Error::kOk) e = supervisor.configure(firmware::so101_supervisor_config(static_cast<float>(so101::kControlHz)));
  firmware::PolicyLinkWatch link_watch(static_cast<std::uint32_t>(so101::kControlHz / 2));  // 0.5 s, as the firmware
  // As dreamchunk-so101: the filter continues from the held goal after a hold, and back from
  // a fault restarts at the goals the servos hold, read back.
  struct ResumeListener final : firmware::SupervisorListener {
    so101::So101Board* arm = nullptr;
    firmware::ControlLoop<so101::So101Board, so101::kMaxObservation, kJ>* control = nullptr;
    void supervisor_changed(const firmware::Supervisor& s) override {
      for (int i = 0; i < s.transitions(); ++i) {
        const firmware::SupervisorTransition& t = s.transition(i);
        float held[kJ];
        if (t.to == firmware::SupervisorState::kHoming && t.from == firmware::SupervisorState::kFault &&
            arm->read_goals(held) == hal::Status::kOk)
          control->resume_at(held);
      }
    }
  } resume_listener;
  resume_listener.arm = &board;
  resume_listener.control = &loop;
  loop.set_supervisor(&supervisor, &resume_listener);
  loop.set_resume_from_command(true);
  if (e != Error::kOk) {
    std::printf("dreamchunk-soak: %s\n", error_name(e));
    return 2;
  }
  FaultyPolicy policy(seed);
  static MemorySample samples[12];
  int n_samples = 0;
  std::uint64_t missed_ticks = 0, late_serves = 0, max_tick_bus_us = 0;
  long serve_at = -1;  // the tick after which the pending request is served
  std::uint32_t served_posts = 0;
  bool overran = false;

  std::printf("soak ticks=%ld N=%d H=%d s=%d d=%d obs=%d latent=%d (seeded JEPA), 30 Hz simulated\n", ticks, candidates,
              cc.chunk_length, cc.execution_horizon, cc.inference_delay, board.observation_dim(), g_model.latent_dim());
  std::fflush(stdout);
  // The sampling's own first use (sscanf, mallinfo2) costs the process about 128 KiB of
  // RSS once: done here, so that the samples show the firmware's memory alone.
  (void)rss_kib();
  (void)mallinfo2();
  const long baseline_tick = std::max<long>(ticks / 100, kTicksPerSchedule);
  const std::uint64_t t0 = clock.t;
  if (!quiet) std::fprintf(stderr, "soak: 0 / %ld ticks, rss %ld KiB\n", ticks, rss_kib());  // stderr's first use
  g_counting = true;  // ---- from here on every allocation is counted ----
  for (long t = 0; t < ticks; ++t) {
    const std::uint64_t tick_start = t0 + static_cast<std::uint64_t>(t) * kPeriodUs;
    {
      Outside o;
      if (clock.t < tick_start) clock.t = tick_start;
      wire.set_fault(bus_fault_at(static_cast<int>(t)));
      policy.link_lost = link_lost_at(static_cast<int>(t));
    }
    const std::uint64_t begun = clock.t;
    // The evidence as dreamchunk-so101 gathers it (the loop adds the bus read's status).
    firmware::SupervisorInputs evidence;
    evidence.started = true;
    evidence.homed = true;
    {
      const firmware::PolicyCounters& pc = g_channel.counters();
      std::uint32_t failed = 0;
      for (int i = 1; i < firmware::kPolicyStatusCount; ++i) failed += pc.failed[i];
      const std::uint32_t age = g_cycle.request_pending() ? g_cycle.telemetry().tick - g_cycle.request().tick : 0;
      evidence.policy_link_ok = link_watch.update(age, pc.batches_submitted, failed);
    }
    evidence.batch_late = g_cycle.telemetry().late;
    evidence.tick_overrun = overran;
    loop.tick(evidence);
    if (!loop.commanded()) board.hold();  // no command: the servos get their goals again (real time)
    // The policy side, in this thread: a new request is answered one tick later (d = 1),
    // every 11th two d later (a late batch).
    const std::uint32_t posted = g_channel.counters().requests_posted;
    if (posted != served_posts) {
      served_posts = posted;
      const bool late = posted % 11 == 3;
      serve_at = t + (late ? 1 : 0);
      if (late) ++late_serves;
    }
    if (serve_at == t) {
      g_channel.serve_once(policy, 2000000, clock);
      serve_at = -1;
    }
    {
      Outside o;
      const std::uint64_t bus_us = clock.t - begun;
      if (bus_us > max_tick_bus_us) max_tick_bus_us = bus_us;
      overran = clock.t > tick_start + kPeriodUs;
      if (overran) ++missed_ticks;
      // Memory: a baseline once start-up and one whole fault schedule are behind (every
      // code path has run), then every tenth of the run.
      if (t + 1 == baseline_tick || (t + 1 > baseline_tick && (t + 1) % (ticks / 10) == 0)) {
        if (n_samples < 12) samples[n_samples++] = MemorySample{t + 1, rss_kib(), static_cast<long>(mallinfo2().uordblks)};
      }
      if (!quiet && (t + 1) % (ticks / 10) == 0) {
        std::fprintf(stderr, "soak: %ld / %ld ticks, firmware allocations %llu, rss %ld KiB\n", t + 1, ticks,
                     static_cast<unsigned long long>(g_firmware_allocs), rss_kib());
      }
    }
  }
  g_counting = false;

  const firmware::LoopCounters& lc = loop.counters();
  const SafetyCounters& sf = loop.safety().counters();
  const fe::FeetechCounters& bc = bus.counters();
  const firmware::PolicyCounters& pc = g_channel.counters();
  const CycleCounters& cyc = g_cycle.counters();
  const WireCheck& wc = wire.check();
  const std::uint64_t violations = wc.position_violations + wc.velocity_violations + wc.acceleration_violations;
  std::printf("faults: replies_dropped=%llu bytes_flipped=%llu servo4_packets_silenced=%llu bus_timeouts=%u "
              "bad_checksums=%u retries=%u link_lost_requests=%llu nan_batches=%llu out_of_range_batches=%llu "
              "late_batches=%llu\n",
              static_cast<unsigned long long>(wire.dropped_replies), static_cast<unsigned long long>(wire.flipped_bytes),
              static_cast<unsigned long long>(wire.silenced_packets), bc.timeouts, bc.bad_checksums, bc.retries,
              static_cast<unsigned long long>(policy.lost), static_cast<unsigned long long>(policy.nan_batches),
              static_cast<unsigned long long>(policy.out_of_range_batches),
              static_cast<unsigned long long>(late_serves));
  std::printf("firmware: ticks=%u acted=%u hold=%u observe_errors=%u command_errors=%u batches_submitted=%u "
              "rejected_batches=%u policy_timeouts=%u late_ticks=%u safety_position_clamped=%u "
              "safety_velocity_limited=%u safety_acceleration_limited=%u safety_braking_ticks=%u\n",
              lc.ticks, lc.ticks - lc.hold_ticks, lc.hold_ticks, lc.observe_errors, lc.command_errors,
              pc.batches_submitted, pc.rejected_by_cycle, pc.failed[static_cast<int>(hal::PolicyStatus::kTimeout)],
              cyc.late_ticks, sf.position_clamped, sf.velocity_limited, sf.acceleration_limited, sf.braking_ticks);
  std::printf("wire: goal_writes=%llu position_violations=%llu velocity_violations=%llu acceleration_violations=%llu "
              "max_step_counts=%d (limit %.1f) max_accel_counts=%d (limit %.1f)\n",
              static_cast<unsigned long long>(wc.goal_writes), static_cast<unsigned long long>(wc.position_violations),
              static_cast<unsigned long long>(wc.velocity_violations),
              static_cast<unsigned long long>(wc.acceleration_violations), wc.max_step_counts, max_step,
              wc.max_accel_counts, max_accel);
  const firmware::SupervisorCounters& sc = supervisor.counters();
  std::printf("supervisor: state=%s transitions=%u safe_holds=%u faults=%u recoveries=%u recovery_ticks_max=%u "
              "ticks_run=%u ticks_safe_hold=%u ticks_fault=%u ticks_homing=%u gated_actions=%u",
              firmware::supervisor_state_name(supervisor.state()), sc.transitions, sc.safe_holds, sc.faults,
              sc.recoveries, sc.max_recovery_ticks, sc.state_ticks[static_cast<int>(firmware::SupervisorState::kRun)],
              sc.state_ticks[static_cast<int>(firmware::SupervisorState::kSafeHold)],
              sc.state_ticks[static_cast<int>(firmware::SupervisorState::kFault)],
              sc.state_ticks[static_cast<int>(firmware::SupervisorState::kHoming)], lc.gated_actions);
  for (int i = 1; i < firmware::kFaultCauseCount; ++i)
    std::printf(" %s=%u", firmware::fault_cause_name(static_cast<firmware::FaultCause>(i)), sc.entries[i]);
  std::printf("\n");
  std::printf("memory:");
  for (int i = 0; i < n_samples; ++i)
    std::printf(" tick %ld rss %ld KiB heap %ld B;", samples[i].tick, samples[i].rss_kib, samples[i].heap_in_use);
  std::printf("\n");
  // Growth from the baseline (the first sample) to the end.
  const long rss_growth = n_samples > 1 ? samples[n_samples - 1].rss_kib - samples[0].rss_kib : 0;
  const long heap_growth = n_samples > 1 ? samples[n_samples - 1].heap_in_use - samples[0].heap_in_use : 0;
  std::printf("summary ticks=%ld firmware_allocations=%llu emulator_allocations=%llu rss_growth_kib=%ld "
              "heap_growth_bytes=%ld violations=%llu missed_ticks=%llu max_tick_bus_us=%llu\n",
              ticks, static_cast<unsigned long long>(g_firmware_allocs),
              static_cast<unsigned long long>(g_outside_allocs), rss_growth, heap_growth,
              static_cast<unsigned long long>(violations), static_cast<unsigned long long>(missed_ticks),
              static_cast<unsigned long long>(max_tick_bus_us));
  return g_firmware_allocs == 0 && violations == 0 && missed_ticks == 0 ? 0 : 1;
}
