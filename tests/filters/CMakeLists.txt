# One test executable per tests/filters/*_test.cc. Tests that analyse fuser outputs with the Allan
# statistics link vgyro::calib too when it is built.
file(GLOB _filters_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
set(_libs vgyro::filters vgyro::models vgyro::core GTest::gmock)
if(TARGET vgyro_calib)
  list(APPEND _libs vgyro::calib)
endif()
# Monte-Carlo tests that take more than ~20 s in Release (excluded from the ASan run: -LE slow).
set(_slow fuser_statistics_test imu_fuser_statistics_test kalman_allan_test)
# Tests that analyse outputs with the Allan statistics (output_fit.h) need vgyro::calib.
set(_needs_calib fuser_statistics_test fuser_dropout_test kalman_allan_test fused_drift_test)
foreach(_src ${_filters_tests})
  get_filename_component(_stem ${_src} NAME_WE)
  if(_stem IN_LIST _needs_calib AND NOT TARGET vgyro_calib)
    continue()
  endif()
  if(_stem IN_LIST _slow)
    vgyro_add_test(filters_${_stem} SOURCES ${_src} LIBS ${_libs} LABELS slow)
  else()
    vgyro_add_test(filters_${_stem} SOURCES ${_src} LIBS ${_libs})
  endif()
endforeach()
