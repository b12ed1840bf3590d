// Hardware in the loop without a pty (docs/hil.md): the task-mode emulator (ServoEmulator
// over a TaskPlant) driven by the real driver stack - FeetechBus packets into receive(),
// replies out of take_due() through an in-memory Uart - and the firmware's So101Board
// with the calibration servo-emu --write-calibration writes. Checked: one period per
// tick in lockstep, the same observations as the in-process board of dreamchunk eval,
// episode resets and results, the side channel's frames, the calibration file, and the
// UdpObjectSensor over loopback.
#include <doctest/doctest.h>

#include <time.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "dreamchunk/hal/feetech/feetech_bus.hpp"
#include "dreamchunk/hal/posix/udp_object_sensor.hpp"
#include "run/episode.hpp"
#include "servo_emu/sensor_server.hpp"
#include "servo_emu/servo_emulator.hpp"
#include "servo_emu/task_plant.hpp"
#include "so101/lerobot_calibration.hpp"
#include "so101/so101_board.hpp"

using namespace dc;
using namespace dc::sim;
namespace fe = dc::hal::feetech;
namespace sw = dc::hal::posix::sensor_wire;
namespace so101 = dc::boards::so101;

namespace {

constexpr const char* kTask = "so101_pick_insert";
const std::uint8_t kIds[6] = {1, 2, 3, 4, 5, 6};

struct FakeClock final : hal::Clock {
  std::uint64_t t = 0;
  std::uint64_t now_us() const override { return t; }
};

// The wire as an in-memory Uart: writes go into the emulator at the clock's time,
// reads take what it has queued (unpaced: due at once); a read that finds nothing lets
// the timeout pass on the clock.
class EmuUart final : public hal::Uart {
 public:
  EmuUart(ServoEmulator& emu, FakeClock& clock) : emu_(emu), clock_(clock) {}
  hal::Status write(const std::uint8_t* data, std::size_t n) override {
    emu_.receive(data, n, clock_.t);
    return hal::Status::kOk;
  }
  hal::Status read(std::uint8_t* data, std::size_t capacity, std::uint32_t timeout_us, std::size_t* received) override {
    if (pending_.empty()) emu_.take_due(~0ull, &pending_);
    *received = 0;
    if (pending_.empty()) {
      clock_.t += timeout_us;
      return hal::Status::kTimeout;
    }
    const std::size_t n = std::min(capacity, pending_.size());
    std::memcpy(data, pending_.data(), n);
    pending_.erase(pending_.begin(), pending_.begin() + static_cast<long>(n));
    *received = n;
    return hal::Status::kOk;
  }
  void flush_input() override {
    pending_.clear();
    emu_.take_due(~0ull, &pending_);
    pending_.clear();
  }
  hal::Status set_baud(std::uint32_t) override { return hal::Status::kOk; }
  std::uint32_t baud() const override { return 1000000; }

 private:
  ServoEmulator& emu_;
  FakeClock& clock_;
  std::vector<std::uint8_t> pending_;
};

// The firmware's object sensor fed from the frames the plant publishes.
class FrameSensor final : public hal::ObjectSensor {
 public:
  explicit FrameSensor(int n) : n_(n) {}
  int feature_count() const override { return n_; }
  hal::Status read(float* features, int n) override {
    if (!have || n != frame.feature_count) return hal::Status::kTimeout;
    for (int i = 0; i < n; ++i) features[i] = frame.features[i];
    return hal::Status::kOk;
  }
  void take(const std::uint8_t* d, std::size_t size) {
    ++frames;
    have = sw::decode_frame(d, size, &frame) == sw::DecodeError::kOk;
  }
  int n_;
  bool have = false;
  int frames = 0;
  sw::Frame frame;
};

so101::Calibration hil_board_calibration(TaskPlant& plant) {
  const std::string text = lerobot_calibration_json(hil_lerobot_calibration(plant.task().board_calibration()));
  so101::LerobotCalibration lr;
  REQUIRE(so101::parse_lerobot_calibration(text.data(), text.size(), &lr) == so101::CalibrationError::kOk);
  return so101::to_board_calibration(lr);
}

// Emulator + driver + board, brought up as dreamchunk-so101 does it.
struct Rig {
  std::unique_ptr<TaskPlant> plant;
  std::unique_ptr<ServoEmulator> emu;
  FakeClock clock;
  std::unique_ptr<EmuUart> uart;
  std::unique_ptr<fe::FeetechBus> bus;
  std::unique_ptr<FrameSensor> sensor;
  std::unique_ptr<so101::So101Board> board;
  int obs_dim = 0;

  explicit Rig(TaskPlantConfig c, EmuConfig e = EmuConfig()) {
    std::string error;
    plant = TaskPlant::create(c, &error);
    REQUIRE_MESSAGE(plant != nullptr, error);
    sensor = std::make_unique<FrameSensor>(plant->task().feature_count());
    plant->set_publisher([this](const std::uint8_t* d, std::size_t n) { sensor->take(d, n); });
    e.pace = false;
    emu = std::make_unique<ServoEmulator>(e, plant.get());
    uart = std::make_unique<EmuUart>(*emu, clock);
    bus = std::make_unique<fe::FeetechBus>(*uart, clock);
    const so101::Calibration cal = hil_board_calibration(*plant);
    board = std::make_unique<so101::So101Board>(*bus, sensor.get(), cal);
    obs_dim = board->observation_dim();
  }
  // dreamchunk-so101 --lockstep's write on a tick without an action.
  void lock() {
    const std::uint8_t one[6] = {1, 1, 1, 1, 1, 1};
    REQUIRE(bus->sync_write(fe::reg::kLock, 1, board->calibration().ids, 6, one) == hal::Status::kOk);
  }
  // configure, read, hold, torque on: what the firmware does before its loop.
  void bring_up() {
    const so101::Calibration& cal = board->calibration();
    for (int i = 0; i < 6; ++i) {
      fe::ServoSettings s;
      s.min_angle_limit = cal.joint[i].range_min;
      s.max_angle_limit = cal.joint[i].range_max;
      s.set_homing_offset = true;
      s.homing_offset = 0;
      REQUIRE(bus->configure(kIds[i], s) == hal::Status::kOk);
    }
    std::uint16_t start[6];
    REQUIRE(bus->read_positions(kIds, 6, start) == hal::Status::kOk);
    REQUIRE(bus->write_goal_positions(kIds, 6, start) == hal::Status::kOk);
    REQUIRE(bus->torque_enable(kIds, 6, true) == hal::Status::kOk);
  }
  // One firmware tick: observe (sync read + sensor), then the action, then command.
  template <class F>
  void tick(float* obs, F&& action) {
    board->observe(obs);
    float a[6];
    if (action(obs, a)) {
      board->command(a);
    } else {
      lock();  // no action: as dreamchunk-so101 --lockstep, the EEPROM lock ends the tick, goals kept
    }
  }
};

// A deterministic closed-loop action: a slow wave about the observed joints.
bool wave(int t, const float* obs, float* a) {
  for (int i = 0; i < 6; ++i) a[i] = obs[i] + 0.04f * static_cast<float>(std::sin(0.2 * t + i));
  return true;
}

}  // namespace

TEST_CASE("lockstep: one control period per firmware tick, the arm is the task's") {
  TaskPlantConfig c;
  c.task = kTask;
  c.episodes = 2;
  Rig rig(c);
  // One period is 1/30 s in whole MuJoCo steps (So101Plant::step), as in dreamchunk eval.
  const double dt = rig.plant->task().plant().model()->opt.timestep;
  const double period = static_cast<double>(std::lround(1.0 / rig.plant->task().spec().control_hz / dt)) * dt;
  rig.bring_up();
  // Before the torque came on the scene was frozen: the hold write moved nothing.
  CHECK(rig.plant->state() == EpisodeState::kWaiting);
  CHECK(rig.plant->counters().periods == 0);
  CHECK(rig.plant->counters().frozen_goal_syncs == 1);
  CHECK(rig.plant->task().time() == doctest::Approx(0.0));
  float obs[so101::kMaxObservation];
  for (int t = 0; t < 5; ++t) {
    rig.tick(obs, [&](const float* o, float* a) { return wave(t, o, a); });
    CHECK(rig.plant->counters().periods == static_cast<std::uint64_t>(t + 1));
    CHECK(rig.plant->step_in_episode() == t + 1);
    CHECK(rig.plant->task().time() == doctest::Approx((t + 1) * period));
  }
  CHECK(rig.plant->state() == EpisodeState::kRunning);
  // The registers show the task's servos.
  for (int i = 0; i < 6; ++i) CHECK(rig.emu->present_position(i) == rig.plant->task().plant().servo(i).present_position());
  // Reads alone simulate nothing (a read of every servo again, as a driver that timed out
  // re-reads, is no period); a tick without an action ends with the EEPROM lock: a period,
  // the goals kept, no action noise drawn.
  rig.board->observe(obs);
  rig.board->observe(obs);
  CHECK(rig.plant->counters().periods == 5);
  CHECK(rig.plant->counters().ticks_without_goals == 1);
  const double before = rig.plant->task().time();
  std::uint16_t goals[6];
  for (int i = 0; i < 6; ++i) goals[i] = rig.plant->task().plant().servo(i).goal_position();
  rig.lock();
  CHECK(rig.plant->counters().periods == 6);
  CHECK(rig.plant->counters().hold_syncs == 1);
  CHECK(rig.plant->task().time() == doctest::Approx(before + period));
  for (int i = 0; i < 6; ++i) CHECK(rig.plant->task().plant().servo(i).goal_position() == goals[i]);
  rig.lock();  // a second write in the same tick: no period, counted
  CHECK(rig.plant->counters().periods == 6);
  rig.board->observe(obs);
  rig.board->hold();  // the goals re-sent: a period
  CHECK(rig.plant->counters().periods == 7);
  rig.board->hold();  // a second write in the same tick: no period, counted
  CHECK(rig.plant->counters().periods == 7);
  CHECK(rig.plant->counters().extra_goal_syncs == 2);
  CHECK(rig.plant->counters().config_mismatches == 0);  // the firmware set LeRobot's P/I/D: the task's
}

TEST_CASE("the firmware over the emulated bus sees what the in-process board of dreamchunk eval sees") {
  Stochasticity st;
  st.sigma = 0.3;  // the action noise must follow the same path
  st.backlash_deg = 0.5;
  TaskPlantConfig c;
  c.task = kTask;
  c.seed = 7;
  c.stochasticity = st;
  Rig rig(c);
  rig.bring_up();

  std::unique_ptr<SimTask> ref = make_task(kTask);
  REQUIRE(ref);
  ref->reset(episode_seed(7, 0), st);
  // Ticks without an action (the cycle's first tick, a late batch) on both sides: eval's
  // board writes nothing, the firmware in lockstep writes nothing.
  auto acts = [](int t, const float* o, float* a) { return t != 0 && t % 7 != 3 && wave(t, o, a); };
  struct Wave : firmware::ActionSource {
    int t = 0;
    bool (*rule)(int, const float*, float*) = nullptr;
    bool act(const float* obs, int, float* a, int) override { return rule(t, obs, a); }
  } source;
  source.rule = acts;
  float obs[so101::kMaxObservation];
  const int dim = rig.obs_dim;
  REQUIRE(dim == ref->spec().obs_dim);
  int mismatches = 0;
  for (int t = 0; t < 40; ++t) {
    source.t = t;
    ref->control_tick(source);
    const float* want = ref->last_observation();
    rig.tick(obs, [&](const float* o, float* a) { return acts(t, o, a); });
    ref->advance();
    for (int k = 0; k < dim; ++k) mismatches += obs[k] != want[k];
  }
  CHECK(mismatches == 0);
  CHECK(rig.plant->counters().hold_syncs == 7);  // t = 0, 3, 10, 17, 24, 31, 38
  CHECK(rig.plant->counters().ticks_without_goals == 0);
  CHECK(rig.sensor->frame.seed == episode_seed(7, 0));
}

TEST_CASE("the same seed gives the same present positions; another seed another scene") {
  auto run = [](std::uint64_t seed, std::vector<std::uint16_t>* positions, std::vector<float>* features) {
    TaskPlantConfig c;
    c.task = kTask;
    c.seed = seed;
    c.stochasticity.sigma = 0.5;
    Rig rig(c);
    rig.bring_up();
    float obs[so101::kMaxObservation];
    for (int t = 0; t < 20; ++t) {
      rig.tick(obs, [&](const float* o, float* a) { return wave(t, o, a); });
      for (int i = 0; i < 6; ++i) positions->push_back(rig.emu->present_position(i));
    }
    features->assign(obs + 6, obs + rig.obs_dim);
  };
  std::vector<std::uint16_t> a, b, other;
  std::vector<float> fa, fb, fother;
  run(3, &a, &fa);
  run(3, &b, &fb);
  run(4, &other, &fother);
  CHECK(a == b);
  CHECK(fa == fb);
  CHECK(fa != fother);  // the scene is randomised from the episode seed
}

TEST_CASE("episodes: the side channel reports the end, the next read resets the scene, done_all after K") {
  TaskPlantConfig c;
  c.task = kTask;
  c.episodes = 2;
  c.seed = 11;
  Rig rig(c);
  rig.bring_up();
  const int limit = rig.plant->task().spec().episode_steps;
  float obs[so101::kMaxObservation];
  float home[6];
  // Holding still never succeeds: each episode times out after exactly episode_steps periods.
  auto hold = [](const float* o, float* a) {
    for (int i = 0; i < 6; ++i) a[i] = o[i];
    return true;
  };
  rig.tick(obs, hold);
  for (int i = 0; i < 6; ++i) home[i] = obs[i];
  const sw::Frame first = rig.sensor->frame;
  CHECK(first.state == sw::EpisodeState::kRunning);
  CHECK(first.episode == 0);
  CHECK(first.step == 0);
  CHECK(first.episodes == 2);
  CHECK(first.seed == episode_seed(11, 0));
  for (int t = 1; t < limit; ++t) rig.tick(obs, hold);
  REQUIRE(rig.plant->results().size() == 1);
  CHECK(rig.plant->results()[0].failure == "timeout");
  CHECK(rig.plant->results()[0].steps == limit);
  CHECK(rig.plant->counters().periods == static_cast<std::uint64_t>(limit));
  // The next read reports the end; its write is ignored (frozen).
  rig.tick(obs, hold);
  CHECK(rig.sensor->frame.state == sw::EpisodeState::kTimeout);
  CHECK(rig.sensor->frame.episode == 0);
  CHECK(rig.sensor->frame.episodes_done == 1);
  CHECK(rig.plant->counters().periods == static_cast<std::uint64_t>(limit));
  // Then the scene is reset to episode 1: a new index and seed, the arm back at home.
  rig.tick(obs, hold);
  CHECK(rig.sensor->frame.state == sw::EpisodeState::kRunning);
  CHECK(rig.sensor->frame.episode == 1);
  CHECK(rig.sensor->frame.step == 0);
  CHECK(rig.sensor->frame.seed == episode_seed(11, 1));
  for (int i = 0; i < 6; ++i) CHECK(obs[i] == home[i]);
  for (int t = 1; t < limit + 1; ++t) rig.tick(obs, hold);
  CHECK(rig.sensor->frame.state == sw::EpisodeState::kTimeout);
  CHECK_FALSE(rig.plant->finished());
  rig.tick(obs, hold);
  CHECK(rig.sensor->frame.state == sw::EpisodeState::kDoneAll);
  CHECK(rig.plant->finished());
  const std::string json = rig.plant->summary_json();
  CHECK(json.find("\"episodes\":2") != std::string::npos);
  CHECK(json.find("\"successes\":0") != std::string::npos);
  CHECK(json.find("\"timeout\":2") != std::string::npos);
  CHECK(json.find("\"ci_high\"") != std::string::npos);
}

TEST_CASE("the expert through the emulated bus: the same episode results as dreamchunk sim") {
  // Success, failure and step counts equal run_episode's, episode for episode.
  TaskPlantConfig c;
  c.task = kTask;
  c.episodes = 2;
  c.seed = 5;
  c.stochasticity.sigma = 0.2;
  Rig rig(c);
  rig.bring_up();
  std::unique_ptr<Expert> expert = make_expert(kTask);
  REQUIRE(expert);
  float obs[so101::kMaxObservation];
  std::uint32_t episode = ~0u;
  for (int guard = 0; guard < 2000 && !rig.plant->finished(); ++guard) {
    rig.tick(obs, [&](const float* o, float* a) {
      if (rig.sensor->frame.state != sw::EpisodeState::kRunning) return false;
      if (rig.sensor->frame.episode != episode) {  // a new episode: restart the source
        episode = rig.sensor->frame.episode;
        expert->reset(rig.sensor->frame.seed);
      }
      return expert->act(o, rig.obs_dim, a, 6);
    });
  }
  REQUIRE(rig.plant->finished());
  REQUIRE(rig.plant->results().size() == 2);
  std::unique_ptr<SimTask> task = make_task(kTask);
  std::unique_ptr<Expert> ref_expert = make_expert(kTask);
  int successes = 0;
  for (int i = 0; i < 2; ++i) {
    EpisodeConfig ec;
    ec.seed = episode_seed(5, static_cast<std::uint64_t>(i));
    ec.stochasticity = c.stochasticity;
    const EpisodeResult want = run_episode(*task, *ref_expert, ec);
    const HilEpisode& got = rig.plant->results()[static_cast<std::size_t>(i)];
    CHECK(got.seed == want.seed);
    CHECK(got.success == want.success);
    CHECK(got.steps == want.steps);
    successes += got.success;
  }
  CHECK(successes >= 1);  // the expert solves the task: success is exercised too
}

TEST_CASE("faults in task mode: dropped and corrupted replies are retried, a vanished servo goes silent") {
  TaskPlantConfig c;
  c.task = kTask;
  EmuConfig e;
  e.faults.drop_probability = 0.1;
  e.faults.corrupt_probability = 0.1;
  e.seed = 3;
  Rig rig(c, e);
  rig.bring_up();
  float obs[so101::kMaxObservation];
  for (int t = 0; t < 30; ++t) rig.tick(obs, [&](const float* o, float* a) { return wave(t, o, a); });
  CHECK(rig.emu->counters().dropped_replies > 0);
  CHECK(rig.emu->counters().corrupted_replies > 0);
  CHECK(rig.bus->counters().retries > 0);
  CHECK(rig.plant->step_in_episode() == 30);  // every tick still one period

  EmuConfig v;
  v.faults.vanish_id = 4;
  v.faults.vanish_at_s = 0.0;
  Rig gone(c, v);
  gone.emu->advance(1000);
  std::uint16_t pos[6];
  CHECK(gone.bus->read_positions(kIds, 6, pos) == hal::Status::kTimeout);
  CHECK(gone.emu->counters().vanished_requests > 0);
}

TEST_CASE("--write-calibration: the firmware's board calibration is the simulation's") {
  TaskPlantConfig c;
  c.task = kTask;
  std::string error;
  std::unique_ptr<TaskPlant> plant = TaskPlant::create(c, &error);
  REQUIRE(plant);
  const so101::Calibration sim = plant->task().board_calibration();
  const std::string path = "hil_calibration_test.json";
  {
    std::FILE* f = std::fopen(path.c_str(), "w");
    REQUIRE(f != nullptr);
    const std::string text = lerobot_calibration_json(hil_lerobot_calibration(sim));
    std::fwrite(text.data(), 1, text.size(), f);
    std::fclose(f);
  }
  char text[4096];
  std::FILE* f = std::fopen(path.c_str(), "r");
  REQUIRE(f != nullptr);
  const std::size_t n = std::fread(text, 1, sizeof text, f);
  std::fclose(f);
  std::remove(path.c_str());
  so101::LerobotCalibration lr;
  REQUIRE(so101::parse_lerobot_calibration(text, n, &lr) == so101::CalibrationError::kOk);
  const so101::Calibration fw = so101::to_board_calibration(lr);
  int symmetric = 0;
  for (int i = 0; i < 6; ++i) {
    CHECK(lr.motor[i].homing_offset == 0);
    CHECK(fw.ids[i] == sim.ids[i]);
    CHECK(fw.joint[i].zero_count == sim.joint[i].zero_count);
    CHECK(fw.joint[i].zero_count == 2048);
    CHECK(fw.joint[i].direction == sim.joint[i].direction);
    CHECK(fw.joint[i].range_min <= sim.joint[i].range_min);
    CHECK(fw.joint[i].range_max >= sim.joint[i].range_max);
    symmetric += fw.joint[i].range_min == sim.joint[i].range_min && fw.joint[i].range_max == sim.joint[i].range_max;
    // Every target: the firmware's count, clamped by the plant to the simulation's range,
    // is the in-process board's count.
    for (float q = -3.2f; q <= 3.2f; q += 0.0037f) {
      bool clamped = false;
      int hil = so101::So101Board::rad_to_counts(fw.joint[i], q, &clamped);
      hil = std::max<int>(sim.joint[i].range_min, std::min<int>(sim.joint[i].range_max, hil));
      const int in_process = so101::So101Board::rad_to_counts(sim.joint[i], q, &clamped);
      REQUIRE(hil == in_process);
    }
    // And every observation: the same radians from the same counts.
    for (int counts = 0; counts < 4096; counts += 7)
      CHECK(so101::So101Board::counts_to_rad(fw.joint[i], static_cast<std::uint16_t>(counts)) ==
            so101::So101Board::counts_to_rad(sim.joint[i], static_cast<std::uint16_t>(counts)));
  }
  CHECK(symmetric == 4);  // wrist_roll and the gripper have asymmetric ranges in the model
}

TEST_CASE("not on the bus: the Panda task and unknown names are refused by name") {
  std::string error;
  TaskPlantConfig c;
  c.task = "panda_insert_perturbed";
  CHECK(TaskPlant::create(c, &error) == nullptr);
  CHECK(error.find("not an SO-101 task") != std::string::npos);
  c.task = "no_such_task";
  CHECK(TaskPlant::create(c, &error) == nullptr);
  CHECK(error.find("unknown task") != std::string::npos);
  for (const std::string& name : task_names()) {
    if (name.rfind("so101_", 0) != 0) continue;
    c.task = name;
    CHECK_MESSAGE(TaskPlant::create(c, &error) != nullptr, name);
  }
}

TEST_CASE("UdpObjectSensor over loopback: subscribe, newest kept, stale and malformed counted, bounded wait") {
  SensorServer server;
  std::string error;
  REQUIRE_MESSAGE(server.open(0, &error), error);
  hal::posix::UdpObjectSensor sensor(3, 2000);
  REQUIRE(sensor.open("127.0.0.1", server.port()) == hal::Status::kOk);
  auto status = []() {
    sw::Frame f;
    f.type = sw::Type::kStatusReply;
    f.state = sw::EpisodeState::kRunning;
    f.episodes_done = 4;
    f.successes = 3;
    std::uint8_t b[sw::kMaxFrameSize];
    const std::size_t n = sw::encode_frame(f, b, sizeof b);
    return std::vector<std::uint8_t>(b, b + n);
  };
  for (int i = 0; i < 100 && server.subscribers() == 0; ++i) {
    server.serve(status);
    const timespec ms{0, 1000000};
    nanosleep(&ms, nullptr);
  }
  REQUIRE(server.subscribers() == 1);

  float out[3] = {};
  // Nothing sent yet: a bounded wait, then a timeout.
  timespec t0{}, t1{};
  clock_gettime(CLOCK_MONOTONIC, &t0);
  CHECK(sensor.read(out, 3) == hal::Status::kTimeout);
  clock_gettime(CLOCK_MONOTONIC, &t1);
  const double waited_ms =
      static_cast<double>(t1.tv_sec - t0.tv_sec) * 1e3 + static_cast<double>(t1.tv_nsec - t0.tv_nsec) * 1e-6;
  CHECK(waited_ms >= 1.9);
  CHECK(waited_ms < 50.0);
  CHECK(sensor.counters().timeouts == 1);

  auto publish = [&](std::uint32_t seq, std::uint32_t episode, float base, int count = 3) {
    sw::Frame f;
    f.sequence = seq;
    f.episode = episode;
    f.seed = 1000 + episode;
    f.step = seq;
    f.state = sw::EpisodeState::kRunning;
    f.feature_count = count;
    for (int i = 0; i < count; ++i) f.features[i] = base + static_cast<float>(i);
    std::uint8_t b[sw::kMaxFrameSize];
    const std::size_t n = sw::encode_frame(f, b, sizeof b);
    server.publish(b, n);
  };
  publish(1, 0, 10.0f);
  publish(2, 0, 20.0f);
  publish(3, 1, 30.0f);
  // Malformed: short, bad magic, bad version, bad count, NaN, oversized.
  std::uint8_t good[sw::kMaxFrameSize];
  sw::Frame g;
  g.feature_count = 3;
  const std::size_t gn = sw::encode_frame(g, good, sizeof good);
  std::vector<std::uint8_t> m(good, good + gn);
  server.publish(m.data(), 10);
  m[0] = 'X';
  server.publish(m.data(), m.size());
  m.assign(good, good + gn);
  m[4] = 9;
  server.publish(m.data(), m.size());
  m.assign(good, good + gn);
  server.publish(m.data(), m.size() - 4);
  m.assign(good, good + gn);
  const float nan = std::nanf("");
  std::memcpy(&m[sw::kHeaderSize], &nan, 4);
  server.publish(m.data(), m.size());
  std::vector<std::uint8_t> big(600, 0x44);
  server.publish(big.data(), big.size());
  publish(2, 0, 99.0f);       // older than the newest: stale
  publish(4, 1, 40.0f, 2);    // the wrong feature count
  const timespec settle{0, 5000000};
  nanosleep(&settle, nullptr);

  REQUIRE(sensor.read(out, 3) == hal::Status::kOk);
  CHECK(sensor.fresh());
  CHECK(out[0] == 30.0f);
  CHECK(out[2] == 32.0f);
  CHECK(sensor.episode() == 1);
  CHECK(sensor.seed() == 1001);
  CHECK(sensor.state() == sw::EpisodeState::kRunning);
  const hal::posix::UdpSensorCounters& k = sensor.counters();
  CHECK(k.frames == 3);
  CHECK(k.malformed == 6);
  CHECK(k.stale == 1);
  CHECK(k.wrong_count == 1);
  CHECK(k.episodes_seen == 2);
  CHECK(k.datagrams == 11);
  // Nothing newer: the newest again after the bounded wait, counted as a timeout.
  CHECK(sensor.read(out, 3) == hal::Status::kOk);
  CHECK_FALSE(sensor.fresh());
  CHECK(out[0] == 30.0f);
  CHECK(k.timeouts == 2);
  CHECK(sensor.read(out, 2) == hal::Status::kBadArgument);

  // Status request -> reply.
  REQUIRE(sensor.request_status() == hal::Status::kOk);
  for (int i = 0; i < 100 && !sensor.have_status(); ++i) {
    server.serve(status);
    nanosleep(&settle, nullptr);
    sensor.poll();
  }
  REQUIRE(sensor.have_status());
  CHECK(sensor.last_status().episodes_done == 4);
  CHECK(sensor.last_status().successes == 3);
  CHECK(server.counters().status_requests == 1);
  // A datagram that is no control message is counted by the server.
  const std::uint8_t junk[3] = {1, 2, 3};
  CHECK(sw::decode_control(junk, 3, nullptr) == sw::DecodeError::kTooShort);
}

TEST_CASE("the side channel frame carries exactly the task's features") {
  TaskPlantConfig c;
  c.task = kTask;
  c.seed = 9;
  Rig rig(c);
  rig.bring_up();
  float obs[so101::kMaxObservation];
  for (int t = 0; t < 3; ++t) rig.tick(obs, [&](const float* o, float* a) { return wave(t, o, a); });
  rig.board->observe(obs);  // this read's frame: the state after 3 periods
  sw::Frame f;
  const std::vector<std::uint8_t>& bytes = rig.plant->last_frame();
  REQUIRE(sw::decode_frame(bytes.data(), bytes.size(), &f) == sw::DecodeError::kOk);
  float want[So101Task::kMaxObs];
  rig.plant->task().features(want);
  REQUIRE(f.feature_count == rig.plant->task().feature_count());
  CHECK(f.feature_count == 7);
  for (int i = 0; i < f.feature_count; ++i) CHECK(f.features[i] == want[i]);
  CHECK(f.step == 3);
  CHECK(f.episode == 0);
  CHECK(f.seed == episode_seed(9, 0));
  CHECK(f.type == sw::Type::kFrame);
  CHECK(rig.sensor->frames == static_cast<int>(rig.plant->counters().frames));
}

// The goals the servos hold, read back over the bus (register 42): what the firmware's
// supervisor restarts the safety filter at after a fault (docs/faults.md, finding 1). A
// servo that does not answer fails the read, and nothing is written.
TEST_CASE("the board reads back the goals the servos hold; a silent servo fails the read") {
  TaskPlantConfig c;
  c.task = kTask;
  c.episodes = 1;
  Rig rig(c);
  rig.bring_up();
  float obs[so101::kMaxObservation];
  for (int t = 0; t < 3; ++t) rig.tick(obs, [&](const float* o, float* a) { return wave(t, o, a); });
  std::uint16_t written[6], held[6];
  for (int i = 0; i < 6; ++i) {
    const std::uint8_t* r = rig.emu->registers(i);
    written[i] = static_cast<std::uint16_t>(r[fe::reg::kGoalPosition] | (r[fe::reg::kGoalPosition + 1] << 8));
  }
  REQUIRE(rig.bus->read_goal_positions(kIds, 6, held) == hal::Status::kOk);
  for (int i = 0; i < 6; ++i) CHECK(held[i] == written[i]);
  float q[6] = {};
  REQUIRE(rig.board->read_goals(q) == hal::Status::kOk);
  const so101::Calibration& cal = rig.board->calibration();
  for (int i = 0; i < 6; ++i) CHECK(q[i] == so101::So101Board::counts_to_rad(cal.joint[i], written[i]));
  rig.emu->set_vanished(2, true);
  float untouched[6] = {9, 9, 9, 9, 9, 9};
  CHECK(rig.board->read_goals(untouched) != hal::Status::kOk);
  for (float v : untouched) CHECK(v == 9.0f);
}
