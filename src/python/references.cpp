// The Cartesian tasks' point references in hqp._core (references.hpp): their legs and parts.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/vector.h>

#include <utility>
#include <vector>

#include <hqp/references.hpp>

#include "common.hpp"

namespace hqp::python {

namespace {

Leaf line(const Vec3& start, const Vec3& goal, double t_start, double t_end) {
  Leaf leaf;
  leaf.kind = Leaf::Kind::line;
  leaf.start = start;
  leaf.delta = goal - start;
  leaf.t_start = t_start;
  leaf.t_end = t_end;
  return leaf;
}

Leaf circle(const Vec3& e1, const Vec3& e2, const Vec3& centre, double radius, double phase, double t_start,
            double t_end, double omega, double ramp) {
  Leaf leaf;
  leaf.kind = Leaf::Kind::circle;
  leaf.e1 = e1;
  leaf.e2 = e2;
  leaf.centre = centre;
  leaf.radius = radius;
  leaf.phase = phase;
  leaf.t_start = t_start;
  leaf.t_end = t_end;
  leaf.omega = omega;
  leaf.ramp = ramp;
  return leaf;
}

}  // namespace

void bind_references(nb::module_& m) {
  nb::class_<Leaf>(m, "Leaf");
  m.def("line", &line, nb::arg("start"), nb::arg("goal"), nb::arg("t_start"), nb::arg("t_end"));
  m.def("circle", &circle, nb::arg("e1"), nb::arg("e2"), nb::arg("centre"), nb::arg("radius"), nb::arg("phase"),
        nb::arg("t_start"), nb::arg("t_end"), nb::arg("omega"), nb::arg("ramp"));

  nb::class_<PointReference>(m, "PointReference")
      .def(nb::init<>())
      .def("add_part", [](PointReference& r, double start, std::vector<Leaf> legs) {
        r.parts.push_back({start, std::move(legs)});
      });
}

}  // namespace hqp::python
