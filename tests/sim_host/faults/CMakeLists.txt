# The fault study (docs/faults.md): the limit checker, the injectors, one cell end to end.
dc_add_doctest(NAME sim_faults SOURCES test_faults.cpp LIBS dc_faults TIMEOUT 300)
set_tests_properties(sim_faults PROPERTIES LABELS "faults")
# The quick study (every cell, 3 episodes): 0 limit violations and 0 missed ticks outside the
# known findings. Release builds only: under the sanitizers it would take far too long.
if(NOT DC_SANITIZE)
  dc_add_doctest(NAME sim_faults_quick SOURCES test_faults_quick.cpp LIBS dc_faults TIMEOUT 600)
  set_tests_properties(sim_faults_quick PROPERTIES LABELS "faults")
endif()
