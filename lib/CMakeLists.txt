vgyro_add_layer(lib core SOURCES
  src/status.cc
  src/units.cc
  src/gyro_record.cc
  src/gyro_names.cc
  src/delta_method.cc
  src/atomic_file.cc
  src/chi_square.cc
  src/huge_pages.cc
  src/time_column.cc
)
target_link_libraries(vgyro_lib PUBLIC Eigen3::Eigen)

# Internal, header-only, not installed: the strict JSON parse (duplicate keys noted) that the binary sidecar
# (vgyro::io) and the model JSON (vgyro::models) share, internal/json_strict.h. Linked only inside the build
# tree ($<BUILD_INTERFACE:...>), so that vgyro::core itself and the installed headers need no JSON.
add_library(vgyro_json_strict INTERFACE)
target_include_directories(vgyro_json_strict INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/internal)
target_link_libraries(vgyro_json_strict INTERFACE nlohmann_json::nlohmann_json vgyro::core)

# vgyro::io: the record readers and writers (CSV, binary + JSON sidecar, .gz). Its own target so that a
# program that only fuses (vgyro::filters) or only wants Allan statistics (vgyro::allan) does not pull
# zlib. The header stays vgyro/core/record_io.h. nlohmann_json is header-only and used only inside
# binary_reader.cc and record_writers.cc (the binary sidecar). Split by role: record_io.cc (options, reader
# choice, whole-record read), csv_reader.cc, binary_reader.cc, record_writers.cc, record_text.cc (shared
# helpers), byte_input.cc (plain or gzip bytes), output_file.cc.
vgyro_add_layer(io io SOURCES
  src/record_io.cc
  src/csv_reader.cc
  src/binary_reader.cc
  src/record_writers.cc
  src/record_text.cc
  src/output_file.cc
  src/byte_input.cc
)
target_link_libraries(vgyro_io PUBLIC vgyro::core Eigen3::Eigen
                      PRIVATE ZLIB::ZLIB $<BUILD_INTERFACE:nlohmann_json::nlohmann_json>
                              $<BUILD_INTERFACE:vgyro_json_strict>)
