# dreamchunk-rt-jitter: the real-time runner pacing the SO-101 DREAM-Chunk tick
# (scripts/bench_jitter.sh, docs/realtime.md).
add_executable(dreamchunk-rt-jitter main.cpp)
target_link_libraries(dreamchunk-rt-jitter PRIVATE dc_core dc_boards dc_firmware dc_third_party)
target_include_directories(dreamchunk-rt-jitter PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
target_compile_options(dreamchunk-rt-jitter PRIVATE -fno-exceptions -fno-rtti)
