vgyro_add_test(core_test SOURCES
  status_units_test.cc
  record_io_test.cc
  LIBS vgyro::core ZLIB::ZLIB GTest::gmock)
