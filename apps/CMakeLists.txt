# The report page, a library of its own so that its tests call it directly
# (the report fuzzer compiles its sources itself, instrumented).
add_library(fieldcal_report STATIC report/page.cc)
target_link_libraries(fieldcal_report PUBLIC fieldcal::io fieldcal::plot)

add_executable(fieldcal
  main.cc
  commands.cc
  flags.cc
  interrupt.cc
  calibrate.cc
  compare.cc
  diagnosis_output.cc
  report.cc
  summary.cc
  apply.cc
  simulate.cc
  crlb.cc
  montecarlo.cc)
target_link_libraries(fieldcal PRIVATE fieldcal_report fieldcal::io gflags)
install(TARGETS fieldcal RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
