// so101_catch_rolling: spec and layout, the closed-loop expert catches the rolling ball,
// episodes are reproducible, the bumpy table (the perturbation) bends the ball's path and
// --perturbation 0 straightens it, the planning copy keeps the ball's present motion but
// forgets the bumps to come, and a ball nobody catches rolls out of reach.
#include <doctest/doctest.h>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "run/episode.hpp"
#include "sim_helpers.hpp"
#include "tasks/task.hpp"

namespace {

using dc::sim::EpisodeResult;
using dc::sim::SimTask;
using dc::sim::Stochasticity;

const char* const kTask = "so101_catch_rolling";
constexpr int kObs = 13;

EpisodeResult run(std::uint64_t seed, double sigma, double perturbation, bool record = false,
                  dc::sim::PolicyKind policy = dc::sim::PolicyKind::kExpert, double backlash_deg = 0.5) {
  return dc::test::run_expert_episode(kTask, seed, {sigma, perturbation, backlash_deg, record, policy});
}

// Holds the arm where it starts (7 cm above the table: the ball rolls underneath).
struct Hold : dc::firmware::ActionSource {
  bool have = false;
  float q[6] = {};
  bool act(const float* obs, int, float* action, int action_dim) override {
    if (!have) {
      for (int i = 0; i < 6; ++i) q[i] = obs[i];
      have = true;
    }
    for (int i = 0; i < action_dim; ++i) action[i] = q[i];
    return true;
  }
};

struct Xy {
  double x, y;
};

// The ball's observed path over `ticks` periods with the arm held still.
std::vector<Xy> ball_path(SimTask& task, Hold& hold, int ticks) {
  std::vector<Xy> p;
  for (int t = 0; t < ticks; ++t) {
    task.control_tick(hold);
    const float* o = task.last_observation();
    p.push_back({o[6], o[7]});
    task.advance();
  }
  return p;
}

// Largest distance of the path's points from the chord through its ends (m).
double bend(const std::vector<Xy>& p) {
  const Xy a = p.front(), b = p.back();
  const double len = std::hypot(b.x - a.x, b.y - a.y);
  double worst = 0.0;
  for (const Xy& q : p) worst = std::fmax(worst, std::fabs((q.x - a.x) * (b.y - a.y) - (q.y - a.y) * (b.x - a.x)) / len);
  return worst;
}

}  // namespace

TEST_CASE("so101_catch_rolling: spec and layout") {
  std::unique_ptr<SimTask> task = dc::sim::make_task(kTask);
  REQUIRE(static_cast<bool>(task));
  const dc::sim::TaskSpec& s = task->spec();
  CHECK(s.name == kTask);
  CHECK(s.control_hz == 30);
  CHECK(s.chunk_length == 30);
  CHECK(s.execution_horizon == 30);
  CHECK(s.episode_steps == 360);
  CHECK(s.obs_dim == kObs);  // 6 joints, ball x y z, basket x y, ball vx vy
  CHECK(s.action_dim == 6);
  REQUIRE(s.action_scale.size() == 6u);
  CHECK(s.action_scale[0] == doctest::Approx(0.0349));
  CHECK(s.action_scale[5] == doctest::Approx(0.0873));
  // The first observation: the ball on the table at the launch side, the basket off it.
  task->reset(3, Stochasticity());
  Hold hold;
  task->control_tick(hold);
  const float* o = task->last_observation();
  CHECK(o[8] == doctest::Approx(0.0175).epsilon(0.05));
  CHECK(std::fabs(o[7]) == doctest::Approx(0.14).epsilon(0.05));
  const double basket_r = std::hypot(o[9], o[10]);
  CHECK(basket_r > 0.159);
  CHECK(basket_r < 0.201);
  CHECK(o[10] * o[7] > 0.0);  // the basket stands on the side the ball comes from
  // The tracked velocity: launched at 0.08-0.15 m/s towards y = 0, and what the
  // positions of the next ticks say.
  const double speed = std::hypot(o[11], o[12]);
  CHECK(speed > 0.075);
  CHECK(speed < 0.155);
  CHECK(o[12] * o[7] < 0.0);
  const float x0 = o[6], y0 = o[7], vx0 = o[11], vy0 = o[12];  // o is the board's buffer
  for (int k = 0; k < 3; ++k) {
    task->advance();
    task->control_tick(hold);
  }
  const float* o3 = task->last_observation();
  const double period = 1.0 / s.control_hz;
  CHECK(std::fabs((o3[6] - x0) / (3 * period) - 0.5 * (vx0 + o3[11])) < 0.005);  // m/s
  CHECK(std::fabs((o3[7] - y0) / (3 * period) - 0.5 * (vy0 + o3[12])) < 0.005);
}

TEST_CASE("so101_catch_rolling: the expert catches the ball and drops it in the basket at sigma 0") {
  for (std::uint64_t seed : {1u, 2u, 3u, 4u}) {
    const EpisodeResult r = run(seed, 0.0, 1.0);
    INFO("seed " << seed << " failure " << r.failure);
    CHECK(r.success);
  }
  const EpisodeResult noisy = run(5, 0.2, 1.0, false, dc::sim::PolicyKind::kExpert, 1.0);
  INFO("sigma 0.2, 1 deg backlash: failure " << noisy.failure);
  CHECK(noisy.success);
}

TEST_CASE("so101_catch_rolling: same seed, same episode") {
  const EpisodeResult a = run(11, 0.2, 1.0, true);
  const EpisodeResult b = run(11, 0.2, 1.0, true);
  CHECK(a.success == b.success);
  CHECK(a.steps == b.steps);
  CHECK(a.observations == b.observations);
  CHECK(a.actions == b.actions);
  const EpisodeResult c = run(12, 0.2, 1.0, true);
  CHECK(c.observations != a.observations);
}

TEST_CASE("so101_catch_rolling: the bumpy table bends the path, perturbation 0 is a flat table") {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    std::unique_ptr<SimTask> flat = dc::sim::make_task(kTask);
    std::unique_ptr<SimTask> bumpy = dc::sim::make_task(kTask);
    Stochasticity s0, s1;
    s0.perturbation = 0.0;
    s1.perturbation = 1.0;
    flat->reset(seed, s0);
    bumpy->reset(seed, s1);
    Hold h0, h1;
    const std::vector<Xy> p0 = ball_path(*flat, h0, 40);
    const std::vector<Xy> p1 = ball_path(*bumpy, h1, 40);
    INFO("seed " << seed << " bend flat " << bend(p0) << " bumpy " << bend(p1));
    // Same launch: the perturbation knob does not change the initial conditions.
    CHECK(p0.front().x == doctest::Approx(p1.front().x));
    CHECK(p0.front().y == doctest::Approx(p1.front().y));
    CHECK(bend(p0) < 3e-4);  // straight
    CHECK(bend(p1) > 1e-3);  // bent by the bumps
    // On the flat table the rolling resistance only slows the ball down.
    double last = 1e9;
    for (std::size_t k = 2; k < p0.size(); ++k) {
      const double v = std::hypot(p0[k].x - p0[k - 1].x, p0[k].y - p0[k - 1].y);
      CHECK(v <= last + 1e-5);
      last = v;
    }
  }
}

TEST_CASE("so101_catch_rolling: the planning copy keeps the present and forgets the bumps to come") {
  for (std::uint64_t seed : {1u, 4u}) {
    std::unique_ptr<SimTask> real = dc::sim::make_task(kTask);
    real->reset(seed, Stochasticity());
    Hold h;
    ball_path(*real, h, 10);
    std::unique_ptr<SimTask> copy = real->clean_copy();
    Hold hc = h;
    const std::vector<Xy> pr = ball_path(*real, h, 30);
    const std::vector<Xy> pc = ball_path(*copy, hc, 30);
    INFO("seed " << seed << " bend real " << bend(pr) << " copy " << bend(pc));
    // Same present: the copy starts where the real ball is, moving the same way.
    CHECK(pc.front().x == doctest::Approx(pr.front().x).epsilon(1e-4));
    CHECK(pc.front().y == doctest::Approx(pr.front().y).epsilon(1e-4));
    CHECK(bend(pc) < 3e-4);  // no bumps in the plan's world
    CHECK(bend(pr) > 1e-3);
    CHECK(std::hypot(pc.back().x - pr.back().x, pc.back().y - pr.back().y) > 3e-3);
  }
  // With a flat table there is no future to forget: the copy rolls the ball like the world.
  std::unique_ptr<SimTask> real = dc::sim::make_task(kTask);
  Stochasticity flat;
  flat.perturbation = 0.0;
  real->reset(7, flat);
  Hold h;
  ball_path(*real, h, 10);
  std::unique_ptr<SimTask> copy = real->clean_copy();
  Hold hc = h;
  const std::vector<Xy> pr = ball_path(*real, h, 30);
  const std::vector<Xy> pc = ball_path(*copy, hc, 30);
  CHECK(std::hypot(pc.back().x - pr.back().x, pc.back().y - pr.back().y) < 1e-4);
}

TEST_CASE("so101_catch_rolling: a ball nobody catches rolls out of reach") {
  int lost = 0;
  for (std::uint64_t seed : {1u, 2u, 3u, 4u}) {
    std::unique_ptr<SimTask> task = dc::sim::make_task(kTask);
    task->reset(seed, Stochasticity());
    Hold h;
    dc::sim::TaskStatus st;
    for (int t = 0; t < task->spec().episode_steps && !st.failed && !st.success; ++t) {
      task->control_tick(h);
      task->advance();
      st = task->status();
    }
    CHECK_FALSE(st.success);
    if (st.failed) {
      CHECK(st.failure == "ball_out_of_reach");
      ++lost;
    }
  }
  CHECK(lost >= 2);
}

TEST_CASE("so101_catch_rolling: open-loop plans catch the ball on a flat table") {
  const EpisodeResult r = run(2, 0.2, 0.0, false, dc::sim::PolicyKind::kExpertOpenLoop, 1.0);
  INFO("failure " << r.failure);
  CHECK(r.success);
}
