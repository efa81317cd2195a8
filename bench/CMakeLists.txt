add_executable(realism_bench sim/realism_bench.cc)
ensemble_target_defaults(realism_bench)
target_link_libraries(realism_bench PRIVATE ensemble_sim_checks)

add_executable(render_bench sim/render_bench.cc)
ensemble_target_defaults(render_bench)
target_link_libraries(render_bench PRIVATE ensemble_simulators benchmark::benchmark)

add_executable(throughput_bench capture/throughput_bench.cc)
ensemble_target_defaults(throughput_bench)
target_link_libraries(throughput_bench PRIVATE ensemble_capture)

add_executable(calib_bench calib/calib_bench.cc)
ensemble_target_defaults(calib_bench)
target_link_libraries(calib_bench PRIVATE ensemble_calib ensemble_simulators)

add_executable(calib_coverage_bench calib/calib_coverage_bench.cc)
ensemble_target_defaults(calib_coverage_bench)
target_link_libraries(calib_coverage_bench PRIVATE ensemble_calib ensemble_sim_checks CLI11::CLI11)

add_executable(color_bench calib/color_bench.cc)
ensemble_target_defaults(color_bench)
target_link_libraries(color_bench PRIVATE ensemble_calib ensemble_simulators CLI11::CLI11)

add_executable(hull_bench reconstruct/hull_bench.cc)
ensemble_target_defaults(hull_bench)
target_link_libraries(hull_bench PRIVATE ensemble_reconstruct ensemble_simulators opencv_imgcodecs)

add_executable(silhouette_bench reconstruct/silhouette_bench.cc)
ensemble_target_defaults(silhouette_bench)
target_link_libraries(silhouette_bench PRIVATE ensemble_reconstruct ensemble_simulators)

add_executable(mesh_bench reconstruct/mesh_bench.cc)
ensemble_target_defaults(mesh_bench)
target_link_libraries(mesh_bench PRIVATE ensemble_reconstruct ensemble_simulators)

add_executable(search_bench edit/search_bench.cc)
ensemble_target_defaults(search_bench)
target_link_libraries(search_bench PRIVATE ensemble_edit ensemble_simulators)

add_executable(edit_bench edit/edit_bench.cc)
ensemble_target_defaults(edit_bench)
target_link_libraries(edit_bench PRIVATE ensemble_edit ensemble_simulators)

add_executable(face_area_bench gaze/face_area_bench.cc)
ensemble_target_defaults(face_area_bench)
target_link_libraries(face_area_bench PRIVATE ensemble_gaze ensemble_simulators)

add_executable(gaze_bench gaze/gaze_bench.cc)
ensemble_target_defaults(gaze_bench)
target_link_libraries(gaze_bench PRIVATE ensemble_gaze ensemble_simulators opencv_imgcodecs
                      opencv_imgproc)
