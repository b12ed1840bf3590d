# Firmware: the thin application wiring a board to the core.
add_library(dc_boards INTERFACE)
target_include_directories(dc_boards INTERFACE ${PROJECT_SOURCE_DIR}/boards)
target_link_libraries(dc_boards INTERFACE dc_core dc_hal)

add_library(dc_firmware INTERFACE)
target_include_directories(dc_firmware INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dc_firmware INTERFACE dc_core dc_hal dc_boards)

# SO-101 footprint probe: the runtime at SO-101 capacities, run for 10 s of ticks.
if(DC_BARE_METAL)
  dc_add_image(NAME so101_footprint SOURCES footprint/so101_footprint.cpp LIBS dc_core dc_boards dc_third_party)
  dc_print_size(so101_footprint)
else()
  add_executable(so101_footprint footprint/so101_footprint.cpp)
  target_link_libraries(so101_footprint PRIVATE dc_core dc_boards dc_third_party)
endif()
target_include_directories(so101_footprint PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
target_compile_options(so101_footprint PRIVATE -fno-exceptions -fno-rtti)
add_test(NAME so101_footprint COMMAND so101_footprint)
set_tests_properties(so101_footprint PROPERTIES TIMEOUT 300 PASS_REGULAR_EXPRESSION "ticks acted")

# The int8 DREAM-Chunk tick on the Cortex-M7 (scripts/m7_tick.sh): built when a
# quantized model and a recording (dreamchunk quantize / m7-record) are given.
set(DC_M7_TICK_MODEL "" CACHE FILEPATH "int8 world model linked into the m7_tick image")
set(DC_M7_TICK_RECORDING "" CACHE FILEPATH "recording (dreamchunk m7-record) linked into the m7_tick image")
set(DC_M7_TICK_LATENT_BITS 8 CACHE STRING "latent bits of the m7_tick model (8 or 16, as quantized)")
if(DC_BARE_METAL AND DC_M7_TICK_MODEL AND DC_M7_TICK_RECORDING)
  configure_file(m7_tick/blobs.S.in ${CMAKE_CURRENT_BINARY_DIR}/m7_tick_blobs.S @ONLY)
  set_source_files_properties(${CMAKE_CURRENT_BINARY_DIR}/m7_tick_blobs.S PROPERTIES
    OBJECT_DEPENDS "${DC_M7_TICK_MODEL};${DC_M7_TICK_RECORDING}")
  dc_add_image(NAME m7_tick SOURCES m7_tick/m7_tick.cpp ${CMAKE_CURRENT_BINARY_DIR}/m7_tick_blobs.S
               LIBS dc_core dc_firmware)
  target_compile_options(m7_tick PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-fno-exceptions -fno-rtti>)
  target_compile_definitions(m7_tick PRIVATE DC_M7_TICK_LATENT_BITS=${DC_M7_TICK_LATENT_BITS})
  dc_print_size(m7_tick)
endif()

# SO-101 firmware for Linux boards over the real serial driver (firmware/so101_linux).
if(CMAKE_SYSTEM_NAME STREQUAL "Linux")
  add_subdirectory(so101_linux)
  add_subdirectory(arm7_linux)  # dreamchunk-arm7: the 7-joint CAN arm firmware
  add_subdirectory(rt_jitter)   # dreamchunk-rt-jitter: the real-time runner's jitter report
endif()
