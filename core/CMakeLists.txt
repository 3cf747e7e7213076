add_library(granpack_core
  node_mailbox.cpp particles.cpp neighbor.cpp step_graph.cpp simulation.cpp lammps_data.cpp thread_team.cpp observables.cpp scene_kernels.cpp state_gather.cpp run_share.cpp
  h5io.cpp snapshot.cpp fsync.cpp checkpoint.cpp domain.cpp)
add_library(granpack::core ALIAS granpack_core)
set_target_properties(granpack_core PROPERTIES EXPORT_NAME core)
target_include_directories(granpack_core PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
                           $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/generated>
                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/granpack> ${RANDOM123_INCLUDE_DIR})
target_include_directories(granpack_core SYSTEM PUBLIC ${HDF5_INCLUDE_DIRS})
find_package(ZLIB REQUIRED)
target_link_libraries(granpack_core PUBLIC TBB::tbb ${HDF5_C_LIBRARIES} ZLIB::ZLIB nlohmann_json::nlohmann_json MPI::MPI_CXX)
target_compile_definitions(granpack_core PUBLIC ${HDF5_DEFINITIONS})
