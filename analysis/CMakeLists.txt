add_library(granpack_analysis geometry.cpp fits.cpp analyze.cpp report.cpp study.cpp)
add_library(granpack::analysis ALIAS granpack_analysis)
set_target_properties(granpack_analysis PROPERTIES EXPORT_NAME analysis)
target_link_libraries(granpack_analysis PUBLIC granpack::core PRIVATE PkgConfig::GSL)
