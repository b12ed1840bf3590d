# Board data: LeRobot calibration import (reads tests/data; not on bare metal, which has no files).
if(NOT DC_BARE_METAL)
  dc_add_doctest(NAME boards_lerobot_calibration SOURCES test_lerobot_calibration.cpp LIBS dc_boards dc_core)
  target_compile_definitions(boards_lerobot_calibration PRIVATE DC_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
endif()
# 7-joint CAN arm boards (Damiao motors): every preset.
dc_add_doctest(NAME boards_arm7 SOURCES test_arm7_board.cpp LIBS dc_boards)
# The 7-joint CAN arm board: Panda layout over DamiaoArm, the 500 Hz MIT stream, faults and the safe hold.
dc_add_doctest(NAME boards_arm7_can SOURCES test_arm7_can_board.cpp LIBS dc_boards dc_firmware)
# The Panda gravity model of the CAN board (boards/arm7/panda_gravity.hpp): hand-checkable cases, every preset.
dc_add_doctest(NAME boards_panda_gravity SOURCES test_panda_gravity.cpp LIBS dc_boards)
# ... and against MuJoCo's gravity torque in the simulation's Panda model: host only.
if(NOT CMAKE_CROSSCOMPILING)
  dc_add_doctest(NAME boards_panda_gravity_mujoco SOURCES test_panda_gravity_mujoco.cpp LIBS dc_boards mujoco::mujoco)
  target_compile_definitions(boards_panda_gravity_mujoco PRIVATE DC_MODELS_DIR="${PROJECT_SOURCE_DIR}/sim_host/models")
endif()
