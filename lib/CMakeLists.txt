vgyro_add_layer(lib core SOURCES
  src/status.cc
  src/units.cc
  src/gyro_record.cc
)
target_link_libraries(vgyro_lib PUBLIC Eigen3::Eigen PRIVATE ZLIB::ZLIB)
