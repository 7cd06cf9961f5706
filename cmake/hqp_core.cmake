# The C++ core as a CMake target, hqp::core: the headers of include/hqp/ (header-only, an
# INTERFACE library) with the libraries they use. Included by the top-level CMakeLists.txt (the
# Python module hqp._core) and by tests/cpp/CMakeLists.txt (the C++ program), so that both build
# the same core with the same flags. The Pinocchio, Coal and ProxSuite configs are found on
# CMAKE_PREFIX_PATH (the wheels' cmeel prefix: `python -m cmeel cmake`).
include_guard(GLOBAL)

# (the system's FindBoost may predate the wheels' Boost and would warn about it)
set(Boost_NO_WARN_NEW_VERSIONS ON)
find_package(pinocchio REQUIRED)
find_package(coal REQUIRED)
# header-only; its `proxsuite` component needs Eigen and cereal (proxsuite[build])
find_package(proxsuite REQUIRED COMPONENTS proxsuite)

option(HQP_WERROR "Treat the compiler's warnings on the project's own code as errors (CI)" OFF)

add_library(hqp_core INTERFACE)
add_library(hqp::core ALIAS hqp_core)
target_include_directories(hqp_core INTERFACE "${CMAKE_CURRENT_LIST_DIR}/../include")
target_compile_features(hqp_core INTERFACE cxx_std_17)
# pinocchio_default: the algorithms; pinocchio_parsers: robot.hpp's MJCF parser. (Imported
# targets: their headers are SYSTEM include directories, so their warnings are not ours.)
# Not -march=native: Eigen's alignment would then differ from the Pinocchio libraries' (their
# Data no longer matched their Model: an assertion in a debug build, a crash in a release one).
target_link_libraries(hqp_core INTERFACE pinocchio::pinocchio_default pinocchio::pinocchio_parsers coal::coal
                                         proxsuite::proxsuite)

# hqp_warnings(TARGET): -Wall -Wextra on TARGET's own sources, -Werror with HQP_WERROR.
function(hqp_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra $<$<BOOL:${HQP_WERROR}>:-Werror>)
endfunction()
