# libFuzzer targets (clang only; scripts/fuzz.sh configures build-fuzz/ with them and runs
# each on its corpus in tests/fuzz/corpus/). Every library is built with the fuzzer's
# coverage and AddressSanitizer + UndefinedBehaviorSanitizer (top-level CMakeLists).
foreach(target fuzz_campaign fuzz_sweep fuzz_lammps_data fuzz_stored_state)
  add_executable(${target} ${target}.cpp)
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${target} PRIVATE granpack::protocols granpack::analysis)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()
