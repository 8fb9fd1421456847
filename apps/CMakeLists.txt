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
target_link_libraries(fieldcal PRIVATE fieldcal::io fieldcal::plot gflags)
install(TARGETS fieldcal RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
