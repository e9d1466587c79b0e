vgyro_add_test(core_test SOURCES
  status_units_test.cc
  LIBS vgyro::core)
