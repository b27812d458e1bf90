# SPDX-License-Identifier: Apache-2.0
# One Google Benchmark program per area: benchmarks/bench_<area>.cpp -> bench_<area>.
# Each compares its kernels against a reference measured in the same run.
find_package(benchmark REQUIRED)
file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${bench_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE gvla_core gvla_warnings benchmark::benchmark)
  if(name STREQUAL "bench_grasp" AND TARGET gvla_collision)
    target_link_libraries(${name} PRIVATE gvla_collision)
    target_compile_definitions(${name} PRIVATE GVLA_BENCH_HAS_FCL=1)
  endif()
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
endforeach()
