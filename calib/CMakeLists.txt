# vgyro::calib: the model fits (paper and joint) on top of vgyro::allan; the only layer that links Ceres.
set(_vgyro_calib_src
  src/adequacy.cc
  src/adequacy_per_gyro.cc
  src/anderson_mixing.cc
  src/calibrate.cc
  src/calibrate_whittle.cc
  src/efficiency.cc
  src/fit_internal.cc
  src/fit_joint.cc
  src/fit_joint_errors.cc
  src/fit_joint_factor.cc
  src/fit_joint_init.cc
  src/fit_joint_lift.cc
  src/fit_joint_model.cc
  src/fit_joint_normal.cc
  src/fit_joint_solve.cc
  src/fit_joint_terms.cc
  src/fit_whittle.cc
  src/white_noise_test.cc
  src/paper.cc
  src/scale_screen.cc
  src/segmented_calibrate.cc
  src/whittle_spectrum.cc
  src/whittle_mask.cc
  src/whittle_stream.cc
)
vgyro_check_listed("src/*.cc" ${_vgyro_calib_src})
vgyro_add_layer(calib calib SOURCES ${_vgyro_calib_src})
target_link_libraries(vgyro_calib PUBLIC vgyro::allan vgyro::models vgyro::core Eigen3::Eigen PRIVATE Ceres::ceres
                      FFTW3::fftw3 Threads::Threads)
