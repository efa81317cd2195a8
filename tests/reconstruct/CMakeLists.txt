# One line per suite. SERIAL: suites that render or carve whole studios run alone, so they never
# starve the capture suites' timing.
ensemble_test(silhouette_mask_test SOURCES silhouette_mask_test.cc LIBS ensemble_reconstruct)
ensemble_test(visual_hull_test SOURCES visual_hull_test.cc LIBS ensemble_reconstruct ensemble_simulators SERIAL)
ensemble_test(silhouette_test SOURCES silhouette_test.cc LIBS ensemble_reconstruct ensemble_simulators LABELS slow SERIAL)
ensemble_test(mesh_test SOURCES mesh_test.cc LIBS ensemble_reconstruct ensemble_simulators)
ensemble_test(texture_test SOURCES texture_test.cc LIBS ensemble_reconstruct ensemble_simulators)
ensemble_test(export_test SOURCES export_test.cc LIBS ensemble_reconstruct TinyGLTF::TinyGLTF draco::draco)
ensemble_test(dispatch_test SOURCES dispatch_test.cc LIBS ensemble_reconstruct)
ensemble_test(middlebury_test SOURCES middlebury_test.cc LIBS ensemble_reconstruct opencv_imgcodecs SERIAL)
target_compile_definitions(middlebury_test PRIVATE ENSEMBLE_SHARED_DATA_DIR="${ENSEMBLE_ROOT}/../shared/data")
ensemble_test(pipeline_test SOURCES pipeline_test.cc LIBS ensemble_reconstruct ensemble_simulators opencv_imgcodecs LABELS slow SERIAL ONE_PROCESS)
