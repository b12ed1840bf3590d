// The Linux real-time runner (firmware/include/dreamchunk/firmware/linux/rt_runner.hpp):
// the deadline arithmetic after an overrun, the latency histogram's percentiles, the
// timer's counters on a real clock (an overrun made on purpose), and the set-up's
// reporting. Timing itself is measured by scripts/bench_jitter.sh, never asserted here.
#include <doctest/doctest.h>

#include <time.h>

#include <cerrno>
#include <cstdio>
#include <string>

#include "dreamchunk/firmware/linux/rt_runner.hpp"

using namespace dc::firmware::linux_fw;

TEST_CASE("next_deadline: on time keeps the deadline; an overrun skips every period it ran over") {
  std::uint32_t missed = 99;
  CHECK(next_deadline(1000, 999, 100, &missed) == 1000);
  CHECK(missed == 0);
  CHECK(next_deadline(1000, 0, 100, &missed) == 1000);
  CHECK(missed == 0);
  // Ending at the deadline is too late for the tick that starts there.
  CHECK(next_deadline(1000, 1000, 100, &missed) == 1100);
  CHECK(missed == 1);
  CHECK(next_deadline(1000, 1099, 100, &missed) == 1100);
  CHECK(missed == 1);
  CHECK(next_deadline(1000, 1100, 100, &missed) == 1200);
  CHECK(missed == 2);
  CHECK(next_deadline(1000, 1350, 100, &missed) == 1400);
  CHECK(missed == 4);
  // The grid never drifts: every deadline stays deadline + k x period, and is ahead of now.
  for (std::uint64_t now = 1000; now < 5000; now += 37) {
    const std::uint64_t d = next_deadline(1000, now, 100, &missed);
    CHECK((d - 1000) % 100 == 0);
    CHECK(d > now);
    CHECK(d - now <= 100);
    CHECK(d == 1000 + static_cast<std::uint64_t>(missed) * 100);
  }
}

TEST_CASE("LatencyHistogram: percentiles within one bin of the exact order statistic; the overflow reports the max") {
  static LatencyHistogram h;  // 80 KB: static, as in the firmware
  h.clear();
  CHECK(h.percentile_us(0.5) == 0.0);
  // 1000 samples: 0.5, 1.5, ..., 999.5 us.
  for (int i = 0; i < 1000; ++i) h.record(static_cast<std::uint64_t>(i) * 1000u + 500u);
  CHECK(h.count() == 1000);
  CHECK(h.max_ns() == 999500u);
  CHECK(h.mean_us() == doctest::Approx(500.0));
  const struct {
    double p, exact_us;
  } cases[] = {{0.5, 499.5}, {0.99, 989.5}, {0.001, 0.5}, {1.0, 999.5}};
  for (const auto& c : cases) {
    CAPTURE(c.p);
    const double v = h.percentile_us(c.p);
    CHECK(v >= c.exact_us);
    CHECK(v <= c.exact_us + 1.0);
  }
  // Samples beyond the last bin: the percentile that falls among them is the maximum.
  h.clear();
  for (int i = 0; i < 98; ++i) h.record(10000);
  h.record(30000000);
  h.record(45000000);
  CHECK(h.percentile_us(0.5) == 11.0);
  CHECK(h.percentile_us(1.0) == doctest::Approx(45000.0));
  CHECK(h.percentile_us(0.99) == doctest::Approx(45000.0));
}

TEST_CASE("PeriodicTimer: counts every wait, never wakes early, and skips the periods an overrun took") {
  static PeriodicTimer t;
  const std::uint64_t period = 2000000;  // 2 ms
  const std::uint64_t t0 = monotonic_ns();
  t.start(period);
  for (int i = 0; i < 20; ++i) t.wait();
  // One tick that takes 3.5 periods: at least 3 periods are missed (more on a loaded machine).
  const timespec nap{0, static_cast<long>(period * 7 / 2)};
  nanosleep(&nap, nullptr);
  const std::uint32_t missed = t.wait();
  CHECK(missed >= 3);
  for (int i = 0; i < 5; ++i) t.wait();
  const std::uint64_t elapsed = monotonic_ns() - t0;
  const TimerCounters& c = t.counters();
  CHECK(c.cycles == 26);
  CHECK(t.wakeup().count() == 26);
  CHECK(t.duration().count() == 26);
  CHECK(c.overruns >= 1);
  CHECK(c.missed_cycles >= missed);
  // Absolute deadlines: every wake is at or after its deadline, so the run took at least
  // one period per wait plus every skipped period.
  CHECK(elapsed >= (c.cycles + c.missed_cycles) * period);
}

TEST_CASE("rt_setup: nothing asked, nothing done; each request either takes or names its errno") {
  const RtStatus none = rt_setup(RtOptions());
  CHECK_FALSE(none.fifo);
  CHECK_FALSE(none.locked);
  CHECK_FALSE(none.pinned);
  CHECK(none.fifo_errno == 0);
  RtOptions o;
  o.cpu = 0;
  const RtStatus pin = rt_setup(o);
  CHECK((pin.pinned ? pin.pin_errno == 0 : pin.pin_errno != 0));
  // The report names each refusal; nothing requested, nothing printed.
  char buf[2048] = {};
  std::FILE* f = fmemopen(buf, sizeof buf, "w");
  REQUIRE(f != nullptr);
  print_rt_status(RtOptions(), none, f);
  std::fclose(f);
  CHECK(buf[0] == '\0');
  RtStatus refused;
  refused.fifo_errno = EPERM;
  refused.lock_errno = ENOMEM;
  RtOptions both;
  both.fifo_priority = 50;
  both.lock_memory = true;
  f = fmemopen(buf, sizeof buf, "w");
  REQUIRE(f != nullptr);
  print_rt_status(both, refused, f);
  std::fclose(f);
  const std::string text(buf);
  CHECK(text.find("SCHED_FIFO priority=50: refused (Operation not permitted)") != std::string::npos);
  CHECK(text.find("CAP_SYS_NICE") != std::string::npos);
  CHECK(text.find("mlockall: refused (Cannot allocate memory)") != std::string::npos);
  CHECK(text.find("memlock") != std::string::npos);
}
