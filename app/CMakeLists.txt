add_executable(dem main.cpp demo_command.cpp bench_command.cpp case_commands.cpp signals.cpp
                   mpi_runtime.cpp)
target_link_libraries(dem PRIVATE dem_cases CLI11::CLI11 tomlplusplus::tomlplusplus dem_warnings)
target_compile_definitions(dem PRIVATE DEM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# Open MPI (Debian: libopenmpi-dev openmpi-bin) when found: `mpirun -np N dem study ...`
if(MPI_CXX_FOUND)
  target_link_libraries(dem PRIVATE MPI::MPI_CXX)
  target_compile_definitions(dem PRIVATE DEM_HAVE_MPI=1)
else()
  target_compile_definitions(dem PRIVATE DEM_HAVE_MPI=0)
endif()
