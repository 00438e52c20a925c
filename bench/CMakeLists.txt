add_executable(bench_engine bench_engine.cpp)
target_link_libraries(bench_engine PRIVATE dem_cases benchmark::benchmark dem_warnings)

# The pair kernels alone, outside the engine (ns per pair on a fixed random set): built with the
# tree's own flags (bench/kernel_probe.cpp says how to build it with the sanitizers).
add_executable(kernel_probe kernel_probe.cpp)
target_link_libraries(kernel_probe PRIVATE dem_kernels dem_warnings)
