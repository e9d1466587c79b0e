# One test executable per tests/tools/*_test.cc; they link the tool's internal library and know where
# the built `vgyro` executable is (VGYRO_EXE) so they can run it end to end.
if(NOT TARGET vgyro_tools)
  return()
endif()
file(GLOB _tools_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cc)
foreach(_src ${_tools_tests})
  get_filename_component(_stem ${_src} NAME_WE)
  vgyro_add_test(tools_${_stem} SOURCES ${_src} LIBS vgyro_tools GTest::gmock)
  # Scratch files under this build tree, not /tmp: test runs of two build trees (a worktree, a CI
  # clone, the sanitizer build) may overlap and would otherwise share the same directory names.
  target_compile_definitions(tools_${_stem} PRIVATE VGYRO_EXE="$<TARGET_FILE:vgyro>"
                                                    VGYRO_TEST_TMP="${CMAKE_CURRENT_BINARY_DIR}/scratch")
  add_dependencies(tools_${_stem} vgyro)
endforeach()
