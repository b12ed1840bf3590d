// Arm7CanBoard over an in-memory CAN bus that plays Damiao motors with the device side of
// the codec (decode_host_frame / encode_state_reply): the Panda observation layout, a task
// command streamed as 50 interpolated MIT cycles, a silent joint -> named fault + safe hold
// -> recovery, a motor over-temperature -> every motor disabled -> recovery once cooled,
// an overload code, bus-off (with and without a restart report), configuration errors,
// the 7-motor variant with a separate gripper, the bus time figures, and the gravity
// feed-forward (Panda on, OpenArm off; streamed, held, clamped). Every preset.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "arm7/arm7_can_board.hpp"
#include "dreamchunk/firmware/control_loop.hpp"

using namespace dc;
using namespace dc::boards::arm7;
namespace damiao = dc::hal::damiao;
namespace can = dc::hal::can;
using hal::Status;
namespace panda = dc::boards::panda;

namespace {

struct FakeClock final : hal::Clock {
  std::uint64_t t = 1000;
  std::uint64_t now_us() const override { return t; }
};

struct FakeMotor {
  damiao::MotorType type = damiao::MotorType::kDM4310;
  std::uint16_t send_id = 0, receive_id = 0;
  bool enabled = false;
  std::uint8_t fault = 0;      // latched fault code, 0 = none
  bool cause = false;          // the fault's cause persists: clear error does not clear it
  bool silent = false;         // receives, never answers
  float q = 0.0f;              // motor frame (direction +1, offset 0 on every preset)
  float dq = 0.0f;
  damiao::MitCommand last;
  int mit_frames = 0;
  int enables = 0, disables = 0, clears = 0;
};

// Motors on a bus. send() hands the frame to every motor; an ideal motor lands on its MIT
// target. Replies arrive 150 us after the command; receive() advances the clock.
class FakeCanBus final : public can::CanBus {
 public:
  explicit FakeCanBus(FakeClock& clock) : clock_(clock) {}

  void add_motors(const damiao::ArmConfig& a) {
    for (int i = 0; i < a.joints; ++i) {
      FakeMotor& m = motors[count++];
      m.type = a.joint[i].motor;
      m.send_id = a.joint[i].send_id;
      m.receive_id = a.joint[i].receive_id;
    }
  }

  Status send(const can::CanFrame& f) override {
    ++frames_sent;
    if (off) return Status::kOk;  // bus-off: the frame never leaves the controller
    for (int i = 0; i < count; ++i) {
      FakeMotor& m = motors[i];
      damiao::HostFrame h;
      if (damiao::decode_host_frame(damiao::motor_limits(m.type), m.send_id, f, &h) != damiao::DamiaoError::kOk) continue;
      if (h.kind == damiao::HostFrameKind::kMit) {
        m.last = h.mit;
        ++m.mit_frames;
        if (m.enabled && m.fault == 0) {
          m.q = h.mit.position;
          m.dq = h.mit.velocity;
        }
      } else if (h.kind == damiao::HostFrameKind::kSpecial) {
        if (h.special == damiao::SpecialCommand::kEnable) {
          ++m.enables;
          if (m.fault == 0) m.enabled = true;
        } else if (h.special == damiao::SpecialCommand::kDisable) {
          ++m.disables;
          m.enabled = false;
        } else if (h.special == damiao::SpecialCommand::kClearError) {
          ++m.clears;
          if (!m.cause) m.fault = 0;
        }
      }
      if (m.silent) continue;
      damiao::MotorState s;
      s.motor_id = static_cast<std::uint8_t>(m.send_id & 0x0F);
      s.code = m.fault != 0 ? m.fault : m.enabled ? 1 : 0;
      s.position = m.q;
      s.velocity = m.dq;
      s.mos_temperature = m.fault == 0xB ? 90 : 40;
      can::CanFrame r;
      REQUIRE(damiao::encode_state_reply(damiao::motor_limits(m.type), m.send_id, m.receive_id, s, &r) ==
              damiao::DamiaoError::kOk);
      queue(r, 150);
    }
    return Status::kOk;
  }

  Status receive(can::CanFrame* f, std::uint32_t timeout_us) override {
    const std::uint64_t until = clock_.t + timeout_us;
    if (rx_count == 0 || rx[0].at > until) {
      clock_.t = until;
      return Status::kTimeout;
    }
    if (rx[0].at > clock_.t) clock_.t = rx[0].at;
    *f = rx[0].frame;
    for (int i = 1; i < rx_count; ++i) rx[i - 1] = rx[i];
    --rx_count;
    return Status::kOk;
  }
  Status set_filters(const can::CanFilter*, int n) override {
    filters = n;
    return Status::kOk;
  }
  bool fd() const override { return fd_capable; }
  const char* name() const override { return "fake"; }

  void queue(const can::CanFrame& f, std::uint32_t delay_us) {
    REQUIRE(rx_count < kQueue);
    const std::uint64_t at = clock_.t + delay_us;
    int i = rx_count;
    while (i > 0 && rx[i - 1].at > at) {
      rx[i] = rx[i - 1];
      --i;
    }
    rx[i].at = at;
    rx[i].frame = f;
    ++rx_count;
  }
  void inject_error(can::CanErrorFlag flag) {
    can::CanErrorEvent e;
    e.set(flag);
    can::CanFrame f;
    can::encode_error_frame(e, &f);
    queue(f, 0);
  }

  FakeMotor motors[kMaxMotors];
  int count = 0;
  bool off = false;
  bool fd_capable = true;
  int filters = -1;
  std::uint32_t frames_sent = 0;

 private:
  static constexpr int kQueue = 64;
  struct Rx {
    std::uint64_t at = 0;
    can::CanFrame frame;
  };
  FakeClock& clock_;
  Rx rx[kQueue];
  int rx_count = 0;
};

struct FakeSensor final : hal::ObjectSensor {
  int feature_count() const override { return 3; }
  Status read(float* f, int n) override {
    for (int i = 0; i < n; ++i) f[i] = 10.0f + static_cast<float>(i);
    return Status::kOk;
  }
};

struct FakeHand final : panda::PandaGripper {
  float width = 0.05f;
  float target = -1.0f;
  Status read_width(float* w) override {
    *w = width;
    return Status::kOk;
  }
  Status write_width_target(float w) override {
    target = w;
    return Status::kOk;
  }
};

// The gravity feed-forward the board adds at the commands' positions (joints 1..7, clamped
// to tau_max), from the last command of each motor; the gripper motor: none.
void expected_gravity(const Arm7CanBoard& b, float* g) {
  float q[kJoints];
  for (int i = 0; i < kJoints; ++i) q[i] = b.arm().last_command(i).q;
  REQUIRE(panda_gravity_torque(q, g) == GravityError::kOk);
  for (int i = 0; i < kJoints; ++i) {
    const float lim = b.config().arm.joint[i].tau_max;
    g[i] = g[i] > lim ? lim : g[i] < -lim ? -lim : g[i];
  }
}

// Mid-range joint positions (joint 4's range is negative), the gripper half open.
void place(FakeCanBus& bus, const Arm7CanConfig& c) {
  for (int i = 0; i < c.arm.joints; ++i) {
    const damiao::JointConfig& j = c.arm.joint[i];
    bus.motors[i].q = 0.5f * (j.q_min + j.q_max) + 0.01f * static_cast<float>(i);
  }
}

// The firmware's pacing: one service() per stream period on the board's clock.
struct Pacer {
  FakeClock& clock;
  Arm7CanBoard& board;
  std::uint64_t next = 0;
  Status run(int n) {
    Status s = Status::kOk;
    for (int k = 0; k < n; ++k) {
      if (next < clock.t) next = clock.t;
      clock.t = next;
      s = board.service();
      next += board.config().stream_period_us;
    }
    return s;
  }
};

Arm7CanConfig fd_panda() { return panda_can_board(can_fd_1m_5m(), true); }

}  // namespace

TEST_CASE("arm7 can board: names, presets, rates") {
  CHECK(std::string(board_fault_name(BoardFault::kSilentJoint)) == "silent_joint");
  CHECK(std::string(board_fault_name(BoardFault::kOverTemperature)) == "over_temperature");
  CHECK(std::string(board_fault_name(BoardFault::kBusOff)) == "bus_off");
  CHECK(std::string(board_fault_name(BoardFault::kMotorFault)) == "motor_fault");
  CHECK(std::string(board_fault_name(BoardFault::kMotorDisabled)) == "motor_disabled");
  CHECK(std::string(board_fault_name(BoardFault::kBusError)) == "bus_error");
  CHECK(std::string(board_fault_name(BoardFault::kNotStarted)) == "not_started");
  CHECK(std::string(board_state_name(BoardState::kHolding)) == "holding");
  CHECK(board_fault_status(BoardFault::kSilentJoint) == Status::kTimeout);
  CHECK(board_fault_status(BoardFault::kOverTemperature) == Status::kDeviceFault);

  // 500 Hz (50 sub-steps) where a cycle's worst-case wire time fits 2 ms, else 400 Hz.
  CHECK(panda_can_board(classic_1m(), false).stream_period_us == 2000);
  CHECK(panda_can_board(classic_1m(), true).stream_period_us == 2500);
  CHECK(panda_can_board(can_fd_1m_5m(), true).stream_period_us == 2000);
  CHECK(openarm_can_board().stream_period_us == 2000);
  CHECK(openarm_can_board(classic_1m()).stream_period_us == 2500);

  FakeClock clock;
  FakeCanBus bus(clock);
  const Arm7CanConfig fd = fd_panda();
  Arm7CanBoard b(bus, clock, fd);
  REQUIRE(b.config_status() == Status::kOk);
  CHECK(b.sub_steps_per_tick() == 50);
  CHECK(b.motors() == 8);
  CHECK(b.gripper_on_bus());
  CHECK(b.action_dim() == 8);
  CHECK(b.observation_dim() == 8);
  // Per-cycle wire time (a command and a reply per motor, worst-case stuffing).
  CHECK(b.arm().exchange_wire_time_ns(8) / 1000 == 908);  // CAN FD 1/5: 16 x 56.8 us
  Arm7CanBoard c7(bus, clock, panda_can_board(classic_1m(), false));
  CHECK(c7.arm().exchange_wire_time_ns(7) == 14u * 135000u);
  Arm7CanBoard c8(bus, clock, panda_can_board(classic_1m(), true));
  CHECK(c8.arm().exchange_wire_time_ns(8) == 16u * 135000u);
  CHECK(c8.sub_steps_per_tick() == 40);

  // The interpolator carries the board's limits: SPEC section 6 minus the margin, velocity
  // and acceleration at motion_scale (0.9) of the reflex thresholds.
  const auto& ic = b.interpolator().config();
  CHECK(ic.joint[1].ddq_max == doctest::Approx(0.9f * 7.5f));
  CHECK(ic.joint[0].dq_max == doctest::Approx(0.9f * 2.175f));
  CHECK(ic.joint[6].dq_max == doctest::Approx(0.9f * 2.61f));
  Arm7CanConfig bad = fd_panda();
  bad.motion_scale = 1.5f;
  CHECK(Arm7CanBoard(bus, clock, bad).config_status() == Status::kBadArgument);
  bad.motion_scale = 0.0f;
  CHECK(Arm7CanBoard(bus, clock, bad).config_status() == Status::kBadArgument);
  CHECK(ic.joint[3].q_max == doctest::Approx(-0.0698f - 0.005f));
  CHECK(ic.joint[7].q_max == kPandaGripperQOpen);  // the gripper motor: its own range, no margin

  // The gripper scale: 0.08 m/rad on the Panda instance.
  CHECK(fd.gripper.width(0.5f) == doctest::Approx(0.04f));
  CHECK(fd.gripper.position(0.08f) == doctest::Approx(1.0f));
  const Arm7CanConfig oa = openarm_can_board();
  CHECK(oa.gripper.position(0.08f) == doctest::Approx(-1.0f));
  Arm7CanBoard ob(bus, clock, oa);
  CHECK(ob.config_status() == Status::kOk);
}

TEST_CASE("arm7 can board: configuration errors are refused") {
  FakeClock clock;
  FakeCanBus bus(clock);
  Arm7CanConfig c = fd_panda();
  c.arm.joints = 6;
  CHECK(Arm7CanBoard(bus, clock, c).config_status() == Status::kBadArgument);
  c = fd_panda();
  c.ddq_max[2] = 0.0f;
  CHECK(Arm7CanBoard(bus, clock, c).config_status() == Status::kBadArgument);
  c = fd_panda();
  c.gripper.q_open = c.gripper.q_closed;
  CHECK(Arm7CanBoard(bus, clock, c).config_status() == Status::kBadArgument);
  c = fd_panda();
  c.arm.joint[3].send_id = c.arm.joint[2].send_id;  // the arm's own check
  Arm7CanBoard bad(bus, clock, c);
  CHECK(bad.config_status() == Status::kBadArgument);
  CHECK(bad.start() == Status::kBadArgument);
  CHECK(bad.service() == Status::kBadArgument);
  float a[kCanActionDim] = {};
  CHECK(bad.command(a) == Status::kBadArgument);
  CHECK(bus.frames_sent == 0);
}

TEST_CASE("arm7 can board: observe gives the Panda layout, before and after start") {
  FakeClock clock;
  FakeCanBus bus(clock);
  const Arm7CanConfig c = fd_panda();
  bus.add_motors(c.arm);
  place(bus, c);
  bus.motors[7].q = 0.5f;  // gripper: 0.04 m
  FakeSensor sensor;
  Arm7CanBoard b(bus, clock, c, &sensor);
  CHECK(b.observation_dim() == 11);
  CHECK(b.state() == BoardState::kIdle);
  CHECK(b.service() == Status::kNotReady);
  CHECK(b.counters().idle_calls == 1);
  float obs[16];
  CHECK(b.observe(obs) == Status::kNotReady);  // read (a refresh), but not started
  REQUIRE(b.start() == Status::kOk);
  CHECK(b.state() == BoardState::kRunning);
  CHECK(b.fault() == BoardFault::kNone);
  CHECK(bus.filters == 8);
  for (int i = 0; i < 8; ++i) CHECK(bus.motors[i].enabled);
  CHECK(b.observe(obs) == Status::kOk);
  for (int i = 0; i < 7; ++i) CHECK(obs[i] == doctest::Approx(bus.motors[i].q).epsilon(1e-3));
  CHECK(obs[7] == doctest::Approx(0.04f).epsilon(1e-3));
  CHECK(obs[8] == 10.0f);
  CHECK(obs[9] == 11.0f);
  CHECK(obs[10] == 12.0f);
  // The stream starts at the measured positions, at rest: a cycle leaves them in place.
  Pacer p{clock, b};
  const std::uint32_t before = b.arm().counters().refreshes;
  CHECK(p.run(1) == Status::kOk);
  for (int i = 0; i < 8; ++i) CHECK(b.arm().last_command(i).q == doctest::Approx(b.arm().joint(i).q).epsilon(1e-3));
  CHECK(b.observe(obs) == Status::kOk);
  CHECK(b.arm().counters().refreshes == before);  // the stream's replies serve the tick
}

TEST_CASE("arm7 can board: a task command is streamed over 50 sub-steps within the limits") {
  FakeClock clock;
  FakeCanBus bus(clock);
  const Arm7CanConfig c = fd_panda();
  bus.add_motors(c.arm);
  place(bus, c);
  bus.motors[7].q = 0.5f;
  Arm7CanBoard b(bus, clock, c);
  REQUIRE(b.start() == Status::kOk);
  float obs[16];
  REQUIRE(b.observe(obs) == Status::kOk);
  // A small step every joint can finish inside one tick (joint 2's ddq 7.5: <= 18.7 mrad).
  float action[kCanActionDim];
  for (int i = 0; i < 7; ++i) action[i] = obs[i] + (i % 2 == 0 ? 0.015f : -0.015f);
  action[7] = 0.0416f;  // +1.6 mm: 0.02 rad of the gripper motor
  REQUIRE(b.command(action) == Status::kOk);
  CHECK(b.counters().clamped_commands == 0);
  int mit_before[8];
  for (int i = 0; i < 8; ++i) mit_before[i] = bus.motors[i].mit_frames;
  Pacer p{clock, b};
  float prev_dq[8] = {};
  float max_dq[8] = {}, max_ddq[8] = {};
  bool nonzero_velocity = false;
  for (int k = 0; k < 50; ++k) {
    REQUIRE(p.run(1) == Status::kOk);
    float g[kJoints];
    expected_gravity(b, g);
    for (int i = 0; i < 8; ++i) {
      const damiao::JointCommand& cmd = b.arm().last_command(i);
      if (std::fabs(cmd.dq) > max_dq[i]) max_dq[i] = std::fabs(cmd.dq);
      const float a = std::fabs(cmd.dq - prev_dq[i]) / 0.002f;
      if (a > max_ddq[i]) max_ddq[i] = a;
      if (cmd.dq != 0.0f) nonzero_velocity = true;
      CHECK(cmd.kp == c.arm.joint[i].kp);
      CHECK(cmd.kd == c.arm.joint[i].kd);
      // No extra damping configured: tau_ff is the Panda's gravity at the setpoint (the
      // default since the board carries the model; it used to be 0), none on the gripper.
      CHECK(cmd.tau == (i < kJoints ? g[i] : 0.0f));
      prev_dq[i] = cmd.dq;
    }
  }
  CHECK(nonzero_velocity);  // velocity targets are streamed, not only positions
  for (int i = 0; i < 8; ++i) {
    CAPTURE(i);
    CHECK(bus.motors[i].mit_frames - mit_before[i] == 50);
    CHECK(max_dq[i] <= c.arm.joint[i].dq_max * (1.0f + 1e-5f));
    CHECK(max_ddq[i] <= c.ddq_max[i] * 1.001f);
  }
  // The targets are reached at the end of the tick.
  for (int i = 0; i < 7; ++i) CHECK(b.arm().last_command(i).q == doctest::Approx(action[i]).epsilon(1e-5));
  CHECK(b.arm().last_command(7).q == doctest::Approx(c.gripper.position(0.0416f)).epsilon(1e-5));
  REQUIRE(b.observe(obs) == Status::kOk);
  for (int i = 0; i < 7; ++i) CHECK(obs[i] == doctest::Approx(action[i]).epsilon(1e-3));  // 16-bit position step 0.38 mrad
  CHECK(obs[7] == doctest::Approx(0.0416f).epsilon(1e-2));
  CHECK(b.counters().stream_cycles == 50);
  CHECK(b.counters().overruns == 0);
  CHECK(b.counters().max_cycle_us <= 2000);
  CHECK(b.counters().missed_reply_cycles == 0);
  CHECK(b.interpolator().counters().acceleration_limited_steps > 0);

  // Clamping and non-finite values are counted; the non-finite one keeps the last command.
  float wild[kCanActionDim];
  for (int i = 0; i < 8; ++i) wild[i] = action[i];
  wild[0] = 100.0f;
  wild[3] = std::numeric_limits<float>::quiet_NaN();
  wild[7] = 1.0f;  // m: beyond 0.08
  REQUIRE(b.command(wild) == Status::kOk);
  CHECK(b.counters().clamped_commands == 2);
  CHECK(b.counters().non_finite_commands == 1);
  CHECK(b.last_command()[0] == doctest::Approx(c.arm.joint[0].q_max - c.limit_margin));
  CHECK(b.last_command()[3] == action[3]);
  CHECK(b.last_command()[7] == doctest::Approx(0.08f));
  // hold(): brakes to rest and stays (the task paused).
  REQUIRE(p.run(10) == Status::kOk);
  b.hold();
  REQUIRE(p.run(200) == Status::kOk);
  CHECK(b.interpolator().settled());
  CHECK(b.counters().holds == 1);
}

TEST_CASE("arm7 can board: a silent joint -> named fault and safe hold -> recovery resumes the task") {
  FakeClock clock;
  FakeCanBus bus(clock);
  const Arm7CanConfig c = fd_panda();
  bus.add_motors(c.arm);
  place(bus, c);
  Arm7CanBoard b(bus, clock, c);
  REQUIRE(b.start() == Status::kOk);
  float obs[16];
  REQUIRE(b.observe(obs) == Status::kOk);
  float action[kCanActionDim];
  for (int i = 0; i < 8; ++i) action[i] = obs[i];
  action[1] += 0.3f;  // a long move: still going when the joint falls silent
  REQUIRE(b.command(action) == Status::kOk);
  Pacer p{clock, b};
  REQUIRE(p.run(20) == Status::kOk);
  bus.motors[3].silent = true;
  // Two misses are tolerated (K = 3); the third makes it silent.
  CHECK(p.run(2) == Status::kTimeout);  // the cycle's own status: a reply missing
  CHECK(b.state() == BoardState::kRunning);
  CHECK(b.counters().missed_reply_cycles == 2);
  CHECK(p.run(1) == Status::kTimeout);
  CHECK(b.state() == BoardState::kHolding);
  CHECK(b.fault() == BoardFault::kSilentJoint);
  CHECK(std::string(b.fault_name()) == "silent_joint");
  CHECK(b.fault_joint() == 3);
  CHECK(b.counters().faults == 1);
  CHECK(b.counters().fault_count(BoardFault::kSilentJoint) == 1);
  // The hold: every motor at the position measured when the fault began, zero velocity,
  // the hold gains.
  float held[8];
  for (int i = 0; i < 8; ++i) held[i] = b.hold_position(i);
  CHECK(held[1] == doctest::Approx(b.arm().joint(1).q));
  REQUIRE(p.run(10) == Status::kTimeout);
  for (int i = 0; i < 8; ++i) {
    const damiao::JointCommand& cmd = b.arm().last_command(i);
    CHECK(cmd.q == held[i]);
    CHECK(cmd.dq == 0.0f);
    CHECK(cmd.kp == c.hold_kp[i]);
    CHECK(cmd.kd == c.hold_kd[i]);
    CHECK(bus.motors[i].last.velocity == doctest::Approx(0.0f).epsilon(0.05));
  }
  CHECK(b.counters().hold_cycles == 10);
  // The task goes on: observe and command report the fault, the target is kept.
  CHECK(b.observe(obs) == Status::kTimeout);
  action[1] = held[1] + 0.01f;
  CHECK(b.command(action) == Status::kTimeout);
  CHECK(b.counters().faulted_commands == 1);
  // The joint answers again: after resume_after healthy cycles the stream resumes from the
  // held positions towards the latest target.
  bus.motors[3].silent = false;
  CHECK(p.run(4) == Status::kTimeout);
  CHECK(b.state() == BoardState::kHolding);
  CHECK(p.run(1) == Status::kOk);
  CHECK(b.state() == BoardState::kRunning);
  CHECK(b.fault() == BoardFault::kNone);
  CHECK(b.counters().recoveries == 1);
  CHECK(b.arm().counters().recoveries == 1);
  REQUIRE(p.run(100) == Status::kOk);
  CHECK(b.arm().last_command(1).q == doctest::Approx(action[1]).epsilon(1e-5));
  CHECK(b.observe(obs) == Status::kOk);
}

TEST_CASE("arm7 can board: a resume holds where the hold was; the target from before the fault is dropped") {
  FakeClock clock;
  FakeCanBus bus(clock);
  const Arm7CanConfig c = fd_panda();
  bus.add_motors(c.arm);
  place(bus, c);
  Arm7CanBoard b(bus, clock, c);
  REQUIRE(b.start() == Status::kOk);
  float obs[16];
  REQUIRE(b.observe(obs) == Status::kOk);
  float action[kCanActionDim];
  for (int i = 0; i < 8; ++i) action[i] = obs[i];
  action[1] += 0.4f;  // a long move, cut short by the fault
  REQUIRE(b.command(action) == Status::kOk);
  Pacer p{clock, b};
  REQUIRE(p.run(20) == Status::kOk);
  bus.motors[2].silent = true;
  (void)p.run(3);
  REQUIRE(b.state() == BoardState::kHolding);
  const float held = b.hold_position(1);
  CHECK(held < action[1] - 0.1f);
  (void)p.run(10);
  bus.motors[2].silent = false;
  (void)p.run(c.resume_after);
  REQUIRE(b.state() == BoardState::kRunning);
  REQUIRE(p.run(200) == Status::kOk);
  // No command came during the hold: the stream stays at the hold, it does not finish the
  // old move (the task restarts from the arm's pose, EpisodeGate::set_paused).
  CHECK(b.arm().last_command(1).q == doctest::Approx(held).epsilon(1e-5));
  CHECK(b.arm().last_command(1).dq == 0.0f);
  // The next command moves it again.
  action[1] = held + 0.05f;
  REQUIRE(b.command(action) == Status::kOk);
  REQUIRE(p.run(200) == Status::kOk);
  CHECK(b.arm().last_command(1).q == doctest::Approx(action[1]).epsilon(1e-5));
}

TEST_CASE("arm7 can board: a motor over-temperature disables every motor until it has cooled") {
  FakeClock clock;
  FakeCanBus bus(clock);
  const Arm7CanConfig c = fd_panda();
  bus.add_motors(c.arm);
  place(bus, c);
  Arm7CanBoard b(bus, clock, c);
  REQUIRE(b.start() == Status::kOk);
  Pacer p{clock, b};
  REQUIRE(p.run(5) == Status::kOk);
  bus.motors[5].fault = 0xB;  // MOS over-temperature, latched, the cause lasting
  bus.motors[5].cause = true;
  CHECK(p.run(1) == Status::kDeviceFault);
  CHECK(b.fault() == BoardFault::kOverTemperature);
  CHECK(b.fault_joint() == 5);
  CHECK(b.state() == BoardState::kDisabled);
  CHECK(b.counters().disables == 1);
  for (int i = 0; i < 8; ++i) {
    CHECK_FALSE(bus.motors[i].enabled);
    CHECK(bus.motors[i].disables == 1);
  }
  CHECK(std::string(damiao::motor_code_name(b.arm().joint(5).code())) == "mos_over_temperature");
  // Disabled: nothing is streamed; a retry (clear error) every 100 ms while it is hot.
  const int mit = bus.motors[0].mit_frames;
  REQUIRE(p.run(120) == Status::kDeviceFault);  // 240 ms
  CHECK(bus.motors[0].mit_frames == mit);
  CHECK(b.counters().retries == 2);
  CHECK(bus.motors[5].clears == 2);
  CHECK(b.state() == BoardState::kDisabled);
  for (int i = 0; i < 8; ++i) CHECK(bus.motors[i].enables == 1);  // no enable while hot
  // Cooled: the next retry clears, enables, holds, and the stream resumes.
  bus.motors[5].cause = false;
  int waited = 0;
  while (b.counters().retries < 3 && waited < 100) {
    REQUIRE(p.run(1) == Status::kDeviceFault);
    ++waited;
  }
  CHECK(waited <= 50);  // the retry comes at its period (100 ms)
  CHECK(b.counters().retries == 3);
  CHECK(b.state() == BoardState::kHolding);
  for (int i = 0; i < 8; ++i) CHECK(bus.motors[i].enabled);
  CHECK(b.fault() == BoardFault::kOverTemperature);  // until the hold's healthy cycles end it
  REQUIRE(p.run(c.resume_after) == Status::kOk);
  CHECK(b.state() == BoardState::kRunning);
  CHECK(b.counters().recoveries == 1);
}

TEST_CASE("arm7 can board: an overload code holds, clear error + enable recover") {
  FakeClock clock;
  FakeCanBus bus(clock);
  const Arm7CanConfig c = fd_panda();
  bus.add_motors(c.arm);
  place(bus, c);
  Arm7CanBoard b(bus, clock, c);
  REQUIRE(b.start() == Status::kOk);
  Pacer p{clock, b};
  REQUIRE(p.run(3) == Status::kOk);
  bus.motors[2].fault = 0xE;
  bus.motors[2].cause = true;
  bus.motors[2].enabled = false;
  CHECK(p.run(1) == Status::kDeviceFault);
  CHECK(b.fault() == BoardFault::kMotorFault);
  CHECK(b.fault_joint() == 2);
  CHECK(b.state() == BoardState::kHolding);
  REQUIRE(p.run(60) == Status::kDeviceFault);  // one retry at 100 ms, refused
  CHECK(b.counters().retries == 1);
  CHECK(b.counters().hold_cycles == 59);
  const float held2 = b.hold_position(2);
  bus.motors[2].q -= 0.05f;  // torque off: the link sagged
  const float sagged = bus.motors[2].q;
  bus.motors[2].cause = false;
  int waited = 0;
  while (b.counters().retries < 2 && waited < 100) {
    REQUIRE(p.run(1) == Status::kDeviceFault);  // the next retry clears and enables
    ++waited;
  }
  CHECK(waited <= 50);
  CHECK(b.counters().retries == 2);
  CHECK(b.state() == BoardState::kHolding);
  // The motor that was torque-off (and sagged meanwhile) is held where it is now, not pulled back.
  CHECK(b.hold_position(2) == doctest::Approx(sagged).epsilon(1e-3));
  CHECK(b.hold_position(2) != doctest::Approx(held2).epsilon(1e-3));
  CHECK(bus.motors[2].enabled);
  REQUIRE(p.run(c.resume_after) == Status::kOk);
  CHECK(b.state() == BoardState::kRunning);
  CHECK(b.counters().recoveries == 1);
  CHECK(b.counters().fault_count(BoardFault::kMotorFault) == 1);
}

TEST_CASE("arm7 can board: bus-off -> named fault and hold; a restart or traffic ends it") {
  FakeClock clock;
  FakeCanBus bus(clock);
  const Arm7CanConfig c = fd_panda();
  bus.add_motors(c.arm);
  place(bus, c);
  Arm7CanBoard b(bus, clock, c);
  REQUIRE(b.start() == Status::kOk);
  Pacer p{clock, b};
  REQUIRE(p.run(3) == Status::kOk);

  bus.off = true;
  bus.inject_error(can::CanErrorFlag::kBusOff);
  CHECK(p.run(1) == Status::kIoError);
  CHECK(b.fault() == BoardFault::kBusOff);
  CHECK(b.fault_joint() == -1);
  CHECK(b.state() == BoardState::kHolding);
  CHECK(b.bus_watch().bus_off());
  CHECK(b.bus_watch().counters().bus_off_events == 1);
  REQUIRE(p.run(20) == Status::kIoError);  // joints also fall silent: the bus stays the cause
  CHECK(b.fault() == BoardFault::kBusOff);
  // The controller restarts (restart-ms) and reports it.
  bus.off = false;
  bus.inject_error(can::CanErrorFlag::kRestarted);
  REQUIRE(p.run(c.resume_after) == Status::kOk);
  CHECK(b.state() == BoardState::kRunning);
  CHECK(b.bus_watch().counters().restarts == 1);
  CHECK(b.counters().recoveries == 1);

  // A back end that never reports the restart: traffic from every motor ends it.
  bus.off = true;
  bus.inject_error(can::CanErrorFlag::kBusOff);
  CHECK(p.run(1) == Status::kIoError);
  CHECK(b.fault() == BoardFault::kBusOff);
  bus.off = false;
  REQUIRE(p.run(c.resume_after) == Status::kOk);
  CHECK(b.state() == BoardState::kRunning);
  CHECK(b.bus_watch().counters().bus_off_cleared_by_traffic == 1);
  CHECK(b.counters().recoveries == 2);
  CHECK(b.counters().fault_count(BoardFault::kBusOff) == 2);
  CHECK(b.arm().counters().error_frames == 3);  // the reports reach the arm driver's counter too
}

TEST_CASE("arm7 can board: a motor that never answers at start is not streamed to") {
  FakeClock clock;
  FakeCanBus bus(clock);
  const Arm7CanConfig c = fd_panda();
  bus.add_motors(c.arm);
  place(bus, c);
  bus.motors[6].silent = true;
  Arm7CanBoard b(bus, clock, c);
  CHECK(b.start() == Status::kTimeout);
  CHECK(b.fault() == BoardFault::kSilentJoint);
  CHECK(b.fault_joint() == 6);
  Pacer p{clock, b};
  REQUIRE(p.run(5) == Status::kTimeout);
  CHECK(b.arm().last_command(6).kp == 0.0f);  // damping only: its position is unknown
  CHECK(b.arm().last_command(0).kp == c.hold_kp[0]);
  // The hold carries gravity on the known motors only.
  float g[kJoints];
  expected_gravity(b, g);
  CHECK(b.arm().last_command(6).tau == 0.0f);
  for (int i = 0; i < 6; ++i) CHECK(b.arm().last_command(i).tau == g[i]);
  CHECK(b.counters().gravity_cycles == 5);
  bus.motors[6].silent = false;
  REQUIRE(p.run(c.resume_after) == Status::kOk);
  CHECK(b.state() == BoardState::kRunning);
}

TEST_CASE("arm7 can board: 7 motors with a separate gripper, classic CAN at 500 Hz") {
  FakeClock clock;
  FakeCanBus bus(clock);
  bus.fd_capable = false;
  const Arm7CanConfig c = panda_can_board(classic_1m(), false);
  bus.add_motors(c.arm);
  place(bus, c);
  FakeHand hand;
  Arm7CanBoard b(bus, clock, c, nullptr, &hand);
  CHECK_FALSE(b.gripper_on_bus());
  CHECK(b.sub_steps_per_tick() == 50);
  REQUIRE(b.start() == Status::kOk);
  float obs[16];
  REQUIRE(b.observe(obs) == Status::kOk);
  CHECK(obs[7] == 0.05f);
  float action[kCanActionDim];
  for (int i = 0; i < 8; ++i) action[i] = obs[i];
  action[7] = 0.02f;
  REQUIRE(b.command(action) == Status::kOk);
  CHECK(hand.target == 0.02f);
  Pacer p{clock, b};
  REQUIRE(p.run(50) == Status::kOk);
  CHECK(b.counters().stream_cycles == 50);
  CHECK(b.counters().overruns == 0);
  // Without any gripper the observation reports the last width target.
  FakeClock clock2;
  FakeCanBus bus2(clock2);
  bus2.add_motors(c.arm);
  place(bus2, c);
  Arm7CanBoard nb(bus2, clock2, c);
  REQUIRE(nb.start() == Status::kOk);
  REQUIRE(nb.observe(obs) == Status::kOk);
  CHECK(obs[7] == panda::kGripperMax);
  action[7] = 0.03f;
  REQUIRE(nb.command(action) == Status::kOk);
  REQUIRE(nb.observe(obs) == Status::kOk);
  CHECK(obs[7] == 0.03f);
}

namespace {
// A scripted source: each tick moves joint 1 by +10 mrad from where the arm is.
struct StepSource final : firmware::ActionSource {
  int calls = 0;
  bool act(const float* obs, int obs_dim, float* action, int action_dim) override {
    ++calls;
    if (obs_dim < 8 || action_dim != 8) return false;
    for (int i = 0; i < 8; ++i) action[i] = obs[i];
    action[0] += 0.01f;
    return true;
  }
};
}  // namespace

TEST_CASE("arm7 can board: the firmware's ControlLoop drives it, 50 service() calls per tick") {
  FakeClock clock;
  FakeCanBus bus(clock);
  const Arm7CanConfig c = fd_panda();
  bus.add_motors(c.arm);
  place(bus, c);
  Arm7CanBoard b(bus, clock, c);
  REQUIRE(b.start() == Status::kOk);
  StepSource src;
  firmware::ControlLoop<Arm7CanBoard, 16, kCanActionDim> loop(b, src, kCanActionDim);
  Pacer p{clock, b};
  const float q0 = b.arm().joint(0).q;
  for (int tick = 0; tick < 10; ++tick) {
    REQUIRE(loop.tick() == Status::kOk);
    REQUIRE(p.run(b.sub_steps_per_tick()) == Status::kOk);
  }
  CHECK(loop.counters().ticks == 10);
  CHECK(loop.counters().observe_errors == 0);
  CHECK(loop.counters().command_errors == 0);
  CHECK(b.counters().stream_cycles == 500);
  // 10 ticks of +10 mrad, each reached inside its tick (joint 1's ddq 15: up to 37.5 mrad).
  CHECK(b.arm().joint(0).q == doctest::Approx(q0 + 0.1f).epsilon(1e-3));
  // Every observation but the first (before any stream cycle) came from the stream's replies.
  CHECK(b.arm().counters().refreshes == 1);
  CHECK(b.arm().counters().frames_sent == 8u * (2u + 500u));  // enable, one refresh, 500 cycles
}

TEST_CASE("arm7 can board: gravity feed-forward on the Panda (streamed, held, clamped), none on OpenArm") {
  CHECK(panda_can_board().gravity == GravityModel::kPanda);
  CHECK(panda_can_board(classic_1m(), false).gravity == GravityModel::kPanda);
  CHECK(fd_panda().gravity == GravityModel::kPanda);
  CHECK(openarm_can_board().gravity == GravityModel::kNone);  // no model of that arm
  CHECK(std::string(gravity_model_name(GravityModel::kPanda)) == "panda");
  CHECK(std::string(gravity_model_name(GravityModel::kNone)) == "none");
  FakeClock clock;
  {
    // Bad enum value: refused.
    FakeCanBus bus(clock);
    Arm7CanConfig c = fd_panda();
    c.gravity = static_cast<GravityModel>(7);
    CHECK(Arm7CanBoard(bus, clock, c).config_status() == Status::kBadArgument);
  }
  // Streaming at rest: tau_ff = the model's torque at the setpoint, on the wire to within the
  // MIT torque step (DM10010L 0.098 Nm, DM6006 0.0098 Nm; zero packs half a step low).
  FakeCanBus bus(clock);
  const Arm7CanConfig c = fd_panda();
  bus.add_motors(c.arm);
  place(bus, c);
  Arm7CanBoard b(bus, clock, c);
  REQUIRE(b.start() == Status::kOk);
  Pacer p{clock, b};
  REQUIRE(p.run(3) == Status::kOk);
  float q[kJoints], g[kJoints];
  for (int i = 0; i < kJoints; ++i) q[i] = b.arm().last_command(i).q;  // the setpoint: the measured start pose
  REQUIRE(panda_gravity_torque(q, g) == GravityError::kOk);
  CHECK(std::fabs(g[1]) > 20.0f);  // the mid-range pose loads the shoulder and the elbow
  CHECK(std::fabs(g[3]) > 20.0f);
  for (int i = 0; i < kJoints; ++i) {
    CAPTURE(i);
    CHECK(b.arm().last_command(i).tau == g[i]);
    CHECK(b.arm().last_command(i).q == doctest::Approx(b.arm().joint(i).q).epsilon(1e-3));
    const float step = 2.0f * damiao::motor_limits(c.arm.joint[i].motor).t_max / 4095.0f;
    CHECK(std::fabs(bus.motors[i].last.torque - g[i]) <= step);
  }
  CHECK(b.arm().last_command(7).tau == 0.0f);  // the gripper motor
  CHECK(b.counters().gravity_cycles == 3);
  CHECK(b.counters().gravity_clamped == 0);
  CHECK(b.counters().gravity_errors == 0);

  // A fault: the hold keeps the gravity of the held pose on every known motor.
  bus.motors[2].silent = true;
  REQUIRE(p.run(3) == Status::kTimeout);
  REQUIRE(b.state() == BoardState::kHolding);
  REQUIRE(p.run(4) == Status::kTimeout);
  float held[kJoints], gh[kJoints];
  for (int i = 0; i < kJoints; ++i) held[i] = b.hold_position(i);
  REQUIRE(panda_gravity_torque(held, gh) == GravityError::kOk);
  for (int i = 0; i < kJoints; ++i) {
    CAPTURE(i);
    CHECK(b.arm().last_command(i).q == held[i]);
    CHECK(b.arm().last_command(i).tau == gh[i]);
  }
  CHECK(b.counters().hold_cycles == 4);
  CHECK(b.counters().gravity_cycles == 3 + 3 + 4);

  // Off (the firmware's --no-gravity): tau_ff is 0 again.
  {
    FakeCanBus bus2(clock);
    Arm7CanConfig off = fd_panda();
    off.gravity = GravityModel::kNone;
    bus2.add_motors(off.arm);
    place(bus2, off);
    Arm7CanBoard nb(bus2, clock, off);
    REQUIRE(nb.start() == Status::kOk);
    Pacer p2{clock, nb};
    REQUIRE(p2.run(2) == Status::kOk);
    for (int i = 0; i < 8; ++i) CHECK(nb.arm().last_command(i).tau == 0.0f);
    CHECK(nb.counters().gravity_cycles == 0);
  }
  // A joint whose tau_max is below the model's torque: clamped and counted, every cycle.
  {
    FakeCanBus bus3(clock);
    Arm7CanConfig weak = fd_panda();
    weak.arm.joint[3].tau_max = 10.0f;
    bus3.add_motors(weak.arm);
    place(bus3, weak);
    Arm7CanBoard wb(bus3, clock, weak);
    REQUIRE(wb.start() == Status::kOk);
    Pacer p3{clock, wb};
    REQUIRE(p3.run(2) == Status::kOk);
    CHECK(std::fabs(wb.arm().last_command(3).tau) == 10.0f);
    CHECK(wb.counters().gravity_clamped == 2);
    CHECK(wb.arm().counters().clamped_values == 0);  // the board clamped before the driver
  }
  // OpenArm: no model, nothing fed.
  {
    FakeCanBus bus4(clock);
    const Arm7CanConfig oa = openarm_can_board();
    bus4.add_motors(oa.arm);
    place(bus4, oa);
    Arm7CanBoard ob(bus4, clock, oa);
    REQUIRE(ob.start() == Status::kOk);
    Pacer p4{clock, ob};
    REQUIRE(p4.run(2) == Status::kOk);
    for (int i = 0; i < 8; ++i) CHECK(ob.arm().last_command(i).tau == 0.0f);
    CHECK(ob.counters().gravity_cycles == 0);
  }
}
