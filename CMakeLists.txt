cmake_minimum_required(VERSION 3.20)
project(granpack VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(GRANPACK_NATIVE "Optimize for the build machine's processor (-march=native)" ON)
option(GRANPACK_BUILD_TESTS "Build the GoogleTest suites" ON)
option(GRANPACK_WERROR "Treat compiler warnings as errors (CI builds with it)" OFF)
option(GRANPACK_SIMD "Vector pair kernel where the target has AVX-512 (off: the scalar kernel only)" ON)
option(GRANPACK_FUZZ "Build the libFuzzer targets of tests/fuzz (clang; scripts/fuzz.sh)" OFF)

# -O3 for Release; no -ffast-math: results must be bit-reproducible across thread counts.
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")
add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(GRANPACK_WERROR)
  add_compile_options(-Werror)
endif()
if(GRANPACK_NATIVE)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native GRANPACK_HAS_MARCH_NATIVE)
  if(GRANPACK_HAS_MARCH_NATIVE)
    # -ffp-contract=off keeps FMA contraction from changing results between builds.
    add_compile_options(-march=native -ffp-contract=off)
  endif()
endif()

if(NOT GRANPACK_SIMD)
  add_compile_definitions(GRANPACK_NO_SIMD)
endif()

if(GRANPACK_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "GRANPACK_FUZZ needs clang (CXX=clang++): libFuzzer is part of it")
  endif()
  # Every library with the fuzzer's coverage and the sanitizers. No vptr check: oneTBB's
  # flow graph destroys its tasks through a base the check cannot see (scripts/sanitize.sh).
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize=vptr
                      -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(TBB REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
set(HDF5_PREFER_PARALLEL OFF)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(MPI REQUIRED COMPONENTS CXX)
find_package(PkgConfig REQUIRED)
pkg_check_modules(GSL REQUIRED IMPORTED_TARGET gsl)
find_path(RANDOM123_INCLUDE_DIR Random123/philox.h REQUIRED)
find_path(CLI11_INCLUDE_DIR CLI/CLI.hpp REQUIRED)

# The source revision recorded in every output (summary.json, HDF5 files, --version).
find_package(Git QUIET)
set(GRANPACK_SOURCE_REVISION "unknown")
if(GIT_FOUND AND EXISTS "${PROJECT_SOURCE_DIR}/.git")
  execute_process(COMMAND ${GIT_EXECUTABLE} describe --always --dirty --abbrev=12
                  WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} OUTPUT_VARIABLE GRANPACK_SOURCE_REVISION
                  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(NOT GRANPACK_SOURCE_REVISION)
    set(GRANPACK_SOURCE_REVISION "unknown")
  endif()
endif()
configure_file(cmake/version.hpp.in ${PROJECT_BINARY_DIR}/generated/granpack/version.hpp @ONLY)

include(GNUInstallDirs)
add_subdirectory(core)
add_subdirectory(protocols)
add_subdirectory(analysis)
add_subdirectory(apps)
add_subdirectory(bench)

# `cmake --install build --prefix P` installs the executable, the libraries and their
# headers, and a package config: find_package(granpack) in another project gives
# granpack::core, granpack::analysis and granpack::protocols (tests/package/consumer).
install(TARGETS granpack RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS granpack_core granpack_analysis granpack_protocols EXPORT granpackTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
foreach(dir core analysis protocols)
  install(DIRECTORY ${dir}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/granpack/${dir} FILES_MATCHING PATTERN "*.hpp")
endforeach()
install(FILES ${PROJECT_BINARY_DIR}/generated/granpack/version.hpp
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/granpack/granpack)
set(GRANPACK_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/granpack)
install(EXPORT granpackTargets NAMESPACE granpack:: DESTINATION ${GRANPACK_CMAKE_DIR})
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/granpackConfig.cmake.in ${PROJECT_BINARY_DIR}/granpackConfig.cmake
                              INSTALL_DESTINATION ${GRANPACK_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/granpackConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/granpackConfig.cmake ${PROJECT_BINARY_DIR}/granpackConfigVersion.cmake
        DESTINATION ${GRANPACK_CMAKE_DIR})

if(GRANPACK_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

if(GRANPACK_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
