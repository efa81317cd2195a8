ensemble_test(cli_test SOURCES cli_test.cc LIBS ensemble_core)
add_dependencies(cli_test ensemble)
target_compile_definitions(cli_test PRIVATE ENSEMBLE_BIN="$<TARGET_FILE:ensemble>")
