# vgyro::filters: the fusers. No Ceres, no JSON: a navigation stack links this lean.
set(_vgyro_filters_src
  src/fuser.cc
  src/imu_fdi.cc
  src/imu_fuser.cc
  src/imu_kalman_allan.cc
  src/kalman_allan.cc
  src/kalman_fuser.cc
  src/static_fuser.cc
  src/target_tau_weights.cc
)
vgyro_check_listed("src/*.cc" ${_vgyro_filters_src})
vgyro_add_layer(filters filters SOURCES ${_vgyro_filters_src})
target_link_libraries(vgyro_filters PUBLIC vgyro::models vgyro::core Eigen3::Eigen)
