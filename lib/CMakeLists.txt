vgyro_add_layer(lib core SOURCES
  src/status.cc
  src/units.cc
  src/gyro_record.cc
  src/gyro_names.cc
  src/delta_method.cc
  src/atomic_file.cc
  src/chi_square.cc
)
target_link_libraries(vgyro_lib PUBLIC Eigen3::Eigen)

# vgyro::io: the record readers and writers (CSV, binary + JSON sidecar, .gz). Its own target so that a
# program that only fuses (vgyro::filters) or only wants Allan statistics (vgyro::allan) does not pull
# zlib. The header stays vgyro/core/record_io.h. nlohmann_json is header-only and used only inside
# record_io.cc (the binary sidecar).
vgyro_add_layer(io io SOURCES
  src/record_io.cc
  src/output_file.cc
  src/byte_input.cc
)
target_link_libraries(vgyro_io PUBLIC vgyro::core Eigen3::Eigen
                      PRIVATE ZLIB::ZLIB $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>)
