# libFuzzer targets, one per parser of outside bytes (docs/fuzzing.md). Built by the
# `fuzz` preset: clang, the whole tree compiled with -fsanitize=fuzzer-no-link plus
# AddressSanitizer and UndefinedBehaviorSanitizer (DC_SANITIZE), the targets linked with
# -fsanitize=fuzzer. `cmake --build --preset fuzz` builds only what they need (dc_fuzz).
#
#   fuzz_<name>        the fuzzer: fuzz/fuzz_<name>.cpp on the real parser
#   dc_make_corpus     writes the seed corpora fuzz/corpus/<name>/ with the project's encoders
#   ctest (fuzz preset) the smoke: every fuzzer for DC_FUZZ_SMOKE_RUNS runs on its seeds
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "DC_FUZZ needs clang (libFuzzer): use the fuzz preset")
endif()

set(DC_FUZZ_SMOKE_RUNS 50000 CACHE STRING "runs per fuzz target in the ctest smoke")

# The CRC and SHA-256 loops compare a counter on every byte: trace-cmp there teaches the
# fuzzer nothing (it cannot solve a checksum) and cost half of every execution.
set_source_files_properties(${PROJECT_SOURCE_DIR}/core/src/crc32.cpp DIRECTORY ${PROJECT_SOURCE_DIR}/core
                            PROPERTIES COMPILE_OPTIONS -fno-sanitize-coverage=trace-cmp)
set_source_files_properties(${PROJECT_SOURCE_DIR}/hal/src/link/sha256.cpp DIRECTORY ${PROJECT_SOURCE_DIR}/hal
                            PROPERTIES COMPILE_OPTIONS -fno-sanitize-coverage=trace-cmp)

add_library(dc_fuzz_options INTERFACE)
target_include_directories(dc_fuzz_options INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_options(dc_fuzz_options INTERFACE -fsanitize=fuzzer)

add_custom_target(dc_fuzz)

# dc_add_fuzzer(<name> SOURCES <src>... [LIBS <lib>...])
function(dc_add_fuzzer name)
  cmake_parse_arguments(PARSE_ARGV 1 arg "" "" "SOURCES;LIBS")
  add_executable(fuzz_${name} ${arg_SOURCES})
  target_link_libraries(fuzz_${name} PRIVATE dc_fuzz_options ${arg_LIBS})
  add_dependencies(dc_fuzz fuzz_${name})
  set(DC_FUZZ_TARGETS ${DC_FUZZ_TARGETS} ${name} PARENT_SCOPE)
endfunction()

dc_add_fuzzer(feetech_parser SOURCES fuzz_feetech_parser.cpp LIBS dc_hal)
dc_add_fuzzer(model_loader SOURCES fuzz_model_loader.cpp LIBS dc_core)
dc_add_fuzzer(lerobot_calibration SOURCES fuzz_lerobot_calibration.cpp LIBS dc_boards)
dc_add_fuzzer(chunk_link_frames SOURCES fuzz_chunk_link_frames.cpp LIBS dc_hal)
dc_add_fuzzer(chunk_link_payload SOURCES fuzz_chunk_link_payload.cpp LIBS dc_hal)
dc_add_fuzzer(slcan_host SOURCES fuzz_slcan_host.cpp LIBS dc_hal)
dc_add_fuzzer(slcan_device SOURCES fuzz_slcan_device.cpp LIBS dc_hal)
dc_add_fuzzer(damiao_reply SOURCES fuzz_damiao_reply.cpp LIBS dc_hal)
dc_add_fuzzer(can_log SOURCES fuzz_can_log.cpp LIBS dc_hal)

# The openpi codec alone (not the Beast client): its source with msgpack-cxx's headers.
add_library(dc_fuzz_openpi_codec STATIC ${PROJECT_SOURCE_DIR}/hal/src/openpi/openpi_codec.cpp)
target_include_directories(dc_fuzz_openpi_codec SYSTEM PRIVATE ${DC_MSGPACK_INCLUDE_DIR})
target_compile_definitions(dc_fuzz_openpi_codec PRIVATE MSGPACK_NO_BOOST)
target_link_libraries(dc_fuzz_openpi_codec PUBLIC dc_hal)
dc_add_fuzzer(openpi_codec SOURCES fuzz_openpi_codec.cpp LIBS dc_fuzz_openpi_codec)

# The demonstration file reader alone (not dc_sim: no MuJoCo): its source with nlohmann::json.
find_package(nlohmann_json REQUIRED)
add_library(dc_fuzz_demo_file STATIC ${PROJECT_SOURCE_DIR}/sim_host/demos/demo_file.cpp)
target_include_directories(dc_fuzz_demo_file PUBLIC ${PROJECT_SOURCE_DIR}/sim_host)
target_link_libraries(dc_fuzz_demo_file PUBLIC nlohmann_json::nlohmann_json)
dc_add_fuzzer(demo_file SOURCES fuzz_demo_file.cpp LIBS dc_fuzz_demo_file)

# Seed corpora from the project's own encoders and test models (not a fuzzer).
add_executable(dc_make_corpus make_corpus.cpp)
target_include_directories(dc_make_corpus PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
target_link_libraries(dc_make_corpus PRIVATE dc_core dc_hal dc_boards dc_fuzz_openpi_codec dc_fuzz_demo_file)
add_dependencies(dc_fuzz dc_make_corpus)

# Smoke (ctest, the fuzz workflow): each fuzzer on its seed corpus for DC_FUZZ_SMOKE_RUNS
# runs, new units into the build tree (never the repository's corpus), fixed seed.
foreach(name IN LISTS DC_FUZZ_TARGETS)
  add_test(NAME fuzz_smoke_${name}
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/smoke.sh $<TARGET_FILE:fuzz_${name}>
                   ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name} ${CMAKE_CURRENT_BINARY_DIR}/smoke/${name}
                   ${DC_FUZZ_SMOKE_RUNS})
  set_tests_properties(fuzz_smoke_${name} PROPERTIES TIMEOUT 300 LABELS fuzz)
endforeach()
