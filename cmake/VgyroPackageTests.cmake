# Tests of the package as a whole (issue 7), included from tests/CMakeLists.txt:
#   downstream_package  install into a temporary prefix, move it, build tests/downstream against it
#   fuzz targets        tests/fuzz/ when VGYRO_BUILD_FUZZERS (clang only)
#   CLI bad input       tests/tools/ registers itself (tests/CMakeLists.txt adds it)
set(_vgyro_downstream_args ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${CMAKE_CXX_COMPILER})
if(TARGET vgyro_calib)
  list(APPEND _vgyro_downstream_args --with-calib)
endif()
add_test(NAME downstream_package
         COMMAND bash ${PROJECT_SOURCE_DIR}/tests/downstream/check_downstream.sh ${_vgyro_downstream_args})
set_tests_properties(downstream_package PROPERTIES LABELS "package" TIMEOUT 900)

if(VGYRO_BUILD_FUZZERS)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "VGYRO_BUILD_FUZZERS needs clang (libFuzzer); CMAKE_CXX_COMPILER is ${CMAKE_CXX_COMPILER_ID}")
  endif()
  add_subdirectory(${PROJECT_SOURCE_DIR}/tests/fuzz ${PROJECT_BINARY_DIR}/tests/fuzz)
endif()
