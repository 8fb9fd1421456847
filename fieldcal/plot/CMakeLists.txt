# SVG plots: the HTML report's and the benchmark figures'.
add_library(fieldcal_plot STATIC svg.cc)
add_library(fieldcal::plot ALIAS fieldcal_plot)
target_include_directories(fieldcal_plot PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(fieldcal_plot PUBLIC Eigen3::Eigen PRIVATE glog::glog)
set_target_properties(fieldcal_plot PROPERTIES EXPORT_NAME plot)
