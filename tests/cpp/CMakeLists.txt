# C++ tests: small standalone programs (harness in check.hpp), run by ctest.
set(_warn -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)

# hitchdyn_test(name [SANITIZE_O0] [COST seconds] [libraries...]). COST: the test's run time in
# seconds under the sanitizers (measured with ctest -j2 beside a build), ctest's COST property, so
# that a parallel ctest starts the longest tests first. SANITIZE_O0: under the sanitizers
# (HITCHDYN_SANITIZE) the test is compiled without optimization, whatever the build type. The
# sanitizers check the same at -O0 (ASan's and UBSan's checks are inserted either way; no optimization
# removes an access before it is checked); the flag is for the tests that are costly to compile and
# quick to run: with clang 14 and ASan + UBSan, test_riccati_fixed.cpp compiled in 70 s at -O0 against
# 139 s at -O1, and ran in 9.2 s against 0.65 s. The tests that run long under the sanitizers
# (test_cases, test_hurwitz) keep the build type's level.
function(hitchdyn_test name)
  cmake_parse_arguments(PARSE_ARGV 1 _ht "SANITIZE_O0" "COST" "")
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE hitchdyn ${_ht_UNPARSED_ARGUMENTS})
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${name} PRIVATE ${_warn})
  endif()
  if(HITCHDYN_SANITIZE)
    target_compile_options(${name} PRIVATE -fsanitize=address,undefined,float-cast-overflow -fno-omit-frame-pointer -fno-sanitize-recover=all)
    target_link_options(${name} PRIVATE -fsanitize=address,undefined,float-cast-overflow)
    if(_ht_SANITIZE_O0)
      target_compile_options(${name} PRIVATE -O0)  # after the build type's flags: this level wins
    endif()
  endif()
  add_test(NAME ${name} COMMAND ${name} --seed 12345 --count 1000)
  if(DEFINED _ht_COST)
    set_tests_properties(${name} PROPERTIES COST ${_ht_COST})
  endif()
endfunction()

hitchdyn_test(test_core SANITIZE_O0 COST 30)
# The control tests, one translation unit per group of Riccati instantiations so that a parallel
# build compiles them side by side: the run-time-size solvers (12 x 4 storage), the fixed-size
# 6 x 1 solvers, and the controller with the closed loop (one 4 x 1 CARE).
hitchdyn_test(test_riccati SANITIZE_O0 COST 45)
hitchdyn_test(test_riccati_fixed SANITIZE_O0 COST 9)
hitchdyn_test(test_control SANITIZE_O0 COST 24)
# the closed-loop simulation: actuator, latency, the RK4 step checked along a run
hitchdyn_test(test_closed_loop SANITIZE_O0 COST 12)
# the sensor models and the real-time estimator: checks, rejection, gate, float, no allocation
hitchdyn_test(test_estimator SANITIZE_O0 COST 21)
# the batched closed loop: saturating tyre, manoeuvres, thread and chunk invariance, no allocation
find_package(Threads REQUIRED)
hitchdyn_test(test_cases COST 5 Threads::Threads)
# the Hurwitz test of the critical speed against the eigenvalues and stability_limit(); the map on threads
hitchdyn_test(test_hurwitz COST 45 Threads::Threads)
# the batched RK4 step: sincos bound, lanes against the scalar step, status per lane, paths, no allocation
hitchdyn_test(test_batch SANITIZE_O0 COST 3)
