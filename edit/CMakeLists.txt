# The editor (the paper's Section 4): Action History Volumes and the interaction dictionary so far
# (see edit/README.md).
add_library(ensemble_edit ahv.cc interaction.cc placement.cc search.cc key_segment.cc)
ensemble_target_defaults(ensemble_edit)
target_link_libraries(ensemble_edit PUBLIC ensemble_core)
