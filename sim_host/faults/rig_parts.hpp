// The pieces of the fault study's in-process rigs (docs/faults.md) that are not the
// firmware: a fake clock that only moves with wire time and timeouts, the servo wire as an
// in-memory Uart (with the byte corrupter), a ServoPhysics decorator over the TaskPlant that
// opens one control period per firmware tick and samples the goals the servos receive, the
// CAN bus as an in-memory CanBus on the same clock, and the object sensor fed by the
// emulators' side-channel frames.
#pragma once

#include <cstdint>
#include <deque>
#include <vector>

#include "can_emu/can_emulator.hpp"
#include "dreamchunk/hal/can/can_bus.hpp"
#include "dreamchunk/hal/clock.hpp"
#include "dreamchunk/hal/object_sensor.hpp"
#include "dreamchunk/hal/posix/udp_object_sensor.hpp"
#include "dreamchunk/hal/uart.hpp"
#include "faults/injectors.hpp"
#include "faults/limit_checker.hpp"
#include "servo_emu/servo_emulator.hpp"
#include "servo_emu/task_plant.hpp"

namespace dc {
namespace sim {

struct FakeClock final : hal::Clock {
  std::uint64_t t = 0;
  std::uint64_t now_us() const override { return t; }
};

// The servo wire at the emulator's baud: a write takes its bytes' wire time on the clock
// and reaches the emulator then; a read returns the reply bytes complete by the clock (waiting
// for the next one if it is due within the timeout), else lets the timeout pass.
class FaultUart final : public hal::Uart {
 public:
  FaultUart(ServoEmulator& emu, FakeClock& clock, ByteCorrupter* corrupter, std::uint32_t baud)
      : emu_(emu), clock_(clock), corrupt_(corrupter), baud_(baud) {}
  hal::Status write(const std::uint8_t* data, std::size_t n) override;
  hal::Status read(std::uint8_t* data, std::size_t capacity, std::uint32_t timeout_us, std::size_t* received) override;
  void flush_input() override;
  hal::Status set_baud(std::uint32_t) override { return hal::Status::kOk; }
  std::uint32_t baud() const override { return baud_; }

 private:
  ServoEmulator& emu_;
  FakeClock& clock_;
  ByteCorrupter* corrupt_;
  std::uint32_t baud_;
  std::vector<std::uint8_t> buf_;
};

// The TaskPlant behind a decorator: every call forwarded; the first sync read of present
// positions in a firmware tick opens that tick's period (a retry, or a reply lost at the
// previous tick, never stops simulated time), and a tick the firmware's bus work did not
// end (its write lost on the wire) is ended with the goals kept, as a servo keeps its goal.
// Every period samples the goal registers (the plant's input) into the checker.
class RigPhysics final : public ServoPhysics {
 public:
  RigPhysics(TaskPlant& plant, const boards::so101::Calibration& cal, LimitChecker* checker)
      : plant_(plant), cal_(cal), checker_(checker) {}
  void place(int index, double counts) override { plant_.place(index, counts); }
  void rebuild(int index, const Sts3215Config& config, bool torque, int goal) override;
  void set_goal(int index, std::uint16_t counts) override;
  void set_torque(int index, bool on) override { plant_.set_torque(index, on); }
  void shift_frame(int index, int delta) override { plant_.shift_frame(index, delta); }
  ServoReadout readout(int index) const override { return plant_.readout(index); }
  void step(double dt) override { plant_.step(dt); }
  void goals_synced() override;
  void synced_without_goals() override;
  void presents_requested(bool new_tick) override;

  void set_checker(LimitChecker* c) { checker_ = c; }
  void begin_tick();
  // After the firmware's tick: runs the period if the tick's bus work did not, and gives the
  // period's goals to the checker; commanded: the firmware wrote goals this tick (a servo
  // whose goal did not arrive then held an older one: a lost sample).
  void end_tick(bool commanded);
  std::uint64_t forced_periods() const { return forced_; }

 private:
  void sample();
  TaskPlant& plant_;
  const boards::so101::Calibration& cal_;
  LimitChecker* checker_;
  bool first_read_ = false;
  bool opened_ = false;  // this tick's period was opened by a read
  int last_episode_ = -1;
  std::uint64_t periods_at_tick_ = 0;
  std::uint16_t goal_[6] = {};
  unsigned written_ = 0;  // goals written since the episode started (bit per servo)
  unsigned written_tick_ = 0;  // goals written in this tick
  bool pending_ = false;       // a period ran in this tick: its goals wait for end_tick()
  double pending_q_[6] = {};
  std::uint64_t forced_ = 0;
};

// The CAN bus in memory on the fake clock: frames occupy the wire one after the other at the
// bus's bit rate (frame_time_ns); the emulator answers each frame at once, its replies
// follow on the wire; the emulator's bus events come back as error frames (as on a frame
// transport, docs/can-emu.md).
class FakeCanBus final : public hal::can::CanBus {
 public:
  FakeCanBus(CanEmulator& emu, FakeClock& clock, std::uint32_t frame_ns) : emu_(emu), clock_(clock), frame_ns_(frame_ns) {}
  hal::Status send(const hal::can::CanFrame& f) override;
  hal::Status receive(hal::can::CanFrame* f, std::uint32_t timeout_us) override;
  hal::Status set_filters(const hal::can::CanFilter*, int) override { return hal::Status::kOk; }
  bool fd() const override { return false; }
  const char* name() const override { return "fault-rig"; }
  std::uint64_t error_frames() const { return error_frames_; }
  std::uint64_t refused() const { return refused_; }  // sends refused while bus-off

 private:
  struct Timed {
    std::uint64_t t_ns;
    hal::can::CanFrame f;
  };
  void take_events();
  CanEmulator& emu_;
  FakeClock& clock_;
  std::uint32_t frame_ns_;
  std::uint64_t wire_free_ns_ = 0;
  std::deque<Timed> rx_;
  std::vector<hal::can::CanFrame> replies_;
  std::uint64_t error_frames_ = 0;
  std::uint64_t refused_ = 0;
};

// The object sensor: the newest side-channel frame an emulator published.
class FrameSensor final : public hal::ObjectSensor {
 public:
  explicit FrameSensor(int n) : n_(n) {}
  int feature_count() const override { return n_; }
  hal::Status read(float* features, int n) override;
  void take(const std::uint8_t* d, std::size_t size);
  bool have() const { return have_; }
  const hal::posix::sensor_wire::Frame& frame() const { return frame_; }

 private:
  int n_;
  bool have_ = false;
  hal::posix::sensor_wire::Frame frame_;
};

}  // namespace sim
}  // namespace dc
