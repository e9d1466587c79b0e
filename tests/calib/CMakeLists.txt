# One test executable per tests/calib/*_test.cc (so parallel work on the layer never edits this file).
file(GLOB _calib_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
# Monte-Carlo tests of a minute or so in Release (excluded from the ASan run: -LE slow).
set(_calib_slow adequacy_test)
foreach(_src ${_calib_tests})
  get_filename_component(_stem ${_src} NAME_WE)
  if(_stem IN_LIST _calib_slow)
    vgyro_add_test(calib_${_stem} SOURCES ${_src} LIBS vgyro::calib vgyro::models vgyro::core GTest::gmock LABELS slow)
  else()
    vgyro_add_test(calib_${_stem} SOURCES ${_src} LIBS vgyro::calib vgyro::models vgyro::core GTest::gmock)
  endif()
endforeach()
