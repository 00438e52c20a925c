add_library(dem_kernels STATIC pair_kernels.cpp wall_kernels.cpp body_kernels.cpp)
target_include_directories(dem_kernels PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_kernels PUBLIC xsimd dem_arch PRIVATE dem_warnings)
# GCC 12 reports false 'uninitialized' warnings inside its own AVX-512 intrinsic headers
# (_mm512_undefined_* placeholders); only the files that use intrinsics are exempted.
set_source_files_properties(pair_kernels.cpp wall_kernels.cpp PROPERTIES COMPILE_OPTIONS "-Wno-uninitialized;$<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>")
# Under the sanitizers the kernels (a few dozen instantiations of the batched law, one per law
# policy, terms and ledger) take GCC over 10 minutes at -O2 with ASan; at -O1 under 5 (clang's
# fuzz build 3.5 minutes at -O1).
if(DEM_SANITIZE OR DEM_FUZZ)
  set_property(SOURCE pair_kernels.cpp wall_kernels.cpp APPEND PROPERTY COMPILE_OPTIONS -O1)
endif()
