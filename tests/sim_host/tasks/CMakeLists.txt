# Simulated tasks: scenes, boards, perturbations and the scripted experts.
dc_add_doctest(NAME sim_panda_task SOURCES test_panda_insert_perturbed.cpp LIBS dc_sim)
dc_add_doctest(NAME sim_so101_catch_rolling SOURCES test_so101_catch_rolling.cpp LIBS dc_sim)
dc_add_doctest(NAME sim_so101_usb_insert SOURCES test_so101_usb_insert.cpp LIBS dc_sim)
foreach(t sim_panda_task sim_so101_catch_rolling sim_so101_usb_insert)
  target_include_directories(${t} PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
endforeach()
