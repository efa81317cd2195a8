ensemble_test(core_test
  SOURCES calibration_io_test.cc camera_model_test.cc geometry_test.cc image_test.cc
          parallel_test.cc status_test.cc studio_config_test.cc take_test.cc wire_test.cc
  LIBS ensemble_core opencv_calib3d)
