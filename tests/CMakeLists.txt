find_package(GTest REQUIRED)
set(VGYRO_TESTS_DIR ${CMAKE_CURRENT_SOURCE_DIR})
include(GoogleTest)

# vgyro_add_test(name SOURCES a.cc b.cc LIBS vgyro::calib ... [LABELS slow])
function(vgyro_add_test name)
  cmake_parse_arguments(A "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${A_SOURCES})
  vgyro_target_defaults(${name})
  target_include_directories(${name} PRIVATE ${VGYRO_TESTS_DIR})
  target_link_libraries(${name} PRIVATE ${A_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE VGYRO_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(A_LABELS)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900 LABELS "${A_LABELS}")
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
  endif()
endfunction()

# Each layer's tests live in tests/<layer>/ and register themselves there.
foreach(_dir core models allan filters calib tools)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${_dir}/CMakeLists.txt)
    add_subdirectory(${_dir})
  endif()
endforeach()
# Package, downstream, fuzz checks (issue 7).
include(VgyroPackageTests)
# The repository is self-contained: no test reads outside it, no absolute machine path (issue 15).
add_test(NAME self_contained COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/self_contained_check.sh ${PROJECT_SOURCE_DIR})
# docs/examples/mimu4444.sh refuses missing input early and clearly.
add_test(NAME example_script_bad_input
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/example_script_check.sh ${PROJECT_SOURCE_DIR}
                 ${CMAKE_CURRENT_BINARY_DIR}/example_script_scratch)
if(VGYRO_BUILD_BENCHMARKS AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()
