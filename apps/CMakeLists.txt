add_executable(fieldcal
  main.cc
  commands.cc
  flags.cc
  interrupt.cc
  calibrate.cc
  compare.cc
  diagnosis_output.cc
  report.cc
  report/page.cc
  summary.cc
  apply.cc
  simulate.cc
  crlb.cc
  export.cc
  montecarlo.cc)
target_link_libraries(fieldcal PRIVATE fieldcal::io fieldcal::plot gflags)
install(TARGETS fieldcal RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
