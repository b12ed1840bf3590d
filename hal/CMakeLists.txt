# HAL interfaces (header-only abstract classes, no heap) and their names, plus the
# Feetech STS back end (codec, parser, bus driver) that every target builds.
add_library(dc_hal STATIC
  src/status.cpp
  src/feetech/protocol.cpp
  src/feetech/feetech_bus.cpp
  src/link/sha256.cpp
  src/link/chunk_link.cpp
  src/can/can_error.cpp
  src/can/slcan.cpp
  src/can/can_log.cpp)
target_include_directories(dc_hal PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# The chunk link's CRC is the core's dc::crc32 (the core links nothing of the HAL).
target_link_libraries(dc_hal PRIVATE dc_core)
target_compile_options(dc_hal PRIVATE -fno-exceptions -fno-rtti)
# Damiao CAN joint motors (MIT mode) and the 7-joint arm driver over can::CanBus: every preset.
target_sources(dc_hal PRIVATE src/damiao/damiao_protocol.cpp src/damiao/damiao_arm.cpp)

# POSIX serial back end (termios2, ppoll): Linux boards and the host only.
if(CMAKE_SYSTEM_NAME STREQUAL "Linux")
  add_library(dc_hal_posix STATIC src/posix/posix_serial.cpp src/posix/udp_socket.cpp src/posix/udp_object_sensor.cpp
    src/posix/socketcan.cpp)
  target_link_libraries(dc_hal_posix PUBLIC dc_hal)
  target_compile_options(dc_hal_posix PRIVATE -fno-exceptions -fno-rtti)
endif()

# openpi WebSocket policy-server client and message codec (Boost.Beast + msgpack-cxx,
# both header-only): Linux, the host and aarch64 boards (a Jetson, a Raspberry Pi). Built
# with exceptions inside (Beast needs them); its headers include neither library, so
# -fno-exceptions code can use the client. A cross compiler must not search /usr/include
# (cmake/DcTargets.cmake): it gets a folder holding only links to the two libraries' headers,
# which are the same for every target.
if(CMAKE_SYSTEM_NAME STREQUAL "Linux" AND NOT DC_BARE_METAL)
  find_package(Threads REQUIRED)
  find_path(DC_BEAST_INCLUDE_DIR boost/beast.hpp PATHS /usr/include NO_CMAKE_FIND_ROOT_PATH)
  find_path(DC_MSGPACK_INCLUDE_DIR msgpack.hpp PATHS /usr/include NO_CMAKE_FIND_ROOT_PATH)
  if(NOT DC_BEAST_INCLUDE_DIR OR NOT DC_MSGPACK_INCLUDE_DIR)
    message(FATAL_ERROR "dc_hal_openpi needs libboost-dev and libmsgpack-cxx-dev (scripts/setup.sh)")
  endif()
  if(CMAKE_CROSSCOMPILING)
    set(_dc_openpi_shim "${PROJECT_BINARY_DIR}/openpi-include")
    file(MAKE_DIRECTORY "${_dc_openpi_shim}")
    file(CREATE_LINK "${DC_BEAST_INCLUDE_DIR}/boost" "${_dc_openpi_shim}/boost" SYMBOLIC)
    file(CREATE_LINK "${DC_MSGPACK_INCLUDE_DIR}/msgpack" "${_dc_openpi_shim}/msgpack" SYMBOLIC)
    file(CREATE_LINK "${DC_MSGPACK_INCLUDE_DIR}/msgpack.hpp" "${_dc_openpi_shim}/msgpack.hpp" SYMBOLIC)
    set(DC_BEAST_INCLUDE_DIR "${_dc_openpi_shim}")
    set(DC_MSGPACK_INCLUDE_DIR "${_dc_openpi_shim}")
  endif()
  add_library(dc_hal_openpi STATIC src/openpi/openpi_codec.cpp src/openpi/openpi_client.cpp)
  target_include_directories(dc_hal_openpi SYSTEM PRIVATE ${DC_BEAST_INCLUDE_DIR} ${DC_MSGPACK_INCLUDE_DIR})
  target_compile_definitions(dc_hal_openpi PRIVATE MSGPACK_NO_BOOST)
  target_link_libraries(dc_hal_openpi PUBLIC dc_hal Threads::Threads)
endif()

# CAN recording and replay in can-utils' log format (RecordingCanBus, CanLogPlayer): every
# preset; the log file sink (FileCanLogSink) with the other POSIX back ends.
target_sources(dc_hal PRIVATE src/can/can_recorder.cpp src/can/can_player.cpp)
if(TARGET dc_hal_posix)
  target_sources(dc_hal_posix PRIVATE src/posix/file_can_log_sink.cpp)
endif()
