add_library(dem_kernels STATIC pair_kernels.cpp pair_kernels_other_laws.cpp wall_kernels.cpp body_kernels.cpp)
target_include_directories(dem_kernels PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_kernels PUBLIC xsimd dem_arch PRIVATE dem_warnings)
# GCC 12 reports false 'uninitialized' warnings inside its own AVX-512 intrinsic headers
# (_mm512_undefined_* placeholders); only the files that use intrinsics are exempted.
set_source_files_properties(pair_kernels.cpp pair_kernels_other_laws.cpp wall_kernels.cpp PROPERTIES COMPILE_OPTIONS "-Wno-uninitialized;$<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>")
# The batched pair kernels: 32 instantiations of the law (law policy, terms, ledger, loader, and
# for the spec's and LAMMPS's laws a broadcast and a gathered parameter variant), split over two
# files so that a parallel build compiles them side by side. Under the sanitizers the kernels
# are compiled at -O1, and the two pair-kernel files without ASan's use-after-scope checks, which
# made them ~9x slower to run and ~6x slower to compile (heap, global and stack-buffer overflows
# are still caught): docs/PERFORMANCE.md, "The pair kernels' build".
if(DEM_SANITIZE OR DEM_FUZZ)
  set_property(SOURCE pair_kernels.cpp pair_kernels_other_laws.cpp wall_kernels.cpp APPEND PROPERTY
               COMPILE_OPTIONS -O1)
  set_property(SOURCE pair_kernels.cpp pair_kernels_other_laws.cpp APPEND PROPERTY
               COMPILE_OPTIONS -fno-sanitize-address-use-after-scope)
endif()
