# C++ tests: small standalone programs (harness in check.hpp), run by ctest.
set(_warn -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)

function(hitchdyn_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE hitchdyn ${ARGN})
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${name} PRIVATE ${_warn})
  endif()
  if(HITCHDYN_SANITIZE)
    target_compile_options(${name} PRIVATE -fsanitize=address,undefined,float-cast-overflow -fno-omit-frame-pointer -fno-sanitize-recover=all)
    target_link_options(${name} PRIVATE -fsanitize=address,undefined,float-cast-overflow)
  endif()
  add_test(NAME ${name} COMMAND ${name} --seed 12345 --count 1000)
endfunction()

hitchdyn_test(test_core)
# The control tests, one translation unit per group of Riccati instantiations so that a parallel
# build compiles them side by side: the run-time-size solvers (12 x 4 storage), the fixed-size
# 6 x 1 solvers, and the controller with the closed loop (one 4 x 1 CARE).
hitchdyn_test(test_riccati)
hitchdyn_test(test_riccati_fixed)
hitchdyn_test(test_control)
# the closed-loop simulation: actuator, latency, the RK4 step checked along a run
hitchdyn_test(test_closed_loop)
# the sensor models and the real-time estimator: checks, rejection, gate, float, no allocation
hitchdyn_test(test_estimator)
# the batched closed loop: saturating tyre, manoeuvres, thread and chunk invariance, no allocation
find_package(Threads REQUIRED)
hitchdyn_test(test_cases Threads::Threads)
# the Hurwitz test of the critical speed against the eigenvalues and stability_limit(); the map on threads
hitchdyn_test(test_hurwitz Threads::Threads)
# the batched RK4 step: sincos bound, lanes against the scalar step, status per lane, paths, no allocation
hitchdyn_test(test_batch)
