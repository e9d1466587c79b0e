# The text outputs of the tools layer that need neither CLI11 nor PLplot: the calibration summary, the
# Kalibr export and the text tables. A small static library, so that the Python module (python/) links
# the same code as the `vgyro` executable; it is built even with VGYRO_BUILD_TOOLS=OFF when the Python
# module needs it. python/ may depend on this library; nothing here depends on python/.
add_library(vgyro_tools_text STATIC calibration_summary.cc kalibr_export.cc text_table.cc)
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

# Everything but main.cc goes into an internal static library, so that tests/tools can link the
# report, plot, export and comparison code directly as well as run the `vgyro` executable.
file(GLOB _vgyro_tool_src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(REMOVE_ITEM _vgyro_tool_src ${CMAKE_CURRENT_SOURCE_DIR}/main.cc ${CMAKE_CURRENT_SOURCE_DIR}/calibration_summary.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/kalibr_export.cc ${CMAKE_CURRENT_SOURCE_DIR}/text_table.cc)
add_library(vgyro_tools STATIC ${_vgyro_tool_src})
vgyro_target_defaults(vgyro_tools)
target_include_directories(vgyro_tools PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(vgyro_tools PUBLIC vgyro_tools_text vgyro::core vgyro::io vgyro::models vgyro::allan CLI11::CLI11
                      nlohmann_json::nlohmann_json PkgConfig::PLPLOT)
foreach(_l filters calib)
  if(TARGET vgyro_${_l})
    target_link_libraries(vgyro_tools PUBLIC vgyro::${_l})
  endif()
endforeach()

add_executable(vgyro main.cc)
vgyro_target_defaults(vgyro)
target_link_libraries(vgyro PRIVATE vgyro_tools)
install(TARGETS vgyro RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
