find_package(GTest REQUIRED)
set(VGYRO_TESTS_DIR ${CMAKE_CURRENT_SOURCE_DIR})
include(GoogleTest)

# vgyro_add_test(name SOURCES a.cc b.cc LIBS vgyro::calib ...)
function(vgyro_add_test name)
  cmake_parse_arguments(A "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${A_SOURCES})
  vgyro_target_defaults(${name})
  target_include_directories(${name} PRIVATE ${VGYRO_TESTS_DIR})
  target_link_libraries(${name} PRIVATE ${A_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE VGYRO_SHARED_DIR="${VGYRO_SHARED_DIR}"
                                             VGYRO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endfunction()

# Each layer's tests live in tests/<layer>/ and register themselves there.
foreach(_dir core models filters calib tools)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${_dir}/CMakeLists.txt)
    add_subdirectory(${_dir})
  endif()
endforeach()
# Package, downstream, fuzz checks (issue 7).
include(VgyroPackageTests)
if(VGYRO_BUILD_BENCHMARKS AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()
