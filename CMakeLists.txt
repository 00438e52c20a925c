cmake_minimum_required(VERSION 3.20)
project(dem VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# SIMD width is chosen at BUILD time: DEM_NATIVE=ON compiles for the build machine (-march=native,
# AVX-512 on the target machines); OFF builds portable x86-64 code (SSE2 batches) that runs anywhere.
option(DEM_NATIVE "Optimise for the build machine (-march=native)" ON)
option(DEM_BUILD_TESTS "Build the GoogleTest suite" ON)
option(DEM_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(DEM_SANITIZE "Build with AddressSanitizer + UBSan" OFF)
option(DEM_TSAN "Build with ThreadSanitizer" OFF)
option(DEM_FUZZ "Build the libFuzzer targets (clang)" OFF)
option(DEM_MPI "Spread run/study/calibrate over MPI ranks when an MPI library is found" ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(xtl REQUIRED)       # Debian's xsimd 8 target links xtl: find it first
find_package(xsimd REQUIRED)
find_package(TBB REQUIRED)
find_package(CLI11 REQUIRED)
find_package(tomlplusplus REQUIRED)
if(DEM_MPI AND NOT DEM_FUZZ)
  set(MPI_CXX_SKIP_MPICXX ON)  # the C API only (no deprecated C++ bindings)
  find_package(MPI COMPONENTS CXX)  # optional: without it dem runs in one process
endif()

add_library(dem_warnings INTERFACE)
target_compile_options(dem_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wmissing-field-initializers
                                              -Wno-sign-conversion)
add_library(dem_arch INTERFACE)
# No floating-point contraction anywhere: GCC's default for C++ (-ffp-contract=fast) fuses a * b + c
# into one FMA wherever it likes, which makes results depend on inlining and on the target. Off,
# every build does the same operations in the same order: the native (AVX-512) and the portable
# (SSE2) builds end a run in the same state bitwise (docs/VALIDATION.md, CI compares them).
set(DEM_FP_CONTRACT off CACHE STRING "-ffp-contract= (off: bitwise across builds; fast: GCC's default, for measurements)")
target_compile_options(dem_arch INTERFACE -ffp-contract=${DEM_FP_CONTRACT})
if(DEM_NATIVE)
  target_compile_options(dem_arch INTERFACE -march=native)
endif()
if(DEM_SANITIZE)
  target_compile_options(dem_arch INTERFACE -fsanitize=address,undefined -fno-sanitize=vptr -fno-omit-frame-pointer
                                            -fno-sanitize-recover=undefined)
  target_link_options(dem_arch INTERFACE -fsanitize=address,undefined -fno-sanitize=vptr)
endif()

if(DEM_TSAN)
  target_compile_options(dem_arch INTERFACE -fsanitize=thread -fno-omit-frame-pointer)
  target_link_options(dem_arch INTERFACE -fsanitize=thread)
endif()
if(DEM_FUZZ)
  # everything instrumented for coverage; the fuzz targets link libFuzzer's main
  target_compile_options(dem_arch INTERFACE -fsanitize=fuzzer-no-link,address,undefined
                                            -fno-sanitize=vptr -fno-omit-frame-pointer)
  target_link_options(dem_arch INTERFACE -fsanitize=address,undefined -fno-sanitize=vptr)
endif()

add_subdirectory(kernels)
add_subdirectory(engine)
add_subdirectory(cases)
add_subdirectory(app)

if(DEM_FUZZ)
  add_subdirectory(fuzz)
endif()
if(DEM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DEM_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
