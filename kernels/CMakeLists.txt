add_library(dem_kernels STATIC pair_kernels.cpp)
target_include_directories(dem_kernels PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_kernels PUBLIC xsimd dem_arch PRIVATE dem_warnings)
# GCC 12 reports false 'uninitialized' warnings inside its own AVX-512 intrinsic headers.
target_compile_options(dem_kernels PRIVATE -Wno-uninitialized)
