# Post-training quantization of the shipped JEPA world models: file, determinism and the
# float-vs-int8 agreement on held-out demonstrations (tests/data, 5 + 3 episodes).
dc_add_doctest(NAME sim_quantize SOURCES test_quantize.cpp LIBS dc_sim)
target_compile_definitions(sim_quantize PRIVATE DC_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
