vgyro_add_layer(lib core SOURCES
  src/status.cc
  src/units.cc
  src/gyro_record.cc
  src/record_io.cc
  src/output_file.cc
  src/byte_input.cc
)
# nlohmann_json is header-only and used only inside record_io.cc (the binary sidecar).
target_link_libraries(vgyro_lib PUBLIC Eigen3::Eigen PRIVATE ZLIB::ZLIB $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
