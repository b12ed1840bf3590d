// The real driver stack (FeetechBus over the POSIX serial back end, termios2 at 1 Mbps)
// against the emulator's pseudo-terminal, paced at 1 Mbps, in one process.
#include <doctest/doctest.h>

#include <time.h>

#include <atomic>
#include <string>
#include <thread>

#include "dreamchunk/hal/feetech/feetech_bus.hpp"
#include "dreamchunk/hal/posix/posix_serial.hpp"
#include "servo_emu/pty_server.hpp"

using namespace dc::hal;
using namespace dc::hal::feetech;

namespace {

struct Served {
  dc::sim::EmuConfig config;
  dc::sim::ServoEmulator emu{config};
  dc::sim::PtyServer pty;
  std::atomic<bool> stop{false}, power_cycle{false};
  std::thread thread;
  bool start() {
    std::string error;
    if (!pty.open(&error)) return false;
    thread = std::thread([this]() { pty.serve(emu, stop, power_cycle); });
    return true;
  }
  ~Served() {
    stop = true;
    if (thread.joinable()) thread.join();
  }
};

const std::uint8_t kIds[6] = {1, 2, 3, 4, 5, 6};

}  // namespace

TEST_CASE("FeetechBus over PosixSerial on the emulator's pty") {
  Served s;
  REQUIRE(s.start());
  posix::PosixSerial serial;
  REQUIRE(serial.open(s.pty.slave_path().c_str(), 1000000) == Status::kOk);
  CHECK(serial.baud() == 1000000);
  posix::MonotonicClock clock;
  FeetechBusConfig cfg;
  cfg.timeout_margin_us = 50000;  // a shared CI machine can stall a process for milliseconds
  FeetechBus bus(serial, clock, cfg);

  for (std::uint8_t id : kIds) {
    CHECK(bus.ping(id) == Status::kOk);
    std::uint16_t model = 0;
    CHECK(bus.read_model_number(id, &model) == Status::kOk);
    CHECK(model == kSts3215ModelNumber);
  }
  CHECK(bus.ping(9) == Status::kTimeout);

  ServoSettings st;
  st.min_angle_limit = 1000;
  st.max_angle_limit = 3000;
  REQUIRE(bus.configure(2, st) == Status::kOk);
  std::uint8_t regs[7] = {};
  REQUIRE(bus.read(2, reg::kMinAngleLimit, regs, 4) == Status::kOk);
  CHECK(get_u16(regs) == 1000);
  CHECK(get_u16(regs + 2) == 3000);
  REQUIRE(bus.read(2, reg::kPCoefficient, regs, 3) == Status::kOk);
  CHECK(regs[0] == 16);
  CHECK(regs[1] == 32);
  CHECK(regs[2] == 0);

  std::uint16_t pos[6] = {};
  REQUIRE(bus.read_positions(kIds, 6, pos) == Status::kOk);
  for (std::uint16_t p : pos) CHECK(p == 2048);
  CHECK(bus.torque_enable(kIds, 6, true) == Status::kOk);
  const std::uint16_t goals[6] = {2100, 2000, 2300, 1800, 2048, 3500};
  const auto tx0 = bus.counters().tx_bytes, rx0 = bus.counters().rx_bytes;
  REQUIRE(bus.read_positions(kIds, 6, pos) == Status::kOk);
  REQUIRE(bus.write_goal_positions(kIds, 6, goals) == Status::kOk);
  CHECK(bus.counters().tx_bytes - tx0 + bus.counters().rx_bytes - rx0 == 88u + bus.counters().late_bytes);

  const timespec wait{1, 0};
  nanosleep(&wait, nullptr);
  REQUIRE(bus.read_positions(kIds, 6, pos) == Status::kOk);
  for (int i = 0; i < 6; ++i) {
    const int expect = i == 1 ? 2000 : (i == 5 ? 3500 : goals[i]);
    CHECK(pos[i] >= expect - 12);
    CHECK(pos[i] <= expect + 12);
  }
  ServoState state[6];
  REQUIRE(bus.read_states(kIds, 6, state) == Status::kOk);
  CHECK(state[0].voltage == 120);
  CHECK(state[0].position == pos[0]);
  CHECK(bus.counters().failed == 1);  // the ping of the absent id 9, and nothing else
}

TEST_CASE("the POSIX back end names its failures") {
  posix::PosixSerial serial;
  CHECK(serial.open("/nonexistent/tty", 1000000) == Status::kIoError);
  CHECK(serial.last_errno() != 0);
  std::uint8_t b[4];
  std::size_t n = 0;
  CHECK(serial.read(b, sizeof b, 10, &n) == Status::kNotReady);
  CHECK(serial.write(b, 1) == Status::kNotReady);
  CHECK(serial.set_baud(115200) == Status::kNotReady);
}
