cmake_minimum_required(VERSION 3.22)
project(vgyro VERSION 0.1.0 DESCRIPTION "Reduced-drift virtual gyro from an array of gyros" LANGUAGES CXX)

option(VGYRO_BUILD_TOOLS "Build the vgyro command-line tool" ON)
option(VGYRO_BUILD_TESTS "Build the unit tests" ON)
option(VGYRO_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
option(VGYRO_BUILD_CALIB "Build the calibration layer (needs Ceres)" ON)
option(VGYRO_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
# The Python module (python/, docs/python.md): AUTO builds it when pybind11, Python 3 with numpy and its
# headers are found, and never under VGYRO_SANITIZE (an ASan extension would need libasan preloaded).
set(VGYRO_BUILD_PYTHON AUTO CACHE STRING "Build the vgyro Python module: AUTO (when pybind11 + numpy are found), ON, OFF")
set_property(CACHE VGYRO_BUILD_PYTHON PROPERTY STRINGS AUTO ON OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(VgyroHelpers)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json 3.2 REQUIRED)
if(VGYRO_BUILD_CALIB)
  find_package(Ceres 2.0 REQUIRED)
  find_package(FFTW3 REQUIRED)  # cmake/FindFFTW3.cmake; the spectral (Whittle) fit's FFTs
  find_package(Threads REQUIRED)
endif()

# The tests' reference data is in tests/data/ (provenance and licences in tests/data/README.md): the
# repository builds and tests without anything beside it.

add_subdirectory(lib)
add_subdirectory(models)
add_subdirectory(allan)
add_subdirectory(filters)
if(VGYRO_BUILD_CALIB)
  add_subdirectory(calib)
endif()
if(VGYRO_BUILD_CALIB)
  # With VGYRO_BUILD_TOOLS=OFF only the tools' text library (the Python module links it) is defined.
  add_subdirectory(tools)
endif()
if(VGYRO_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(VGYRO_BUILD_CALIB AND (VGYRO_BUILD_PYTHON STREQUAL "ON" OR (VGYRO_BUILD_PYTHON STREQUAL "AUTO" AND NOT VGYRO_SANITIZE)))
  add_subdirectory(python)
endif()

include(VgyroInstall)
