# AVX2 against portable Allan kernels on the same input (issue 15 item 2). The portable build is a test-only
# copy of vgyro::allan's sources compiled with VGYRO_ALLAN_NO_AVX2 (the switch allan_simd.h documents for this);
# two executables dump every estimate, compare_kernels.py compares them. The kernels one by one: allan_simd_test.cc.
get_target_property(_allan_src vgyro_allan SOURCES)
get_target_property(_allan_dir vgyro_allan SOURCE_DIR)
set(_portable_src)
foreach(_s ${_allan_src})
  list(APPEND _portable_src ${_allan_dir}/${_s})
endforeach()
add_library(vgyro_allan_portable_for_test STATIC ${_portable_src})
vgyro_target_defaults(vgyro_allan_portable_for_test)
target_include_directories(vgyro_allan_portable_for_test PUBLIC ${_allan_dir}/include)
target_compile_definitions(vgyro_allan_portable_for_test PUBLIC VGYRO_ALLAN_NO_AVX2)
target_link_libraries(vgyro_allan_portable_for_test PUBLIC vgyro::models vgyro::core Eigen3::Eigen)

add_executable(allan_kernel_dump allan_kernel_dump_main.cc)
vgyro_target_defaults(allan_kernel_dump)
target_link_libraries(allan_kernel_dump PRIVATE vgyro::allan)
add_executable(allan_kernel_dump_portable allan_kernel_dump_main.cc)
vgyro_target_defaults(allan_kernel_dump_portable)
target_link_libraries(allan_kernel_dump_portable PRIVATE vgyro_allan_portable_for_test)

find_package(Python3 COMPONENTS Interpreter REQUIRED)
add_test(NAME allan_avx2_vs_portable
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/compare_kernels.py
                 $<TARGET_FILE:allan_kernel_dump> $<TARGET_FILE:allan_kernel_dump_portable>)
set_tests_properties(allan_avx2_vs_portable PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300)
