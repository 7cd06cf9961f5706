# The compiled control tick, hqp._core: the headers of include/hqp/ (the target hqp::core,
# cmake/hqp_core.cmake) and the bindings of src/python/, built by scikit-build-core from
# pyproject.toml against the C++ libraries that the Pinocchio, Coal and ProxSuite wheels ship
# (their headers, libraries and CMake configs live under site-packages/cmeel.prefix).
cmake_minimum_required(VERSION 3.22)
project(hqp_core LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT COMMAND_ERROR_IS_FATAL ANY)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE CMEEL_PREFIX COMMAND_ERROR_IS_FATAL ANY)
list(APPEND CMAKE_PREFIX_PATH "${CMEEL_PREFIX}")

find_package(nanobind CONFIG REQUIRED)
include(cmake/hqp_core.cmake)

# NOMINSIZE: nanobind builds for size (-Os) by default, which left Eigen's small dense kernels
# out of line: the tick took 25 us instead of 9.6 us (paper.yaml's stack, measured here).
nanobind_add_module(_core NB_STATIC NOMINSIZE src/python/module.cpp src/python/references.cpp
                    src/python/solvers.cpp src/python/tick.cpp)
target_link_libraries(_core PRIVATE hqp::core)
hqp_warnings(_core)
# The build's cmeel prefix is a temporary one (pip's isolated build): at run time the module
# finds libpinocchio_*.so and libcoal.so in the installed wheels' prefix, next to the package.
set_target_properties(_core PROPERTIES INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib")
install(TARGETS _core LIBRARY DESTINATION hqp)
