# One test executable per tests/filters/*_test.cc. The tests that analyse fuser outputs with the Allan
# statistics (output_fit.h: FitWhiteAndRandomWalk) link vgyro::allan; none needs vgyro::calib (Ceres).
file(GLOB _filters_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
set(_libs vgyro::filters vgyro::allan vgyro::models vgyro::core GTest::gmock)
# Monte-Carlo tests that take more than ~20 s in Release (excluded from the ASan run: -LE slow).
set(_slow fuser_statistics_test imu_fuser_statistics_test)
foreach(_src ${_filters_tests})
  get_filename_component(_stem ${_src} NAME_WE)
  if(_stem IN_LIST _slow)
    vgyro_add_test(filters_${_stem} SOURCES ${_src} LIBS ${_libs} LABELS slow)
  else()
    vgyro_add_test(filters_${_stem} SOURCES ${_src} LIBS ${_libs})
  endif()
endforeach()
