add_library(granpack_protocols
  json_reader.cpp campaign.cpp insertion.cpp phase_registry.cpp
  pour.cpp sediment.cpp relax_run.cpp load.cpp measure.cpp discharge.cpp rough_base.cpp runner.cpp run_checkpoints.cpp progress_line.cpp run_log.cpp run_summary.cpp resume.cpp sweep.cpp batch.cpp trajectory.cpp)
add_library(granpack::protocols ALIAS granpack_protocols)
set_target_properties(granpack_protocols PROPERTIES EXPORT_NAME protocols)
target_link_libraries(granpack_protocols PUBLIC granpack::core granpack::analysis nlohmann_json::nlohmann_json)
