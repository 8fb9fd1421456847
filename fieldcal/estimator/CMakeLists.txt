add_library(fieldcal_estimator
  attitude.cc
  bound.cc
  calibration.cc
  compressed_cost.cc
  covariance.cc
  derived.cc
  diagnosis.cc
  gyro.cc
  joint.cc
  joint_cost.cc
  latent_information.cc
  linear.cc
  own_norm.cc
  models.cc
  ml.cc
  montecarlo.cc
  parallel.cc
  parameters.cc
  pipeline.cc
  refinement.cc
  robust.cc
  sample_ranges.cc
  sample_selection.cc
  samples.cc
  selection.cc
  simulate.cc
  survey.cc)
add_library(fieldcal::estimator ALIAS fieldcal_estimator)
target_include_directories(fieldcal_estimator PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(fieldcal_estimator PUBLIC fieldcal::residuals Ceres::ceres
                      Eigen3::Eigen glog::glog)
set_target_properties(fieldcal_estimator PROPERTIES POSITION_INDEPENDENT_CODE ON)
set_target_properties(fieldcal_estimator PROPERTIES EXPORT_NAME estimator)
