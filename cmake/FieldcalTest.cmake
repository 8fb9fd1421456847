# fieldcal_add_test(NAME source.cc [LIBS lib...] [SHARDS n]): one GoogleTest
# executable registered with ctest, linked against the estimator library and
# the tests' shared helpers (tests/testing.h, the fieldcal_testing library).
function(fieldcal_add_test name)
  cmake_parse_arguments(ARG "" "SHARDS" "LIBS" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE fieldcal_testing fieldcal::estimator
                        ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    FIELDCAL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FIELDCAL_BINARY="$<TARGET_FILE:fieldcal>")
  if(NOT ARG_SHARDS)
    add_test(NAME ${name} COMMAND ${name})
    return()
  endif()
  # SHARDS n: n ctest tests, each running every n-th case (GoogleTest's
  # sharding), so that ctest -j runs a long suite on several cores.
  math(EXPR last "${ARG_SHARDS} - 1")
  foreach(shard RANGE ${last})
    add_test(NAME ${name}_${shard} COMMAND ${name})
    set_tests_properties(${name}_${shard} PROPERTIES ENVIRONMENT
      "GTEST_TOTAL_SHARDS=${ARG_SHARDS};GTEST_SHARD_INDEX=${shard}")
  endforeach()
endfunction()
