# One test executable per tests/calib/*_test.cc (so parallel work on the layer never edits this file).
file(GLOB _calib_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(_src ${_calib_tests})
  get_filename_component(_stem ${_src} NAME_WE)
  vgyro_add_test(calib_${_stem} SOURCES ${_src} LIBS vgyro::calib vgyro::models vgyro::io vgyro::core GTest::gmock)
endforeach()
