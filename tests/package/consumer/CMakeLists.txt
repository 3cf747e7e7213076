# A project of its own that uses an installed granpack through find_package: the test of
# the package (tests/package/consumer_test.sh).
cmake_minimum_required(VERSION 3.20)
project(granpack_consumer LANGUAGES C CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(granpack 0.1 REQUIRED)
add_executable(two_spheres two_spheres.cpp)
target_link_libraries(two_spheres PRIVATE granpack::core)
