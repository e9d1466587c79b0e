# One test executable per test file (calib_<name>). A new test file needs its line here.
set(_calib_tests
  adequacy_test
  calibrate_consuming_test
  extra_terms_test
  fit_joint_coverage_test
  fit_joint_factor_test
  fit_joint_solver_test
  fit_joint_test
  olc_drift_prediction_test
  paper_options_test
  paper_test
  scale_screen_welch_test
  segmented_adequacy_test
  segmented_allan_test
  segmented_screen_test
  whittle_factor_test
  white_noise_test
  whittle_mask_test
  whittle_segmented_test
  whittle_spectrum_test
  whittle_stream_test
  whittle_test
)
list(TRANSFORM _calib_tests APPEND .cc OUTPUT_VARIABLE _calib_test_files)
vgyro_check_listed("*_test.cc" ${_calib_test_files})
# Monte-Carlo tests that take more than ~20 s in Release (excluded from the ASan run: -LE slow).
# extra_terms_test takes ~5 s in Release, several times that under ASan.
set(_slow fit_joint_coverage_test adequacy_test segmented_adequacy_test extra_terms_test whittle_factor_test)
foreach(_stem ${_calib_tests})
  if(_stem IN_LIST _slow)
    vgyro_add_test(calib_${_stem} SOURCES ${_stem}.cc LIBS vgyro::calib vgyro::models vgyro::io vgyro::core GTest::gmock
                   LABELS slow)
  else()
    vgyro_add_test(calib_${_stem} SOURCES ${_stem}.cc LIBS vgyro::calib vgyro::models vgyro::io vgyro::core GTest::gmock)
  endif()
endforeach()
# Internal test of the joint fit's solver against Ceres (calib/src/fit_joint_internal.h).
target_include_directories(calib_fit_joint_solver_test PRIVATE ${PROJECT_SOURCE_DIR}/calib/src)
target_link_libraries(calib_fit_joint_solver_test PRIVATE Ceres::ceres)
