# vgyro::allan: the Allan statistics (estimators, their exact covariances, chi-square bounds, the simple
# white-noise + random-walk fit). Between models and calib; no Ceres, no JSON: a program that only wants
# Allan deviations links this.
#   allan_scales.cc          scale grids, estimator names, input checks (allan_internal.h)
#   allan_estimators.cc      the batch estimators
#   octave_accumulator.cc    the streaming octave estimator (its state: NonOverlappingOctaveAccumulator::Impl)
#   allan_simd_portable.cc   hot loops, portable versions and the run-time dispatch (contract: allan_simd.h)
#   allan_simd_avx2.cc       hot loops, AVX2 + FMA versions: the only file compiled with -mavx2 -mfma
#   allan_kernels.cc         exact estimator covariances and confidence bounds
set(_vgyro_allan_src
  src/allan_estimators.cc
  src/allan_kernels.cc
  src/allan_scales.cc
  src/allan_simd_avx2.cc
  src/allan_simd_portable.cc
  src/octave_accumulator.cc
  src/segmented_allan.cc
  src/white_random_walk_fit.cc
)
vgyro_check_listed("src/*.cc" ${_vgyro_allan_src})
vgyro_add_layer(allan allan SOURCES ${_vgyro_allan_src})
target_link_libraries(vgyro_allan PUBLIC vgyro::models vgyro::core Eigen3::Eigen)
# AVX2 + FMA kernels on x86-64 (GCC or Clang), chosen at run time; the rest of the library stays on the
# baseline ISA. Elsewhere allan_simd_avx2.cc compiles to nothing and the portable versions run.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$" AND CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set_source_files_properties(src/allan_simd_avx2.cc PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
  target_compile_definitions(vgyro_allan PRIVATE VGYRO_ALLAN_AVX2_KERNELS=1)
endif()
