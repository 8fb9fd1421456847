# fieldcal_add_test(NAME source.cc [LIBS lib...]): one GoogleTest executable
# registered with ctest, linked against the estimator library and the tests'
# shared helpers (tests/testing.h, the fieldcal_testing library).
function(fieldcal_add_test name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE fieldcal_testing fieldcal::estimator
                        ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    FIELDCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FIELDCAL_BINARY="$<TARGET_FILE:fieldcal>")
  add_test(NAME ${name} COMMAND ${name})
endfunction()
