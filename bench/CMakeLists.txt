# Benchmarks of the C++ core (issue 5). Two builds of the same source:
#   bench_core         portable: the project's flags only (Release: -O3), no -march
#   bench_core_native  the same with -march=native, for comparison; never shipped
add_executable(bench_core bench_core.cpp)
target_link_libraries(bench_core PRIVATE hitchdyn)
target_include_directories(bench_core PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})

add_executable(bench_core_native bench_core.cpp)
target_link_libraries(bench_core_native PRIVATE hitchdyn)
target_include_directories(bench_core_native PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(bench_core_native PRIVATE HDBENCH_NATIVE=1)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(bench_core_native PRIVATE -march=native)
endif()

# The operation counts (a counting scalar through the templated kernels), a separate executable
# because those instantiations are slow to compile; its timings would mean nothing.
add_executable(bench_count bench_core.cpp)
target_link_libraries(bench_count PRIVATE hitchdyn)
target_include_directories(bench_count PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(bench_count PRIVATE HDBENCH_COUNT=1)
target_compile_options(bench_count PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-O1>)
