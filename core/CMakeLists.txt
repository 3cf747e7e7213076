add_library(granpack_core
  particles.cpp neighbor.cpp step_graph.cpp simulation.cpp lammps_data.cpp
  h5io.cpp snapshot.cpp fsync.cpp checkpoint.cpp domain.cpp)
add_library(granpack::core ALIAS granpack_core)
target_include_directories(granpack_core PUBLIC ${PROJECT_SOURCE_DIR} ${RANDOM123_INCLUDE_DIR}
                           ${PROJECT_BINARY_DIR}/generated)
target_include_directories(granpack_core SYSTEM PUBLIC ${HDF5_INCLUDE_DIRS})
find_package(ZLIB REQUIRED)
target_link_libraries(granpack_core PUBLIC TBB::tbb ${HDF5_C_LIBRARIES} ZLIB::ZLIB nlohmann_json::nlohmann_json MPI::MPI_CXX)
target_compile_definitions(granpack_core PUBLIC ${HDF5_DEFINITIONS})
