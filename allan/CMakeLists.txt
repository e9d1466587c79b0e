# vgyro::allan: the Allan statistics (estimators, their exact covariances, chi-square bounds, the simple
# white-noise + random-walk fit). Between models and calib; no Ceres, no JSON: a program that only wants
# Allan deviations links this.
set(_vgyro_allan_src
  src/allan.cc
  src/allan_kernels.cc
  src/segmented_allan.cc
  src/white_random_walk_fit.cc
)
vgyro_check_listed("src/*.cc" ${_vgyro_allan_src})
vgyro_add_layer(allan allan SOURCES ${_vgyro_allan_src})
target_link_libraries(vgyro_allan PUBLIC vgyro::models vgyro::core Eigen3::Eigen)
