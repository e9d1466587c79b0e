# One test executable per tests/calib/*_test.cc (so parallel work on the layer never edits this file).
file(GLOB _calib_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
# Monte-Carlo tests that take more than ~20 s in Release (excluded from the ASan run: -LE slow).
set(_slow fit_joint_coverage_test adequacy_test segmented_adequacy_test extra_terms_test)
foreach(_src ${_calib_tests})
  get_filename_component(_stem ${_src} NAME_WE)
  if(_stem IN_LIST _slow)
    vgyro_add_test(calib_${_stem} SOURCES ${_src} LIBS vgyro::calib vgyro::models vgyro::io vgyro::core GTest::gmock
                   LABELS slow)
  else()
    vgyro_add_test(calib_${_stem} SOURCES ${_src} LIBS vgyro::calib vgyro::models vgyro::io vgyro::core GTest::gmock)
  endif()
endforeach()
