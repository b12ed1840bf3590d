# World-model training (libtorch): torch/core equivalence of exported files, determinism,
# and a loss-falls check on a synthetic plant. libtorch's headers need exceptions and
# RTTI, so this test is built like the host tools (not with dc_test_options, whose
# -fno-exceptions -fno-rtti would also have to match doctest's main): its own copy of the
# doctest main, the same command line.
add_executable(train_world_models test_world_models.cpp ${PROJECT_SOURCE_DIR}/tests/support/doctest_main.cpp)
target_link_libraries(train_world_models PRIVATE dc_third_party dc_train)
add_test(NAME train_world_models COMMAND train_world_models)
set_tests_properties(train_world_models PROPERTIES TIMEOUT 300)
