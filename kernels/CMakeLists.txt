add_library(dem_kernels STATIC pair_kernels.cpp pair_kernels_other_laws.cpp wall_kernels.cpp body_kernels.cpp)
target_include_directories(dem_kernels PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(dem_kernels PUBLIC xsimd dem_arch PRIVATE dem_warnings)
# GCC 12 reports false 'uninitialized' warnings inside its own AVX-512 intrinsic headers
# (_mm512_undefined_* placeholders); only the files that use intrinsics are exempted.
set_source_files_properties(pair_kernels.cpp pair_kernels_other_laws.cpp wall_kernels.cpp PROPERTIES COMPILE_OPTIONS "-Wno-uninitialized;$<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>")
# The batched pair kernels are 32 instantiations of the law (one per law policy, terms, ledger
# and loader), split over two files so that a parallel build compiles them side by side: under
# ASan + UBSan at -O1 (with use-after-scope), GCC 12 takes 193 s and 137 s for the two
# (2026-12-22, AMD EPYC in a slow phase), where one file of the same 32 took 564 s and the former
# file of 48 about 15 minutes.
# Under the sanitizers they are compiled at -O1 (at -O2 the two take 519 s / 367 s and run 12 %
# faster), and without ASan's use-after-scope checks: at -O1 the batches live on the stack, and
# poisoning each one's shadow as its scope opens and closes made the packed kernel 54x slower than
# release (696 against 12.8 ns per pair under ASan + UBSan; 79.7 without) and its file 6x slower
# to compile (193 s; 30 s without: docs/PERFORMANCE.md, "The pair kernels' build"). Heap, global
# and stack-buffer overflows are still caught there.
if(DEM_SANITIZE OR DEM_FUZZ)
  set_property(SOURCE pair_kernels.cpp pair_kernels_other_laws.cpp wall_kernels.cpp APPEND PROPERTY
               COMPILE_OPTIONS -O1 -fno-sanitize-address-use-after-scope)
endif()
