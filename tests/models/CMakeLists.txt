vgyro_add_test(models_test SOURCES
  array_noise_model_test.cc
  simulator_test.cc
  theory_test.cc
  fuzz_regression_test.cc
  min_drift_weights_test.cc
  LIBS vgyro::models)
# The virtual IMU's geometry file and alignment from data (issue 18); reads tests/data/ through vgyro::io.
vgyro_add_test(models_imu_test SOURCES
  array_geometry_test.cc
  imu_alignment_test.cc
  LIBS vgyro::models vgyro::io vgyro::core)
