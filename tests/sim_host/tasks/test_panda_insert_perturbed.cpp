// panda_insert_perturbed: the closed-loop expert succeeds (also when the container is
// pushed), episodes are reproducible, and the Panda board keeps bad targets off the arm.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <string>

#include "run/episode.hpp"
#include "sim_helpers.hpp"
#include "sim/mujoco_model.hpp"
#include "tasks/panda_tasks.hpp"
#include "tasks/task.hpp"

namespace {

using dc::sim::EpisodeResult;
using dc::sim::PandaTask;

const char* const kTask = "panda_insert_perturbed";

EpisodeResult run(std::uint64_t seed, double sigma, bool record = false) {
  dc::test::EpisodeKnobs k;
  k.sigma = sigma;
  k.record = record;
  return dc::test::run_expert_episode(kTask, seed, k);
}

// The task with its Panda interface (the registry hands out SimTasks; no RTTI here).
std::unique_ptr<PandaTask> make_panda() {
  std::string error;
  dc::sim::MjModelPtr m = dc::sim::load_model(dc::sim::models_dir() + "/panda_insert_perturbed.xml", &error);
  INFO(error);
  REQUIRE(static_cast<bool>(m));
  return dc::sim::make_panda_insert_perturbed(m);
}

// Plays one fixed action every tick.
struct Fixed : dc::firmware::ActionSource {
  float a[8] = {};
  bool act(const float*, int, float* action, int action_dim) override {
    for (int i = 0; i < action_dim; ++i) action[i] = a[i];
    return true;
  }
};

}  // namespace

TEST_CASE("panda_insert_perturbed: spec and layout") {
  std::unique_ptr<PandaTask> task = make_panda();
  const dc::sim::TaskSpec& s = task->spec();
  CHECK(s.control_hz == 10);
  CHECK(s.chunk_length == 10);
  CHECK(s.execution_horizon == 10);
  CHECK(s.obs_dim == 14);
  CHECK(s.action_dim == 8);
  CHECK(s.action_scale.size() == 8u);
  CHECK(task->arm().ok());
  CHECK(static_cast<bool>(dc::sim::make_task(kTask)));
}

TEST_CASE("panda_insert_perturbed: the expert succeeds at sigma 0") {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const EpisodeResult r = run(seed, 0.0);
    INFO("seed " << seed << " failure " << r.failure);
    CHECK(r.success);
  }
}

TEST_CASE("panda_insert_perturbed: same seed, same episode") {
  const EpisodeResult a = run(11, 0.2, true);
  const EpisodeResult b = run(11, 0.2, true);
  CHECK(a.success == b.success);
  CHECK(a.steps == b.steps);
  CHECK(a.observations == b.observations);
  CHECK(a.actions == b.actions);
}

TEST_CASE("panda_insert_perturbed: the container is pushed and the expert follows it") {
  const EpisodeResult r = run(5, 0.0, true);
  REQUIRE(r.steps > 1);
  const std::size_t w = 14;
  const float* first = r.observations.data();
  const float* last = r.observations.data() + (static_cast<std::size_t>(r.steps) - 1) * w;
  const double moved = std::hypot(last[11] - first[11], last[12] - first[12]);
  CHECK(moved > 0.02);  // 3-5 cm push, clamped to the reachable area
  CHECK(r.success);
}

TEST_CASE("panda_insert_perturbed: the expert grasps again when the can leaves the hand") {
  std::unique_ptr<PandaTask> task = make_panda();
  std::unique_ptr<dc::sim::Expert> expert = dc::sim::make_expert(kTask);
  task->reset(2, dc::sim::Stochasticity());
  expert->reset(2);
  const mjModel* m = task->model();
  const int qadr = m->jnt_qposadr[dc::sim::joint_id(m, "can")];
  const int vadr = m->jnt_dofadr[dc::sim::joint_id(m, "can")];
  bool dropped = false;
  dc::sim::TaskStatus st;
  for (int t = 0; t < task->spec().episode_steps && !st.success && !st.failed; ++t) {
    task->control_tick(*expert);
    task->advance();
    mjData* d = task->data();
    if (!dropped && d->qpos[qadr + 2] > 0.11) {
      // Lifted: the can slips out and lands upright 4 cm away, back on the table.
      d->qpos[qadr + 0] += 0.04;
      d->qpos[qadr + 2] = 0.05;
      d->qpos[qadr + 3] = 1.0;
      d->qpos[qadr + 4] = d->qpos[qadr + 5] = d->qpos[qadr + 6] = 0.0;
      for (int k = 0; k < 6; ++k) d->qvel[vadr + k] = 0.0;
      dropped = true;
    }
    st = task->status();
  }
  CHECK(dropped);
  INFO("failure " << st.failure);
  CHECK(st.success);
}

TEST_CASE("panda board: a target outside the joint limits is clamped and counted") {
  std::unique_ptr<PandaTask> task = make_panda();
  PandaTask* panda = task.get();
  task->reset(3, dc::sim::Stochasticity());
  const auto before = panda->board().counters().clamped_commands;
  Fixed src;
  const double ready[7] = {0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398};
  for (int i = 0; i < 7; ++i) src.a[i] = static_cast<float>(ready[i]);
  src.a[0] = 4.0f;   // joint1 beyond 2.8973
  src.a[3] = 0.5f;   // joint4 beyond -0.0698
  src.a[7] = 0.2f;   // gripper beyond 0.08 m
  task->control_tick(src);
  CHECK(panda->board().counters().clamped_commands == before + 3);
  const auto& target = panda->arm().generator().target();
  CHECK(target[0] <= 2.8973);
  CHECK(target[3] <= -0.0698);
  CHECK(target[0] > 2.8);
  task->advance();
  for (int i = 0; i < 7; ++i) {
    CHECK(panda->arm().generator().target()[static_cast<std::size_t>(i)] <= dc::boards::panda::kQMax[i]);
    CHECK(panda->arm().generator().target()[static_cast<std::size_t>(i)] >= dc::boards::panda::kQMin[i]);
  }
}

TEST_CASE("panda board: NaN actions are refused") {
  std::unique_ptr<PandaTask> task = make_panda();
  PandaTask* panda = task.get();
  task->reset(4, dc::sim::Stochasticity());
  const auto target_before = panda->arm().generator().target();
  const auto refused_before = panda->loop_counters().non_finite_actions;
  Fixed src;
  for (int i = 0; i < 8; ++i) src.a[i] = static_cast<float>(target_before[static_cast<std::size_t>(i < 7 ? i : 0)]) + 0.1f;
  src.a[2] = std::numeric_limits<float>::quiet_NaN();
  src.a[7] = 0.04f;
  task->control_tick(src);
  CHECK(panda->loop_counters().non_finite_actions == refused_before + 1);
  CHECK_FALSE(panda->arm().in_reflex());
  const auto& target = panda->arm().generator().target();
  for (int i = 0; i < 7; ++i) CHECK(target[static_cast<std::size_t>(i)] == target_before[static_cast<std::size_t>(i)]);
  task->advance();
  CHECK_FALSE(task->status().failed);
}
