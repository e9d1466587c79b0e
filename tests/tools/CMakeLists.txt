# One test executable per test file (tools_<name>); they link the tool's internal library and know where
# the built `vgyro` executable is (VGYRO_EXE) so they can run it end to end. A new test file needs its line here.
if(NOT TARGET vgyro_tools)
  return()
endif()
set(_tools_tests
  allan_cli_test
  allan_plot_palette_test
  attack_test
  bad_input_test
  calibrate_cli_test
  calibrate_stream_cli_test
  calibration_summary_test
  cli_messages_test
  cli_test
  column_match_test
  compare_test
  demo_large_array_test
  demo_test
  fuse_array_cli_test
  fuse_cli_test
  kalibr_test
  memory_limit_cli_test
  noise_floor_test
  prepare_record_test
  real_data_test
  report_notes_test
  report_test
  scale_cost_cli_test
  scale_cost_test
  segments_cli_test
  simulate_cli_test
  target_tau_cli_test
  validate_cli_test
)
list(TRANSFORM _tools_tests APPEND .cc OUTPUT_VARIABLE _tools_test_files)
vgyro_check_listed("*_test.cc" ${_tools_test_files})
# More than ~20 s in Release (excluded from the sanitizer run: -LE slow).
set(_tools_slow demo_large_array_test)
foreach(_stem ${_tools_tests})
  if(_stem IN_LIST _tools_slow)
    vgyro_add_test(tools_${_stem} SOURCES ${_stem}.cc LIBS vgyro_tools GTest::gmock LABELS slow)
  else()
    vgyro_add_test(tools_${_stem} SOURCES ${_stem}.cc LIBS vgyro_tools GTest::gmock)
  endif()
  # Scratch files under this build tree, not /tmp: test runs of two build trees (a worktree, a CI
  # clone, the sanitizer build) may overlap and would otherwise share the same directory names.
  target_compile_definitions(tools_${_stem} PRIVATE VGYRO_EXE="$<TARGET_FILE:vgyro>"
                                                    VGYRO_TEST_TMP="${CMAKE_CURRENT_BINARY_DIR}/scratch")
  add_dependencies(tools_${_stem} vgyro)
endforeach()
