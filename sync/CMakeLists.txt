add_library(ensemble_sync
  assembler.cc
  clock_model.cc
  frame_id.cc
  trigger_box.cc
  trigger_index.cc
)
ensemble_target_defaults(ensemble_sync)
target_link_libraries(ensemble_sync PUBLIC ensemble_core)
