# Feetech STS codec, parser and bus driver: every preset (no OS needed).
dc_add_doctest(NAME hal_feetech_protocol SOURCES test_feetech_protocol.cpp LIBS dc_hal)
dc_add_doctest(NAME hal_feetech_bus SOURCES test_feetech_bus.cpp LIBS dc_hal)
