// The fault study's pieces (docs/faults.md): the independent limit checker catches a
// hand-built violation of each kind and passes a sequence at its limits; the injectors do
// exactly what the scenarios say; a short in-process cell runs the real tick path.
#include <doctest/doctest.h>

#include <bitset>
#include <cmath>
#include <vector>

#include "faults/fault_study.hpp"
#include "faults/injectors.hpp"
#include "faults/limit_checker.hpp"

using namespace dc;
using namespace dc::sim;

namespace {

LimitCheckConfig one_joint(double q_min, double q_max, double v, double a, double j, double dt = 0.1) {
  LimitCheckConfig c;
  c.name = "test";
  c.dt_s = dt;
  c.joints.push_back(CheckedJoint{q_min, q_max, v, a, j});
  c.quantum = 1e-9;  // rounding of the decimal steps below
  return c;
}

LimitCheckCounts run(const LimitCheckConfig& c, const std::vector<double>& q) {
  LimitChecker k(c);
  for (double v : q) k.push(&v);
  return k.counts();
}

std::uint64_t of(const LimitCheckCounts& c, LimitKind k) { return c.violations[static_cast<int>(k)]; }

}  // namespace

TEST_CASE("checker: a sequence at the limits passes, each kind of violation is caught once") {
  // dt 0.1: velocity 1 rad/s = 0.1 per sample, acceleration 10 rad/s^2 = 0.1 per sample^2.
  const LimitCheckConfig c = one_joint(-1.0, 1.0, 1.0, 10.0, 0.0);
  // Accelerate at the limit to full speed, run, brake at the limit: all inside.
  const LimitCheckCounts ok = run(c, {0.0, 0.0, 0.1, 0.2, 0.3, 0.3});
  CHECK(ok.samples == 6);
  CHECK(of(ok, LimitKind::kVelocity) == 0);
  CHECK(of(ok, LimitKind::kAcceleration) == 0);
  // A step of 0.15 in one sample: velocity 1.5 rad/s > 1 (and an acceleration of 15).
  const LimitCheckCounts v = run(c, {0.0, 0.0, 0.15});
  CHECK(of(v, LimitKind::kVelocity) == 1);
  CHECK(of(v, LimitKind::kAcceleration) == 1);
  CHECK(of(v, LimitKind::kPosition) == 0);
  // Out of range by more than the quantum.
  CHECK(of(run(c, {0.9, 0.95, 1.0, 1.02}), LimitKind::kPosition) == 1);
  // A non-finite sample is its own kind and does not enter the history.
  CHECK(of(run(c, {0.0, NAN, 0.05}), LimitKind::kNonFinite) == 1);
  CHECK(run(c, {0.0, NAN, 0.05}).total() == 1);
  // restart(): a jump across an episode boundary is no violation.
  LimitChecker k(c);
  double a = 0.0, b = 0.9;
  k.push(&a);
  k.restart();
  k.push(&b);
  CHECK(k.counts().total() == 0);
}

TEST_CASE("checker: jerk and the quantization tolerance") {
  // dt 0.1, jerk 100 rad/s^3 = 0.1 per sample^3; no velocity / acceleration limit.
  const LimitCheckConfig c = one_joint(-10.0, 10.0, 0.0, 0.0, 100.0);
  // Third difference of 0, 0, 0, 0.2: 0.2 > 0.1.
  const LimitCheckCounts j = run(c, {0.0, 0.0, 0.0, 0.2});
  CHECK(of(j, LimitKind::kJerk) == 1);
  CHECK(j.worst_ratio[static_cast<int>(LimitKind::kJerk)] == doctest::Approx(2.0));
  // A quantum of 0.02: a third difference within 8 quanta over the limit passes.
  LimitCheckConfig q = c;
  q.quantum = 0.02;
  CHECK(of(run(q, {0.0, 0.0, 0.0, 0.2}), LimitKind::kJerk) == 0);
  CHECK(of(run(q, {0.0, 0.0, 0.0, 0.3}), LimitKind::kJerk) == 1);
  // A velocity step within 2 quanta over the limit passes (one count of rounding each side).
  LimitCheckConfig vq = one_joint(-10.0, 10.0, 1.0, 0.0, 0.0);
  vq.quantum = 0.01;
  CHECK(run(vq, {0.0, 0.12}).total() == 0);
  CHECK(run(vq, {0.0, 0.125}).total() == 1);
}

TEST_CASE("checker: a hand-built SO-101 goal sequence with one speed violation is caught at its sample") {
  // 30 Hz, the STS3215's 4.71 rad/s: 0.157 rad per tick; one count = 2 pi / 4096.
  LimitCheckConfig c = one_joint(-1.9, 1.9, 4.71, 38.96, 0.0, 1.0 / 30.0);
  c.quantum = 2.0 * M_PI / 4096.0;
  std::vector<double> q;
  double p = 0.0, v = 0.0;
  for (int k = 0; k < 60; ++k) {  // a legal ramp: accelerate at 38.96 rad/s^2 up to 4.71 rad/s
    v = std::min(4.71, v + 38.96 / 30.0);
    p += v / 30.0;
    q.push_back(std::min(p, 1.8));
  }
  LimitChecker k(c);
  for (std::size_t i = 0; i < q.size(); ++i) {
    double x = q[i];
    if (i == 10) x += 0.3;  // one goal 0.3 rad off the ramp
    k.push(&x);
  }
  CHECK(k.counts().violations[static_cast<int>(LimitKind::kVelocity)] >= 1);
  REQUIRE(!k.first_violations().empty());
  CHECK(k.first_violations()[0].find("sample 11") != std::string::npos);
}

TEST_CASE("checker: a jump after a lost target is counted apart, the same jump without one is a violation") {
  const LimitCheckConfig c = one_joint(-1.0, 1.0, 1.0, 10.0, 0.0);
  // The sender ramps at 0.05 per sample; the plant misses sample 3 (holds 0.1), then gets 0.25.
  const double q[5] = {0.0, 0.05, 0.1, 0.1, 0.25};
  const bool lost[5] = {false, false, false, true, false};
  LimitChecker k(c);
  for (int i = 0; i < 5; ++i) {
    const bool l = lost[i];
    k.push(&q[i], &l);
  }
  CHECK(k.counts().lost_samples == 1);
  CHECK(k.counts().total() == 0);
  CHECK(k.counts().lost_total() >= 1);
  LimitChecker plain(c);
  for (int i = 0; i < 5; ++i) plain.push(&q[i]);
  CHECK(plain.counts().total() == k.counts().lost_total());
}

TEST_CASE("byte corrupter: no flips at p = 0, one bit per flip, the rate it was given") {
  ByteCorrupter none(0.0, 1);
  std::vector<std::uint8_t> buf(10000, 0x5a);
  none.apply(buf.data(), buf.size());
  CHECK(none.flipped() == 0);
  for (std::uint8_t b : buf) CHECK(b == 0x5a);
  ByteCorrupter c(1e-2, 7);
  std::uint64_t bits = 0;
  for (int round = 0; round < 100; ++round) {
    std::vector<std::uint8_t> d(10000, 0x00);
    c.apply(d.data(), d.size());
    for (std::uint8_t b : d) {
      CHECK(std::bitset<8>(b).count() <= 1);
      bits += std::bitset<8>(b).count();
    }
  }
  CHECK(c.bytes() == 1000000);
  CHECK(bits == c.flipped());
  CHECK(c.flipped() > 9500);
  CHECK(c.flipped() < 10500);
}

TEST_CASE("policy faults: link loss, late, NaN and out-of-range batches only while active") {
  PolicyFaults link(FaultKind::kLinkLoss, 1);
  CHECK(link.link_up());
  link.set_active(true);
  CHECK_FALSE(link.link_up());
  CHECK(link.counters().refused_ticks == 1);

  PolicyFaults late(FaultKind::kLateBatches, 2);
  float chunk[21] = {};
  int extra = 0;
  late.on_batch(chunk, 21, &extra);
  CHECK(extra == 0);
  late.set_active(true);
  late.on_batch(chunk, 21, &extra);
  CHECK(extra == 4);  // 2 d ticks after the due tick

  PolicyFaults nan(FaultKind::kNanChunks, 1);
  nan.set_active(true);
  nan.on_batch(chunk, 21, &extra);
  int nans = 0;
  for (float v : chunk) nans += std::isnan(v) ? 1 : 0;
  CHECK(nans == 3);  // values 0, 7, 14

  PolicyFaults range(FaultKind::kOutOfRange, 1);
  range.set_active(true);
  range.on_batch(chunk, 21, &extra);
  for (int i = 0; i < 21; ++i) {
    CHECK(std::isfinite(chunk[i]));
    CHECK(std::fabs(chunk[i]) >= 1e4f);
  }
  CHECK(range.counters().poisoned_values == 21);
}

TEST_CASE("scenarios: names unique, bus faults on their bus, windows inside the episode") {
  const std::vector<FaultScenario>& s = fault_scenarios();
  REQUIRE(s.size() >= 10);
  CHECK(s[0].name == "none");
  for (std::size_t i = 0; i < s.size(); ++i) {
    for (std::size_t j = i + 1; j < s.size(); ++j) CHECK(s[i].name != s[j].name);
    CHECK(find_fault_scenario(s[i].name) == &s[i]);
  }
  const FaultScenario* b = find_fault_scenario("can_bus_off_50ms");
  REQUIRE(b != nullptr);
  CHECK_FALSE(b->applies(true));
  CHECK(b->applies(false));
  const FaultScenario* l = find_fault_scenario("link_loss_1s");
  REQUIRE(l != nullptr);
  CHECK(l->applies(true));
  CHECK(l->applies(false));
  CHECK_FALSE(l->active(1.99));
  CHECK(l->active(2.0));
  CHECK_FALSE(l->active(3.0));
}

TEST_CASE("one cell end to end: SO-101 over the emulated bus, out-of-range chunks, no violation") {
  FaultStudyConfig c;
  c.tasks = {"so101_pick_insert"};
  c.scenarios = {"out_of_range_chunks"};
  c.episodes = 1;
  c.jobs = 1;
  c.progress = false;
  c.models_dir = DC_SHIPPED_MODELS_DIR;
  FaultStudyResult r;
  std::string error;
  REQUIRE_MESSAGE(run_fault_study(c, &r, &error), error);
  REQUIRE(r.cells.size() == 1);
  const FaultCell& cell = r.cells[0];
  CHECK(cell.episodes == 1);
  CHECK(cell.limits.samples > 60);
  CHECK(cell.limits.total() == 0);
  CHECK(cell.missed_ticks == 0);
  CHECK(cell.injected.at("faulted_batches") > 0);
}
