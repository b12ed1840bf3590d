// The simulated SO-101 back end end to end: board conversions and limits, the
// firmware loop's refusal of bad actions, the servo-driven plant, tasks, the expert,
// the planning copy, demonstration files.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <string>

#include "demos/demo_file.hpp"
#include "experts/so101_cartesian.hpp"
#include "sim/mujoco_model.hpp"
#include "run/episode.hpp"
#include "so101/so101_board.hpp"
#include "tasks/so101_task.hpp"

using namespace dc;
using namespace dc::sim;

namespace {

// A servo bus that records what the board sends.
struct FakeBus : hal::ServoBus {
  std::uint16_t present[6] = {2048, 2048, 2048, 2048, 2048, 2048};
  std::uint16_t goal[6] = {};
  int writes = 0;
  hal::Status read_positions(const std::uint8_t*, int n, std::uint16_t* counts) override {
    for (int i = 0; i < n; ++i) counts[i] = present[i];
    return hal::Status::kOk;
  }
  hal::Status write_goal_positions(const std::uint8_t*, int n, const std::uint16_t* counts) override {
    for (int i = 0; i < n; ++i) goal[i] = counts[i];
    ++writes;
    return hal::Status::kOk;
  }
};

struct ConstantSource : firmware::ActionSource {
  float value[6] = {};
  bool give = true;
  bool act(const float*, int, float* action, int n) override {
    for (int i = 0; i < n; ++i) action[i] = value[i];
    return give;
  }
};

}  // namespace

TEST_CASE("the SO-101 board converts counts and clamps every command to the calibrated range") {
  FakeBus bus;
  boards::so101::Calibration cal;
  cal.joint[0].range_min = 1000;
  cal.joint[0].range_max = 3000;
  cal.joint[1].direction = -1;
  boards::so101::So101Board board(bus, nullptr, cal);
  bus.present[0] = 2048 + 1024;  // a quarter turn
  bus.present[1] = 2048 + 1024;
  float obs[6];
  REQUIRE(board.observe(obs) == hal::Status::kOk);
  CHECK(obs[0] == doctest::Approx(3.14159265 / 2));
  CHECK(obs[1] == doctest::Approx(-3.14159265 / 2));  // reversed joint
  const float q[6] = {3.0f, 0.5f, 0.0f, 0.0f, 0.0f, 0.0f};
  REQUIRE(board.command(q) == hal::Status::kOk);
  CHECK(bus.goal[0] == 3000);  // 3 rad would be count 4004: clamped
  CHECK(board.counters().clamped_commands == 1);
  CHECK(bus.goal[1] == static_cast<std::uint16_t>(std::lround(2048 - 0.5 * 4096 / (2 * 3.14159265))));
  const float bad[6] = {std::numeric_limits<float>::quiet_NaN(), 0, 0, 0, 0, 0};
  REQUIRE(board.command(bad) == hal::Status::kOk);
  CHECK(bus.goal[0] == 3000);  // the joint keeps its last command
  CHECK(board.counters().non_finite_commands == 1);
}

TEST_CASE("the control loop refuses non-finite actions and holds") {
  FakeBus bus;
  boards::so101::So101Board board(bus, nullptr, boards::so101::Calibration());
  ConstantSource source;
  firmware::ControlLoop<boards::so101::So101Board, 16, 6> loop(board, source, 6);
  loop.tick();
  CHECK(bus.writes == 1);
  source.value[2] = std::numeric_limits<float>::infinity();
  loop.tick();
  CHECK(bus.writes == 1);  // nothing reached the servos
  CHECK(loop.counters().non_finite_actions == 1);
  source.value[2] = 0.0f;
  source.give = false;
  loop.tick();
  CHECK(bus.writes == 1);
  CHECK(loop.counters().hold_ticks == 2);
}

TEST_CASE("pick_insert: the expert succeeds, episodes are reproducible, noise changes them") {
  std::unique_ptr<SimTask> task = make_task("so101_pick_insert");
  std::unique_ptr<Expert> expert = make_expert("so101_pick_insert");
  REQUIRE(task != nullptr);
  REQUIRE(expert != nullptr);
  CHECK(task->spec().obs_dim == 13);
  CHECK(task->spec().action_dim == 6);
  EpisodeConfig c;
  int successes = 0;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    c.seed = seed;
    successes += run_episode(*task, *expert, c).success;
  }
  CHECK(successes >= 3);
  c.seed = 2;
  c.record = true;
  const EpisodeResult a = run_episode(*task, *expert, c);
  const EpisodeResult b = run_episode(*task, *expert, c);
  CHECK(a.steps == b.steps);
  CHECK(a.success == b.success);
  REQUIRE(a.actions.size() == b.actions.size());
  CHECK(a.actions == b.actions);
  CHECK(a.observations == b.observations);
  c.stochasticity.sigma = 0.2;
  const EpisodeResult noisy = run_episode(*task, *expert, c);
  CHECK(noisy.actions != a.actions);
}

TEST_CASE("the servo-driven arm holds its home pose with a small gravity sag") {
  std::unique_ptr<SimTask> task = make_task("so101_pick_insert");
  task->reset(1, Stochasticity());
  struct Hold : firmware::ActionSource {
    float q0[6] = {};
    bool first = true;
    bool act(const float* obs, int, float* action, int n) override {
      if (first)
        for (int i = 0; i < n; ++i) q0[i] = obs[i];
      first = false;
      for (int i = 0; i < n; ++i) action[i] = q0[i];
      return true;
    }
  } hold;
  for (int t = 0; t < 60; ++t) {
    task->control_tick(hold);
    task->advance();
  }
  const float* obs = task->last_observation();
  for (int i = 0; i < 6; ++i) {
    CHECK(std::isfinite(obs[i]));
    CHECK(std::fabs(obs[i] - hold.q0[i]) < 0.035f);  // P-only loop under gravity: < 2 deg
  }
  CHECK(task->status().failed == false);
}

TEST_CASE("the planning copy knows the present, not the future push") {
  std::unique_ptr<SimTask> task = make_task("so101_pick_insert");
  std::unique_ptr<Expert> expert = make_expert("so101_pick_insert");
  Stochasticity st;
  st.sigma = 0.1;
  task->reset(5, st);
  expert->reset(5);
  std::unique_ptr<SimTask> copy = task->clean_copy();
  std::unique_ptr<Expert> copy_expert = expert->clone();
  std::vector<double> real, planned;
  std::vector<std::string> names;
  int differ = 0;
  for (int t = 0; t < 300; ++t) {
    task->control_tick(*expert);
    task->advance();
    copy->control_tick(*copy_expert);
    copy->advance();
    task->trace(&real, &names);
    copy->trace(&planned, &names);
    // target_x/target_y: the hole; the push moves it only in the real world.
    differ += std::fabs(real[8] - planned[8]) + std::fabs(real[9] - planned[9]) > 0.005;
  }
  CHECK(differ > 0);
}

TEST_CASE("the Cartesian servo keeps the wrist roll target inside the joint's range") {
  std::string error;
  MjModelPtr m = load_model(models_dir() + "/so101_pick_insert.xml", &error);
  INFO(error);
  REQUIRE(static_cast<bool>(m));
  const int j = joint_id(m.get(), "wrist_roll");
  REQUIRE(j >= 0);
  So101CartesianServo servo(m);
  servo.reset();
  double q[6] = {0.0, 0.2, 0.2, 1.1, 2.6, 0.0};  // roll near its upper stop
  double ee[3];
  float action[6];
  // A held square that stays turned (the wrist at the stop cannot turn it): without the
  // 90 deg symmetry the target would wind up past the stop without end.
  for (int t = 0; t < 400; ++t) {
    servo.observe(q, ee);
    servo.turn_held(q, -0.3, 3.14159265358979323846 / 2, 0.5);
    servo.command(q, ee, 0.003, 0.0, action);
    REQUIRE(std::isfinite(action[4]));
    CHECK(action[4] >= m->jnt_range[2 * j]);
    CHECK(action[4] <= m->jnt_range[2 * j + 1]);
  }
}

TEST_CASE("pick_insert: a block lying on its side is a named failure") {
  std::unique_ptr<SimTask> task = make_task("so101_pick_insert");
  REQUIRE(task != nullptr);
  task->reset(3, Stochasticity());
  CHECK(task->status().failed == false);
  // Lay the block on its side on the table (90 deg about x), as a release onto the
  // fixture's wall leaves it.
  So101Task& so = static_cast<So101Task&>(*task);
  mjData* d = so.plant().data();
  const mjModel* mm = so.plant().model();
  const int adr = mm->jnt_qposadr[joint_id(mm, "block")];
  d->qpos[adr + 2] = 0.01;
  d->qpos[adr + 3] = std::sqrt(0.5);
  d->qpos[adr + 4] = std::sqrt(0.5);
  d->qpos[adr + 5] = 0.0;
  d->qpos[adr + 6] = 0.0;
  mj_forward(mm, d);
  const TaskStatus s = task->status();
  CHECK(s.failed);
  CHECK(s.failure == "block_toppled");
  CHECK_FALSE(s.success);
}

TEST_CASE("demonstration files round-trip and refuse foreign or truncated files") {
  DemoSet d;
  d.task = "so101_pick_insert";
  d.control_hz = 30;
  d.obs_dim = 3;
  d.action_dim = 2;
  d.sigma_exposure = 0.2;
  d.episodes = {{11, 0, 2, true}, {12, 2, 1, false}};
  d.observations = {1, 2, 3, 4, 5, 6, 7, 8, 9};
  d.actions = {0.5f, 0.25f, 1, 2, 3, 4};
  const std::string path = "test_demos.bin";
  std::string error;
  REQUIRE(write_demos(path, d, &error));
  DemoSet r;
  REQUIRE(read_demos(path, &r, &error));
  CHECK(r.task == d.task);
  CHECK(r.episodes.size() == 2);
  CHECK(r.episodes[1].seed == 12);
  CHECK_FALSE(r.episodes[1].success);
  CHECK(r.observations == d.observations);
  CHECK(r.actions == d.actions);
  CHECK(r.sigma_exposure == 0.2);
  // Truncated arrays.
  std::FILE* f = std::fopen(path.c_str(), "rb");
  REQUIRE(f != nullptr);
  std::vector<char> bytes(4096);
  const std::size_t n = std::fread(bytes.data(), 1, bytes.size(), f);
  std::fclose(f);
  f = std::fopen(path.c_str(), "wb");
  std::fwrite(bytes.data(), 1, n - 5, f);
  std::fclose(f);
  CHECK_FALSE(read_demos(path, &r, &error));
  CHECK(error.find("truncated") != std::string::npos);
  f = std::fopen(path.c_str(), "wb");
  std::fputs("not a demo file\n", f);
  std::fclose(f);
  CHECK_FALSE(read_demos(path, &r, &error));
  d.observations.pop_back();  // sizes disagree
  CHECK_FALSE(write_demos(path, d, &error));
  std::remove(path.c_str());
}

// Found by fuzzing (fuzz/fuzz_demo_file.cpp): the reader trusted the metadata line. A file
// without "episodes" (the first input below, as found) read a missing key of a const JSON
// object (undefined behaviour: an assertion here); a key of the wrong type threw
// nlohmann::json's type_error out of read_demos; a float or a too-large integer for an int
// converted out of range (undefined / wrapped); start + length wrapped past 2^64; and
// steps x dims was allocated before a single array byte was read (a 20-byte header asked
// for terabytes). Each is now a refusal with a message.
TEST_CASE("demonstration files: malformed metadata is refused with a message, never a crash") {
  const auto read = [](const std::string& meta, const std::string& arrays, DemoSet* out, std::string* error) {
    std::istringstream in("DREAMCHUNK-DEMOS 1\n" + meta + "\n" + arrays, std::ios::binary);
    return read_demos(in, "fuzz.demos", out, error);
  };
  DemoSet r;
  std::string error;
  const std::string two_floats(8, '\0');
  CHECK_FALSE(read("{\"action\":\"joint taervationnts (rad) x 3\",\"seed\":42,\"sigma_exposure\":0.2,\"steps\":1,"
                   "\"task\":\"panda_insert_perturbed\"}",
                   std::string("\0\0\0\0\0\0\x80\x3e\0\0\0\x3f\0\0\0\x80\0\0\0\xbf", 20), &r, &error));
  CHECK(error == "fuzz.demos: bad dimensions");
  // Without episodes the file is fine (the writer always writes the key, others may not).
  REQUIRE(read("{\"steps\":1,\"obs_dim\":1,\"action_dim\":1}", two_floats, &r, &error));
  CHECK(r.episodes.empty());
  CHECK(r.observations.size() == 1);
  for (const char* meta : {"{\"steps\":1,\"obs_dim\":1,\"action_dim\":1,\"task\":5}",
                           "{\"steps\":1,\"obs_dim\":\"1\",\"action_dim\":1}",
                           "{\"steps\":1,\"obs_dim\":1e300,\"action_dim\":1}",
                           "{\"steps\":1,\"obs_dim\":4294967297,\"action_dim\":1}",
                           "{\"steps\":1.5,\"obs_dim\":1,\"action_dim\":1}",
                           "{\"steps\":-1,\"obs_dim\":1,\"action_dim\":1}",
                           "{\"steps\":1,\"obs_dim\":1,\"action_dim\":1,\"seed\":-3}",
                           "{\"steps\":1,\"obs_dim\":1,\"action_dim\":1,\"episodes\":5}",
                           "{\"steps\":1,\"obs_dim\":1,\"action_dim\":1,\"episodes\":{\"a\":{}}}",
                           "{\"steps\":1,\"obs_dim\":1,\"action_dim\":1,\"episodes\":[5]}",
                           "{\"steps\":1,\"obs_dim\":1,\"action_dim\":1,\"episodes\":[{\"success\":1}]}",
                           "[1,2,3]"}) {
    CAPTURE(meta);
    CHECK_FALSE(read(meta, two_floats, &r, &error));
    CHECK(error == "fuzz.demos: bad metadata");
  }
  CHECK_FALSE(read("{\"steps\":1,\"obs_dim\":1,\"action_dim\":1,\"episodes\":[{\"start\":18446744073709551615,"
                   "\"length\":1}]}",
                   two_floats, &r, &error));
  CHECK(error == "fuzz.demos: episode runs past the arrays");
  // A header claiming more steps than the file holds: refused at the end of the bytes,
  // nothing of its size allocated (also when steps x dims overflows).
  for (const char* meta : {"{\"steps\":1000000000000,\"obs_dim\":1,\"action_dim\":1}",
                           "{\"steps\":4611686018427387904,\"obs_dim\":4,\"action_dim\":1}",
                           "{\"steps\":18446744073709551615,\"obs_dim\":2147483647,\"action_dim\":2147483647}"}) {
    CAPTURE(meta);
    CHECK_FALSE(read(meta, two_floats, &r, &error));
    CHECK(error == "fuzz.demos: truncated arrays");
    CHECK(r.observations.capacity() <= (1u << 19));
  }
}
