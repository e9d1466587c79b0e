# One test executable per test file (filters_<name>). A new test file needs its line here. The tests that
# analyse fuser outputs with the Allan statistics (output_fit.h: FitWhiteAndRandomWalk) link vgyro::allan;
# none needs vgyro::calib (Ceres).
set(_filters_tests
  fault_injection_test
  fuser_conformance_test
  fuser_dropout_test
  fused_drift_test
  fuser_dynamic_test
  fuser_statistics_test
  imu_fdi_test
  imu_fuser_statistics_test
  imu_fuser_test
  imu_kalman_allan_test
  imu_kalman_gm_test
  imu_target_tau_test
  kalman_allan_test
  kalman_fuser_test
  static_fuser_test
  target_tau_weights_test
)
list(TRANSFORM _filters_tests APPEND .cc OUTPUT_VARIABLE _filters_test_files)
vgyro_check_listed("*_test.cc" ${_filters_test_files})
set(_libs vgyro::filters vgyro::allan vgyro::models vgyro::core GTest::gmock)
# Monte-Carlo tests that take more than ~20 s in Release (excluded from the ASan run: -LE slow).
set(_slow fuser_statistics_test imu_fuser_statistics_test kalman_allan_test)
# fused_drift_test calibrates (CalibrateRecord), so it needs vgyro::calib (Ceres); skipped without it.
set(_needs_calib fused_drift_test)
foreach(_stem ${_filters_tests})
  set(_these_libs ${_libs})
  if(_stem IN_LIST _needs_calib)
    if(NOT TARGET vgyro_calib)
      continue()
    endif()
    list(APPEND _these_libs vgyro::calib)
  endif()
  if(_stem IN_LIST _slow)
    vgyro_add_test(filters_${_stem} SOURCES ${_stem}.cc LIBS ${_these_libs} LABELS slow)
  else()
    vgyro_add_test(filters_${_stem} SOURCES ${_stem}.cc LIBS ${_these_libs})
  endif()
endforeach()
