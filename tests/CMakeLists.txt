# Helpers the tests share (testing.h).
add_library(fieldcal_testing STATIC testing.cc)
target_link_libraries(fieldcal_testing PUBLIC fieldcal::estimator GTest::gtest)

fieldcal_add_test(io_test io_test.cc LIBS fieldcal::io)
fieldcal_add_test(linear_test linear_test.cc)
fieldcal_add_test(joint_test joint_test.cc)
fieldcal_add_test(bound_test bound_test.cc)
fieldcal_add_test(ml_test ml_test.cc)
fieldcal_add_test(gyro_test gyro_test.cc)
fieldcal_add_test(degenerate_test degenerate_test.cc)
# In two shards: under the sanitizers it is the longest test by far.
fieldcal_add_test(cli_test cli_test.cc LIBS fieldcal::io SHARDS 2)
fieldcal_add_test(models_test models_test.cc)
fieldcal_add_test(montecarlo_test montecarlo_test.cc LIBS nlohmann_json::nlohmann_json)
fieldcal_add_test(selection_test selection_test.cc)
fieldcal_add_test(diagnosis_test diagnosis_test.cc)
fieldcal_add_test(report_test report_test.cc LIBS fieldcal_report)
fieldcal_add_test(attitude_test attitude_test.cc)
# In two shards too: under the sanitizers its gyroscope tests are the
# longest after cli_test's shards. GoogleTest deals the cases out in file
# order, so the two gyroscope tests, one after the other, fall in two shards.
fieldcal_add_test(real_data_test real_data_test.cc LIBS fieldcal::io SHARDS 2)
fieldcal_add_test(export_test export_test.cc LIBS fieldcal::io)
fieldcal_add_test(survey_test survey_test.cc)

# Data safety and resource limits of the tool; the shim fakes a full disk.
add_library(enospc_shim MODULE enospc_shim.cc)
target_link_libraries(enospc_shim PRIVATE ${CMAKE_DL_LIBS})
fieldcal_add_test(safety_test safety_test.cc LIBS fieldcal::io)
target_compile_definitions(safety_test PRIVATE
  ENOSPC_SHIM="$<TARGET_FILE:enospc_shim>")
add_dependencies(safety_test enospc_shim fieldcal)
# Interrupting benchmarks/paper_figures; "" (the test skips) without it.
if(FIELDCAL_BUILD_BENCHMARKS)
  target_compile_definitions(safety_test PRIVATE
    PAPER_FIGURES_BINARY="$<TARGET_FILE:paper_figures>")
  add_dependencies(safety_test paper_figures)
else()
  target_compile_definitions(safety_test PRIVATE PAPER_FIGURES_BINARY="")
endif()

# The longest tests under the sanitizers (cli_test's shards, the real
# recordings) start first under ctest -j, whatever ctest has timed before.
set_tests_properties(cli_test_0 cli_test_1 real_data_test_0 real_data_test_1
                     PROPERTIES COST 100)

option(FIELDCAL_BUILD_FUZZERS "Build the libFuzzer targets (clang only)" OFF)
if(FIELDCAL_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()

# The installed package, used from a project of its own (tests/install), and
# the installed Python module imported, when it is built.
if(FIELDCAL_BUILD_PYTHON)
  set(_fieldcal_installed_python ${Python3_EXECUTABLE} ${FIELDCAL_PYTHON_INSTALL_DIR})
endif()
add_test(NAME install_consumer
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/install/run.sh ${PROJECT_BINARY_DIR}
                 ${_fieldcal_installed_python})
