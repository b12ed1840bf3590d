# Host-only tests of the simulation back end.
add_subdirectory(servo)
add_subdirectory(models)
add_subdirectory(panda)
add_subdirectory(sim)
add_subdirectory(tasks)
# Training tools: only where `dreamchunk train` is built (sim_host/CMakeLists.txt).
if(DC_WITH_TORCH)
  find_package(Torch QUIET)
  if(Torch_FOUND)
    add_subdirectory(train)
  endif()
endif()
