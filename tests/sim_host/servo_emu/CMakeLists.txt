# STS3215 bus emulator: conformance from the protocol description (no OS), the real
# driver over the emulator's pty, and the SO-101 firmware closed loop over the pty.
dc_add_doctest(NAME sim_servo_emu_conformance SOURCES test_servo_emulator.cpp LIBS dc_servo_emu)
