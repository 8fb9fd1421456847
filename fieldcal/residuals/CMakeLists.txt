add_library(fieldcal_residuals INTERFACE)
add_library(fieldcal::residuals ALIAS fieldcal_residuals)
target_include_directories(fieldcal_residuals INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(fieldcal_residuals INTERFACE Ceres::ceres Eigen3::Eigen)
set_target_properties(fieldcal_residuals PROPERTIES EXPORT_NAME residuals)
