# Gaze of freely moving actors (the paper's Section 3); see reconstruct/gaze/README.md.
file(GLOB ENSEMBLE_GAZE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(ensemble_gaze ${ENSEMBLE_GAZE_SOURCES})
ensemble_target_defaults(ensemble_gaze)
target_link_libraries(ensemble_gaze PUBLIC ensemble_core opencv_core
                      PRIVATE opencv_imgproc opencv_objdetect opencv_video Threads::Threads)
# Haar/LBP cascades come from Debian's opencv-data (nothing is downloaded).
target_compile_definitions(ensemble_gaze PRIVATE
                           ENSEMBLE_OPENCV_CASCADE_DIR="/usr/share/opencv4")
