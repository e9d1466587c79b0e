# vgyro::allan: the Allan statistics (estimators, their exact covariances, chi-square bounds, the simple
# white-noise + random-walk fit). Between models and calib; no Ceres, no JSON: a program that only wants
# Allan deviations links this.
vgyro_add_layer(allan allan SOURCES
  src/allan.cc
  src/allan_kernels.cc
  src/segmented_allan.cc
  src/white_random_walk_fit.cc
)
target_link_libraries(vgyro_allan PUBLIC vgyro::models vgyro::core Eigen3::Eigen)
