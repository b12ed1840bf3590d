// `dreamchunk can-play FILE (--slcan PATH | --socketcan IFACE)`: replays a can-utils log
// (candump -l) onto a CAN bus at the recorded timing, as canplayer does, with
// hal::can::CanLogPlayer (docs/can-bus.md, "Recording and replay").
#pragma once

namespace CLI {
class App;
}

namespace dc {
namespace sim {

void add_can_play_command(CLI::App& app);

}  // namespace sim
}  // namespace dc
