// The supervisor (firmware/include/dreamchunk/firmware/supervisor.hpp, docs/supervisor.md):
// every transition, every cause (entered in the tick its threshold is reached, kept while
// present, resumed after its clear dwell, counters exact), the priority between causes,
// a randomized property test over many input sequences, and the control loop with it.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <initializer_list>

#include "dreamchunk/firmware/control_loop.hpp"
#include "dreamchunk/firmware/supervisor.hpp"
#include "dreamchunk/hal/status.hpp"
#include "dreamchunk/rng.hpp"

namespace {

using dc::firmware::FaultAction;
using dc::firmware::FaultCause;
using dc::firmware::Supervisor;
using dc::firmware::SupervisorConfig;
using dc::firmware::SupervisorInputs;
using dc::firmware::SupervisorState;
using S = SupervisorState;
using C = FaultCause;

constexpr int kCauses = dc::firmware::kFaultCauseCount;

SupervisorInputs up() {
  SupervisorInputs in;
  in.started = true;
  in.homed = true;
  return in;
}

// Small, distinct thresholds so each is checked for what it is.
SupervisorConfig small_config() {
  SupervisorConfig c;
  c.link_lost_ticks = 2;
  c.pool_exhausted_ticks = 4;
  c.late_batch_ticks = 3;
  c.tick_overrun_ticks = 5;
  c.joint_timeout_ticks = 3;
  c.device_error_ticks = 1;
  c.bus_off_ticks = 2;
  c.hold_clear_ticks = 4;
  c.fault_clear_ticks = 6;
  return c;
}

std::uint16_t threshold(const SupervisorConfig& c, C cause) {
  switch (cause) {
    case C::kPolicyLinkLost: return c.link_lost_ticks;
    case C::kPoolExhausted: return c.pool_exhausted_ticks;
    case C::kLateBatches: return c.late_batch_ticks;
    case C::kTickOverrun: return c.tick_overrun_ticks;
    case C::kJointTimeout: return c.joint_timeout_ticks;
    case C::kDeviceError: return c.device_error_ticks;
    case C::kBusOff: return c.bus_off_ticks;
    default: return 0;
  }
}

// The inputs with the evidence of `cause` present (on top of `in`).
SupervisorInputs with(C cause, SupervisorInputs in = up()) {
  switch (cause) {
    case C::kPolicyLinkLost: in.policy_link_ok = false; break;
    case C::kPoolExhausted: in.have_action = false; break;
    case C::kLateBatches: in.batch_late = true; break;
    case C::kTickOverrun: in.tick_overrun = true; break;
    case C::kJointTimeout: in.joints_ok = false; break;
    case C::kDeviceError: in.device_error = true; break;
    case C::kBusOff: in.bus_off = true; break;
    default: break;
  }
  return in;
}

// A supervisor in kRun after one step (startup -> homing -> run).
void bring_up(Supervisor* s, const SupervisorConfig& c) {
  REQUIRE(s->configure(c) == dc::Error::kOk);
  REQUIRE(s->step(up()) == S::kRun);
}

// A safe-hold cause: enters in the tick its threshold is reached, stays while present,
// resumes straight to run after hold_clear_ticks clear ticks; counters exact.
void check_hold_cause(C cause) {
  const SupervisorConfig c = small_config();
  Supervisor s;
  bring_up(&s, c);
  const std::uint16_t k = threshold(c, cause);
  for (int t = 1; t < k; ++t) {
    CHECK(s.step(with(cause)) == S::kRun);
    CHECK(s.policy_may_act());
  }
  CHECK(s.step(with(cause)) == S::kSafeHold);  // the k-th tick with the evidence
  CHECK(s.changed());
  CHECK(s.cause() == cause);
  CHECK_FALSE(s.policy_may_act());
  CHECK(s.source_runs());
  CHECK(s.fault_action() == FaultAction::kNone);
  REQUIRE(s.transitions() == 1);
  CHECK(s.transition(0).from == S::kRun);
  CHECK(s.transition(0).to == S::kSafeHold);
  CHECK(s.transition(0).cause == cause);
  CHECK(s.transition(0).tick == static_cast<std::uint32_t>(k));  // step 0 was the bring-up
  for (int t = 0; t < 20; ++t) {  // stays while present
    CHECK(s.step(with(cause)) == S::kSafeHold);
    CHECK_FALSE(s.changed());
    CHECK(s.clear_ticks() == 0);
  }
  for (int t = 1; t < c.hold_clear_ticks; ++t) {
    CHECK(s.step(up()) == S::kSafeHold);
    CHECK(s.clear_ticks() == static_cast<std::uint32_t>(t));
  }
  // One tick of the evidence in the dwell starts it again.
  CHECK(s.step(with(cause)) == S::kSafeHold);
  CHECK(s.clear_ticks() == 0);
  for (int t = 1; t < c.hold_clear_ticks; ++t) CHECK(s.step(up()) == S::kSafeHold);
  CHECK(s.step(up()) == S::kRun);
  CHECK(s.changed());
  CHECK(s.cause() == C::kNone);
  CHECK(s.policy_may_act());
  const auto& n = s.counters();
  const std::uint32_t held = 1 + 20 + (c.hold_clear_ticks - 1) + 1 + (c.hold_clear_ticks - 1);
  CHECK(n.steps == 1 + (k - 1) + held + 1);
  CHECK(n.transitions == 4);  // startup -> homing -> run -> safe_hold -> run
  CHECK(n.safe_holds == 1);
  CHECK(n.faults == 0);
  CHECK(n.recoveries == 1);
  CHECK(n.last_recovery_ticks == held);
  CHECK(n.max_recovery_ticks == held);
  CHECK(n.state_ticks[static_cast<int>(S::kSafeHold)] == held);
  CHECK(n.state_ticks[static_cast<int>(S::kRun)] == 1 + (k - 1) + 1);
  CHECK(n.cause_ticks[static_cast<int>(cause)] == held);
  CHECK(n.evidence_ticks[static_cast<int>(cause)] == static_cast<std::uint32_t>(k + 20 + 1));
  for (int i = 0; i < kCauses; ++i)
    CHECK(n.entries[i] == (i == static_cast<int>(cause) ? 1u : 0u));
}

// A fault cause: enters in the tick its threshold is reached (from run, from safe hold
// and from homing), stays while present, resumes through homing after fault_clear_ticks.
void check_fault_cause(C cause, SupervisorConfig c = small_config()) {
  c.latch_device_error = false;
  Supervisor s;
  bring_up(&s, c);
  const std::uint16_t k = threshold(c, cause);
  for (int t = 1; t < k; ++t) CHECK(s.step(with(cause)) == S::kRun);
  CHECK(s.step(with(cause)) == S::kFault);
  CHECK(s.cause() == cause);
  CHECK_FALSE(s.source_runs());
  CHECK(s.fault_ticks() == 1);
  for (int t = 0; t < 10; ++t) CHECK(s.step(with(cause)) == S::kFault);
  CHECK(s.fault_ticks() == 11);
  for (int t = 1; t < c.fault_clear_ticks; ++t) CHECK(s.step(up()) == S::kFault);
  // Clear: a re-homing pass; the arm is not home yet, so it waits there.
  SupervisorInputs not_home = up();
  not_home.homed = false;
  CHECK(s.step(not_home) == S::kHoming);
  CHECK(s.fault_ticks() == 0);
  CHECK(s.cause() == C::kNone);
  CHECK_FALSE(s.source_runs());
  CHECK(s.step(not_home) == S::kHoming);
  CHECK(s.step(up()) == S::kRun);
  const auto& n = s.counters();
  CHECK(n.faults == 1);
  CHECK(n.recoveries == 1);
  const std::uint32_t away = 1 + 10 + (c.fault_clear_ticks - 1) + 2;
  CHECK(n.last_recovery_ticks == away);
  CHECK(n.entries[static_cast<int>(cause)] == 1);
  CHECK(n.state_ticks[static_cast<int>(S::kFault)] == 1 + 10 + (c.fault_clear_ticks - 1));
  CHECK(n.state_ticks[static_cast<int>(S::kHoming)] == 2);
  CHECK(n.transitions == 5);  // startup -> homing -> run -> fault -> homing -> run

  // From a safe hold (escalation) and during homing.
  for (int t = 0; t < c.pool_exhausted_ticks; ++t) s.step(with(C::kPoolExhausted));
  REQUIRE(s.state() == S::kSafeHold);
  for (int t = 1; t < k; ++t) CHECK(s.step(with(cause, with(C::kPoolExhausted))) == S::kSafeHold);
  CHECK(s.step(with(cause, with(C::kPoolExhausted))) == S::kFault);
  CHECK(s.cause() == cause);
  for (int t = 0; t < c.fault_clear_ticks; ++t) s.step(not_home);
  REQUIRE(s.state() == S::kHoming);
  for (int t = 1; t < k; ++t) CHECK(s.step(with(cause, not_home)) == S::kHoming);
  CHECK(s.step(with(cause, not_home)) == S::kFault);
}

}  // namespace

TEST_CASE("supervisor: names of every state and cause") {
  const char* states[] = {"startup", "homing", "run", "safe_hold", "fault"};
  for (int i = 0; i < dc::firmware::kSupervisorStateCount; ++i)
    CHECK(std::strcmp(dc::firmware::supervisor_state_name(static_cast<S>(i)), states[i]) == 0);
  const char* causes[] = {"none",         "policy_link_lost", "pool_exhausted", "late_batches",
                          "joint_timeout", "device_error",    "bus_off",        "tick_overrun"};
  for (int i = 0; i < kCauses; ++i) CHECK(std::strcmp(dc::firmware::fault_cause_name(static_cast<C>(i)), causes[i]) == 0);
  CHECK(std::strcmp(dc::firmware::fault_action_name(FaultAction::kTorqueOff), "torque_off") == 0);
  for (int i = 1; i < kCauses; ++i)  // every cause leads to exactly one of the two states
    CHECK(dc::firmware::is_fault_cause(static_cast<C>(i)) != dc::firmware::is_hold_cause(static_cast<C>(i)));
}

TEST_CASE("supervisor: configure refuses a threshold of zero") {
  Supervisor s;
  SupervisorConfig c;
  CHECK(s.configure(c) == dc::Error::kOk);
  std::uint16_t SupervisorConfig::*fields[] = {
      &SupervisorConfig::link_lost_ticks,     &SupervisorConfig::pool_exhausted_ticks, &SupervisorConfig::late_batch_ticks,
      &SupervisorConfig::tick_overrun_ticks,  &SupervisorConfig::joint_timeout_ticks,  &SupervisorConfig::device_error_ticks,
      &SupervisorConfig::bus_off_ticks,       &SupervisorConfig::hold_clear_ticks,     &SupervisorConfig::fault_clear_ticks};
  for (auto f : fields) {
    SupervisorConfig bad = small_config();
    bad.*f = 0;
    CHECK(s.configure(bad) == dc::Error::kBadConfig);
    CHECK(s.config().pool_exhausted_ticks == c.pool_exhausted_ticks);  // unchanged
  }
  // The board presets: seconds at the tick rate.
  const SupervisorConfig so = dc::firmware::so101_supervisor_config(30.0f);
  CHECK(so.pool_exhausted_ticks == 15);
  CHECK(so.joint_timeout_ticks == 10);
  CHECK(so.fault_clear_ticks == 30);
  CHECK(so.latch_device_error);
  CHECK(dc::firmware::so101_supervisor_config(100.0f).joint_timeout_ticks == 33);
  const SupervisorConfig a7 = dc::firmware::arm7_supervisor_config(10.0f);
  CHECK(a7.joint_timeout_ticks == 1);
  CHECK(a7.pool_exhausted_ticks == 5);
  CHECK(a7.fault_clear_ticks == 2);
  CHECK_FALSE(a7.latch_device_error);
  CHECK(s.configure(so) == dc::Error::kOk);
  CHECK(s.configure(a7) == dc::Error::kOk);
}

TEST_CASE("supervisor: startup -> homing -> run") {
  Supervisor s;
  REQUIRE(s.configure(small_config()) == dc::Error::kOk);
  CHECK(s.state() == S::kStartup);
  SupervisorInputs in;  // not started: stays, whatever else the evidence says
  in.bus_off = true;
  in.policy_link_ok = false;
  for (int t = 0; t < 5; ++t) {
    CHECK(s.step(in) == S::kStartup);
    CHECK_FALSE(s.changed());
    CHECK_FALSE(s.source_runs());
  }
  in = SupervisorInputs{};
  in.started = true;  // started, not home
  CHECK(s.step(in) == S::kHoming);
  CHECK(s.changed());
  REQUIRE(s.transitions() == 1);
  CHECK(s.transition(0).from == S::kStartup);
  CHECK(s.transition(0).tick == 5);
  CHECK(s.step(in) == S::kHoming);
  CHECK_FALSE(s.changed());
  in.homed = true;
  in.policy_link_ok = false;  // policy evidence does not count in homing: run, then the hold decides
  CHECK(s.step(in) == S::kRun);
  CHECK(s.policy_may_act());
  // Both in one step when the arm is up and home.
  Supervisor t;
  REQUIRE(t.configure(small_config()) == dc::Error::kOk);
  CHECK(t.step(up()) == S::kRun);
  REQUIRE(t.transitions() == 2);
  CHECK(t.transition(0).to == S::kHoming);
  CHECK(t.transition(1).from == S::kHoming);
  CHECK(t.transition(1).to == S::kRun);
  CHECK(t.counters().transitions == 2);
  CHECK(t.counters().recoveries == 0);  // a first start is no recovery
  CHECK(t.counters().state_ticks[static_cast<int>(S::kRun)] == 1);
  // A fault during homing (board evidence counts from homing on, not in the startup tick).
  Supervisor u;
  REQUIRE(u.configure(small_config()) == dc::Error::kOk);
  SupervisorInputs h;
  h.started = true;
  h.device_error = true;
  CHECK(u.step(h) == S::kHoming);
  CHECK(u.step(h) == S::kFault);
  CHECK(u.cause() == C::kDeviceError);
  // reset(): back to startup, counters kept.
  u.reset();
  CHECK(u.state() == S::kStartup);
  CHECK(u.cause() == C::kNone);
  CHECK_FALSE(u.latched());
  CHECK(u.counters().faults == 1);
}

TEST_CASE("supervisor: policy link lost -> safe hold -> run") { check_hold_cause(C::kPolicyLinkLost); }
TEST_CASE("supervisor: pool exhausted -> safe hold -> run") { check_hold_cause(C::kPoolExhausted); }
TEST_CASE("supervisor: a run of late batches -> safe hold -> run") { check_hold_cause(C::kLateBatches); }
TEST_CASE("supervisor: tick overruns -> safe hold -> run") { check_hold_cause(C::kTickOverrun); }
TEST_CASE("supervisor: joint timeout -> fault -> homing -> run") { check_fault_cause(C::kJointTimeout); }
TEST_CASE("supervisor: bus off -> fault -> homing -> run") { check_fault_cause(C::kBusOff); }
TEST_CASE("supervisor: device error (not latched) -> fault -> homing -> run") { check_fault_cause(C::kDeviceError); }

TEST_CASE("supervisor: a latched device error clears only after the operator's acknowledgement") {
  const SupervisorConfig c = small_config();  // latch_device_error by default
  Supervisor s;
  bring_up(&s, c);
  CHECK(s.step(with(C::kDeviceError)) == S::kFault);  // within the tick
  CHECK(s.latched());
  CHECK(s.fault_action() == FaultAction::kTorqueOff);
  for (int t = 0; t < 10 * c.fault_clear_ticks; ++t) CHECK(s.step(up()) == S::kFault);
  CHECK(s.clear_ticks() == 0);
  CHECK(s.clear_latched());
  CHECK_FALSE(s.clear_latched());  // nothing left to release
  for (int t = 1; t < c.fault_clear_ticks; ++t) CHECK(s.step(up()) == S::kFault);
  CHECK(s.step(up()) == S::kRun);  // fault -> homing -> run in one step (homed)
  REQUIRE(s.transitions() == 2);
  CHECK(s.transition(0).to == S::kHoming);
  CHECK(s.counters().latched_clears == 1);
  // Still present when acknowledged: it latches again.
  CHECK(s.step(with(C::kDeviceError)) == S::kFault);
  CHECK(s.clear_latched());
  CHECK(s.step(with(C::kDeviceError)) == S::kFault);
  CHECK(s.latched());
}

// --fault-exit-s: the firmware exits when the fault persists for its time with the cause
// still present; a cause that clears counts down to the resume instead (a servo back after a
// 1 s silence, docs/faults.md finding 5); a latched error persists.
TEST_CASE("supervisor: fault_persists counts only ticks of a fault whose cause is present") {
  SupervisorConfig c = small_config();
  c.latch_device_error = false;
  Supervisor s;
  bring_up(&s, c);
  const std::uint16_t k = threshold(c, C::kJointTimeout);
  for (int t = 0; t < k; ++t) s.step(with(C::kJointTimeout));
  REQUIRE(s.state() == S::kFault);
  CHECK_FALSE(s.fault_persists(0));  // 0: never exit
  CHECK_FALSE(s.fault_persists(5));
  for (int t = 0; t < 3; ++t) s.step(with(C::kJointTimeout));
  CHECK(s.fault_ticks() == 4);
  CHECK_FALSE(s.fault_persists(5));
  s.step(with(C::kJointTimeout));
  CHECK(s.fault_persists(5));  // 5 ticks in fault, the cause present
  // The cause clears: the clear dwell runs, the exit is no longer due however long it takes.
  for (int t = 1; t < c.fault_clear_ticks; ++t) {
    s.step(up());
    CHECK(s.state() == S::kFault);
    CHECK(s.fault_ticks() > 5);
    CHECK_FALSE(s.fault_persists(5));
  }
  CHECK(s.step(up()) == S::kRun);
  CHECK_FALSE(s.fault_persists(1));
  // A latched device error never clears: it persists.
  Supervisor latched;
  bring_up(&latched, small_config());
  CHECK(latched.step(with(C::kDeviceError)) == S::kFault);
  for (int t = 0; t < 10; ++t) latched.step(up());
  CHECK(latched.latched());
  CHECK(latched.fault_persists(5));
}

TEST_CASE("supervisor: what the fault does, per cause and config") {
  SupervisorConfig c = small_config();
  c.latch_device_error = false;
  for (C cause : {C::kBusOff, C::kDeviceError, C::kJointTimeout}) {
    Supervisor s;
    bring_up(&s, c);
    for (int t = 0; t < threshold(c, cause); ++t) s.step(with(cause));
    REQUIRE(s.state() == S::kFault);
    CHECK(s.fault_action() == (cause == C::kDeviceError ? FaultAction::kTorqueOff : FaultAction::kHold));
  }
  c.torque_off_on_bus_off = true;
  c.torque_off_on_device_error = false;
  c.torque_off_on_joint_timeout = true;
  for (C cause : {C::kBusOff, C::kDeviceError, C::kJointTimeout}) {
    Supervisor s;
    bring_up(&s, c);
    for (int t = 0; t < threshold(c, cause); ++t) s.step(with(cause));
    CHECK(s.fault_action() == (cause == C::kDeviceError ? FaultAction::kHold : FaultAction::kTorqueOff));
  }
  Supervisor s;
  bring_up(&s, c);
  CHECK(s.fault_action() == FaultAction::kNone);
}

TEST_CASE("supervisor: evidence below its threshold, or intermittent, never leaves run") {
  const SupervisorConfig c = small_config();
  Supervisor s;
  bring_up(&s, c);
  for (int t = 0; t < 200; ++t) {
    // Each cause present for one tick fewer than its threshold, then absent for a tick.
    SupervisorInputs in = up();
    for (int i = 1; i < kCauses; ++i) {
      const C cause = static_cast<C>(i);
      const int k = threshold(c, cause);
      if (k > 1 && t % k != k - 1) in = with(cause, in);
    }
    CHECK(s.step(in) == S::kRun);
  }
  CHECK(s.counters().transitions == 2);
  CHECK(s.counters().evidence_ticks[static_cast<int>(C::kTickOverrun)] == 160);
  CHECK(s.counters().evidence_ticks[static_cast<int>(C::kDeviceError)] == 0);  // threshold 1: never shown
}

TEST_CASE("supervisor: priority when several causes are present") {
  SupervisorConfig c = small_config();
  c.latch_device_error = false;
  SupervisorConfig one = c;  // every threshold 1: all are active in the same tick
  one.link_lost_ticks = one.pool_exhausted_ticks = one.late_batch_ticks = one.tick_overrun_ticks = 1;
  one.joint_timeout_ticks = one.device_error_ticks = one.bus_off_ticks = 1;
  const C order[] = {C::kBusOff, C::kDeviceError, C::kJointTimeout, C::kPolicyLinkLost, C::kPoolExhausted,
                     C::kLateBatches, C::kTickOverrun};
  // With the causes from order[i] on present, the state's cause is order[i].
  for (int i = 0; i < 7; ++i) {
    Supervisor s;
    bring_up(&s, one);
    SupervisorInputs in = up();
    for (int j = i; j < 7; ++j) in = with(order[j], in);
    s.step(in);
    CHECK(s.cause() == order[i]);
    CHECK(s.state() == (dc::firmware::is_fault_cause(order[i]) ? S::kFault : S::kSafeHold));
  }
  // A more urgent cause replaces the present one (counted); a less urgent one does not.
  Supervisor s;
  bring_up(&s, one);
  CHECK(s.step(with(C::kLateBatches)) == S::kSafeHold);
  CHECK(s.step(with(C::kTickOverrun, with(C::kLateBatches))) == S::kSafeHold);
  CHECK(s.cause() == C::kLateBatches);
  CHECK(s.step(with(C::kPolicyLinkLost, with(C::kLateBatches))) == S::kSafeHold);
  CHECK(s.cause() == C::kPolicyLinkLost);
  REQUIRE(s.transitions() == 1);
  CHECK(s.transition(0).from == S::kSafeHold);
  CHECK(s.transition(0).to == S::kSafeHold);
  CHECK(s.counters().entries[static_cast<int>(C::kPolicyLinkLost)] == 1);
  CHECK(s.counters().safe_holds == 1);
  // The present cause clears while another of its class is active: that one.
  CHECK(s.step(with(C::kTickOverrun)) == S::kSafeHold);
  CHECK(s.cause() == C::kTickOverrun);
  // Escalation to a fault, then a more urgent fault.
  CHECK(s.step(with(C::kJointTimeout)) == S::kFault);
  CHECK(s.cause() == C::kJointTimeout);
  CHECK(s.step(with(C::kBusOff, with(C::kJointTimeout))) == S::kFault);
  CHECK(s.cause() == C::kBusOff);
  CHECK(s.counters().faults == 1);
  CHECK(s.counters().entries[static_cast<int>(C::kBusOff)] == 1);
  // Bus-off gone, joints still silent: the fault continues for the joints, the dwell waits.
  CHECK(s.step(with(C::kJointTimeout)) == S::kFault);
  CHECK(s.cause() == C::kJointTimeout);
  CHECK(s.clear_ticks() == 0);
}

TEST_CASE("supervisor: policy evidence is ignored while the source does not run") {
  SupervisorConfig c = small_config();
  c.latch_device_error = false;
  Supervisor s;
  bring_up(&s, c);
  for (int t = 0; t < c.joint_timeout_ticks; ++t) s.step(with(C::kJointTimeout));
  REQUIRE(s.state() == S::kFault);
  // In the fault the link is down and there is no action: the fault still clears.
  SupervisorInputs in = with(C::kPoolExhausted, with(C::kPolicyLinkLost));
  for (int t = 1; t < c.fault_clear_ticks; ++t) CHECK(s.step(in) == S::kFault);
  // homing -> run, then the policy's evidence counts from zero: the link (threshold 2) holds
  // after two ticks in run.
  CHECK(s.step(in) == S::kRun);
  CHECK(s.step(in) == S::kRun);
  CHECK(s.step(in) == S::kSafeHold);
  CHECK(s.cause() == C::kPolicyLinkLost);
}

TEST_CASE("supervisor: property test over random input sequences") {
  dc::Pcg32 rng(17, 3);
  const C causes[] = {C::kPolicyLinkLost, C::kPoolExhausted, C::kLateBatches, C::kTickOverrun,
                      C::kJointTimeout,   C::kDeviceError,   C::kBusOff};
  std::uint64_t steps_total = 0, holds_total = 0, faults_total = 0, recoveries_total = 0;
  for (int seq = 0; seq < 400; ++seq) {
    SupervisorConfig c;
    auto pick = [&](int lo, int hi) { return static_cast<std::uint16_t>(lo + static_cast<int>(rng.next() % (hi - lo + 1))); };
    c.link_lost_ticks = pick(1, 6);
    c.pool_exhausted_ticks = pick(1, 12);
    c.late_batch_ticks = pick(1, 8);
    c.tick_overrun_ticks = pick(1, 5);
    c.joint_timeout_ticks = pick(1, 10);
    c.device_error_ticks = pick(1, 3);
    c.bus_off_ticks = pick(1, 3);
    c.hold_clear_ticks = pick(1, 10);
    c.fault_clear_ticks = pick(1, 15);
    c.latch_device_error = rng.next() % 2 == 0;
    Supervisor s;
    REQUIRE(s.configure(c) == dc::Error::kOk);
    // Bursty evidence: each cause flips on with a small probability and off with a larger one.
    bool on[kCauses] = {};
    float p_on[kCauses], p_off[kCauses];
    for (int i = 0; i < kCauses; ++i) {
      p_on[i] = 0.002f + 0.05f * static_cast<float>(rng.next() % 100) / 100.0f;
      p_off[i] = 0.05f + 0.5f * static_cast<float>(rng.next() % 100) / 100.0f;
    }
    int in_run_with[kCauses] = {};      // consecutive ticks in run with the evidence present
    std::uint32_t last_seen[kCauses] = {};  // step index + 1 of the last tick with the evidence
    std::uint32_t transitions = 0, entries = 0, holds = 0, faults = 0;
    bool homed = false;
    for (std::uint32_t t = 0; t < 2000; ++t) {
      SupervisorInputs in;
      in.started = t >= 3;
      if (rng.next() % 4 == 0) homed = !homed || rng.next() % 2 == 0;
      in.homed = homed;
      for (C cause : causes) {
        const int i = static_cast<int>(cause);
        const float u = static_cast<float>(rng.next() % 10000) / 10000.0f;
        on[i] = on[i] ? u >= p_off[i] : u < p_on[i];
        if (on[i]) {
          in = with(cause, in);
          last_seen[i] = t + 1;
        }
      }
      const S before = s.state();
      const C cause_before = s.cause();
      const S after = s.step(in);
      // Reaction within one tick: never run while a cause's evidence has been present in
      // run for its threshold.
      for (C cause : causes) {
        const int i = static_cast<int>(cause);
        in_run_with[i] = before == S::kRun && on[i] ? in_run_with[i] + 1 : 0;
        if (in_run_with[i] >= threshold(c, cause)) CHECK(after != S::kRun);
      }
      // The state and its cause agree.
      CHECK(s.policy_may_act() == (after == S::kRun));
      if (after == S::kSafeHold) CHECK(dc::firmware::is_hold_cause(s.cause()));
      if (after == S::kFault) CHECK(dc::firmware::is_fault_cause(s.cause()));
      if (after != S::kSafeHold && after != S::kFault) CHECK(s.cause() == C::kNone);
      // Only the documented edges, and a resume only after the dwell without its cause.
      for (int k = 0; k < s.transitions(); ++k) {
        const auto& tr = s.transition(k);
        CHECK(tr.tick == t);
        if (tr.cause != C::kNone) ++entries;
        if (tr.cause == C::kDeviceError && c.latch_device_error) CHECK(s.latched());
        if (tr.from == tr.to) continue;
        ++transitions;
        holds += tr.to == S::kSafeHold;
        faults += tr.to == S::kFault;
        switch (tr.from) {
          case S::kStartup: CHECK(tr.to == S::kHoming); break;
          case S::kHoming: CHECK((tr.to == S::kRun || tr.to == S::kFault)); break;
          case S::kRun: CHECK((tr.to == S::kSafeHold || tr.to == S::kFault)); break;
          case S::kSafeHold: CHECK((tr.to == S::kRun || tr.to == S::kFault)); break;
          case S::kFault: CHECK(tr.to == S::kHoming); break;
        }
        if (tr.from == S::kSafeHold && tr.to == S::kRun) {
          CHECK(before == S::kSafeHold);
          const int i = static_cast<int>(cause_before);
          CHECK(t + 1 - last_seen[i] >= c.hold_clear_ticks);
        }
        if (tr.from == S::kFault && tr.to == S::kHoming) {
          const int i = static_cast<int>(cause_before);
          CHECK(t + 1 - last_seen[i] >= c.fault_clear_ticks);
          CHECK_FALSE(s.latched());
        }
        if (tr.from == S::kHoming && tr.to == S::kRun) CHECK(in.homed);
      }
      if (before == S::kStartup && !in.started) CHECK(after == S::kStartup);
      // A latched device error is never left without the acknowledgement.
      if (before == S::kFault && s.latched()) CHECK(after == S::kFault);
      if (t % 500 == 499 && s.latched()) s.clear_latched();
    }
    const auto& n = s.counters();
    CHECK(n.steps == 2000);
    CHECK(n.transitions == transitions);
    CHECK(n.safe_holds == holds);
    CHECK(n.faults == faults);
    std::uint32_t sum = 0, entry_sum = 0, cause_sum = 0;
    for (std::uint32_t v : n.state_ticks) sum += v;
    for (std::uint32_t v : n.entries) entry_sum += v;
    for (std::uint32_t v : n.cause_ticks) cause_sum += v;
    CHECK(sum == 2000);
    CHECK(entry_sum == entries);
    CHECK(cause_sum == n.state_ticks[static_cast<int>(S::kSafeHold)] + n.state_ticks[static_cast<int>(S::kFault)]);
    CHECK(n.max_recovery_ticks >= n.last_recovery_ticks);
    steps_total += n.steps;
    holds_total += n.safe_holds;
    faults_total += n.faults;
    recoveries_total += n.recoveries;
  }
  // The sequences exercised every path, many times.
  CHECK(steps_total == 800000);
  CHECK(holds_total > 1000);
  CHECK(faults_total > 1000);
  CHECK(recoveries_total > 1000);
}

// ---- the control loop with a supervisor ---------------------------------------------

namespace {

constexpr int kJ = 2;
struct Board {
  float q[kJ] = {0.0f, 0.5f};
  float last[kJ] = {};
  int commands = 0;
  dc::hal::Status status = dc::hal::Status::kOk;
  bool follow = false;  // the joints move to the command (a perfect servo)
  int observation_dim() const { return kJ; }
  dc::hal::Status observe(float* obs) {
    for (int i = 0; i < kJ; ++i) obs[i] = q[i];
    return status;
  }
  dc::hal::Status command(const float* a) {
    for (int i = 0; i < kJ; ++i) {
      last[i] = a[i];
      if (follow) q[i] = a[i];
    }
    ++commands;
    return dc::hal::Status::kOk;
  }
};
using Loop = dc::firmware::ControlLoop<Board, 4, kJ>;

struct Source : dc::firmware::ActionSource {
  bool give = true;
  int calls = 0;
  float a[kJ] = {0.1f, 0.2f};
  bool act(const float*, int, float* action, int n) override {
    ++calls;
    for (int i = 0; i < n; ++i) action[i] = a[i] + 0.001f * static_cast<float>(calls);
    return give;
  }
};

struct Log : dc::firmware::SupervisorListener {
  int calls = 0;
  S last_from = S::kStartup, last_to = S::kStartup;
  C last_cause = C::kNone;
  void supervisor_changed(const Supervisor& s) override {
    ++calls;
    const auto& t = s.transition(s.transitions() - 1);
    last_from = t.from;
    last_to = t.to;
    last_cause = t.cause;
  }
};

Loop::Safety::Config limits() {
  Loop::Safety::Config c;
  c.joints = kJ;
  c.dt_s = 0.1f;
  for (int i = 0; i < kJ; ++i) {
    c.joint[i].q_min = -1.0f;
    c.joint[i].q_max = 1.0f;
    c.joint[i].dq_max = 1.0f;
    c.joint[i].ddq_max = 5.0f;
  }
  return c;
}

}  // namespace

TEST_CASE("control loop + supervisor: a fault-free run commands exactly what the loop without one does") {
  Board b1, b2;
  Source s1, s2;
  Loop plain(b1, s1, kJ), supervised(b2, s2, kJ);
  Supervisor sup;
  REQUIRE(sup.configure(small_config()) == dc::Error::kOk);
  supervised.set_supervisor(&sup);
  for (int t = 0; t < 50; ++t) {
    s1.give = s2.give = t % 7 != 0;  // short holds, below the pool threshold
    plain.tick();
    SupervisorInputs in = up();
    supervised.tick(in);
    CHECK(plain.commanded() == supervised.commanded());
    CHECK(b1.last[0] == b2.last[0]);
    CHECK(b1.last[1] == b2.last[1]);
    CHECK(sup.state() == S::kRun);
  }
  CHECK(b1.commands == b2.commands);
  CHECK(s1.calls == s2.calls);
  CHECK(supervised.counters().gated_actions == 0);
  CHECK(supervised.counters().hold_ticks == plain.counters().hold_ticks);
}

TEST_CASE("control loop + supervisor: pool exhausted holds (the source still runs), resumes, tells the listener") {
  Board board;
  Source src;
  Loop loop(board, src, kJ);
  Supervisor sup;
  const SupervisorConfig c = small_config();
  REQUIRE(sup.configure(c) == dc::Error::kOk);
  Log log;
  loop.set_supervisor(&sup, &log);
  REQUIRE(loop.enable_safety(limits()) == dc::Error::kOk);
  board.follow = true;
  for (int t = 0; t < 10; ++t) loop.tick(up());
  CHECK(log.calls == 1);  // startup -> homing -> run: one call, two transitions
  CHECK(log.last_to == S::kRun);
  src.give = false;
  // have_action is the previous tick's: the supervisor sees k ticks without an action at
  // tick k + 1 and holds there.
  for (int t = 0; t < c.pool_exhausted_ticks; ++t) {
    loop.tick(up());
    CHECK(sup.state() == S::kRun);
  }
  loop.tick(up());
  CHECK(sup.state() == S::kSafeHold);
  CHECK(log.last_to == S::kSafeHold);
  CHECK(log.last_cause == C::kPoolExhausted);
  // The source comes back: its actions are dropped during the dwell, the arm brakes. The
  // first tick still sees the previous tick's missing action, then hold_clear_ticks clear.
  src.give = true;
  const int calls = src.calls;
  for (int t = 0; t < c.hold_clear_ticks + 1; ++t) {
    loop.tick(up());
    if (sup.state() == S::kSafeHold) CHECK_FALSE(loop.acted());
  }
  CHECK(src.calls == calls + c.hold_clear_ticks + 1);
  CHECK(loop.counters().gated_actions == static_cast<std::uint32_t>(c.hold_clear_ticks));
  CHECK(sup.state() == S::kRun);
  CHECK(loop.acted());  // the resume tick's action goes out
  CHECK(log.last_from == S::kSafeHold);
  CHECK(sup.counters().recoveries == 1);
}

TEST_CASE("control loop + supervisor: joints that stop answering fault the loop; the source waits; homing resumes") {
  Board board;
  Source src;
  Loop loop(board, src, kJ);
  Supervisor sup;
  SupervisorConfig c = small_config();
  REQUIRE(sup.configure(c) == dc::Error::kOk);
  loop.set_supervisor(&sup);
  loop.tick(up());
  REQUIRE(sup.state() == S::kRun);
  board.status = dc::hal::Status::kTimeout;  // from observe's status: joints_ok false
  for (int t = 1; t < c.joint_timeout_ticks; ++t) {
    loop.tick(up());
    CHECK(sup.state() == S::kRun);
    CHECK(loop.commanded());  // below the threshold the loop acts on the last reading
  }
  loop.tick(up());
  CHECK(sup.state() == S::kFault);
  CHECK(sup.cause() == C::kJointTimeout);
  CHECK_FALSE(loop.commanded());  // the tick it faults commands nothing
  const int calls = src.calls, commands = board.commands;
  for (int t = 0; t < 5; ++t) loop.tick(up());
  CHECK(src.calls == calls);  // the source does not run in a fault
  CHECK(board.commands == commands);
  CHECK(loop.counters().source_skipped == 6);
  board.status = dc::hal::Status::kOk;
  for (int t = 0; t < c.fault_clear_ticks; ++t) loop.tick(up());
  CHECK(sup.state() == S::kRun);  // fault -> homing (no home pose: homed from the caller) -> run
  CHECK(loop.commanded());
  // A device error from observe's status: latched, torque off, never resumes by itself.
  board.status = dc::hal::Status::kDeviceFault;
  loop.tick(up());
  CHECK(sup.state() == S::kFault);
  CHECK(sup.cause() == C::kDeviceError);
  CHECK(sup.fault_action() == FaultAction::kTorqueOff);
  board.status = dc::hal::Status::kOk;
  for (int t = 0; t < 3 * c.fault_clear_ticks; ++t) loop.tick(up());
  CHECK(sup.state() == S::kFault);
}

TEST_CASE("control loop + supervisor: homing drives the filter to the home pose within the limits") {
  Board board;
  board.follow = true;
  board.q[0] = -0.8f;
  board.q[1] = 0.9f;
  Source src;
  Loop loop(board, src, kJ);
  Supervisor sup;
  REQUIRE(sup.configure(small_config()) == dc::Error::kOk);
  loop.set_supervisor(&sup);
  const float home[kJ] = {0.3f, -0.2f};
  CHECK(loop.set_home(home, 0.01f) == dc::Error::kBadConfig);  // needs the safety filter
  REQUIRE(loop.enable_safety(limits()) == dc::Error::kOk);
  const float bad[kJ] = {0.0f, NAN};
  CHECK(loop.set_home(bad, 0.01f) == dc::Error::kBadConfig);
  REQUIRE(loop.set_home(home, 0.01f) == dc::Error::kOk);
  SupervisorInputs in;
  in.started = true;  // homed is the loop's to decide
  float prev = board.q[0], prev_v = 0.0f;
  int t = 0;
  for (; t < 100 && sup.state() != S::kRun; ++t) {
    loop.tick(in);
    if (sup.state() == S::kHoming) {
      CHECK(src.calls == 0);
      const float v = (board.last[0] - prev) / 0.1f;
      CHECK(std::fabs(v) <= 1.0f + 1e-4f);
      CHECK(std::fabs(v - prev_v) <= 0.5f + 1e-3f);
      prev = board.last[0];
      prev_v = v;
    }
  }
  CHECK(sup.state() == S::kRun);
  CHECK(t > 10);  // 1.1 rad at <= 1 rad/s, from rest to rest
  CHECK(loop.counters().homing_ticks > 10);
  CHECK(board.q[0] == doctest::Approx(0.3f));
  CHECK(board.q[1] == doctest::Approx(-0.2f));
  CHECK(src.calls == 1);  // the source starts with the run
}
