find_package(PkgConfig REQUIRED)
pkg_check_modules(ARAVIS REQUIRED IMPORTED_TARGET aravis-0.8)

# Aravis' fake GigE Vision cameras, for the tests that run the Aravis backend.
add_library(ensemble_fake_gige STATIC fake_gige.cc)
ensemble_target_defaults(ensemble_fake_gige)
target_link_libraries(ensemble_fake_gige PUBLIC PkgConfig::ARAVIS)

ensemble_test(capture_test SOURCES camera_conformance_test.cc pipeline_test.cc
              LIBS ensemble_capture ensemble_simulators ensemble_fake_gige)
