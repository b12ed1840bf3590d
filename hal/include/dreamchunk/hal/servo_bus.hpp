// A bus of position servos addressed by id, in raw encoder counts (Feetech STS3215 on
// the SO-101: 4096 counts per turn). Back ends: the simulated servos of sim_host, and
// the Feetech serial driver (issue 6). Board code converts counts to joint units.
#pragma once

#include <cstdint>

#include "dreamchunk/hal/status.hpp"

namespace dc {
namespace hal {

class ServoBus {
 public:
  // Present position (register 56) of n servos, in the order of ids.
  virtual Status read_positions(const std::uint8_t* ids, int n, std::uint16_t* counts) = 0;
  // Goal position (register 42) of n servos in one transaction (a sync write on STS).
  virtual Status write_goal_positions(const std::uint8_t* ids, int n, const std::uint16_t* counts) = 0;
  // The goal position (register 42) each servo holds, read back: where a servo that missed
  // writes (no reply to a sync write: a lost one goes unseen) still drives. kNotReady on a
  // bus that cannot read it.
  virtual Status read_goal_positions(const std::uint8_t* ids, int n, std::uint16_t* counts) {
    (void)ids;
    (void)n;
    (void)counts;
    return Status::kNotReady;
  }

 protected:
  ~ServoBus() = default;
};

}  // namespace hal
}  // namespace dc
