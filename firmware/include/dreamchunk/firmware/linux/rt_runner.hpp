// The Linux real-time runner of the firmwares (issue 17 item 5, docs/realtime.md):
//
//   rt_setup(RtOptions)   SCHED_FIFO at a priority, mlockall(MCL_CURRENT | MCL_FUTURE),
//                         malloc kept from returning memory to the kernel, and the stack
//                         pre-faulted, each when permitted; RtStatus says which took and,
//                         for each refusal, why and what grants it (print_rt_status).
//   PeriodicTimer         absolute-deadline pacing: clock_nanosleep(TIMER_ABSTIME) on
//                         CLOCK_MONOTONIC, deadlines k x period from the start (no drift).
//                         A tick that ends past its next deadline is an overrun: the periods
//                         it ran over are skipped and counted (missed cycles), never caught up
//                         by a burst of late ticks.
//   LatencyHistogram      fixed 1 us bins (no heap): wake-up latency (the time from the
//                         deadline to the return of clock_nanosleep) and tick duration,
//                         p50 / p99 / max.
//
// Static storage only; nothing here allocates (the histograms are members, the stack is
// pre-faulted with a local array).
#pragma once

#include <errno.h>
#include <malloc.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include <cstdint>
#include <cstdio>
#include <cstring>

namespace dc {
namespace firmware {
namespace linux_fw {

inline std::uint64_t monotonic_ns() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::uint64_t>(ts.tv_sec) * 1000000000ull + static_cast<std::uint64_t>(ts.tv_nsec);
}

inline void sleep_until_ns(std::uint64_t t_ns) {
  timespec ts{static_cast<time_t>(t_ns / 1000000000ull), static_cast<long>(t_ns % 1000000000ull)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

struct RtOptions {
  int fifo_priority = 0;                      // 1..99: SCHED_FIFO at this priority; 0: leave the policy
  bool lock_memory = false;                   // mlockall(MCL_CURRENT | MCL_FUTURE) + malloc kept
  std::size_t prefault_stack_bytes = 256 * 1024;  // touched once, with lock_memory (stays resident)
  int cpu = -1;                               // >= 0: pin the calling thread to this CPU
};

struct RtStatus {
  bool fifo = false;
  int fifo_errno = 0;
  bool locked = false;
  int lock_errno = 0;
  bool malloc_kept = false;
  bool stack_prefaulted = false;
  bool pinned = false;
  int pin_errno = 0;
};

namespace detail {
// Touches `bytes` of stack below the caller's frame, one write per page, so that those
// pages are resident (and, after mlockall, locked) before the first tick needs them.
__attribute__((noinline)) inline void prefault_stack(std::size_t bytes) {
  constexpr std::size_t kChunk = 64 * 1024;
  volatile unsigned char buf[kChunk];
  for (std::size_t i = 0; i < kChunk; i += 4096) buf[i] = 0;
  buf[kChunk - 1] = 0;
  if (bytes > kChunk) prefault_stack(bytes - kChunk);  // recursion: each level its own 64 KiB
  buf[0] = buf[1];  // used after the call: no tail call may reuse this frame
}
}  // namespace detail

// Applies the options to the calling thread / process. Never fails: each refusal is in
// the status (a firmware runs without real-time priority on a development machine).
inline RtStatus rt_setup(const RtOptions& o) {
  RtStatus s;
  if (o.cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(o.cpu, &set);
    s.pinned = sched_setaffinity(0, sizeof set, &set) == 0;
    if (!s.pinned) s.pin_errno = errno;
  }
  if (o.lock_memory) {
    s.locked = mlockall(MCL_CURRENT | MCL_FUTURE) == 0;
    if (!s.locked) s.lock_errno = errno;
    // Freed memory stays in the process (and locked): no trim, no mmap for large blocks,
    // so an allocation after start-up (there should be none) never page-faults.
    s.malloc_kept = mallopt(M_TRIM_THRESHOLD, -1) == 1 && mallopt(M_MMAP_MAX, 0) == 1;
    if (o.prefault_stack_bytes > 0) {
      detail::prefault_stack(o.prefault_stack_bytes);
      s.stack_prefaulted = true;
    }
  }
  if (o.fifo_priority > 0) {
    sched_param sp{};
    sp.sched_priority = o.fifo_priority;
    s.fifo = sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
    if (!s.fifo) s.fifo_errno = errno;
  }
  return s;
}

// One line per requested item: what took, and for a refusal why and what would grant it.
inline void print_rt_status(const RtOptions& o, const RtStatus& s, std::FILE* f) {
  if (o.fifo_priority > 0) {
    if (s.fifo)
      std::fprintf(f, "realtime SCHED_FIFO priority=%d: ok\n", o.fifo_priority);
    else
      std::fprintf(f,
                   "realtime SCHED_FIFO priority=%d: refused (%s): run as root, or grant CAP_SYS_NICE "
                   "(setcap cap_sys_nice+ep BINARY) or an rtprio limit (/etc/security/limits.conf: USER - rtprio 80); "
                   "the tick runs at normal priority\n",
                   o.fifo_priority, std::strerror(s.fifo_errno));
  }
  if (o.lock_memory) {
    if (s.locked)
      std::fprintf(f, "realtime mlockall: ok (malloc kept=%s, stack pre-faulted=%zu KiB)\n", s.malloc_kept ? "yes" : "no",
                   o.prefault_stack_bytes / 1024);
    else
      std::fprintf(f,
                   "realtime mlockall: refused (%s): grant CAP_IPC_LOCK or raise the memlock limit (ulimit -l; "
                   "/etc/security/limits.conf: USER - memlock unlimited); pages may fault during a tick\n",
                   std::strerror(s.lock_errno));
  }
  if (o.cpu >= 0) {
    if (s.pinned)
      std::fprintf(f, "realtime cpu=%d: pinned\n", o.cpu);
    else
      std::fprintf(f, "realtime cpu=%d: refused (%s)\n", o.cpu, std::strerror(s.pin_errno));
  }
}

// Latencies in 1 us bins up to kBins - 1 us; above that, one overflow bin (the maximum is
// kept exactly).
class LatencyHistogram {
 public:
  static constexpr int kBins = 20000;  // 20 ms

  void record(std::uint64_t ns) {
    const std::uint64_t us = ns / 1000u;
    ++bins_[us < static_cast<std::uint64_t>(kBins) ? us : kBins];
    ++count_;
    if (ns > max_ns_) max_ns_ = ns;
    sum_ns_ += ns;
  }
  void clear() { *this = LatencyHistogram(); }
  std::uint64_t count() const { return count_; }
  std::uint64_t max_ns() const { return max_ns_; }
  double mean_us() const { return count_ ? static_cast<double>(sum_ns_) / static_cast<double>(count_) / 1000.0 : 0.0; }
  // The smallest bin edge (us) at or below which at least a fraction p of the samples
  // lie: the upper edge of the bin holding the ceil(p n)-th sample; samples in the
  // overflow bin report the maximum.
  double percentile_us(double p) const {
    if (count_ == 0) return 0.0;
    std::uint64_t rank = static_cast<std::uint64_t>(p * static_cast<double>(count_) + 0.999999);
    if (rank < 1) rank = 1;
    if (rank > count_) rank = count_;
    std::uint64_t seen = 0;
    for (int b = 0; b < kBins; ++b) {
      seen += bins_[b];
      if (seen >= rank) return static_cast<double>(b + 1);
    }
    return static_cast<double>(max_ns_) / 1000.0;
  }

 private:
  std::uint32_t bins_[kBins + 1] = {};
  std::uint64_t count_ = 0, max_ns_ = 0, sum_ns_ = 0;
};

// Where the next tick starts after a tick that ended at `now`, given the deadline it was
// due to end by: the first deadline k x period after `deadline` that is still ahead of
// now. *missed is the number of periods skipped (0 on time). Pure, for tests.
inline std::uint64_t next_deadline(std::uint64_t deadline, std::uint64_t now, std::uint64_t period, std::uint32_t* missed) {
  *missed = 0;
  if (now < deadline || period == 0) return deadline;
  const std::uint64_t late = now - deadline;
  const std::uint64_t k = late / period + 1;  // periods to skip so that the deadline is ahead
  *missed = static_cast<std::uint32_t>(k);
  return deadline + k * period;
}

struct TimerCounters {
  std::uint64_t cycles = 0;         // waits
  std::uint64_t overruns = 0;       // ticks that ended past their next deadline
  std::uint64_t missed_cycles = 0;  // periods skipped because of them
};

// Absolute-deadline pacing on CLOCK_MONOTONIC. start() sets the first deadline one period
// from now; wait() ends a tick: sleeps until its deadline (or, after an overrun, skips the
// missed periods), records the wake-up latency and the tick's duration, and returns the
// number of periods skipped.
class PeriodicTimer {
 public:
  void start(std::uint64_t period_ns) {
    period_ns_ = period_ns;
    tick_start_ns_ = monotonic_ns();
    deadline_ns_ = tick_start_ns_ + period_ns;
  }
  std::uint32_t wait() {
    const std::uint64_t now = monotonic_ns();
    ++counters_.cycles;
    duration_.record(now - tick_start_ns_);
    std::uint32_t missed = 0;
    if (now >= deadline_ns_) {
      deadline_ns_ = next_deadline(deadline_ns_, now, period_ns_, &missed);
      ++counters_.overruns;
      counters_.missed_cycles += missed;
    }
    sleep_until_ns(deadline_ns_);
    tick_start_ns_ = monotonic_ns();
    wakeup_.record(tick_start_ns_ - deadline_ns_);
    deadline_ns_ += period_ns_;
    return missed;
  }
  std::uint64_t period_ns() const { return period_ns_; }
  std::uint64_t tick_start_ns() const { return tick_start_ns_; }
  const TimerCounters& counters() const { return counters_; }
  const LatencyHistogram& wakeup() const { return wakeup_; }      // deadline -> running
  const LatencyHistogram& duration() const { return duration_; }  // tick start -> wait()

 private:
  std::uint64_t period_ns_ = 0, deadline_ns_ = 0, tick_start_ns_ = 0;
  TimerCounters counters_;
  LatencyHistogram wakeup_, duration_;
};

// One line: "jitter ticks=N wakeup_us_p50=.. p99=.. max=.. tick_us_p50=.. p99=.. max=.. overruns=.. missed_cycles=.."
inline void print_jitter(const PeriodicTimer& t, std::FILE* f) {
  const LatencyHistogram& w = t.wakeup();
  const LatencyHistogram& d = t.duration();
  std::fprintf(f,
               " jitter_ticks=%llu wakeup_us_p50=%.0f wakeup_us_p99=%.0f wakeup_us_max=%.1f tick_us_p50=%.0f "
               "tick_us_p99=%.0f tick_us_max=%.1f overruns=%llu missed_cycles=%llu",
               static_cast<unsigned long long>(t.counters().cycles), w.percentile_us(0.5), w.percentile_us(0.99),
               static_cast<double>(w.max_ns()) / 1000.0, d.percentile_us(0.5), d.percentile_us(0.99),
               static_cast<double>(d.max_ns()) / 1000.0, static_cast<unsigned long long>(t.counters().overruns),
               static_cast<unsigned long long>(t.counters().missed_cycles));
}

}  // namespace linux_fw
}  // namespace firmware
}  // namespace dc
