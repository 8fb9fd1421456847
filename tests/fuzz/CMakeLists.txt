# libFuzzer targets for the readers of untrusted text: the delimited-table
# parser, the batch manifest, the two-file time alignment and the
# calibration-file reader; and for the report built from what they read (apps/report, fieldcal/plot). Clang
# only: configure a separate build with
#   -DCMAKE_CXX_COMPILER=clang++ -DFIELDCAL_BUILD_FUZZERS=ON
# and build the target fieldcal_fuzzers (README, "Reliability"). Each
# target's seed corpus is corpus/<target>/; `ctest -R _corpus` replays it.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "FIELDCAL_BUILD_FUZZERS needs clang (libFuzzer); "
                      "configure with -DCMAKE_CXX_COMPILER=clang++")
endif()

# Each target is built from the sources it exercises, all instrumented
# (coverage, ASan, UBSan), rather than linked against fieldcal_io, which
# would compile the whole estimator.
set(table_fuzzer_sources fieldcal/io/table.cc)
set(manifest_fuzzer_sources fieldcal/io/manifest.cc)
set(calibration_file_fuzzer_sources fieldcal/io/calibration_file.cc
    fieldcal/estimator/calibration.cc fieldcal/estimator/parameters.cc)
set(alignment_fuzzer_sources fieldcal/io/recording.cc fieldcal/io/table.cc
    fieldcal/estimator/samples.cc)
set(report_fuzzer_sources apps/report/page.cc fieldcal/plot/svg.cc
    ${calibration_file_fuzzer_sources} ${alignment_fuzzer_sources}
    fieldcal/estimator/compressed_cost.cc
    fieldcal/estimator/covariance.cc fieldcal/estimator/derived.cc
    fieldcal/estimator/diagnosis.cc fieldcal/estimator/joint_cost.cc
    fieldcal/estimator/linear.cc fieldcal/estimator/own_norm.cc
    fieldcal/estimator/sample_ranges.cc
    fieldcal/estimator/parallel.cc fieldcal/estimator/robust.cc
    fieldcal/estimator/sample_selection.cc fieldcal/estimator/samples.cc
    fieldcal/estimator/selection.cc fieldcal/estimator/survey.cc)
set(FIELDCAL_FUZZERS table_fuzzer manifest_fuzzer alignment_fuzzer
    calibration_file_fuzzer report_fuzzer)
foreach(fuzzer ${FIELDCAL_FUZZERS})
  list(TRANSFORM ${fuzzer}_sources PREPEND ${PROJECT_SOURCE_DIR}/)
  add_executable(${fuzzer} ${fuzzer}.cc ${${fuzzer}_sources})
  target_include_directories(${fuzzer} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${fuzzer} PRIVATE Ceres::ceres Eigen3::Eigen glog::glog
                        nlohmann_json::nlohmann_json)
  # Undefined behaviour aborts, as a sanitizer report of ASan does, also
  # where UBSAN_OPTIONS does not say halt_on_error (the corpus replay).
  target_compile_options(${fuzzer} PRIVATE -fsanitize=fuzzer,address,undefined
                         -fno-sanitize-recover=undefined)
  target_link_options(${fuzzer} PRIVATE -fsanitize=fuzzer,address,undefined)
  add_test(NAME ${fuzzer}_corpus
           COMMAND ${fuzzer} -runs=0 ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${fuzzer})
endforeach()
add_custom_target(fieldcal_fuzzers DEPENDS ${FIELDCAL_FUZZERS})
