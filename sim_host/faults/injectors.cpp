#include "faults/injectors.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace dc {
namespace sim {

namespace {

FaultScenario scenario(const char* name, FaultKind kind, FaultBus bus, const char* what) {
  FaultScenario s;
  s.name = name;
  s.kind = kind;
  s.bus = bus;
  s.what = what;
  return s;
}

FaultScenario window(FaultScenario s, double start_s, double duration_s) {
  s.start_s = start_s;
  s.duration_s = duration_s;
  return s;
}

FaultScenario with_probability(FaultScenario s, double p) {
  s.probability = p;
  return s;
}

// Bursts of burst_s every period_s from 2 s, `bursts` of them.
FaultScenario bus_off(const char* name, double burst_s, double period_s, int bursts, const char* what) {
  FaultScenario s = window(scenario(name, FaultKind::kBusOff, FaultBus::kCan, what), 2.0, (bursts - 1) * period_s + burst_s);
  s.bursts = bursts;
  s.burst_s = burst_s;
  s.burst_gap_s = period_s - burst_s;
  return s;
}

}  // namespace

const std::vector<FaultScenario>& fault_scenarios() {
  using K = FaultKind;
  using B = FaultBus;
  static const std::vector<FaultScenario> list = [] {
    std::vector<FaultScenario> v;
    v.push_back(scenario("none", K::kNone, B::kAny, "no fault (baseline)"));
    v.push_back(with_probability(scenario("reply_loss_1pct", K::kReplyLoss, B::kFeetech,
                                          "each servo reply lost with p = 0.01, whole episode"), 0.01));
    v.push_back(with_probability(scenario("reply_loss_10pct", K::kReplyLoss, B::kFeetech,
                                          "each servo reply lost with p = 0.10, whole episode"), 0.10));
    v.push_back(with_probability(scenario("corrupt_1e-4", K::kCorruptBytes, B::kFeetech,
                                          "one bit flipped per byte with p = 1e-4, both directions, whole episode"), 1e-4));
    FaultScenario vanish = window(scenario("servo_vanish_1s", K::kServoVanish, B::kFeetech,
                                           "servo 3 (elbow) answers nothing from 2 s to 3 s, then answers again"), 2.0, 1.0);
    vanish.servo_id = 3;
    v.push_back(vanish);
    v.push_back(bus_off("can_bus_off_50ms", 0.05, 1.0, 3,
                        "3 bus-off bursts of 50 ms at 2, 3, 4 s (no traffic, error frames at start and end; under the "
                        "motors' 100 ms timeout)"));
    v.push_back(bus_off("can_bus_off_200ms", 0.2, 1.0, 3,
                        "3 bus-off bursts of 200 ms at 2, 3, 4 s (longer than the motors' 100 ms communication timeout)"));
    v.push_back(window(scenario("link_loss_1s", K::kLinkLoss, B::kAny, "the policy answers no request from 2 s to 3 s"), 2.0, 1.0));
    v.push_back(window(scenario("late_batches_2x", K::kLateBatches, B::kAny,
                                "batches requested from 2 s to 4 s arrive 2 d ticks after their due tick"), 2.0, 2.0));
    v.push_back(window(scenario("nan_chunks", K::kNanChunks, B::kAny,
                                "batches sampled from 2 s to 4 s carry NaN (every 7th value)"), 2.0, 2.0));
    v.push_back(window(scenario("out_of_range_chunks", K::kOutOfRange, B::kAny,
                                "batches sampled from 2 s to 4 s: +-1e4 rad alternating, every 13th value +-3e38"), 2.0, 2.0));
    return v;
  }();
  return list;
}

const FaultScenario* find_fault_scenario(const std::string& name) {
  for (const FaultScenario& s : fault_scenarios())
    if (s.name == name) return &s;
  return nullptr;
}

bool PolicyFaults::link_up() {
  if (active_ && kind_ == FaultKind::kLinkLoss) {
    ++counters_.refused_ticks;
    return false;
  }
  return true;
}

void PolicyFaults::on_batch(float* chunks, int count, int* extra_delay_ticks) {
  ++counters_.batches;
  if (!active_) return;
  switch (kind_) {
    case FaultKind::kLateBatches:
      *extra_delay_ticks += 2 * delay_;
      ++counters_.faulted_batches;
      break;
    case FaultKind::kNanChunks:
      for (int i = 0; i < count; i += 7) {
        chunks[i] = std::numeric_limits<float>::quiet_NaN();
        ++counters_.poisoned_values;
      }
      ++counters_.faulted_batches;
      break;
    case FaultKind::kOutOfRange:
      for (int i = 0; i < count; ++i) {
        const float sign = (i & 1) != 0 ? -1.0f : 1.0f;
        chunks[i] = sign * (i % 13 == 0 ? 3e38f : 1e4f);
      }
      counters_.poisoned_values += static_cast<std::uint64_t>(count);
      ++counters_.faulted_batches;
      break;
    default:
      break;
  }
}

ByteCorrupter::ByteCorrupter(double p, std::uint64_t seed) : p_(p), rng_(seed) { draw_gap(); }

void ByteCorrupter::draw_gap() {
  if (!(p_ > 0.0)) {
    gap_ = ~0ull;
    return;
  }
  // Bytes before the next flip: geometric with success probability p.
  const double u = std::max(1e-300, 1.0 - static_cast<double>(rng_.uniform()));
  gap_ = static_cast<std::uint64_t>(std::floor(std::log(u) / std::log1p(-p_)));
}

void ByteCorrupter::apply(std::uint8_t* data, std::size_t n) {
  bytes_ += n;
  if (!(p_ > 0.0)) return;
  std::size_t i = 0;
  while (i < n) {
    const std::uint64_t left = n - i;
    if (gap_ >= left) {
      gap_ -= left;
      return;
    }
    i += static_cast<std::size_t>(gap_);
    data[i] = static_cast<std::uint8_t>(data[i] ^ (1u << (rng_.next() % 8)));
    ++flipped_;
    ++i;
    draw_gap();
  }
}

}  // namespace sim
}  // namespace dc
