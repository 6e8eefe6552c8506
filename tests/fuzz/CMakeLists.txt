# libFuzzer harness (clang only): cmake -DCMAKE_CXX_COMPILER=clang++ -DHITCHDYN_BUILD_FUZZ=ON
add_executable(fuzz_core fuzz_core.cpp ${PROJECT_SOURCE_DIR}/cpp/src/hitchdyn_c.cpp)
target_link_libraries(fuzz_core PRIVATE hitchdyn)
# -g1 (line tables: a crash's stack trace keeps its files and lines) in place of full debug
# information: fuzz_core.cpp compiled in 192 s of clang CPU against 231 s with -g (three compiles side
# by side); -O1 saved no more (189 s), and -O2 keeps the executions per second
target_compile_options(fuzz_core PRIVATE -g1 -O2 -fsanitize=fuzzer,address,undefined,float-cast-overflow -fno-sanitize-recover=all
  -fno-sanitize-coverage=trace-cmp)
target_link_options(fuzz_core PRIVATE -fsanitize=fuzzer,address,undefined,float-cast-overflow)
