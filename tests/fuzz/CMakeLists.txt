# libFuzzer harness (clang only): cmake -DCMAKE_CXX_COMPILER=clang++ -DHITCHDYN_BUILD_FUZZ=ON
add_executable(fuzz_core fuzz_core.cpp ${PROJECT_SOURCE_DIR}/cpp/src/hitchdyn_c.cpp)
target_link_libraries(fuzz_core PRIVATE hitchdyn)
target_compile_options(fuzz_core PRIVATE -g -O2 -fsanitize=fuzzer,address,undefined,float-cast-overflow -fno-sanitize-recover=all
  -fno-sanitize-coverage=trace-cmp)
target_link_options(fuzz_core PRIVATE -fsanitize=fuzzer,address,undefined,float-cast-overflow)
