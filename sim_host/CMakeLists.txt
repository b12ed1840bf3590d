# Host back end and host tools: simulation (MuJoCo plants, servo model, tasks, experts),
# the dreamchunk CLI, benchmarks. The only place where the standard library, MuJoCo,
# CLI11 and JSON are used freely.
if(DC_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_executable(dc_bench_core bench/bench_core.cpp)
  target_link_libraries(dc_bench_core PRIVATE dc_core dc_third_party benchmark::benchmark)
  target_include_directories(dc_bench_core PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
endif()

# mujoco::mujoco comes from cmake/DcMujoco.cmake (top level, host builds).
add_subdirectory(servo)
add_subdirectory(panda)

# The simulation back end: plants, simulated boards, tasks, experts, episodes, demos.
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
add_library(dc_sim STATIC
  sim/mujoco_model.cpp
  sim/so101_plant.cpp
  tasks/so101_task.cpp
  tasks/registry.cpp
  tasks/so101_pick_insert.cpp
  tasks/so101_catch_rolling.cpp
  tasks/so101_usb_insert.cpp
  tasks/panda_task.cpp
  tasks/panda_insert_perturbed.cpp
  experts/so101_kinematics.cpp
  experts/so101_cartesian.cpp
  experts/panda_kinematics.cpp
  run/episode.cpp
  run/plots.cpp
  run/progress.cpp
  demos/demo_file.cpp
  run/eval.cpp
  run/baseline_source.cpp  # the baselines of SPEC section 3 (rtc, bid, adaptive; docs/baselines.md)
  run/baseline_eval.cpp
  policy/flow_vjp.cpp
  run/demo.cpp
  train/export.cpp  # torch-free: model files are read by eval too
  quant/quantize.cpp
  quant/gptq.cpp
  quant/quantize_rssm.cpp
  quant/m7_record.cpp
)
target_include_directories(dc_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dc_sim PRIVATE dc_third_party)  # Eigen: the quantizer's GPTQ (quant/gptq.cpp)
target_link_libraries(dc_sim PUBLIC dc_core dc_hal dc_boards dc_firmware dc_sim_servo dc_sim_panda mujoco::mujoco
                      nlohmann_json::nlohmann_json)
target_compile_definitions(dc_sim PUBLIC DC_MODELS_DIR="${CMAKE_CURRENT_SOURCE_DIR}/models"
                                          DC_SHIPPED_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")

add_subdirectory(servo_emu)
add_subdirectory(can_emu)  # Damiao CAN arm emulator (dc_can_emu, dreamchunk can-emu)
add_subdirectory(soak)  # dreamchunk-soak: 10^6 firmware ticks with faults, allocations counted
add_subdirectory(policy_server)  # openpi WebSocket policy server (dc_openpi_server)
add_subdirectory(faults)  # the fault-injection study (dc_faults, dreamchunk faults)

if(DC_BUILD_BENCH)
  # Float vs int8 world model (the shipped LeWM, quantized in process).
  add_executable(dc_bench_int8 bench/bench_int8.cpp)
  target_link_libraries(dc_bench_int8 PRIVATE dc_sim benchmark::benchmark)
  target_compile_definitions(dc_bench_int8 PRIVATE DC_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
endif()

# dreamchunk policy-server: the flow policy over openpi's protocol and the chunk link.
add_library(dc_policy_server_command STATIC policy_server/policy_server_command.cpp policy_server/policy_server_link.cpp)
target_link_libraries(dc_policy_server_command PUBLIC dc_sim dc_openpi_server dc_hal_posix dc_servo_emu CLI11::CLI11)

add_executable(dreamchunk cli/main.cpp)
target_link_libraries(dreamchunk PRIVATE dc_sim CLI11::CLI11 dc_servo_emu_command dc_policy_server_command)
target_link_libraries(dreamchunk PRIVATE dc_can_emu_command)
target_link_libraries(dreamchunk PRIVATE dc_faults_command)

# Training tools on libtorch (Debian libtorch-dev): optional, the core never links it.
# Torch_FOUND comes from the top level (found once, for these tools and their tests).
if(DC_WITH_TORCH AND Torch_FOUND)
  add_subdirectory(train)
  target_link_libraries(dreamchunk PRIVATE dc_train)
  if(DC_BUILD_BENCH)
    # The same model in libtorch, beside dc_bench_int8 (scripts/bench_int8.sh).
    add_executable(dc_bench_torch bench/bench_torch.cpp)
    target_link_libraries(dc_bench_torch PRIVATE dc_train)
  endif()
  target_compile_definitions(dreamchunk PRIVATE DC_HAVE_TORCH=1)
endif()

# The control tick with the chunk link idle, saturated by a flood, or beside a spinning
# policy thread (scripts/bench_link_tick.sh, docs/chunk-link.md).
find_package(Threads REQUIRED)
add_executable(dc_bench_link_tick bench/bench_link_tick.cpp)
target_link_libraries(dc_bench_link_tick PRIVATE dc_sim dc_hal_posix dc_firmware Threads::Threads)
target_compile_definitions(dc_bench_link_tick PRIVATE DC_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
