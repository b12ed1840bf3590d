cmake_minimum_required(VERSION 3.25)
project(dreamchunk VERSION 0.1.0 LANGUAGES C CXX ASM)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(DC_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(DC_BUILD_BENCH "Build the Google Benchmark host benchmarks" ON)
option(DC_WITH_TORCH "Build the libtorch training tools (dreamchunk train) when libtorch is found" ON)
option(DC_FUZZ "Build the libFuzzer targets in fuzz/ (clang; the fuzz preset)" OFF)

# DC_BARE_METAL is set by toolchains/arm-none-eabi-cortex-m7.cmake.
if(DC_SANITIZE)
  # vptr checks need RTTI on both sides of a virtual call; the core and the tests are
  # built without RTTI and the host tools with it, by design, so that check is off.
  add_compile_options(-fsanitize=address,undefined -fno-sanitize=vptr -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

add_compile_options(-Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)

include(cmake/DcTargets.cmake)
if(NOT CMAKE_CROSSCOMPILING)
  include(cmake/DcMujoco.cmake)
  # libtorch (training tools and their tests): optional, never linked by the core.
  if(DC_WITH_TORCH)
    find_package(Torch QUIET)
    if(NOT Torch_FOUND)
      message(STATUS "libtorch not found: `dreamchunk train` is not built (apt-get install libtorch-dev)")
    endif()
  endif()
endif()

enable_testing()
add_subdirectory(core)
add_subdirectory(hal)
add_subdirectory(boards)
add_subdirectory(firmware)
add_subdirectory(tests)
if(NOT CMAKE_CROSSCOMPILING)
  add_subdirectory(sim_host)
endif()
if(DC_FUZZ)
  add_subdirectory(fuzz)
endif()
