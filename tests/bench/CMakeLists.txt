# Benchmarks (Google Benchmark), not run by ctest. Build: cmake --build build/release --target benchmarks
#   tests/bench/<layer>_<name>_bench.cc   -> executable bench_<layer>_<name> (Google Benchmark main)
#   tests/bench/<name>_main.cc            -> executable <name> with its own main (e.g. Monte-Carlo programs)
# Run them from a Release build, one at a time, on an otherwise idle machine.
find_package(benchmark REQUIRED)
add_custom_target(benchmarks)
set(_libs vgyro::allan vgyro::models vgyro::io vgyro::core)
foreach(_l filters calib)
  if(TARGET vgyro_${_l})
    list(APPEND _libs vgyro::${_l})
  endif()
endforeach()
# A new benchmark or program needs its line here.
set(_benches
  calib_allan
  calib_joint_fit
  core_binary_write
  core_record_io
  filters_fusers
  filters_imu
  models_simulator
)
set(_mains
  adequacy_montecarlo
  allan_stream_rss
  calib_montecarlo
  long_run
)
list(TRANSFORM _benches APPEND _bench.cc OUTPUT_VARIABLE _bench_files)
list(TRANSFORM _mains APPEND _main.cc OUTPUT_VARIABLE _main_files)
vgyro_check_listed("*_bench.cc" ${_bench_files})
vgyro_check_listed("*_main.cc" ${_main_files})
foreach(_name ${_benches})
  add_executable(bench_${_name} ${_name}_bench.cc)
  vgyro_target_defaults(bench_${_name})
  target_include_directories(bench_${_name} PRIVATE ${VGYRO_TESTS_DIR})
  target_link_libraries(bench_${_name} PRIVATE ${_libs} benchmark::benchmark benchmark::benchmark_main)
  add_dependencies(benchmarks bench_${_name})
endforeach()
foreach(_name ${_mains})
  add_executable(${_name} ${_name}_main.cc)
  vgyro_target_defaults(${_name})
  target_include_directories(${_name} PRIVATE ${VGYRO_TESTS_DIR})
  target_link_libraries(${_name} PRIVATE ${_libs})
  add_dependencies(benchmarks ${_name})
endforeach()

# Reduced-size runs of the Monte-Carlo programs under ctest (issue 17 item 7), so that their checks gate
# CI: each exits 1 when one of its checks fails. Label `slow` (excluded from the ASan run).
#   long_run: 2e6 epochs (the full run is 1e8): symmetric PD covariance, finite outputs, |z| < 6 at
#     checkpoints, flat RSS; ~4 s of CPU in Release.
#   calib_montecarlo: 4 seeds of the 6-gyro array at N = 2^18 (every joint calibration succeeds), and
#     2 seeds of the 12-gyro two-factor array at N = 2^18 (the default joint fit always gives weights).
if(TARGET long_run)
  add_test(NAME bench_long_run_reduced COMMAND long_run --epochs 2000000)
  set_tests_properties(bench_long_run_reduced PROPERTIES LABELS slow TIMEOUT 900)
endif()
if(TARGET calib_montecarlo)
  add_test(NAME bench_calib_montecarlo_reduced COMMAND calib_montecarlo 4 18)
  add_test(NAME bench_calib_montecarlo_factor_reduced COMMAND calib_montecarlo --factor-mc 12 262144 2)
  set_tests_properties(bench_calib_montecarlo_reduced bench_calib_montecarlo_factor_reduced
                       PROPERTIES LABELS slow TIMEOUT 900)
endif()
