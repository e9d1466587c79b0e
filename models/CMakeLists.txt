vgyro_add_layer(models models SOURCES
  src/array_noise_model.cc
  src/theory.cc
  src/simulator.cc
  src/model_io.cc
  src/array_geometry.cc
  src/array_geometry_io.cc
  src/imu_alignment.cc
)
# model_io.cc writes model files through vgyro::io's WriteFileAtomically (output_file.h), so models needs io
# (and, through it, zlib).
target_link_libraries(vgyro_models PUBLIC vgyro::core Eigen3::Eigen PRIVATE vgyro::io nlohmann_json::nlohmann_json)
