# Firmware pieces that run on every target: the tick <-> policy hand-off.
dc_add_doctest(NAME firmware_policy_service SOURCES test_policy_service.cpp LIBS dc_core dc_firmware)
target_include_directories(firmware_policy_service PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
# The joint interpolator between the task ticks and the motors' MIT stream (header-only).
dc_add_doctest(NAME firmware_joint_interpolator SOURCES test_joint_interpolator.cpp LIBS dc_firmware)
# The control loop with the safety filter between the source and the board.
dc_add_doctest(NAME firmware_control_loop_safety SOURCES test_control_loop_safety.cpp LIBS dc_firmware)
# The supervisor state machine: every transition and cause, priorities, a property test,
# and the control loop with it (header-only).
dc_add_doctest(NAME firmware_supervisor SOURCES test_supervisor.cpp LIBS dc_firmware)
