# The C++ baseline of python/bench/bench_python.py (not run by ctest): the same library calls as the
# Python API on the same data. Run: python3 python/bench/bench_python.py --cpp build/release/python/bench/vgyro_python_bench_cpp
add_executable(vgyro_python_bench_cpp cpp_timing.cc)
vgyro_target_defaults(vgyro_python_bench_cpp)
target_link_libraries(vgyro_python_bench_cpp PRIVATE vgyro::allan vgyro::filters vgyro::models vgyro::core)
if(TARGET benchmarks)
  add_dependencies(benchmarks vgyro_python_bench_cpp)
endif()
