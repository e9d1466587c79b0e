# pytest suites of the Python module, registered with ctest (label `python`; never in the ASan build, where
# the module is not built). One ctest entry per file so that `ctest -j` runs them in parallel.
set(_py_tests test_allan test_errors test_roundtrip test_demo test_threads)
set(_env "PYTHONPATH=${VGYRO_PYTHON_BUILD_DIR}" "PYTHONDONTWRITEBYTECODE=1")
if(TARGET vgyro)
  list(APPEND _env "VGYRO_EXE=$<TARGET_FILE:vgyro>")
endif()
foreach(_t IN LISTS _py_tests)
  add_test(NAME python_${_t}
           COMMAND ${VGYRO_PYTHON_EXECUTABLE} -m pytest -q -p no:cacheprovider
                   --basetemp=${CMAKE_CURRENT_BINARY_DIR}/tmp_${_t} ${CMAKE_CURRENT_SOURCE_DIR}/${_t}.py
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(python_${_t} PROPERTIES ENVIRONMENT "${_env}" LABELS python TIMEOUT 600)
endforeach()
# The installed package: `cmake --install` into a fresh prefix, import it from there (label package).
add_test(NAME python_install
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_install.sh ${PROJECT_BINARY_DIR} ${VGYRO_PYTHON_EXECUTABLE}
                 ${VGYRO_PYTHON_INSTALL_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(python_install PROPERTIES LABELS "python;package" TIMEOUT 900)
# The notebook-style example of docs/ runs and writes its plot (a small record to keep it quick).
add_test(NAME python_example_allan_plot
         COMMAND ${VGYRO_PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/docs/examples/python_allan_plot.py
                 --samples 65536 -o ${CMAKE_CURRENT_BINARY_DIR}/allan_python.png
         WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
set_tests_properties(python_example_allan_plot PROPERTIES ENVIRONMENT "${_env};MPLCONFIGDIR=${CMAKE_CURRENT_BINARY_DIR}/mpl"
                     LABELS python TIMEOUT 300)
