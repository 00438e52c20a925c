file(READ ${CMAKE_CURRENT_SOURCE_DIR}/plot/plot_results.py PLOT_SCRIPT)
configure_file(plot/plot_script.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/plot_script.hpp @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS plot/plot_results.py)

# The engine's fingerprint (a hash of engine/ and kernels/), remade whenever one of them changes:
# stored impacts computed by another engine are not reused.
file(GLOB DEM_ENGINE_SOURCES ${PROJECT_SOURCE_DIR}/engine/*.cpp ${PROJECT_SOURCE_DIR}/engine/*.hpp
                             ${PROJECT_SOURCE_DIR}/kernels/*.cpp ${PROJECT_SOURCE_DIR}/kernels/*.hpp)
set(DEM_FINGERPRINT ${CMAKE_CURRENT_BINARY_DIR}/generated/engine_fingerprint.hpp)
add_custom_command(
  OUTPUT ${DEM_FINGERPRINT}
  COMMAND ${CMAKE_COMMAND} -DOUT=${DEM_FINGERPRINT} -DROOT=${PROJECT_SOURCE_DIR}
          -P ${PROJECT_SOURCE_DIR}/cmake/engine_fingerprint.cmake
  DEPENDS ${DEM_ENGINE_SOURCES} ${PROJECT_SOURCE_DIR}/cmake/engine_fingerprint.cmake
  COMMENT "engine fingerprint"
  VERBATIM)
add_custom_target(dem_engine_fingerprint DEPENDS ${DEM_FINGERPRINT})

add_library(dem_cases STATIC lib/bed.cpp lib/bench_bed.cpp lib/toml_reader.cpp lib/case_file.cpp
                             lib/prepare.cpp lib/impact.cpp lib/vtk_output.cpp lib/series.cpp
                             lib/labiouse.cpp lib/study.cpp lib/plate.cpp lib/calibrate.cpp
                             lib/work_units.cpp)
target_include_directories(dem_cases PUBLIC ${PROJECT_SOURCE_DIR}
                                     PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_compile_definitions(dem_cases PRIVATE DEM_VERSION_STRING="${PROJECT_VERSION}")
# dem calibrate's optimisers: NLopt (Debian: libnlopt-dev, and libnlopt-cxx-dev for nlopt.hpp)
find_package(NLopt CONFIG REQUIRED)
if(TARGET NLopt::nlopt)
  set(DEM_NLOPT NLopt::nlopt)
else()
  set(DEM_NLOPT NLopt::nlopt_cxx)
endif()
target_link_libraries(dem_cases PUBLIC dem_engine tomlplusplus::tomlplusplus PRIVATE ${DEM_NLOPT} dem_warnings)
add_dependencies(dem_cases dem_engine_fingerprint)
