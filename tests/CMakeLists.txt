# One GoogleTest executable per source folder; tests mirror the sources.
set(GRANPACK_TEST_DATA ${CMAKE_CURRENT_SOURCE_DIR}/data)
set(GRANPACK_EXE $<TARGET_FILE:granpack>)

function(granpack_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE
    GRANPACK_TEST_DATA="${GRANPACK_TEST_DATA}"
    GRANPACK_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    GRANPACK_EXE="$<TARGET_FILE:granpack>")
  add_dependencies(${name} granpack)
  gtest_discover_tests(${name}
    PROPERTIES ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1"
    DISCOVERY_TIMEOUT 60)
endfunction()

granpack_test(core_tests
  SOURCES core/contact_law_test.cpp core/collision_test.cpp core/neighbor_test.cpp core/conservation_test.cpp
          core/step_graph_test.cpp core/thread_team_test.cpp core/observables_test.cpp core/determinism_test.cpp core/guards_test.cpp core/io_test.cpp
          core/checkpoint_test.cpp core/energy_test.cpp core/stiff_test.cpp core/decomposition_test.cpp
          core/walls_test.cpp core/rolling_test.cpp core/simd_pairs_test.cpp core/simd_integrate_test.cpp
          core/contact_history_test.cpp
          core/run_share_test.cpp
  LIBS granpack::core)
granpack_test(protocols_tests
  SOURCES protocols/campaign_test.cpp protocols/pour_test.cpp protocols/sediment_test.cpp
          protocols/relax_test.cpp protocols/bad_campaigns_test.cpp protocols/extreme_test.cpp
          protocols/sweep_test.cpp protocols/discharge_test.cpp protocols/phase_progress_test.cpp
          protocols/runner_parts_test.cpp
  LIBS granpack::protocols)
granpack_test(analysis_tests
  SOURCES analysis/geometry_test.cpp analysis/fits_test.cpp analysis/analyze_test.cpp analysis/study_test.cpp
  LIBS granpack::analysis)
granpack_test(apps_tests
  SOURCES apps/cli_test.cpp apps/resume_test.cpp apps/mpi_test.cpp apps/batch_test.cpp apps/trajectory_test.cpp
  LIBS granpack::protocols)

# The shared-memory mailbox of the ranks' step exchanges, on 3 ranks (its own main: MPI
# first, one report).
add_executable(node_mailbox_test core/node_mailbox_test.cpp)
target_link_libraries(node_mailbox_test PRIVATE granpack::core GTest::gtest)
add_test(NAME NodeMailbox.ThreeRanksUnderMpirun
         COMMAND mpirun --oversubscribe --allow-run-as-root -np 3 $<TARGET_FILE:node_mailbox_test>)
set_tests_properties(NodeMailbox.ThreeRanksUnderMpirun PROPERTIES TIMEOUT 120
                     ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1")

# The installed package, used from another project through find_package(granpack).
add_test(NAME Package.FindPackageFromAnotherProject
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/package/consumer_test.sh ${PROJECT_BINARY_DIR})

# A disk that fills up during a run (a small tmpfs): a clear failure, then a resume to the
# same bits. With checkpoints (it fills in a checkpoint or its manifest) and without (in
# the final snapshot, its XDMF, the report).
add_test(NAME Reliability.DiskFullFailsCleanlyAndResumesToTheSameBits
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/apps/disk_full_test.sh $<TARGET_FILE:granpack>
                 $<TARGET_FILE:granpack-compare-snapshots> ${PROJECT_SOURCE_DIR}/campaigns/kill-resume.json
                 "24k 40k 60k 90k 150k")
add_test(NAME Reliability.DiskFullWithoutCheckpointsFailsCleanly
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/apps/disk_full_test.sh $<TARGET_FILE:granpack>
                 $<TARGET_FILE:granpack-compare-snapshots> ${CMAKE_CURRENT_SOURCE_DIR}/apps/data/no-checkpoints.json
                 "16k 32k 48k 64k")
set_tests_properties(Reliability.DiskFullFailsCleanlyAndResumesToTheSameBits
                     Reliability.DiskFullWithoutCheckpointsFailsCleanly PROPERTIES TIMEOUT 300)
