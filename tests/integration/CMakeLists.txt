# SERIAL: its capture tests keep a 25 Hz frame clock, and beside its own demo test (or any
# other that loads both cores) they missed it (assembly latency p50 0.6-0.8 s, sets incomplete).
ensemble_test(cli_test SOURCES cli_test.cc LIBS ensemble_core SERIAL)
add_dependencies(cli_test ensemble)
target_compile_definitions(cli_test PRIVATE ENSEMBLE_BIN="$<TARGET_FILE:ensemble>")
ensemble_test(gaze_cli_test SOURCES gaze_cli_test.cc LIBS ensemble_core LABELS slow ONE_PROCESS)
add_dependencies(gaze_cli_test ensemble)
target_compile_definitions(gaze_cli_test PRIVATE ENSEMBLE_BIN="$<TARGET_FILE:ensemble>")
ensemble_test(gaze_worker_test SOURCES gaze_worker_test.cc LIBS ensemble_core ensemble_reconstruct LABELS slow ONE_PROCESS)
add_dependencies(gaze_worker_test ensemble)
target_compile_definitions(gaze_worker_test PRIVATE ENSEMBLE_BIN="$<TARGET_FILE:ensemble>")
