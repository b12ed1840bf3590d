# Firmware pieces for Linux boards only (POSIX clocks and scheduling): the real-time runner.
dc_add_doctest(NAME firmware_rt_runner SOURCES test_rt_runner.cpp LIBS dc_firmware)
