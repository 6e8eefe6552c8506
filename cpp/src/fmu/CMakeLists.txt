# The plant as an FMI 2.0 FMU binary (Model Exchange and Co-Simulation): a shared library with the
# fmi2* functions over the C library. Built with the Python wheel, which installs it inside the
# package (hitchdyn/fmu/binaries/<platform>/); hitchdyn.fmu.export zips it with the model description.
# The controller with its estimator as a second FMU (Co-Simulation), hitchdyn_controller_fmu: its
# own binary, as each FMU's fmi2* functions have the same names; export_controller zips it.
add_library(hitchdyn_fmu SHARED hitchdyn_fmu.cpp)
target_link_libraries(hitchdyn_fmu PRIVATE hitchdyn_c hitchdyn)
add_library(hitchdyn_controller_fmu SHARED hitchdyn_controller_fmu.cpp)
target_link_libraries(hitchdyn_controller_fmu PRIVATE hitchdyn_c hitchdyn)
foreach(_fmu hitchdyn_fmu hitchdyn_controller_fmu)
  set_target_properties(${_fmu} PROPERTIES PREFIX "" OUTPUT_NAME ${_fmu}
    CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${_fmu} PRIVATE -fno-exceptions -fno-rtti -fno-threadsafe-statics)
  endif()
  if(CMAKE_SYSTEM_NAME STREQUAL "Linux")
    # only the fmi2* functions are exported (not the C library's), and no C++ runtime is needed
    target_link_options(${_fmu} PRIVATE -Wl,--exclude-libs,ALL -Wl,--as-needed)
  endif()
endforeach()

# The FMI platform folder of this build.
if(CMAKE_SIZEOF_VOID_P EQUAL 8)
  set(_bits 64)
else()
  set(_bits 32)
endif()
if(WIN32)
  set(HITCHDYN_FMU_PLATFORM win${_bits})
elseif(APPLE)
  set(HITCHDYN_FMU_PLATFORM darwin${_bits})
else()
  set(HITCHDYN_FMU_PLATFORM linux${_bits})
endif()
if(HITCHDYN_BUILD_PYTHON)
  install(TARGETS hitchdyn_fmu hitchdyn_controller_fmu LIBRARY DESTINATION hitchdyn/fmu/binaries/${HITCHDYN_FMU_PLATFORM}
                               RUNTIME DESTINATION hitchdyn/fmu/binaries/${HITCHDYN_FMU_PLATFORM})
endif()
