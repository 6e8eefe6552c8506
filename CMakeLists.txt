cmake_minimum_required(VERSION 3.18)

# The version lives in pyproject.toml only; read it from there (or from scikit-build-core).
if(DEFINED SKBUILD_PROJECT_VERSION)
  set(_hitchdyn_version "${SKBUILD_PROJECT_VERSION}")
else()
  file(READ "${CMAKE_CURRENT_SOURCE_DIR}/pyproject.toml" _pyproject)
  string(REGEX MATCH "\nversion = \"([0-9]+\\.[0-9]+\\.[0-9]+)\"" _m "${_pyproject}")
  set(_hitchdyn_version "${CMAKE_MATCH_1}")
endif()

# The Python package's build (scikit-build-core) takes clang when it is on PATH and no compiler was
# chosen (CC, CXX or CMAKE_<LANG>_COMPILER unset): the bindings are heavy in templates, and clang's
# front end compiles the wheel in about half gcc's CPU time (278 s against 551 s, bench/README). Set
# CXX (and CC) to choose another compiler, or HITCHDYN_WHEEL_PREFER_CLANG=OFF to keep CMake's default.
# Builds outside scikit-build-core keep CMake's default compiler.
option(HITCHDYN_WHEEL_PREFER_CLANG "Python package builds: prefer clang when no compiler was chosen" ON)
if(DEFINED SKBUILD AND HITCHDYN_WHEEL_PREFER_CLANG AND NOT DEFINED CMAKE_CXX_COMPILER AND NOT DEFINED CMAKE_C_COMPILER
   AND NOT DEFINED ENV{CXX} AND NOT DEFINED ENV{CC})
  find_program(HITCHDYN_CLANGXX NAMES clang++)
  find_program(HITCHDYN_CLANG NAMES clang)
  if(HITCHDYN_CLANGXX AND HITCHDYN_CLANG)
    set(CMAKE_CXX_COMPILER "${HITCHDYN_CLANGXX}" CACHE FILEPATH "C++ compiler (clang preferred for the wheel)")
    set(CMAKE_C_COMPILER "${HITCHDYN_CLANG}" CACHE FILEPATH "C compiler (clang preferred for the wheel)")
  endif()
endif()

project(hitchdyn VERSION ${_hitchdyn_version} LANGUAGES CXX C)

set(_top OFF)
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(_top ON)
endif()

option(HITCHDYN_BUILD_TESTS "Build the C++ tests" ${_top})
option(HITCHDYN_BUILD_PYTHON "Build the Python extension hitchdyn._core" OFF)
option(HITCHDYN_BUILD_BENCH "Build the C++ benchmarks" OFF)
option(HITCHDYN_BUILD_EXAMPLES "Build the C++ examples" ${_top})
option(HITCHDYN_INSTALL "Install headers, the C library and the CMake package" ${_top})
option(HITCHDYN_SANITIZE "Build tests with AddressSanitizer and UBSan (float-cast-overflow included)" OFF)
option(HITCHDYN_BUILD_FUZZ "Build the libFuzzer harness (clang)" OFF)
option(HITCHDYN_BUILD_FMU "Build the FMI 2.0 FMU binaries of the plant and of the controller with its estimator (cpp/src/fmu)" ${HITCHDYN_BUILD_PYTHON})

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Eigen: a system or user-provided config first, else the one pip's cmeel-eigen carries.
find_package(Eigen3 3.4 CONFIG QUIET)
if(NOT Eigen3_FOUND)
  find_package(Python COMPONENTS Interpreter QUIET)
  if(Python_Interpreter_FOUND)
    execute_process(COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
                    OUTPUT_VARIABLE _cmeel_prefix OUTPUT_STRIP_TRAILING_WHITESPACE
                    ERROR_QUIET RESULT_VARIABLE _cmeel_rc)
    if(_cmeel_rc EQUAL 0 AND _cmeel_prefix)
      list(APPEND CMAKE_PREFIX_PATH "${_cmeel_prefix}")
    endif()
  endif()
  find_package(Eigen3 3.4 CONFIG REQUIRED)
endif()

include(GNUInstallDirs)

configure_file(cpp/version.hpp.in "${PROJECT_BINARY_DIR}/include/hitchdyn/version.hpp" @ONLY)

# The header-only core.
add_library(hitchdyn INTERFACE)
add_library(hitchdyn::hitchdyn ALIAS hitchdyn)
target_include_directories(hitchdyn INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/cpp/include>
  $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(hitchdyn INTERFACE Eigen3::Eigen)
target_compile_features(hitchdyn INTERFACE cxx_std_17)

if(EXISTS "${PROJECT_SOURCE_DIR}/cpp/src/hitchdyn_c.cpp" AND
   (HITCHDYN_BUILD_TESTS OR HITCHDYN_BUILD_EXAMPLES OR HITCHDYN_INSTALL OR HITCHDYN_BUILD_FUZZ OR HITCHDYN_BUILD_FMU))
  # The C interface: a small static library over the core (not needed by the Python module).
  # Its users need only its C header and libm: the core (and Eigen) is a private build-time
  # dependency, and the library is compiled without exceptions, RTTI or thread-safe statics, so that
  # it references nothing of the C++ runtime and links with a plain C toolchain.
  add_library(hitchdyn_c STATIC cpp/src/hitchdyn_c.cpp)
  add_library(hitchdyn::hitchdyn_c ALIAS hitchdyn_c)
  target_include_directories(hitchdyn_c PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/cpp/include>
    $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(hitchdyn_c PRIVATE $<BUILD_INTERFACE:hitchdyn>)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(hitchdyn_c PRIVATE -fno-exceptions -fno-rtti -fno-threadsafe-statics)
  endif()
  find_library(HITCHDYN_LIBM m)
  if(HITCHDYN_LIBM)
    target_link_libraries(hitchdyn_c PUBLIC m)
  endif()
  set_target_properties(hitchdyn_c PROPERTIES POSITION_INDEPENDENT_CODE ON)
  set(_hitchdyn_has_c ON)
endif()

if(HITCHDYN_BUILD_PYTHON)
  find_package(Python COMPONENTS Interpreter Development.Module REQUIRED)
  find_package(pybind11 CONFIG REQUIRED)
  # No link-time optimization for the module: with it every binding translation unit is compiled
  # a second time, serially, at link; the numeric kernels are header-only templates inlined per
  # translation unit anyway.
  if(NOT DEFINED CMAKE_INTERPROCEDURAL_OPTIMIZATION)
    set(CMAKE_INTERPROCEDURAL_OPTIMIZATION OFF)
  endif()
  file(GLOB _bind_sources CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/python/bindings/*.cpp")
  # the longest unit (both Riccati solvers) first, so that a parallel build starts it first
  list(SORT _bind_sources)
  list(REMOVE_ITEM _bind_sources "${PROJECT_SOURCE_DIR}/python/bindings/bind_riccati.cpp")
  list(INSERT _bind_sources 0 "${PROJECT_SOURCE_DIR}/python/bindings/bind_riccati.cpp")
  pybind11_add_module(_core MODULE ${_bind_sources})
  target_link_libraries(_core PRIVATE hitchdyn)
  # The binding sources are compiled in two groups, one translation unit each (CMake's unity build):
  # the compile time of a unit is about half template instantiation in the front end, and a group
  # instantiates pybind11's machinery and the core templates its files share (the 4 x 4
  # eigensolver, the exact model's dual-number Jacobians, the dynamic-size decompositions) once
  # instead of once per file. clang 14 CPU time, -O3, one job on an idle core: the Riccati solvers,
  # c2d and the analysis (the first group) took 108 s against 139 s as three groups; the model, the
  # batch, the controller, the estimator and the cases (the second group) 74 s against 83 s as two;
  # all in one unit 160 s. Two groups are quicker on two cores than one: the first group on one
  # core, the second with the C library and the FMU (103 s together) on the other. The groups are
  # compiled in the order of their first file in the list above, so the longest (Riccati's) starts
  # first. HITCHDYN_UNITY_BINDINGS=OFF compiles each file on its own (quicker rebuilds while
  # editing one of them).
  option(HITCHDYN_UNITY_BINDINGS "Compile the Python bindings in groups (unity build)" ON)
  if(HITCHDYN_UNITY_BINDINGS)
    set(_b "${PROJECT_SOURCE_DIR}/python/bindings")
    set_source_files_properties("${_b}/bind_riccati.cpp" "${_b}/bind_discretize.cpp" "${_b}/bind_analysis.cpp"
                                "${_b}/bind_sweep_poles.cpp" PROPERTIES UNITY_GROUP linalg)
    set_source_files_properties("${_b}/module.cpp" "${_b}/bind_params.cpp" "${_b}/bind_model.cpp"
                                "${_b}/bind_batch.cpp" "${_b}/bind_control.cpp" "${_b}/bind_cases.cpp"
                                "${_b}/bind_estimation.cpp" PROPERTIES UNITY_GROUP model)
    set_target_properties(_core PROPERTIES UNITY_BUILD ON UNITY_BUILD_MODE GROUP)
  endif()
  target_compile_definitions(_core PRIVATE HITCHDYN_VERSION_STRING="${PROJECT_VERSION}")
  install(TARGETS _core LIBRARY DESTINATION hitchdyn)
endif()

if(HITCHDYN_BUILD_FMU AND TARGET hitchdyn_c)
  add_subdirectory(cpp/src/fmu)
endif()

if(HITCHDYN_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
  if(TARGET hitchdyn_c)
    add_subdirectory(tests/c)
  endif()
endif()

if(HITCHDYN_BUILD_EXAMPLES AND EXISTS "${PROJECT_SOURCE_DIR}/cpp/examples/CMakeLists.txt")
  add_subdirectory(cpp/examples)
endif()

if(HITCHDYN_BUILD_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

if(HITCHDYN_BUILD_BENCH)
  add_subdirectory(bench)
endif()

if(HITCHDYN_INSTALL)
  include(CMakePackageConfigHelpers)
  install(DIRECTORY cpp/include/hitchdyn DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(FILES "${PROJECT_BINARY_DIR}/include/hitchdyn/version.hpp"
          DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/hitchdyn)
  set(_cmake_dir ${CMAKE_INSTALL_LIBDIR}/cmake/hitchdyn)
  # Two export sets: the header-only C++ core (its config finds Eigen) and the C library (its link
  # interface names nothing but libm, so a C consumer needs no Eigen).
  install(TARGETS hitchdyn EXPORT hitchdynTargets INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(EXPORT hitchdynTargets NAMESPACE hitchdyn:: DESTINATION ${_cmake_dir})
  if(_hitchdyn_has_c)
    install(TARGETS hitchdyn_c EXPORT hitchdyn_cTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
    install(EXPORT hitchdyn_cTargets NAMESPACE hitchdyn:: DESTINATION ${_cmake_dir})
  endif()
  set(HITCHDYN_HAS_C ${_hitchdyn_has_c})
  configure_package_config_file(cmake/hitchdynConfig.cmake.in
    "${PROJECT_BINARY_DIR}/hitchdynConfig.cmake"
    INSTALL_DESTINATION ${_cmake_dir})
  write_basic_package_version_file("${PROJECT_BINARY_DIR}/hitchdynConfigVersion.cmake"
    COMPATIBILITY SameMinorVersion)
  install(FILES "${PROJECT_BINARY_DIR}/hitchdynConfig.cmake" "${PROJECT_BINARY_DIR}/hitchdynConfigVersion.cmake"
          DESTINATION ${_cmake_dir})

  # pkg-config: hitchdyn.pc (the C++ headers; Eigen through eigen3.pc when pkg-config knows one,
  # else the include directory this build used) and hitchdyn_c.pc (the C library and libm only).
  # The prefix is found relative to the .pc file, so the installed tree may be moved.
  set(_pc_dir ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
  file(RELATIVE_PATH _pc_to_prefix "${CMAKE_INSTALL_PREFIX}/${_pc_dir}" "${CMAKE_INSTALL_PREFIX}")
  string(REGEX REPLACE "/$" "" _pc_to_prefix "${_pc_to_prefix}")
  set(HITCHDYN_PC_TO_PREFIX "${_pc_to_prefix}")
  set(HITCHDYN_PC_EIGEN_REQUIRES "")
  set(HITCHDYN_PC_EIGEN_CFLAGS "")
  find_package(PkgConfig QUIET)
  if(PKG_CONFIG_FOUND)
    # as a consumer's pkg-config sees it: its environment and system paths, not CMAKE_PREFIX_PATH
    pkg_check_modules(_hd_eigen3_pc QUIET NO_CMAKE_PATH eigen3>=3.4)
  endif()
  if(_hd_eigen3_pc_FOUND)
    set(HITCHDYN_PC_EIGEN_REQUIRES "eigen3 >= 3.4")
  else()
    get_target_property(_eigen_inc Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
    foreach(_d IN LISTS _eigen_inc)
      string(APPEND HITCHDYN_PC_EIGEN_CFLAGS " -I${_d}")
    endforeach()
  endif()
  configure_file(cmake/hitchdyn.pc.in "${PROJECT_BINARY_DIR}/pkgconfig/hitchdyn.pc" @ONLY)
  install(FILES "${PROJECT_BINARY_DIR}/pkgconfig/hitchdyn.pc" DESTINATION ${_pc_dir})
  if(_hitchdyn_has_c)
    set(HITCHDYN_PC_LIBM "")
    if(HITCHDYN_LIBM)
      set(HITCHDYN_PC_LIBM " -lm")
    endif()
    configure_file(cmake/hitchdyn_c.pc.in "${PROJECT_BINARY_DIR}/pkgconfig/hitchdyn_c.pc" @ONLY)
    install(FILES "${PROJECT_BINARY_DIR}/pkgconfig/hitchdyn_c.pc" DESTINATION ${_pc_dir})
  endif()
endif()
