// so101_usb_insert: layout, the closed-loop expert, reproducibility, the hub bump and its
// absence at perturbation 0, the planning copy that does not know the bump, the latch
// (it takes a real pull to unplug), the cable that pulls a plug let go outside a port over,
// and the open-loop replay of the expert's plans losing episodes to the bump.
#include <doctest/doctest.h>

#include <cmath>
#include <memory>
#include <string>

#include "run/episode.hpp"
#include "sim_helpers.hpp"
#include "sim/mujoco_model.hpp"
#include "sim/so101_plant.hpp"
#include "tasks/so101_tasks.hpp"
#include "tasks/task.hpp"

namespace {

using dc::sim::EpisodeResult;
using dc::sim::So101Task;

const char* const kTask = "so101_usb_insert";
constexpr std::size_t kObs = 14;

// The CLI's episode seeds (splitmix64 of the run seed and the episode index).
std::uint64_t episode_seed(std::uint64_t seed, int index) {
  std::uint64_t z = seed * 0x9E3779B97F4A7C15ULL + static_cast<std::uint64_t>(index) + 1;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

EpisodeResult run(std::uint64_t seed, double sigma, double perturbation = 1.0, bool record = false,
                  dc::sim::PolicyKind policy = dc::sim::PolicyKind::kExpert, double backlash_deg = 0.5) {
  return dc::test::run_expert_episode(kTask, seed, {sigma, perturbation, backlash_deg, record, policy});
}

// The task with its So101Task interface (plant access), on a model prepared as the
// registry prepares it.
std::unique_ptr<So101Task> make_usb() {
  std::string error;
  dc::sim::MjModelOwner owned = dc::sim::load_model_owned(dc::sim::models_dir() + "/so101_usb_insert.xml", &error);
  INFO(error);
  REQUIRE(static_cast<bool>(owned));
  dc::sim::So101Plant::place_rotor_inertia(owned.get());
  dc::sim::MjModelPtr m(std::move(owned));
  return dc::sim::make_so101_usb_insert(m);
}

// Holds the arm at its first observed pose, jaw open.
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

double port_shift(const EpisodeResult& r) {
  const float* first = r.observations.data();
  double most = 0.0;
  for (int t = 0; t < r.steps; ++t) {
    const float* o = r.observations.data() + static_cast<std::size_t>(t) * kObs;
    most = std::fmax(most, std::hypot(o[10] - first[10], o[11] - first[11]));
  }
  return most;
}

// The plug's tip height after `ticks` control periods with an external force (N, world
// frame) on it every period, the arm held still and away from it.
double pull(std::uint64_t seed, double fx, double fz, int ticks) {
  std::unique_ptr<So101Task> task = make_usb();
  task->reset(seed, dc::sim::Stochasticity());
  const mjModel* m = task->plant().model();
  const int plug = dc::sim::body_id(m, "plug");
  Hold hold;
  for (int t = 0; t < ticks; ++t) {
    task->control_tick(hold);
    mjData* d = task->plant().data();
    d->xfrc_applied[6 * plug + 0] = fx;
    d->xfrc_applied[6 * plug + 2] += fz;  // on top of the latch the task set
    task->advance();
  }
  return task->plant().data()->xpos[3 * plug + 2];
}

}  // namespace

TEST_CASE("so101_usb_insert: spec and layout") {
  std::unique_ptr<So101Task> task = make_usb();
  const dc::sim::TaskSpec& s = task->spec();
  CHECK(s.name == kTask);
  CHECK(s.control_hz == 30);
  CHECK(s.chunk_length == 30);
  CHECK(s.execution_horizon == 30);
  CHECK(s.episode_steps == 450);
  CHECK(s.obs_dim == 14);
  CHECK(s.action_dim == 6);
  REQUIRE(s.action_scale.size() == 6u);
  for (double a : s.action_scale) CHECK(a > 0.0);
  CHECK(static_cast<bool>(dc::sim::make_task(kTask)));
  // First observation: the plug seated in port A, 4 cm from port B, same yaw modulo 180.
  task->reset(7, dc::sim::Stochasticity());
  Hold hold;
  task->control_tick(hold);
  const float* o = task->last_observation();
  CHECK(o[8] == doctest::Approx(0.008).epsilon(0.1));  // tip at the seated depth
  CHECK(std::hypot(o[6] - o[10], o[7] - o[11]) == doctest::Approx(0.04).epsilon(0.02));
  CHECK(o[12] == doctest::Approx(0.020));
  CHECK(std::fabs(o[9] - o[13]) < 0.01);
  CHECK(std::fabs(o[13]) <= 3.14159265 / 2 + 1e-6);
}

TEST_CASE("so101_usb_insert: the expert succeeds at sigma 0 and at sigma 0.2") {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const EpisodeResult r = run(seed, 0.0);
    INFO("seed " << seed << " failure " << r.failure);
    CHECK(r.success);
  }
  const EpisodeResult noisy = run(4, 0.2);
  INFO("failure " << noisy.failure);
  CHECK(noisy.success);
}

TEST_CASE("so101_usb_insert: same seed, same episode") {
  const EpisodeResult a = run(11, 0.2, 1.0, true);
  const EpisodeResult b = run(11, 0.2, 1.0, true);
  CHECK(a.success == b.success);
  CHECK(a.steps == b.steps);
  CHECK(a.observations == b.observations);
  CHECK(a.actions == b.actions);
}

TEST_CASE("so101_usb_insert: the hub is bumped and the expert follows; perturbation 0 switches it off") {
  const EpisodeResult r = run(5, 0.0, 1.0, true);
  REQUIRE(r.steps > 1);
  CHECK(port_shift(r) > 0.012);  // 1.5-3 cm, clamped to the reachable area
  INFO("failure " << r.failure);
  CHECK(r.success);
  const EpisodeResult calm = run(5, 0.0, 0.0, true);
  CHECK(port_shift(calm) == 0.0);
  CHECK(calm.success);
}

TEST_CASE("so101_usb_insert: the planning copy does not know the bump") {
  // Find the tick at which port B first moves in the real episode.
  const EpisodeResult r = run(6, 0.0, 1.0, true);
  int moved = -1;
  for (int t = 1; t < r.steps && moved < 0; ++t) {
    const float* o = r.observations.data() + static_cast<std::size_t>(t) * kObs;
    if (std::hypot(o[10] - r.observations[10], o[11] - r.observations[11]) > 1e-6) moved = t;
  }
  REQUIRE(moved > 2);
  // Replay to a few ticks before it (the bump armed, not begun), then run the clean copy
  // and the real task side by side on copies of the same expert.
  std::unique_ptr<dc::sim::SimTask> task = dc::sim::make_task(kTask);
  std::unique_ptr<dc::sim::Expert> expert = dc::sim::make_expert(kTask);
  task->reset(6, dc::sim::Stochasticity());
  expert->reset(6);
  for (int t = 0; t < moved - 2; ++t) {
    task->control_tick(*expert);
    task->advance();
  }
  std::unique_ptr<dc::sim::SimTask> copy = task->clean_copy();
  std::unique_ptr<dc::sim::Expert> planner = expert->clone();
  float start[2] = {task->last_observation()[10], task->last_observation()[11]};
  double real_shift = 0.0, copy_shift = 0.0;
  for (int k = 0; k < 30; ++k) {
    task->control_tick(*expert);
    task->advance();
    copy->control_tick(*planner);
    copy->advance();
    real_shift = std::fmax(real_shift, std::hypot(task->last_observation()[10] - start[0], task->last_observation()[11] - start[1]));
    copy_shift = std::fmax(copy_shift, std::hypot(copy->last_observation()[10] - start[0], copy->last_observation()[11] - start[1]));
  }
  CHECK(real_shift > 0.01);
  CHECK(copy_shift == 0.0);
}

TEST_CASE("so101_usb_insert: the latch holds the plug until a real pull straight up") {
  CHECK(pull(3, 0.0, 0.0, 20) < 0.0085);   // seated (8 mm) under its own weight
  CHECK(pull(3, 0.0, 9.0, 20) < 0.0085);   // 9 N up: less than the 10 N latch + weight
  CHECK(pull(3, 0.0, 11.0, 5) > 0.020);    // 11 N up: it snaps free and out of the port
}

TEST_CASE("so101_usb_insert: a plug let go outside a port falls over; in a port it stands") {
  for (int where = 0; where < 2; ++where) {
    std::unique_ptr<So101Task> task = make_usb();
    task->reset(9, dc::sim::Stochasticity());
    Hold hold;
    task->control_tick(hold);
    const float* o = task->last_observation();
    const double port_b[2] = {o[10], o[11]};
    const mjModel* m = task->plant().model();
    mjData* d = task->plant().data();
    const int adr = m->jnt_qposadr[dc::sim::joint_id(m, "plug")];
    if (where == 0) {
      // Upright on its tip on the table, clear of the hub and the arm.
      d->qpos[adr + 0] = 0.25;
      d->qpos[adr + 1] = 0.12;
      d->qpos[adr + 2] = 0.0002;
    } else {
      // Seated in port B.
      d->qpos[adr + 0] = port_b[0];
      d->qpos[adr + 1] = port_b[1];
    }
    dc::sim::TaskStatus st;
    for (int t = 0; t < 45 && !st.failed; ++t) {
      task->control_tick(hold);
      task->advance();
      st = task->status();
    }
    INFO("where " << where);
    if (where == 0) {
      CHECK(st.failed);
      CHECK(st.failure == "plug_toppled");
    } else {
      CHECK_FALSE(st.failed);
      CHECK(task->last_observation()[8] < 0.0095);
    }
  }
}

TEST_CASE("so101_usb_insert: a stale open-loop plan costs episodes the closed loop wins") {
  // The first twelve episodes of `dreamchunk sim --seed 1` at sigma 0.2, 1 deg backlash:
  // the closed-loop expert against the replay of its own 1 s plans (H = 30), which keeps
  // inserting and letting go where port B was before the bump.
  int closed = 0, open = 0;
  for (int i = 0; i < 12; ++i) {
    const std::uint64_t seed = episode_seed(1, i);
    closed += run(seed, 0.2, 1.0, false, dc::sim::PolicyKind::kExpert, 1.0).success;
    open += run(seed, 0.2, 1.0, false, dc::sim::PolicyKind::kExpertOpenLoop, 1.0).success;
  }
  INFO("closed " << closed << " open " << open);
  CHECK(closed >= 11);
  CHECK(open <= closed - 4);
}
