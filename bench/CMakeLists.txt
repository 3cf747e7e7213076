# Tools for the validation and benchmark scripts (not part of the library).
add_executable(granpack-compare-dump compare_dump.cpp)
target_link_libraries(granpack-compare-dump PRIVATE granpack::core)
add_executable(granpack-compare-snapshots compare_snapshots.cpp)
target_link_libraries(granpack-compare-snapshots PRIVATE granpack::core)
add_executable(granpack-work-precision work_precision.cpp)
target_link_libraries(granpack-work-precision PRIVATE granpack::core)
add_executable(granpack-analysis-benchmark analysis_benchmark.cpp)
target_link_libraries(granpack-analysis-benchmark PRIVATE granpack::analysis)
