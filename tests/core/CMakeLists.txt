set(DC_TEST_SUPPORT ${PROJECT_SOURCE_DIR}/tests/support)

dc_add_doctest(NAME core_model_format SOURCES test_model_format.cpp LIBS dc_core)
dc_add_doctest(NAME core_kernels SOURCES test_kernels.cpp LIBS dc_core)
dc_add_doctest(NAME core_latent_matcher SOURCES test_latent_matcher.cpp LIBS dc_core)
dc_add_doctest(NAME core_execution_cycle SOURCES test_execution_cycle.cpp LIBS dc_core)
dc_add_doctest(NAME core_rollout_incremental SOURCES test_rollout_incremental.cpp LIBS dc_core)
dc_add_doctest(NAME core_golden SOURCES test_golden.cpp LIBS dc_core)
dc_add_doctest(NAME core_quant SOURCES test_quant.cpp LIBS dc_core)
dc_add_doctest(NAME core_quant_rssm SOURCES test_quant_rssm.cpp LIBS dc_core)
dc_add_doctest(NAME core_latest_mailbox SOURCES test_latest_mailbox.cpp LIBS dc_core)
foreach(t core_model_format core_kernels core_latent_matcher core_execution_cycle
          core_rollout_incremental core_golden core_quant core_quant_rssm)
  target_include_directories(${t} PRIVATE ${DC_TEST_SUPPORT})
endforeach()

# The counting allocator replaces malloc itself, which the sanitizers' runtimes also
# do: the zero-allocation proof runs on every target except host-asan.
if(NOT DC_SANITIZE)
  dc_add_doctest(NAME core_alloc_free
    SOURCES test_alloc.cpp ${DC_TEST_SUPPORT}/counting_allocator.cpp
    LIBS dc_core TIMEOUT 600)
  target_include_directories(core_alloc_free PRIVATE ${DC_TEST_SUPPORT})
endif()

# The mailbox's two-thread test runs where there are threads (Linux targets).
if(CMAKE_SYSTEM_NAME STREQUAL "Linux")
  find_package(Threads REQUIRED)
  target_link_libraries(core_latest_mailbox PRIVATE Threads::Threads)
endif()

# The safety filter at the boards' limits (boards/arm7, boards/so101: header constants only).
dc_add_doctest(NAME core_safety_filter SOURCES test_safety_filter.cpp LIBS dc_core dc_boards TIMEOUT 600)
