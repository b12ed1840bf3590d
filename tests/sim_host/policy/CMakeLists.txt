# The flow-matching policy: its float inference always; its trainer when libtorch is built.
dc_add_doctest(NAME sim_flow_policy SOURCES test_flow_policy.cpp LIBS dc_sim)
target_include_directories(sim_flow_policy PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
if(DC_WITH_TORCH AND Torch_FOUND)
  dc_add_doctest(NAME train_policy SOURCES test_policy_train.cpp LIBS dc_train TIMEOUT 300)
  dc_add_doctest(NAME train_policy_early SOURCES test_policy_early.cpp LIBS dc_train TIMEOUT 300)
endif()
# The baselines' rules (RTC, BID, adaptive chunking) and the flow network's analytic VJP.
dc_add_doctest(NAME sim_baselines SOURCES test_baselines.cpp LIBS dc_sim)
target_include_directories(sim_baselines PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
dc_add_doctest(NAME sim_baseline_source SOURCES test_baseline_source.cpp LIBS dc_sim)
target_include_directories(sim_baseline_source PRIVATE ${PROJECT_SOURCE_DIR}/tests/support)
