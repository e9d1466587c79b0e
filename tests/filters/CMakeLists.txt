# One test executable per tests/filters/*_test.cc. Tests that analyse fuser outputs with the Allan
# statistics link vgyro::calib too when it is built.
file(GLOB _filters_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
set(_libs vgyro::filters vgyro::models vgyro::core GTest::gmock)
if(TARGET vgyro_calib)
  list(APPEND _libs vgyro::calib)
endif()
foreach(_src ${_filters_tests})
  get_filename_component(_stem ${_src} NAME_WE)
  vgyro_add_test(filters_${_stem} SOURCES ${_src} LIBS ${_libs})
endforeach()
