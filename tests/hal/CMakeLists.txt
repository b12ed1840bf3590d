# Feetech STS codec, parser and bus driver: every preset (no OS needed).
dc_add_doctest(NAME hal_feetech_protocol SOURCES test_feetech_protocol.cpp LIBS dc_hal)
dc_add_doctest(NAME hal_feetech_bus SOURCES test_feetech_bus.cpp LIBS dc_hal)
# Damiao MIT-mode codec and the 7-joint arm driver over an in-memory CAN bus: every preset.
dc_add_doctest(NAME hal_damiao SOURCES test_damiao_protocol.cpp test_damiao_arm.cpp LIBS dc_hal)
# openpi WebSocket client and codec against fake servers on 127.0.0.1 (host only).
if(NOT CMAKE_CROSSCOMPILING)
  dc_add_doctest(NAME hal_openpi SOURCES test_openpi.cpp LIBS dc_hal_openpi dc_openpi_server TIMEOUT 60)
endif()
# Compact chunk link (SHA-256/HMAC, frames, replay window, reassembly, endpoints): every preset.
dc_add_doctest(NAME hal_chunk_link SOURCES test_chunk_link.cpp LIBS dc_hal)
# Chunk link over UDP on 127.0.0.1 and a pty pair, and SHA-256/HMAC against mbedtls (host only).
if(NOT CMAKE_CROSSCOMPILING)
  find_library(DC_MBEDCRYPTO_LIBRARY mbedcrypto)
  find_package(Threads REQUIRED)
  if(DC_MBEDCRYPTO_LIBRARY)
    dc_add_doctest(NAME hal_chunk_link_posix SOURCES test_chunk_link_posix.cpp
                   LIBS dc_hal_posix ${DC_MBEDCRYPTO_LIBRARY} Threads::Threads TIMEOUT 60)
    target_compile_definitions(hal_chunk_link_posix PRIVATE DC_HAVE_MBEDTLS=1)
  else()
    message(STATUS "libmbedcrypto not found: hal_chunk_link_posix runs without the mbedtls cross-check")
    dc_add_doctest(NAME hal_chunk_link_posix SOURCES test_chunk_link_posix.cpp
                   LIBS dc_hal_posix Threads::Threads TIMEOUT 60)
  endif()
endif()
# CAN codecs: error frames, slcan (host and device side), can-utils log: every preset.
dc_add_doctest(NAME hal_can SOURCES test_can.cpp LIBS dc_hal)
# CAN back ends on the host: slcan over a pty pair, the SocketCAN frame path over
# socketpair(AF_UNIX, SOCK_SEQPACKET), vcan0 where it exists, log2asc / asc2log.
if(NOT CMAKE_CROSSCOMPILING)
  find_package(Threads REQUIRED)
  dc_add_doctest(NAME hal_can_posix SOURCES test_can_posix.cpp LIBS dc_hal_posix Threads::Threads TIMEOUT 60)
  target_compile_definitions(hal_can_posix PRIVATE DC_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
endif()
# CAN recording (RecordingCanBus) and replay (CanLogPlayer) over in-memory buses: every
# preset. On the host also the log file sink against log2asc, the sample log file, and
# `dreamchunk can-play` end to end over a pty pair (DC_DREAMCHUNK; skips if not built).
if(NOT CMAKE_CROSSCOMPILING)
  find_package(Threads REQUIRED)
  dc_add_doctest(NAME hal_can_record SOURCES test_can_record.cpp LIBS dc_hal_posix Threads::Threads TIMEOUT 60)
  target_compile_definitions(hal_can_record PRIVATE DC_CAN_RECORD_POSIX=1
                             DC_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
  set_tests_properties(hal_can_record PROPERTIES ENVIRONMENT "DC_DREAMCHUNK=${CMAKE_BINARY_DIR}/sim_host/dreamchunk")
else()
  dc_add_doctest(NAME hal_can_record SOURCES test_can_record.cpp LIBS dc_hal)
endif()
