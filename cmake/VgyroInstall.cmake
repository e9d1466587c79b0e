include(CMakePackageConfigHelpers)
set(VGYRO_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/vgyro)

set(_vgyro_layers core models filters)
if(VGYRO_BUILD_CALIB)
  list(APPEND _vgyro_layers calib)
endif()
foreach(layer IN LISTS _vgyro_layers)
  if(layer STREQUAL "core")
    set(_tgt vgyro_lib)
    set(_dir lib)
  else()
    set(_tgt vgyro_${layer})
    set(_dir ${layer})
  endif()
  if(NOT TARGET ${_tgt})
    continue()
  endif()
  install(TARGETS ${_tgt} EXPORT vgyro_${layer}Targets
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
    RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/${_dir}/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(EXPORT vgyro_${layer}Targets NAMESPACE vgyro:: DESTINATION ${VGYRO_CMAKE_DIR})
endforeach()

configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/vgyroConfig.cmake.in
  ${PROJECT_BINARY_DIR}/vgyroConfig.cmake INSTALL_DESTINATION ${VGYRO_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/vgyroConfigVersion.cmake COMPATIBILITY SameMajorVersion)
install(FILES ${PROJECT_BINARY_DIR}/vgyroConfig.cmake ${PROJECT_BINARY_DIR}/vgyroConfigVersion.cmake
  ${PROJECT_SOURCE_DIR}/cmake/FindFFTW3.cmake
  DESTINATION ${VGYRO_CMAKE_DIR})
