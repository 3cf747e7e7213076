add_executable(granpack granpack.cpp)
target_include_directories(granpack PRIVATE ${CLI11_INCLUDE_DIR})
target_link_libraries(granpack PRIVATE granpack::protocols granpack::analysis)
