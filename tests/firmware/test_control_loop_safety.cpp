// The control loop with the safety filter on (firmware/control_loop.hpp,
// core/include/dreamchunk/safety_filter.hpp): what reaches the board is limited whatever the
// source gives; a tick without an action brakes, then holds (no command); a scene reset
// restarts the filter from the observed joints; off, the board gets the actions as before.
#include <doctest/doctest.h>

#include <cmath>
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
