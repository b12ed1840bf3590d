# HAL interfaces (header-only abstract classes, no heap) and their names, plus the
# Feetech STS back end (codec, parser, bus driver) that every target builds.
add_library(dc_hal STATIC
  src/status.cpp
  src/feetech/protocol.cpp
  src/feetech/feetech_bus.cpp)
target_include_directories(dc_hal PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_options(dc_hal PRIVATE -fno-exceptions -fno-rtti)

# POSIX serial back end (termios2, ppoll): Linux boards and the host only.
if(CMAKE_SYSTEM_NAME STREQUAL "Linux")
  add_library(dc_hal_posix STATIC src/posix/posix_serial.cpp)
  target_link_libraries(dc_hal_posix PUBLIC dc_hal)
  target_compile_options(dc_hal_posix PRIVATE -fno-exceptions -fno-rtti)
endif()
