vgyro_add_layer(models models SOURCES
  src/array_noise_model.cc
  src/factor_reference_array.cc
  src/min_drift_weights.cc
  src/theory.cc
  src/simulator.cc
  src/model_io.cc
  src/array_geometry.cc
  src/array_geometry_io.cc
  src/imu_alignment.cc
)
target_link_libraries(vgyro_models PUBLIC vgyro::core Eigen3::Eigen PRIVATE nlohmann_json::nlohmann_json $<BUILD_INTERFACE:vgyro_json_strict>)
