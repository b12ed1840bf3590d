# Feetech STS3215 bus emulator (host): servo register files over the simulation's servo
# model, served on a pseudo-terminal; the `dreamchunk servo-emu` subcommand.
add_library(dc_servo_emu STATIC servo_emulator.cpp pty_server.cpp)
target_include_directories(dc_servo_emu PUBLIC ${PROJECT_SOURCE_DIR}/sim_host)
target_link_libraries(dc_servo_emu PUBLIC dc_hal dc_boards dc_core dc_sim_servo nlohmann_json::nlohmann_json)

add_library(dc_servo_emu_command STATIC servo_emu_command.cpp)
target_link_libraries(dc_servo_emu_command PUBLIC dc_servo_emu CLI11::CLI11)
