# A project outside fieldcal's tree that uses the installed package as a user
# would: find_package(fieldcal), the headers under <fieldcal/...>, the
# libraries by their exported names. Built and run by tests/install/run.sh.
cmake_minimum_required(VERSION 3.16)
project(fieldcal_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(fieldcal REQUIRED)
add_executable(fieldcal_consumer consumer.cc)
target_link_libraries(fieldcal_consumer PRIVATE fieldcal::io)
