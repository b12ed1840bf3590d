# Host training tools (libtorch): flow-matching chunk policy and world models, trained on
# demonstration files and exported to the core's model format (docs/learning.md).
# libtorch's headers are included as SYSTEM: its warnings are not ours.
foreach(_t torch torch_cpu c10)
  if(TARGET ${_t})
    get_target_property(_inc ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(_inc)
      set_property(TARGET ${_t} APPEND PROPERTY INTERFACE_SYSTEM_INCLUDE_DIRECTORIES ${_inc})
    endif()
  endif()
endforeach()

add_library(dc_train STATIC
  train_cli.cpp
  loss_curve.cpp
  policy_train.cpp
  wm_nets.cpp
  world_model_train.cpp
)
target_link_libraries(dc_train PUBLIC dc_sim ${TORCH_LIBRARIES} CLI11::CLI11 nlohmann_json::nlohmann_json)
