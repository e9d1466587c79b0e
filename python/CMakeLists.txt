# python/: the `vgyro` Python module (pybind11), built by the same CMake build (docs/python.md).
# Included from the top level when VGYRO_BUILD_PYTHON is ON, or AUTO and everything needed is found:
# pybind11 (Debian pybind11-dev), a Python 3 interpreter whose numpy imports, and its headers
# (python3-dev). AUTO never fails the build: without them the module is skipped with a message.
#
# Interpreter: Python3_EXECUTABLE if given; else the first `python3` that can import numpy, among
# the one on PATH and the system's (a pyenv or venv python3 without numpy comes first on PATH on
# some machines, and Debian's python3-numpy / python3-pytest belong to the system interpreter).

set(_vgyro_py_required OFF)
if(VGYRO_BUILD_PYTHON STREQUAL "ON")
  set(_vgyro_py_required ON)
endif()

function(_vgyro_python_skip why)
  if(_vgyro_py_required)
    message(FATAL_ERROR "VGYRO_BUILD_PYTHON=ON but ${why}")
  endif()
  message(STATUS "vgyro Python module: skipped (${why}; install pybind11-dev python3-dev python3-numpy)")
endfunction()

# Prefer an interpreter that imports numpy.
if(NOT Python3_EXECUTABLE)
  set(_cands)
  find_program(_vgyro_py_path NAMES python3 NO_CACHE)
  if(_vgyro_py_path)
    list(APPEND _cands "${_vgyro_py_path}")
  endif()
  foreach(_p /usr/bin/python3 /usr/local/bin/python3)
    if(EXISTS "${_p}")
      list(APPEND _cands "${_p}")
    endif()
  endforeach()
  list(REMOVE_DUPLICATES _cands)
  foreach(_c IN LISTS _cands)
    execute_process(COMMAND "${_c}" -c "import numpy, sysconfig, os; assert os.path.exists(os.path.join(sysconfig.get_paths()['include'], 'Python.h'))"
                    RESULT_VARIABLE _rc OUTPUT_QUIET ERROR_QUIET)
    if(_rc EQUAL 0)
      set(Python3_EXECUTABLE "${_c}" CACHE FILEPATH "Python interpreter of the vgyro module (one that imports numpy)")
      break()
    endif()
  endforeach()
  if(NOT Python3_EXECUTABLE)
    _vgyro_python_skip("no python3 that imports numpy and has its headers")
    return()
  endif()
endif()

find_package(Python3 3.7 COMPONENTS Interpreter Development.Module NumPy QUIET)
if(NOT Python3_FOUND OR NOT Python3_NumPy_FOUND)
  _vgyro_python_skip("Python 3 development files or numpy not found for ${Python3_EXECUTABLE}")
  return()
endif()
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT pybind11_FOUND)
  _vgyro_python_skip("pybind11 not found")
  return()
endif()
message(STATUS "vgyro Python module: ${Python3_EXECUTABLE} (Python ${Python3_VERSION}, pybind11 ${pybind11_VERSION})")
set(VGYRO_PYTHON_EXECUTABLE "${Python3_EXECUTABLE}" CACHE INTERNAL "")

# The package is assembled in the build tree, importable with PYTHONPATH=${VGYRO_PYTHON_BUILD_DIR}.
set(VGYRO_PYTHON_BUILD_DIR ${PROJECT_BINARY_DIR}/python CACHE INTERNAL "")
set(_pkg_dir ${VGYRO_PYTHON_BUILD_DIR}/vgyro)

pybind11_add_module(vgyro_python MODULE NO_EXTRAS  # no LTO: the vgyro libraries it links are not LTO objects
  src/module.cc
  src/record.cc
  src/model.cc
  src/allan.cc
  src/calibrate.cc
  src/fuser.cc)
vgyro_target_defaults(vgyro_python)
target_include_directories(vgyro_python PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
# vgyro_tools_text (tools/CMakeLists.txt): the calibration summary, the Kalibr export and the text tables
# of the tools layer (no PLplot or CLI11), the same code the `vgyro` executable runs.
target_link_libraries(vgyro_python PRIVATE vgyro_tools_text vgyro::calib vgyro::allan vgyro::filters vgyro::models vgyro::io vgyro::core)
set_target_properties(vgyro_python PROPERTIES OUTPUT_NAME _vgyro LIBRARY_OUTPUT_DIRECTORY ${_pkg_dir})

set(_py_sources vgyro/__init__.py)
foreach(_f IN LISTS _py_sources)
  configure_file(${_f} ${VGYRO_PYTHON_BUILD_DIR}/${_f} COPYONLY)
endforeach()

# cmake --install: into <prefix>/${VGYRO_PYTHON_INSTALL_DIR}/vgyro. The default is the prefix-relative
# path of the interpreter's own scheme for add-on packages (Debian: lib/python3.X/dist-packages, which
# its python3 searches under /usr/local; elsewhere lib/python3.X/site-packages).
if(NOT VGYRO_PYTHON_INSTALL_DIR)
  execute_process(COMMAND "${Python3_EXECUTABLE}" -c
    "import sysconfig; s = 'posix_local' if 'posix_local' in sysconfig.get_scheme_names() else 'posix_prefix'; p = sysconfig.get_path('platlib', s, vars={'base': '/B', 'platbase': '/B'}); p = p[len('/B/'):] ; print(p[len('local/'):] if p.startswith('local/') else p)"
    OUTPUT_VARIABLE _py_inst OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _rc)
  if(NOT _rc EQUAL 0 OR _py_inst STREQUAL "")
    set(_py_inst "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/site-packages")
  endif()
  set(VGYRO_PYTHON_INSTALL_DIR "${_py_inst}" CACHE STRING "Where `cmake --install` puts the vgyro Python package (relative to the prefix)")
endif()
install(TARGETS vgyro_python LIBRARY DESTINATION ${VGYRO_PYTHON_INSTALL_DIR}/vgyro COMPONENT python)
install(FILES ${_py_sources} DESTINATION ${VGYRO_PYTHON_INSTALL_DIR}/vgyro COMPONENT python)

# Tests (pytest, run by ctest): python/tests.
if(VGYRO_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(VGYRO_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
