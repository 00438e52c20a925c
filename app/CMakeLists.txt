add_executable(dem main.cpp demo_command.cpp bench_command.cpp case_commands.cpp signals.cpp)
target_link_libraries(dem PRIVATE dem_cases CLI11::CLI11 tomlplusplus::tomlplusplus dem_warnings)
target_compile_definitions(dem PRIVATE DEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
