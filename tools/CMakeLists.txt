# The text outputs of the tools layer that need neither CLI11 nor PLplot: the calibration summary, the
# Kalibr export and the text tables. A small static library, so that the Python module (python/) links
# the same code as the `vgyro` executable; it is built even with VGYRO_BUILD_TOOLS=OFF when the Python
# module needs it. python/ may depend on this library; nothing here depends on python/.
set(_vgyro_tools_text_src
  calibration_summary.cc
  kalibr_export.cc
  text_table.cc
)
add_library(vgyro_tools_text STATIC ${_vgyro_tools_text_src})
vgyro_target_defaults(vgyro_tools_text)
target_include_directories(vgyro_tools_text PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(vgyro_tools_text PUBLIC vgyro::calib vgyro::filters vgyro::models vgyro::core)
if(NOT VGYRO_BUILD_TOOLS)
  # Only built when something links it (the Python module).
  set_target_properties(vgyro_tools_text PROPERTIES EXCLUDE_FROM_ALL ON)
  return()
endif()

find_package(CLI11 REQUIRED)
# Plots (tools layer only): PLplot, Debian libplplot-dev + plplot-driver-cairo (PNG); its svg driver is built in.
find_package(PkgConfig REQUIRED)
pkg_check_modules(PLPLOT REQUIRED IMPORTED_TARGET plplot)

# Everything but main.cc and the text library goes into an internal static library, so that tests/tools
# can link the report, plot, export and comparison code directly as well as run the `vgyro` executable.
set(_vgyro_tool_src
  allan_plot.cc
  calibrate_stream.cc
  calibration_report.cc
  cli_main.cc
  cli_messages.cc
  cmd_allan.cc
  cmd_calibrate.cc
  cmd_compare.cc
  cmd_demo.cc
  demo_large_array.cc
  cmd_fuse.cc
  cmd_imu.cc
  cmd_plan.cc
  cmd_simulate.cc
  cmd_validate.cc
  column_match.cc
  compare.cc
  input_options.cc
  model_guard.cc
  progress.cc
  report.cc
  residual_plot.cc
  safety.cc
  scale_cost.cc
  segments.cc
)
vgyro_check_listed("*.cc" ${_vgyro_tool_src} ${_vgyro_tools_text_src} main.cc)
add_library(vgyro_tools STATIC ${_vgyro_tool_src})
vgyro_target_defaults(vgyro_tools)
target_include_directories(vgyro_tools PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(vgyro_tools PUBLIC vgyro_tools_text vgyro::core vgyro::io vgyro::models vgyro::allan vgyro::filters
                      vgyro::calib CLI11::CLI11 nlohmann_json::nlohmann_json PkgConfig::PLPLOT)

add_executable(vgyro main.cc)
vgyro_target_defaults(vgyro)
target_link_libraries(vgyro PRIVATE vgyro_tools)
install(TARGETS vgyro RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
