# The paper's controller as a C++ program (paper_controller.cpp): the core of include/hqp/
# (the target hqp::core, ../../cmake/hqp_core.cmake) without Python, against the C++ libraries
# of the Pinocchio and Coal wheels and the headers of the ProxSuite wheel. Their prefix is what
# `python -m cmeel cmake` prints:
#
#   cmake -S tests/cpp -B build/cpp -DCMAKE_PREFIX_PATH="$(python -m cmeel cmake)" [-DHQP_WERROR=ON]
#   cmake --build build/cpp
#
# The headers of Eigen, urdfdom and cereal that those packages' CMake configs ask for come from
# the test extra (cmeel-eigen, cmeel-urdfdom-headers, cmeel-cereal; see pyproject.toml).
# HQP_WERROR=ON (CI, through tests/test_cpp_core.py) makes a warning in our code an error.
cmake_minimum_required(VERSION 3.22)
project(hqp_paper_controller LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

include("${CMAKE_CURRENT_SOURCE_DIR}/../../cmake/hqp_core.cmake")

add_executable(paper_controller paper_controller.cpp)
target_link_libraries(paper_controller PRIVATE hqp::core)
hqp_warnings(paper_controller)
# -O3, as hqp._core is built (CMakeLists.txt: NOMINSIZE, Release)
target_compile_options(paper_controller PRIVATE $<$<CONFIG:Release>:-O3>)
# its own functions in the dynamic symbol table, so that an allocation's call stack names them
# (HQP_TRACE_ALLOCATIONS: the test attributes each allocation of a tick to the code it is in)
set_target_properties(paper_controller PROPERTIES ENABLE_EXPORTS ON)
