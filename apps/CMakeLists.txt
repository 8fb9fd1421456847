# The report page, a library of its own so that its tests call it directly
# (the report fuzzer compiles its sources itself, instrumented).
add_library(fieldcal_report STATIC report/page.cc)
target_link_libraries(fieldcal_report PUBLIC fieldcal::io fieldcal::plot)

# How the fieldcal programs end, the tool's and benchmarks/paper_figures':
# exit codes with one line on stderr (exit.h), Ctrl-C and SIGTERM with no
# file left (interrupt.h). It prints and exits, so it is no part of the
# fieldcal libraries.
add_library(fieldcal_exit STATIC exit.cc interrupt.cc)
target_link_libraries(fieldcal_exit PUBLIC fieldcal::io)

add_executable(fieldcal
  main.cc
  flags.cc
  calibrate.cc
  compare.cc
  diagnosis_output.cc
  report.cc
  summary.cc
  apply.cc
  simulate.cc
  crlb.cc
  export.cc
  batch.cc
  batch_summary.cc
  montecarlo.cc)
target_link_libraries(fieldcal PRIVATE fieldcal_exit fieldcal_report fieldcal::io
                      gflags)
install(TARGETS fieldcal RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
