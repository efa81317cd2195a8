# One line per suite; the calibration suites share the simulated studio's board takes.
ensemble_test(formats_test SOURCES formats_test.cc LIBS ensemble_calib)
target_compile_definitions(formats_test PRIVATE ENSEMBLE_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
ensemble_test(report_test SOURCES report_test.cc LIBS ensemble_calib)
ensemble_test(calibrate_test SOURCES calibrate_test.cc LIBS ensemble_calib ensemble_sim_checks opencv_imgcodecs LABELS slow SERIAL)
ensemble_test(color_test SOURCES color_test.cc LIBS ensemble_calib ensemble_simulators LABELS slow)
