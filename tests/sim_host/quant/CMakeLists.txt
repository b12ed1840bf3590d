# Post-training quantization of the shipped JEPA world models: file, determinism and the
# float-vs-int8 agreement on held-out demonstrations (tests/data, 5 + 3 episodes).
dc_add_doctest(NAME sim_quantize SOURCES test_quantize.cpp LIBS dc_sim)
target_compile_definitions(sim_quantize PRIVATE DC_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data")
# The sanitizer build (Debug, unoptimised Eigen) runs the LeWM int8 case only: each case
# costs about a minute there against seconds in Release.
if(DC_SANITIZE)
  target_compile_definitions(sim_quantize PRIVATE DC_QUANTIZE_TEST_ONE_CASE=1)
endif()
# GPTQ weight rounding (quant/gptq.cpp) against nearest rounding, on synthetic layers.
dc_add_doctest(NAME sim_gptq SOURCES test_gptq.cpp LIBS dc_sim)
