# Input and output: delimited tables, two-stream alignment, the calibration
# file and all-or-nothing writes. The estimator knows no files.
add_library(fieldcal_io
  table.cc
  recording.cc
  atomic_file.cc
  calibration_file.cc
  result_file.cc
  export.cc
  montecarlo_file.cc
  manifest.cc)
add_library(fieldcal::io ALIAS fieldcal_io)
target_include_directories(fieldcal_io PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(fieldcal_io PUBLIC fieldcal::estimator nlohmann_json::nlohmann_json)
set_target_properties(fieldcal_io PROPERTIES POSITION_INDEPENDENT_CODE ON)
set_target_properties(fieldcal_io PROPERTIES EXPORT_NAME io)
