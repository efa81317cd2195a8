ensemble_test(capture_test SOURCES camera_conformance_test.cc pipeline_test.cc
              LIBS ensemble_capture ensemble_simulators)
