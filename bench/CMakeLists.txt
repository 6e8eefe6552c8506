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

# The CasADi peer (bench/casadi_model.py): the paper's model (A1) in CasADi symbolics, its RK4 step
# and Jacobians generated as C when the bench is built, checked against hitchdyn first (the build
# fails on a mismatch). Generated code, so never committed; built only when the configuring Python
# has casadi and hitchdyn, else bench_core builds without it. Compiled with bench_core's flags
# (portable, no -march), once at -O2 and once at -O3, both linked into bench_core.
find_package(Python COMPONENTS Interpreter QUIET)
set(_hd_casadi OFF)
if(Python_EXECUTABLE)
  execute_process(COMMAND "${Python_EXECUTABLE}" -c "import casadi, hitchdyn"
                  RESULT_VARIABLE _hd_casadi_rc OUTPUT_QUIET ERROR_QUIET)
  if(_hd_casadi_rc EQUAL 0)
    set(_hd_casadi ON)
  endif()
endif()
if(_hd_casadi)
  set(_gen "${CMAKE_CURRENT_BINARY_DIR}/casadi_gen")
  add_custom_command(
    OUTPUT "${_gen}/hd_casadi_o2.c" "${_gen}/hd_casadi_o3.c" "${_gen}/hd_casadi_o2.h" "${_gen}/hd_casadi_o3.h"
    COMMAND "${Python_EXECUTABLE}" "${CMAKE_CURRENT_SOURCE_DIR}/casadi_model.py" --check --generate "${_gen}"
    DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/casadi_model.py"
    COMMENT "CasADi: checking the model against hitchdyn and generating its C")
  add_library(hd_casadi_o2 OBJECT "${_gen}/hd_casadi_o2.c")
  target_compile_options(hd_casadi_o2 PRIVATE $<$<C_COMPILER_ID:GNU,Clang>:-O2>)
  add_library(hd_casadi_o3 OBJECT "${_gen}/hd_casadi_o3.c")
  target_compile_options(hd_casadi_o3 PRIVATE $<$<C_COMPILER_ID:GNU,Clang>:-O3>)
  target_sources(bench_core PRIVATE $<TARGET_OBJECTS:hd_casadi_o2> $<TARGET_OBJECTS:hd_casadi_o3>
                                    "${_gen}/hd_casadi_o2.h" "${_gen}/hd_casadi_o3.h")
  target_include_directories(bench_core PRIVATE "${_gen}")
  target_compile_definitions(bench_core PRIVATE HDBENCH_CASADI=1)
  message(STATUS "hitchdyn bench: CasADi peer on (${Python_EXECUTABLE})")
else()
  message(STATUS "hitchdyn bench: CasADi peer off (no casadi or hitchdyn in ${Python_EXECUTABLE})")
endif()
