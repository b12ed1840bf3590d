// The control loop with the safety filter on (firmware/control_loop.hpp,
// core/include/dreamchunk/safety_filter.hpp): what reaches the board is limited whatever the
// source gives; a tick without an action brakes, then holds (no command); a scene reset
// restarts the filter from the observed joints; off, the board gets the actions as before.
#include <doctest/doctest.h>

#include <cmath>
#include <initializer_list>
#include <limits>

#include "dreamchunk/firmware/control_loop.hpp"
#include "dreamchunk/hal/status.hpp"

namespace {

constexpr int kJ = 2;
using Loop = dc::firmware::ControlLoop<struct FakeBoard, 4, kJ>;

struct FakeBoard {
  float q[kJ] = {0.0f, 0.5f};  // what observe() reports
  float last[kJ] = {};
  int commands = 0;
  int observation_dim() const { return kJ; }
  dc::hal::Status observe(float* obs) {
    for (int i = 0; i < kJ; ++i) obs[i] = q[i];
    return dc::hal::Status::kOk;
  }
  dc::hal::Status command(const float* a) {
    for (int i = 0; i < kJ; ++i) last[i] = a[i];
    ++commands;
    return dc::hal::Status::kOk;
  }
};

struct Source : dc::firmware::ActionSource {
  bool give = true;
  float a[kJ] = {};
  bool act(const float*, int, float* action, int n) override {
    for (int i = 0; i < n; ++i) action[i] = a[i];
    return give;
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

TEST_CASE("control loop + safety filter: limited commands, braking holds, scene resets") {
  FakeBoard board;
  Source src;
  Loop loop(board, src, kJ);
  // Off: the action as it came.
  src.a[0] = 5.0f;
  loop.tick();
  CHECK(board.last[0] == 5.0f);
  CHECK(loop.commanded());
  CHECK(loop.enable_safety(limits()) == dc::Error::kOk);
  Loop::Safety::Config wrong = limits();
  wrong.joints = 1;
  CHECK(loop.enable_safety(wrong) == dc::Error::kBadConfig);
  REQUIRE(loop.enable_safety(limits()) == dc::Error::kOk);
  // On: from the observed joints (0, 0.5), at most dq_max dt = 0.1 rad per tick, the
  // velocity changing by at most ddq_max dt = 0.5 rad/s per tick.
  float prev = board.q[0], prev_v = 0.0f;
  for (int t = 0; t < 30; ++t) {
    src.a[0] = t % 2 ? 1e30f : -1e30f;  // alternating extremes
    src.a[1] = t == 3 ? std::numeric_limits<float>::quiet_NaN() : 0.5f;
    loop.tick();
    const float v = (board.last[0] - prev) / 0.1f;
    CHECK(std::fabs(v) <= 1.0f + 1e-4f);
    CHECK(std::fabs(v - prev_v) <= 0.5f + 1e-3f);
    CHECK(board.last[0] >= -1.0f);
    CHECK(board.last[0] <= 1.0f);
    prev = board.last[0];
    prev_v = v;
  }
  CHECK(loop.counters().non_finite_actions == 1);  // refused before the filter: that tick brakes
  CHECK(loop.counters().braking_ticks == 1);
  CHECK(loop.safety().counters().position_clamped > 0);
  // A steady target, then no action: the motion brakes to rest (commands), then holds.
  auto step = [&]() {
    loop.tick();
    const float v = (board.last[0] - prev) / 0.1f;
    CHECK(std::fabs(v - prev_v) <= 0.5f + 1e-3f);  // no sudden stop, ever
    prev = board.last[0];
    prev_v = v;
  };
  src.a[0] = 0.9f;
  src.a[1] = 0.5f;
  for (int t = 0; t < 40; ++t) step();
  src.a[0] = -0.9f;
  for (int t = 0; t < 3; ++t) step();  // moving again
  src.give = false;
  int braking = 0;
  const int before = board.commands;
  const std::uint32_t braking_before = loop.counters().braking_ticks;
  for (int t = 0; t < 20; ++t) {
    step();
    if (loop.commanded()) ++braking;
  }
  CHECK(braking > 0);
  CHECK(braking < 20);  // then at rest: nothing written
  CHECK(board.commands == before + braking);
  CHECK(loop.counters().braking_ticks - braking_before == static_cast<std::uint32_t>(braking));
  CHECK(prev_v == doctest::Approx(0.0f).epsilon(1e-3));
  // A scene reset: the filter starts again where the arm is observed.
  board.q[0] = -0.7f;
  loop.scene_reset();
  src.give = true;
  src.a[0] = -0.7f;
  loop.tick();
  CHECK(board.last[0] == doctest::Approx(-0.7f));
  // Off again: the actions go through unfiltered.
  loop.disable_safety();
  src.a[0] = 0.95f;
  loop.tick();
  CHECK(board.last[0] == 0.95f);
}

// After a hold the servos still drive to the last goal, and the measurement may be far from
// it (a gripper squeezing an object): a resume from the measurement would step the goal by
// the difference. set_resume_from_command(true) continues from the held goal; resume_at(q)
// restarts at goals read back from the actuators (docs/faults.md, finding 1).
TEST_CASE("control loop: a resume continues from the held goal, or restarts at goals read back") {
  for (const bool from_command : {false, true}) {
    CAPTURE(from_command);
    FakeBoard board;
    board.q[0] = 0.0f;
    board.q[1] = 0.0f;
    Source src;
    Loop loop(board, src, kJ);
    REQUIRE(loop.enable_safety(limits()) == dc::Error::kOk);
    loop.set_resume_from_command(from_command);
    // Close towards -0.3 and hold there: the measured joint stays at 0 (blocked).
    src.a[0] = -0.3f;
    src.a[1] = 0.0f;
    for (int t = 0; t < 30; ++t) loop.tick();
    REQUIRE(board.last[0] == doctest::Approx(-0.3f));
    src.give = false;  // a hold: brake (already at rest), then no command
    for (int t = 0; t < 5; ++t) loop.tick();
    CHECK_FALSE(loop.commanded());
    // Resume with the action where the goal already is.
    loop.resumed();
    src.give = true;
    loop.tick();
    if (from_command) {
      CHECK(board.last[0] == doctest::Approx(-0.3f));  // no step: the goal continues where it was held
    } else {
      CHECK(board.last[0] > -0.3f + 0.05f);  // restarted at the measurement (0): a step of at least 0.25 rad
    }
  }
  // resume_at: the goals the actuators hold, read back, become the filter's start.
  FakeBoard board;
  Source src;
  Loop loop(board, src, kJ);
  const float held[kJ] = {0.2f, -0.4f};
  CHECK(loop.resume_at(held) == dc::Error::kNotConfigured);  // needs the filter
  REQUIRE(loop.enable_safety(limits()) == dc::Error::kOk);
  const float bad[kJ] = {std::numeric_limits<float>::quiet_NaN(), 0.0f};
  CHECK(loop.resume_at(bad) != dc::Error::kOk);
  REQUIRE(loop.resume_at(held) == dc::Error::kOk);
  src.a[0] = 0.2f;
  src.a[1] = -0.4f;
  loop.tick();
  CHECK(board.last[0] == doctest::Approx(0.2f));
  CHECK(board.last[1] == doctest::Approx(-0.4f));
}
