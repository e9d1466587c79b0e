# Per-target settings: no global flags.
# VGYRO_BUILD_FUZZERS (clang only, with VGYRO_SANITIZE): every vgyro target gets libFuzzer's coverage
# instrumentation, so the fuzzers in tests/fuzz/ see the branches of the library code.
option(VGYRO_BUILD_FUZZERS "Build the libFuzzer targets in tests/fuzz (clang only)" OFF)
function(vgyro_target_defaults target)
  target_compile_features(${target} PUBLIC cxx_std_17)
  set_target_properties(${target} PROPERTIES CXX_EXTENSIONS OFF POSITION_INDEPENDENT_CODE ON)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic)
  if(VGYRO_SANITIZE)
    target_compile_options(${target} PUBLIC -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
    target_link_options(${target} PUBLIC -fsanitize=address,undefined)
    # Eigen stops trusting malloc's 16-byte alignment under ASan (__SANITIZE_ADDRESS__) and switches to its
    # offset-storing allocator, but Debian's libceres.a is built without ASan and uses plain malloc/free.
    # Their inline Eigen templates are merged at link time, so memory allocated one way was freed the other
    # (ASan: bad-free in BDCSVD under ceres::Covariance). glibc's and ASan's malloc both return 16-byte
    # aligned blocks on x86_64, so keep Eigen's plain-malloc path, as in libceres.a.
    target_compile_definitions(${target} PUBLIC EIGEN_MALLOC_ALREADY_ALIGNED=1)
  endif()
  if(VGYRO_BUILD_FUZZERS)
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer-no-link)
  endif()
endfunction()

# A library layer: vgyro_<layer> with alias vgyro::<layer>, headers in include/.
function(vgyro_add_layer layer export_name)
  cmake_parse_arguments(A "" "" "SOURCES" ${ARGN})
  add_library(vgyro_${layer} ${A_SOURCES})
  add_library(vgyro::${export_name} ALIAS vgyro_${layer})
  set_target_properties(vgyro_${layer} PROPERTIES EXPORT_NAME ${export_name} OUTPUT_NAME vgyro_${export_name})
  target_include_directories(vgyro_${layer} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  vgyro_target_defaults(vgyro_${layer})
endfunction()

# Source lists are explicit (issue 15): a new file needs its line in the CMakeLists.txt of its folder.
# vgyro_check_listed(<pattern> <file>...) fails the configure step when a file matching <pattern> (relative
# to the current source dir, e.g. "src/*.cc" or "*_test.cc") is not among <file>..., so that a file added
# without its line (e.g. one arriving in a merge) is reported instead of silently not built or not tested.
# Only a check at configure time: what is built is the explicit list.
function(vgyro_check_listed pattern)
  file(GLOB _present RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/${pattern})
  foreach(_f ${_present})
    if(NOT _f IN_LIST ARGN)
      file(RELATIVE_PATH _dir ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR})
      message(FATAL_ERROR "${_dir}/${_f} is not in the source list of ${_dir}/CMakeLists.txt: add its line there "
                          "(source lists are explicit), or remove the file")
    endif()
  endforeach()
endfunction()
