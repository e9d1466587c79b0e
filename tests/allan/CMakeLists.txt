# One test executable per test file (allan_<name>): the Allan layer's tests link vgyro::allan only (no Ceres).
# A new test file needs its line here.
set(_allan_tests
  allan_consuming_test
  allan_estimator_test
  allan_kernels_test
  allan_reference_test
  allan_simd_test
  allan_theory_test
  simulator_allan_test
  white_random_walk_fit_test
)
list(TRANSFORM _allan_tests APPEND .cc OUTPUT_VARIABLE _allan_test_files)
vgyro_check_listed("*_test.cc" ${_allan_test_files})
foreach(_stem ${_allan_tests})
  vgyro_add_test(allan_${_stem} SOURCES ${_stem}.cc LIBS vgyro::allan vgyro::models vgyro::io vgyro::core GTest::gmock)
endforeach()
# allan_simd_test calls the internal kernels (allan/src/allan_simd.h) of both versions; it sees the AVX2 ones
# when the library was built with them.
target_include_directories(allan_allan_simd_test PRIVATE ${PROJECT_SOURCE_DIR}/allan/src)
get_target_property(_allan_defs vgyro_allan COMPILE_DEFINITIONS)
if("VGYRO_ALLAN_AVX2_KERNELS=1" IN_LIST _allan_defs)
  target_compile_definitions(allan_allan_simd_test PRIVATE VGYRO_ALLAN_AVX2_KERNELS=1)
endif()
# AVX2 against portable kernels on the same input, every output of the estimators.
add_subdirectory(kernels)
