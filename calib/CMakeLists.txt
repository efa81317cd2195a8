# One library; each .cc here is one part of the calibration (see calib/README.md).
file(GLOB ENSEMBLE_CALIB_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(ensemble_calib ${ENSEMBLE_CALIB_SOURCES})
ensemble_target_defaults(ensemble_calib)
target_link_libraries(ensemble_calib PUBLIC ensemble_core opencv_core
                      PRIVATE opencv_imgproc opencv_imgcodecs opencv_calib3d opencv_aruco opencv_mcc
                              Ceres::ceres)
