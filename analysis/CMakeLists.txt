add_library(granpack_analysis geometry.cpp fits.cpp analyze.cpp report.cpp study.cpp)
add_library(granpack::analysis ALIAS granpack_analysis)
target_link_libraries(granpack_analysis PUBLIC granpack::core PRIVATE PkgConfig::GSL)
