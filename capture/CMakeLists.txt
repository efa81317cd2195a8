find_package(PkgConfig REQUIRED)
pkg_check_modules(ARAVIS REQUIRED IMPORTED_TARGET aravis-0.8)
pkg_check_modules(LIBV4L2 REQUIRED IMPORTED_TARGET libv4l2)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)

add_library(ensemble_capture
  aravis_camera.cc
  camera.cc
  health.cc
  pipeline.cc
  usb_devices.cc
  v4l2_camera.cc
)
ensemble_target_defaults(ensemble_capture)
target_link_libraries(ensemble_capture PUBLIC ensemble_core ensemble_sync PRIVATE PkgConfig::ARAVIS PkgConfig::LIBV4L2
                                                                       PkgConfig::LIBUSB)
