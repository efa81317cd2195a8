# The editor (the paper's Section 4), see edit/README.md.
add_library(ensemble_edit ahv.cc interaction.cc placement.cc search.cc key_segment.cc inter_key.cc
                          path.cc metrics.cc render.cc report.cc spec.cc editor.cc)
ensemble_target_defaults(ensemble_edit)
target_link_libraries(ensemble_edit PUBLIC ensemble_core PRIVATE Ceres::ceres opencv_imgcodecs)
