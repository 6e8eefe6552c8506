# A C program against the C interface.
add_executable(test_c_api test_c_api.c)
target_link_libraries(test_c_api PRIVATE hitchdyn_c m)
set_target_properties(test_c_api PROPERTIES LINKER_LANGUAGE CXX C_STANDARD 11 C_STANDARD_REQUIRED ON)
add_test(NAME test_c_api COMMAND test_c_api)
