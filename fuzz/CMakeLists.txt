# libFuzzer targets (clang only): configure with -DCMAKE_CXX_COMPILER=clang++ -DDEM_FUZZ=ON.
# scripts/fuzz.sh builds them and runs each for a bounded time on its corpus.
foreach(target fuzz_case_file fuzz_checkpoint)
  add_executable(${target} ${target}.cpp)
  target_link_libraries(${target} PRIVATE dem_cases)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
