# vgyro::calib: the model fits (paper and joint) on top of vgyro::allan; the only layer that links Ceres.
file(GLOB _vgyro_calib_src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
if(_vgyro_calib_src)
  vgyro_add_layer(calib calib SOURCES ${_vgyro_calib_src})
  target_link_libraries(vgyro_calib PUBLIC vgyro::allan vgyro::models vgyro::core Eigen3::Eigen PRIVATE Ceres::ceres
                        FFTW3::fftw3 Threads::Threads)
endif()
