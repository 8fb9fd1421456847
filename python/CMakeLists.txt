# The Python module `fieldcal` (fieldcal_module.cc), built beside the tool
# from the same libraries, and its pytest tests (tests/).
pybind11_add_module(fieldcal_python MODULE NO_EXTRAS fieldcal_module.cc)
set_target_properties(fieldcal_python PROPERTIES OUTPUT_NAME fieldcal)
target_link_libraries(fieldcal_python PRIVATE fieldcal::io)

# Relative to the install prefix: Debian's layout, on the path of Debian's
# python3 for the prefix /usr/local (/usr/local/lib/python3.11/dist-packages).
set(FIELDCAL_PYTHON_INSTALL_DIR
    "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages"
    CACHE STRING "Where cmake --install puts the Python module, relative to the prefix")
install(TARGETS fieldcal_python LIBRARY DESTINATION ${FIELDCAL_PYTHON_INSTALL_DIR})

if(FIELDCAL_BUILD_TESTS)
  # The built module, the tool (round trips against its files) and the
  # bundled recordings; no cache or bytecode written into the source tree.
  add_test(NAME python_test
           COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider
                   ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python_test PROPERTIES ENVIRONMENT
    "PYTHONPATH=$<TARGET_FILE_DIR:fieldcal_python>;PYTHONDONTWRITEBYTECODE=1;FIELDCAL_BINARY=$<TARGET_FILE:fieldcal>;FIELDCAL_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endif()
