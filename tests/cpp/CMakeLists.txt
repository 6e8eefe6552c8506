add_executable(hitchdyn_tests test_main.cpp)
