// The fault study's independent limit checker (docs/faults.md): it watches the sequence of
// targets a plant receives (the SO-101 servos' goal registers once per control period, the
// Panda motors' MIT position targets once per motor cycle and once per task period) and
// counts every sample outside a joint's range and every first, second and third difference
// beyond the velocity, acceleration and jerk limits. It shares no code with the firmware's
// safety filter: only the limits' numbers come from the board descriptions.
//
// Between two samples the plant holds the last target, so a period without a new target is
// a sample equal to the previous one (the caller pushes the held value). restart() forgets
// the history (a new episode: the scene was reset, the arm is somewhere else).
//
// A sample may be marked lost per joint: the firmware sent a new target that never reached
// the plant (a goal write lost on the wire, a servo that did not listen, a bus-off), so the
// plant held the older one. A difference that involves a lost sample (the last three
// samples) is counted apart, in lost_write, because the sender cannot see it happen: the
// firmware's own command sequence can be inside every limit while the plant's is not.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace dc {
namespace sim {

struct CheckedJoint {
  double q_min = 0.0, q_max = 0.0;  // range
  double dq_max = 0.0;              // |first difference| / dt   (0: not checked)
  double ddq_max = 0.0;             // |second difference| / dt^2 (0: not checked)
  double dddq_max = 0.0;            // |third difference| / dt^3  (0: not checked)
};

struct LimitCheckConfig {
  std::string name;   // "so101 goals 30 Hz", ...
  double dt_s = 0.0;  // sample period
  std::vector<CheckedJoint> joints;
  // Absolute tolerance on a sample's value (the target's quantization: a goal register's
  // count, an MIT frame's 16-bit position step); a k-th difference gets 2^k of it.
  double quantum = 0.0;
};

enum class LimitKind : int { kPosition = 0, kVelocity, kAcceleration, kJerk, kNonFinite, kCount };
const char* limit_kind_name(LimitKind k);

struct LimitCheckCounts {
  std::uint64_t samples = 0;
  std::uint64_t violations[static_cast<int>(LimitKind::kCount)] = {};
  std::uint64_t lost_write[static_cast<int>(LimitKind::kCount)] = {};  // involving a lost sample
  std::uint64_t lost_samples = 0;
  // Largest |difference| / limit seen per kind (velocity, acceleration, jerk; position:
  // the largest excursion beyond the range, in the samples' unit).
  double worst_ratio[static_cast<int>(LimitKind::kCount)] = {};
  std::uint64_t total() const;       // violations (not involving a lost sample)
  std::uint64_t lost_total() const;  // lost_write
  void add(const LimitCheckCounts& o);
};

class LimitChecker {
 public:
  explicit LimitChecker(LimitCheckConfig config);
  void restart();
  // Forgets one joint's history (its actuator stopped driving: its old target is void).
  void restart_joint(int j);
  // One sample: the target of every joint (config().joints.size() values); lost: per joint,
  // the target the firmware sent for this sample did not arrive (null: none lost); valid: per
  // joint, whether it has a target at all (null: all; an invalid one is skipped).
  void push(const double* q, const bool* lost = nullptr, const bool* valid = nullptr);
  const LimitCheckCounts& counts() const { return counts_; }
  const LimitCheckConfig& config() const { return cfg_; }
  // The first violations seen, "kind joint j sample k: value / limit" (at most 8).
  const std::vector<std::string>& first_violations() const { return first_; }

 private:
  void flag(LimitKind kind, int joint, bool lost, double value, double limit);
  LimitCheckConfig cfg_;
  LimitCheckCounts counts_;
  std::vector<double> hist_;  // the last 3 samples per joint, newest first
  std::vector<int> have_;     // per joint: samples in the history (0..3)
  std::vector<int> since_lost_;  // per joint: samples since the last lost one (large: none)
  std::vector<std::string> first_;
};

}  // namespace sim
}  // namespace dc
