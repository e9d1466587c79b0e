# A downstream consumer of an installed vgyro, built by tests/downstream/check_downstream.sh against
# `cmake --install` output (never against the build tree). It is a project of its own: it sees vgyro only
# through find_package(vgyro) and CMAKE_PREFIX_PATH.
cmake_minimum_required(VERSION 3.22)
project(vgyro_downstream LANGUAGES CXX)

option(VGYRO_DOWNSTREAM_CALIB "Also build the consumer of vgyro::calib (needs Ceres to be findable)" ON)

# The navigation-stack consumer: the fusers only (no Ceres may be needed to find or link it).
find_package(vgyro 0.1 REQUIRED COMPONENTS filters)
add_executable(nav_fuse main.cc)
target_link_libraries(nav_fuse PRIVATE vgyro::filters)

# The Allan-only consumer: the Allan statistics (no Ceres may be needed to find or link it either).
find_package(vgyro 0.1 REQUIRED COMPONENTS allan)
add_executable(allan_only allan_main.cc)
target_link_libraries(allan_only PRIVATE vgyro::allan)

if(VGYRO_DOWNSTREAM_CALIB)
  find_package(vgyro 0.1 REQUIRED COMPONENTS calib)
  add_executable(calib_fit calib_main.cc)
  target_link_libraries(calib_fit PRIVATE vgyro::calib)
endif()
