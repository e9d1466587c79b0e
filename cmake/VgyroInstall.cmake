include(CMakePackageConfigHelpers)
set(VGYRO_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/vgyro)

set(_vgyro_layers core io models allan filters)
if(VGYRO_BUILD_CALIB)
  list(APPEND _vgyro_layers calib)
endif()
foreach(layer IN LISTS _vgyro_layers)
  if(layer STREQUAL "core")
    set(_tgt vgyro_lib)
    set(_dir lib)
  elseif(layer STREQUAL "io")
    set(_tgt vgyro_io)
    set(_dir "")  # its header is in lib/include, installed with core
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
  if(_dir)
    install(DIRECTORY ${PROJECT_SOURCE_DIR}/${_dir}/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  endif()
  install(EXPORT vgyro_${layer}Targets NAMESPACE vgyro:: DESTINATION ${VGYRO_CMAKE_DIR})
endforeach()

configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/vgyroConfig.cmake.in
  ${PROJECT_BINARY_DIR}/vgyroConfig.cmake INSTALL_DESTINATION ${VGYRO_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/vgyroConfigVersion.cmake COMPATIBILITY SameMajorVersion)
install(FILES ${PROJECT_BINARY_DIR}/vgyroConfig.cmake ${PROJECT_BINARY_DIR}/vgyroConfigVersion.cmake
  ${PROJECT_SOURCE_DIR}/cmake/FindFFTW3.cmake
  DESTINATION ${VGYRO_CMAKE_DIR})
