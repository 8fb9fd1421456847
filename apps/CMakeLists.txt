# Input and output: delimited tables, two-stream alignment, the calibration
# file. Only the apps and their tests use it; the estimator knows no files.
add_library(fieldcal_io STATIC
  io/table.cc
  io/recording.cc
  io/atomic_file.cc
  io/calibration_file.cc)
target_include_directories(fieldcal_io PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(fieldcal_io PUBLIC fieldcal::estimator nlohmann_json::nlohmann_json)

# SVG plots, for the HTML report and the benchmark figures.
add_library(fieldcal_plot STATIC report/svg.cc)
target_include_directories(fieldcal_plot PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(fieldcal_plot PUBLIC Eigen3::Eigen PRIVATE glog::glog)

add_executable(fieldcal
  main.cc
  calibrate.cc
  compare.cc
  diagnosis_output.cc
  report.cc
  report/page.cc
  sample_selection.cc
  summary.cc
  model_flags.cc
  apply.cc
  simulate.cc
  crlb.cc
  montecarlo.cc)
target_link_libraries(fieldcal PRIVATE fieldcal_io fieldcal_plot gflags)
install(TARGETS fieldcal RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
