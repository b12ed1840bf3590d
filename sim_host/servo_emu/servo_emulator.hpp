// Emulated Feetech STS3215 servos on one half-duplex bus, for bench tests of the real
// serial driver (docs/feetech-bus.md, "Emulator"). Time is an input: receive() takes
// the arrival time of the host's bytes, replies come out as bytes stamped with the time
// their stop bit leaves the wire, so the pty server (pty_server.hpp) can release them
// at the configured baud, and a test can drive the emulator without any OS.
//
// Each servo: the register file of hal/feetech/sts3215_registers.hpp (EEPROM area with
// the lock register's semantics: with lock = 1 a write changes the live value but is
// not saved, a power cycle restores the saved EEPROM) over a physics back end
// (servo_physics.hpp): by default the simulation's Sts3215Servo model driving a rigid
// link, stepped in 1 ms steps up to the time of each transaction; or a whole MuJoCo
// SO-101 task (task_plant.hpp, docs/hil.md). The servo's position loop works in the
// homing-offset frame (present = actual - offset), as the real firmware does.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <vector>

#include "dreamchunk/hal/feetech/protocol.hpp"
#include "dreamchunk/hal/feetech/sts3215_registers.hpp"
#include "dreamchunk/rng.hpp"
#include "servo/sts3215_servo.hpp"
#include "servo_emu/servo_physics.hpp"
#include "so101/lerobot_calibration.hpp"

namespace dc {
namespace sim {

struct EmuFaults {
  double drop_probability = 0.0;     // per reply
  double corrupt_probability = 0.0;  // per reply: one bit of one byte flipped
  int overload_id = 0;               // this servo trips overload (bit 0x20) at overload_at_s; latches
  double overload_at_s = 0.0;
  int duplicate_id = 0;              // a second servo answers to this id: replies collide (wired AND)
  int vanish_id = 0;                 // this servo stops answering at vanish_at_s
  double vanish_at_s = 0.0;
};

struct EmuConfig {
  int servos = 6;                 // ids 1..servos
  std::uint32_t baud = 1000000;   // byte pacing: 10 bit times per byte
  bool pace = true;               // false: replies are due at once
  std::uint32_t return_delay_us = 0;  // register 7 at power-on (x 2 us); 0: servos set up for LeRobot
  std::uint64_t seed = 1;
  EmuFaults faults;
  // Optional LeRobot calibration: goals outside [range_min, range_max] are counted, and
  // the arm powers on at the middle of each range (the calibration pose).
  bool have_calibration = false;
  boards::so101::LerobotCalibration calibration;
};

struct EmuServoStats {
  int id = 0;
  std::uint64_t goals_written = 0;
  std::uint64_t out_of_limit_goals = 0;        // outside the angle limit registers (9/11): clamped by the servo
  std::uint64_t out_of_calibration_goals = 0;  // outside the calibration's range (if given)
  int goal_min = 65535, goal_max = -1;
  std::uint64_t replies = 0;
};

struct EmuCounters {
  std::uint64_t rx_bytes = 0, tx_bytes = 0;
  std::uint64_t packets = 0;
  std::uint64_t bad_checksums = 0, garbage_bytes = 0, bad_lengths = 0;
  std::uint64_t by_instruction[256] = {};
  std::uint64_t replies = 0;
  std::uint64_t dropped_replies = 0;
  std::uint64_t corrupted_replies = 0;
  std::uint64_t collided_replies = 0;
  std::uint64_t vanished_requests = 0;     // requests to a servo that vanished
  std::uint64_t locked_eeprom_writes = 0;  // EEPROM writes with lock = 1 (live only, not saved)
  std::uint64_t read_only_writes = 0;      // ignored
  std::uint64_t power_cycles = 0;
};

struct OutByte {
  std::uint64_t t_us;  // the byte is complete on the wire at this time
  std::uint8_t value;
  bool packet_end;     // the last byte of a status packet
};

class ServoEmulator {
 public:
  // Rigid links (RigidLinks), owned.
  explicit ServoEmulator(const EmuConfig& config);
  // Another back end, not owned; it must outlive the emulator.
  ServoEmulator(const EmuConfig& config, ServoPhysics* physics);

  // Bytes written by the host, arriving at t_us (non-decreasing).
  void receive(const std::uint8_t* data, std::size_t n, std::uint64_t t_us);
  // Steps every servo's physics up to t_us.
  void advance(std::uint64_t t_us);
  // Reply bytes not yet taken, in wire order.
  std::deque<OutByte>& output() { return out_; }
  // Pops every byte due at t_us into `bytes`; returns the time of the next one (or 0).
  std::uint64_t take_due(std::uint64_t t_us, std::vector<std::uint8_t>* bytes);
  // When the next status packet is complete on the wire (0: nothing pending). The pty
  // server releases whole packets then: never earlier than the wire, one wake-up per
  // packet instead of one per byte.
  std::uint64_t next_packet_end_us() const;

  // Power off and on: RAM to defaults, EEPROM from its saved copy, latched faults cleared.
  void power_cycle();
  // Fault injection at run time (the fault study, sim_host/faults): servo `id` stops
  // answering (true) or answers again (false); its registers are kept.
  void set_vanished(int id, bool vanished);

  const EmuCounters& counters() const { return counters_; }
  std::vector<EmuServoStats> servo_stats() const;
  // Register-frame present position of servo `index` (0-based), and its error bits.
  std::uint16_t present_position(int index) const;
  std::uint8_t error_bits(int index) const;
  const std::uint8_t* registers(int index) const;  // live register file (71 bytes)
  int servo_count() const { return static_cast<int>(servos_.size()); }
  std::string stats_json() const;  // one JSON object: counters and per-servo stats

 private:
  struct Servo {
    int index = 0;
    bool duplicate = false;  // the fault-injected twin
    std::uint8_t regs[hal::feetech::kRegisterFileSize] = {};
    std::uint8_t saved_eeprom[hal::feetech::kFirstRamAddress] = {};
    bool overloaded = false;
    bool vanished = false;
    std::uint8_t pending_addr = 0;
    std::uint8_t pending[hal::feetech::kMaxParams] = {};
    int pending_len = 0;
    EmuServoStats stats;
  };

  // place: put the servo at its power-on pose (false: it stays where it is).
  void init_servo(Servo& s, int index, bool duplicate, bool place = true);
  void init_servos();
  void rebuild_model(Servo& s);
  void refresh_present(Servo& s);
  void store(Servo& s, std::uint8_t address, const std::uint8_t* data, int n);
  void handle(const hal::feetech::Packet& p, std::uint64_t t_us);
  std::vector<Servo*> servos_with_id(std::uint8_t id);
  bool answers(const Servo& s) const;
  // Queues the status reply of the servos in `group` (one servo, or colliding twins).
  void reply(const std::vector<Servo*>& group, const std::uint8_t* data_of_first, int n, std::uint64_t* t_us);
  std::uint32_t byte_us() const;

  EmuConfig cfg_;
  std::unique_ptr<RigidLinks> own_physics_;
  ServoPhysics* physics_;
  std::vector<Servo> servos_;
  hal::feetech::PacketParser parser_;
  std::deque<OutByte> out_;
  EmuCounters counters_;
  Pcg32 rng_;
  std::uint64_t now_us_ = 0;       // physics time
  std::uint64_t wire_free_us_ = 0; // half-duplex wire busy until
  std::uint64_t rx_clock_us_ = 0;  // when the last received byte was complete on the wire
  bool presents_intact_ = true;    // the last sync read of present positions was answered in full
};

}  // namespace sim
}  // namespace dc
