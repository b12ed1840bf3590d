// The physics behind the emulated bus (docs/hil.md). The protocol side (packets,
// register files, faults, wire timing, statistics: ServoEmulator) is one; what the
// servos move is a back end:
//   RigidLinks  each servo's Sts3215Servo model drives its own rigid link (bus tests);
//   TaskPlant   the six servos are the joints of a MuJoCo SO-101 task (task_plant.hpp):
//               the arm with the servo model and backlash, objects, perturbations.
// Positions here are in the register frame (present = actual - homing offset), counts.
#pragma once

#include <cstdint>
#include <vector>

#include "servo/sts3215_servo.hpp"

namespace dc {
namespace sim {

// What a servo's read-only registers show.
struct ServoReadout {
  std::uint16_t position = 2048;  // 56
  std::int16_t speed = 0;         // 58, counts/s
  std::int16_t load = 0;          // 60, 0.1 % of stall torque
  bool moving = false;            // 66
};

class ServoPhysics {
 public:
  virtual ~ServoPhysics() = default;
  // Power-on pose of servo `index` (0-based; the fault-injected twin has index = servos),
  // in counts of the register frame; a back end that owns the pose ignores it.
  virtual void place(int index, double counts) = 0;
  // The servo's model is rebuilt from its registers (gains, profile, torque limit): the
  // position is kept, the model holds it, then takes `goal` (-1: none written yet).
  virtual void rebuild(int index, const Sts3215Config& config, bool torque, int goal) = 0;
  virtual void set_goal(int index, std::uint16_t counts) = 0;  // clamped to the angle limits already
  virtual void set_torque(int index, bool on) = 0;
  // The homing offset grew by `delta` counts: the frame moves, not the link.
  virtual void shift_frame(int index, int delta) = 0;
  virtual ServoReadout readout(int index) const = 0;
  // The emulator's clock advanced by `dt` seconds (1 ms steps).
  virtual void step(double dt) = 0;
  // A sync write that set goal positions has been applied to every servo it lists.
  virtual void goals_synced() {}
  // A sync write of other registers only (no goal positions): in lockstep, the end of a
  // tick without an action (dreamchunk-so101 --lockstep writes the EEPROM lock, already set).
  virtual void synced_without_goals() {}
  // A sync read of the present positions is about to be answered (after this call the
  // emulator refreshes every register from readout()). new_tick: it lists every servo
  // and the previous one was answered in full, so it is not a driver's retry.
  virtual void presents_requested(bool new_tick) { (void)new_tick; }
};

// Today's back end: every servo drives a rigid link (0.01 kg m^2, 1e-3 N m s/rad),
// integrated in the emulator's 1 ms steps.
class RigidLinks final : public ServoPhysics {
 public:
  void place(int index, double counts) override;
  void rebuild(int index, const Sts3215Config& config, bool torque, int goal) override;
  void set_goal(int index, std::uint16_t counts) override;
  void set_torque(int index, bool on) override;
  void shift_frame(int index, int delta) override;
  ServoReadout readout(int index) const override;
  void step(double dt) override;

 private:
  struct Link {
    Sts3215Servo model{Sts3215Config()};
    double q = 0.0, dq = 0.0;  // radians in the register frame (0 = count 2048)
  };
  Link& link(int index);
  std::vector<Link> links_;
};

}  // namespace sim
}  // namespace dc
