# vgyro::filters: the fusers. No Ceres, no JSON: a navigation stack links this lean.
file(GLOB _vgyro_filters_src CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cc)
if(_vgyro_filters_src)
  vgyro_add_layer(filters filters SOURCES ${_vgyro_filters_src})
  target_link_libraries(vgyro_filters PUBLIC vgyro::models vgyro::core Eigen3::Eigen)
endif()
