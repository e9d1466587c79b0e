# One test executable per tests/allan/*_test.cc: the Allan layer's tests link vgyro::allan only (no Ceres).
file(GLOB _allan_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(_src ${_allan_tests})
  get_filename_component(_stem ${_src} NAME_WE)
  vgyro_add_test(allan_${_stem} SOURCES ${_src} LIBS vgyro::allan vgyro::models vgyro::io vgyro::core GTest::gmock)
endforeach()
# AVX2 against portable kernels on the same input.
add_subdirectory(kernels)
