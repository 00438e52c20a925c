add_library(dem_cases STATIC lib/bed.cpp lib/bench_bed.cpp)
target_include_directories(dem_cases PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_cases PUBLIC dem_engine PRIVATE dem_warnings)
