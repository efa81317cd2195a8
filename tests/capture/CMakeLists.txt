find_package(PkgConfig REQUIRED)
pkg_check_modules(ARAVIS REQUIRED IMPORTED_TARGET aravis-0.8)

# Aravis' fake GigE Vision cameras, for the tests that run the Aravis backend.
add_library(ensemble_fake_gige STATIC fake_gige.cc)
ensemble_target_defaults(ensemble_fake_gige)
target_link_libraries(ensemble_fake_gige PUBLIC PkgConfig::ARAVIS)
add_executable(fake_gige_studio fake_gige_studio.cc)
ensemble_target_defaults(fake_gige_studio)
target_link_libraries(fake_gige_studio PRIVATE ensemble_fake_gige)
target_compile_definitions(ensemble_fake_gige
                           PRIVATE ENSEMBLE_FAKE_GIGE_STUDIO="$<TARGET_FILE:fake_gige_studio>")

ensemble_test(capture_test SOURCES camera_conformance_test.cc fake_v4l2.cc pipeline_test.cc
              LIBS ensemble_capture ensemble_simulators ensemble_fake_gige)
add_dependencies(capture_test fake_gige_studio)

# Runs fake GigE Vision studios for half a minute each: one at a time (a capture host runs one
# studio), and kept out of the sanitizer pass.
ensemble_test(aravis_studio_test SOURCES aravis_studio_test.cc
              LIBS ensemble_capture ensemble_fake_gige LABELS slow SERIAL)
add_dependencies(aravis_studio_test fake_gige_studio)
