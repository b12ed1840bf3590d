# Firmware: the thin application wiring a board to the core.
add_library(dc_boards INTERFACE)
target_include_directories(dc_boards INTERFACE ${PROJECT_SOURCE_DIR}/boards)
target_link_libraries(dc_boards INTERFACE dc_hal)

add_library(dc_firmware INTERFACE)
target_include_directories(dc_firmware INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(dc_firmware INTERFACE dc_hal dc_boards)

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

# SO-101 firmware for Linux boards over the real serial driver (firmware/so101_linux).
if(CMAKE_SYSTEM_NAME STREQUAL "Linux")
  add_subdirectory(so101_linux)
endif()
