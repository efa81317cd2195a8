add_subdirectory(core)
add_subdirectory(integration)
add_subdirectory(simulators)
