vgyro_add_test(models_test SOURCES
  array_noise_model_test.cc
  simulator_test.cc
  fuzz_regression_test.cc
  min_drift_weights_test.cc
  LIBS vgyro::models)
