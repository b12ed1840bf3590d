// `dreamchunk servo-emu`: N emulated STS3215 servos on a pseudo-terminal.
#pragma once

namespace CLI {
class App;
}

namespace dc {
namespace sim {

void add_servo_emu_command(CLI::App& app);

}  // namespace sim
}  // namespace dc
