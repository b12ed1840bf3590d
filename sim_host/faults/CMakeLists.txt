# `dreamchunk faults` (docs/faults.md): the fault-injection study over the emulated buses.
add_library(dc_faults STATIC limit_checker.cpp injectors.cpp rig_parts.cpp fault_study.cpp)
target_include_directories(dc_faults PUBLIC ${PROJECT_SOURCE_DIR}/sim_host)
target_link_libraries(dc_faults PUBLIC dc_sim dc_servo_emu_task dc_can_emu dc_boards dc_firmware)

add_library(dc_faults_command STATIC faults_command.cpp)
target_link_libraries(dc_faults_command PUBLIC dc_faults CLI11::CLI11)
