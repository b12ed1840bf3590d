# Damiao CAN arm emulator (host): the simulated Panda's joints behind emulated Damiao
# motors in MIT mode on slcan / SocketCAN / a socketpair; the `dreamchunk can-emu`
# subcommand (docs/can-emu.md).
add_library(dc_can_emu STATIC emulated_motor.cpp can_emulator.cpp can_serve.cpp)
target_include_directories(dc_can_emu PUBLIC ${PROJECT_SOURCE_DIR}/sim_host)
# The sensor channel's server and the pty come from servo-emu's libraries.
target_link_libraries(dc_can_emu PUBLIC dc_sim dc_hal dc_hal_posix dc_boards dc_servo_emu_task nlohmann_json::nlohmann_json)

add_library(dc_can_emu_command STATIC can_emu_command.cpp)
target_link_libraries(dc_can_emu_command PUBLIC dc_can_emu dc_servo_emu_task CLI11::CLI11)
# `dreamchunk can-play`: replays a can-utils log onto slcan / SocketCAN (hal::can::CanLogPlayer).
target_sources(dc_can_emu_command PRIVATE can_play_command.cpp)
