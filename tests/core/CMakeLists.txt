vgyro_add_test(core_test SOURCES
  status_units_test.cc
  record_io_test.cc
  fuzz_regression_test.cc
  chi_square_test.cc
  status_value_test.cc
  delta_method_names_test.cc
  huge_pages_test.cc
  time_column_test.cc
  LIBS vgyro::io vgyro::core ZLIB::ZLIB GTest::gmock)
