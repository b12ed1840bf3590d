// Fault injection for the fault study (docs/faults.md): the named scenarios and the
// injectors that live outside the firmware - a policy-side BatchFaults between the policy
// and the execution cycle, and a per-byte corrupter for the in-memory UART. Reply loss and
// the vanishing servo are the servo emulator's (EmuFaults, ServoEmulator::set_vanished), the
// bus-off bursts the CAN emulator's (CanEmulator::start_bus_off).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "dreamchunk/rng.hpp"
#include "run/cycle_source.hpp"

namespace dc {
namespace sim {

enum class FaultKind {
  kNone,
  kReplyLoss,      // servo replies dropped with `probability` each, the whole episode
  kCorruptBytes,   // every byte on the servo wire (both directions) gets one bit flipped with `probability`
  kServoVanish,    // servo `servo_id` stops answering for the window, then answers again
  kBusOff,         // CAN bus-off bursts: `bursts` of `burst_s`, `burst_gap_s` apart, from start_s
  kLinkLoss,       // the policy answers no request in the window
  kLateBatches,    // batches requested in the window arrive 2 d ticks after their due tick (at phase 3d)
  kNanChunks,      // batches sampled in the window carry NaN (every 7th value)
  kOutOfRange,     // batches sampled in the window are far outside every joint range (+-1e4 rad, some +-3e38)
};

// Which tasks a scenario applies to: bus faults to the tasks on that bus, policy faults to all.
enum class FaultBus { kAny, kFeetech, kCan };

struct FaultScenario {
  std::string name;
  FaultKind kind = FaultKind::kNone;
  FaultBus bus = FaultBus::kAny;
  double probability = 0.0;
  double start_s = 0.0;     // window start, seconds of episode time (control periods x period)
  double duration_s = 0.0;  // window length; 0: the whole episode (no recovery measured)
  int servo_id = 0;
  int bursts = 0;
  double burst_s = 0.0, burst_gap_s = 0.0;
  std::string what;  // one line for the table's legend
  bool applies(bool feetech_task) const { return bus == FaultBus::kAny || (bus == FaultBus::kFeetech) == feetech_task; }
  bool transient() const { return duration_s > 0.0; }
  // Within the window at episode time t (s).
  bool active(double t) const { return transient() ? t >= start_s && t < start_s + duration_s : kind != FaultKind::kNone; }
};

// Every scenario of the study, in table order.
const std::vector<FaultScenario>& fault_scenarios();
const FaultScenario* find_fault_scenario(const std::string& name);

struct PolicyFaultCounters {
  std::uint64_t refused_ticks = 0;    // ticks a request waited because the link was down
  std::uint64_t batches = 0;          // batches sampled
  std::uint64_t faulted_batches = 0;  // batches changed or delayed
  std::uint64_t poisoned_values = 0;  // values set to NaN or out of range
};

// The policy side of a scenario: link loss, late, NaN and out-of-range batches while active.
class PolicyFaults final : public BatchFaults {
 public:
  PolicyFaults(FaultKind kind, int inference_delay) : kind_(kind), delay_(inference_delay) {}
  void set_active(bool active) { active_ = active; }
  bool link_up() override;
  void on_batch(float* chunks, int count, int* extra_delay_ticks) override;
  const PolicyFaultCounters& counters() const { return counters_; }

 private:
  FaultKind kind_;
  int delay_;
  bool active_ = false;
  PolicyFaultCounters counters_;
};

// One bit of a byte flipped with probability p per byte (geometric gaps, seeded).
class ByteCorrupter {
 public:
  ByteCorrupter(double p, std::uint64_t seed);
  void apply(std::uint8_t* data, std::size_t n);
  std::uint64_t flipped() const { return flipped_; }
  std::uint64_t bytes() const { return bytes_; }

 private:
  void draw_gap();
  double p_;
  Pcg32 rng_;
  std::uint64_t gap_ = 0;  // bytes left before the next flip
  std::uint64_t flipped_ = 0, bytes_ = 0;
};

}  // namespace sim
}  // namespace dc
