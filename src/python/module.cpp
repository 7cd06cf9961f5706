// nanobind bindings of the compiled tick: hqp._core. Built by scikit-build-core from
// pyproject.toml (CMakeLists.txt); the Python side is hqp/runtime/compiled.py. Each area is bound in its
// own source: solvers.cpp, references.cpp, tick.cpp.
#include <nanobind/nanobind.h>
#include <nanobind/stl/string.h>

#include <string>

#include "common.hpp"

namespace nb = nanobind;

namespace {

//! How the module was built (hqp bench records it with the machine).
nb::dict build_info() {
  nb::dict info;
#ifdef NDEBUG
  info["ndebug"] = true;
#else
  info["ndebug"] = false;
#endif
#ifdef __OPTIMIZE__
  info["optimized"] = true;
#else
  info["optimized"] = false;
#endif
  info["compiler"] = std::string(__VERSION__);
  info["eigen"] = std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) + "." +
                  std::to_string(EIGEN_MINOR_VERSION);
  return info;
}

}  // namespace

NB_MODULE(_core, m) {
  m.doc() = "The compiled control tick (hqp.runtime.compiled is its Python side).";
  m.def("build_info", &build_info);
  // the largest size of a tick's vectors and matrices (types.hpp): larger stacks run in Python
  m.attr("MAX_SIZE") = hqp::kMaxSize;
  hqp::python::bind_solvers(m);
  hqp::python::bind_references(m);
  hqp::python::bind_tick(m);
}
