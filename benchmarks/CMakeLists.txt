# Benchmarks link the libraries, never the app (they measure the library, not
# the tool); paper_figures also links how the tool ends (apps/exit.h,
# apps/interrupt.h): a signal or a failed write leaves no file, as there.
#   speed_benchmark: Google Benchmark over sample counts, each stage.
#   paper_figures:   the seed paper's Figures 1 and 2 and the accuracy over
#                    sample counts, as SVG files (benchmarks/RESULTS.md).
add_executable(speed_benchmark speed_benchmark.cc)
target_link_libraries(speed_benchmark PRIVATE fieldcal::estimator fieldcal::io
                      benchmark::benchmark)

add_executable(paper_figures paper_figures.cc svg_plot.cc)
target_link_libraries(paper_figures PRIVATE fieldcal_exit fieldcal::estimator
                      fieldcal::io fieldcal::plot gflags)
