# dreamchunk-soak: the SO-101 firmware tick for 10^6 ticks with faults injected, counting
# the firmware's heap allocations after start-up (it interposes malloc: not with the
# sanitizers, which interpose it themselves). docs/realtime.md, "Soak".
if(NOT DC_SANITIZE)
  add_executable(dreamchunk-soak soak_main.cpp)
  target_link_libraries(dreamchunk-soak PRIVATE dc_servo_emu dc_firmware dc_boards dc_core dc_third_party)
  target_include_directories(dreamchunk-soak PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
  # The short soak: every check of the long one (no firmware allocation after start-up, no
  # limit broken on the wire, no missed tick) over 20000 ticks, every fault of the schedule.
  add_test(NAME sim_soak_short COMMAND dreamchunk-soak --ticks 20000 --quiet)
  set_tests_properties(sim_soak_short PROPERTIES TIMEOUT 300 PASS_REGULAR_EXPRESSION "firmware_allocations=0 ")
endif()
