add_library(dem_engine STATIC
            simulation.cpp simulation_integrate.cpp simulation_lists.cpp simulation_forces.cpp
            simulation_guards.cpp simulation_state.cpp simulation_diagnostics.cpp
            cell_grid.cpp sand_pairs.cpp walls.cpp large_bodies.cpp contact_table.cpp
            lammps_data.cpp checkpoint.cpp files.cpp clump_inertia.cpp)
target_include_directories(dem_engine PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_engine PUBLIC dem_kernels TBB::tbb Eigen3::Eigen dem_arch PRIVATE dem_warnings)
# GCC 12: false 'uninitialized' warnings from its AVX-512 intrinsic headers (see kernels/).
set_source_files_properties(sand_pairs.cpp clump_inertia.cpp PROPERTIES COMPILE_OPTIONS "-Wno-uninitialized;$<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>")
