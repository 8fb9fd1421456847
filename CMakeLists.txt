cmake_minimum_required(VERSION 3.16)
project(fieldcal VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(FIELDCAL_BUILD_TESTS "Build the tests" ON)
option(FIELDCAL_BUILD_BENCHMARKS "Build the benchmarks" ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(glog REQUIRED)
find_package(gflags REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

add_compile_options(-Wall -Wextra)

add_subdirectory(fieldcal/residuals)
add_subdirectory(fieldcal/estimator)
add_subdirectory(fieldcal/io)
add_subdirectory(fieldcal/plot)
add_subdirectory(apps)

# The Python module (python/, docs/DESIGN.md §9), with pybind11. On by default
# when pybind11 and Python's development files are found; with
# -DFIELDCAL_BUILD_PYTHON=ON they are required, with OFF not looked for.
# Debian's interpreter by default: python3-numpy, python3-pybind11 and
# python3-pytest are installed for it (a pyenv or virtualenv python3 on PATH
# would otherwise be found first); -DPython3_EXECUTABLE=... chooses another.
if(NOT DEFINED FIELDCAL_BUILD_PYTHON OR FIELDCAL_BUILD_PYTHON)
  if(NOT Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH
        "The Python interpreter the module is built for")
  endif()
  if(FIELDCAL_BUILD_PYTHON)
    set(_fieldcal_python_required REQUIRED)
  endif()
  find_package(Python3 COMPONENTS Interpreter Development.Module
               ${_fieldcal_python_required})
  if(Python3_FOUND)
    find_package(pybind11 2.6 CONFIG ${_fieldcal_python_required})
  endif()
  if(NOT DEFINED FIELDCAL_BUILD_PYTHON)
    if(Python3_FOUND AND pybind11_FOUND)
      set(_fieldcal_python_found ON)
    else()
      set(_fieldcal_python_found OFF)
      message(STATUS "fieldcal: no pybind11 or Python development files: "
                     "the Python module is not built")
    endif()
  endif()
endif()
option(FIELDCAL_BUILD_PYTHON "Build the Python module (pybind11)"
       ${_fieldcal_python_found})

if(FIELDCAL_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(FieldcalTest)
  add_subdirectory(tests)
endif()
if(FIELDCAL_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(benchmarks)
endif()
if(FIELDCAL_BUILD_PYTHON)
  add_subdirectory(python)  # after enable_testing(): it registers a test
endif()

# Installation: the libraries, their headers under include/fieldcal/ (included
# as <fieldcal/estimator/joint.h>), and a package config for
# find_package(fieldcal) with the targets fieldcal::estimator, fieldcal::io,
# fieldcal::plot and fieldcal::residuals.
include(CMakePackageConfigHelpers)
install(TARGETS fieldcal_residuals fieldcal_estimator fieldcal_io fieldcal_plot
        EXPORT fieldcalTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY fieldcal DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
        FILES_MATCHING PATTERN "*.h")
install(EXPORT fieldcalTargets NAMESPACE fieldcal::
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/fieldcal)
configure_package_config_file(cmake/fieldcalConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/fieldcalConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/fieldcal)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/fieldcalConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/fieldcalConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/fieldcalConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/fieldcal)
