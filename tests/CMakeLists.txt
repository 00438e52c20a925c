find_package(GTest REQUIRED)
include(GoogleTest)
add_library(dem_test_support STATIC support.cpp)
target_link_libraries(dem_test_support PUBLIC dem_cases GTest::gtest)

function(dem_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE dem_test_support GTest::gtest_main dem_warnings)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

dem_test(test_contact_law)
dem_test(test_law_policy)
dem_test(test_collisions)
dem_test(test_rolling)
dem_test(test_rolling_resistance)
dem_test(test_shear_history)
dem_test(test_broad_phase)
dem_test(test_pair_lists)
dem_test(test_parallel)
dem_test(test_energy)
dem_test(test_bed)
dem_test(test_preparation)
dem_test(test_kernels)
dem_test(test_time_step)
dem_test(test_data_file)
dem_test(test_checkpoint)
dem_test(test_case_layer)
target_compile_definitions(test_case_layer PRIVATE DEM_BINARY="$<TARGET_FILE:dem>"
                                                   DEM_TEST_CASES="${CMAKE_CURRENT_SOURCE_DIR}/cases"
                                                   DEM_TEST_CACHE="${CMAKE_CURRENT_BINARY_DIR}/bed-cache")
add_dependencies(test_case_layer dem)
dem_test(test_case_files)
target_compile_definitions(test_case_files PRIVATE DEM_BINARY="$<TARGET_FILE:dem>"
                                                   DEM_TEST_CASES="${CMAKE_CURRENT_SOURCE_DIR}/cases"
                                                   DEM_TEST_CACHE="${CMAKE_CURRENT_BINARY_DIR}/bed-cache")
add_dependencies(test_case_files dem)
dem_test(test_labiouse)
dem_test(test_plate)
dem_test(test_body_forces)
dem_test(test_clump)
dem_test(test_calibration)
target_compile_definitions(test_calibration PRIVATE DEM_BINARY="$<TARGET_FILE:dem>"
                                                    DEM_TEST_CASES="${CMAKE_CURRENT_SOURCE_DIR}/cases"
                                                    DEM_TEST_CACHE="${CMAKE_CURRENT_BINARY_DIR}/bed-cache")
add_dependencies(test_calibration dem)
dem_test(test_work_units)
target_compile_definitions(test_work_units PRIVATE DEM_BINARY="$<TARGET_FILE:dem>"
                                                   DEM_TEST_CASES="${CMAKE_CURRENT_SOURCE_DIR}/cases"
                                                   DEM_TEST_CACHE="${CMAKE_CURRENT_BINARY_DIR}/bed-cache")
add_dependencies(test_work_units dem)
# mpirun dem ...: the same results from 1, 2 and 3 ranks as from one process (when MPI is built in)
if(MPI_CXX_FOUND AND MPIEXEC_EXECUTABLE)
  dem_test(test_mpi)
  target_compile_definitions(test_mpi PRIVATE DEM_BINARY="$<TARGET_FILE:dem>"
                                              DEM_MPIEXEC="${MPIEXEC_EXECUTABLE}"
                                              DEM_TEST_CASES="${CMAKE_CURRENT_SOURCE_DIR}/cases"
                                              DEM_TEST_CACHE="${CMAKE_CURRENT_BINARY_DIR}/bed-cache")
  add_dependencies(test_mpi dem)
endif()
