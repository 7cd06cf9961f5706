// The task interface: a task reads the model and the updated state and writes its term into one
// the caller owns (allocated once, kept from tick to tick), as Pinocchio's algorithms write into
// Data. The reference is tasks/base.py; the impedance law is its base's.
#pragma once

#include <stdexcept>
#include <string>

#include <hqp/references.hpp>
#include <hqp/state.hpp>
#include <hqp/term.hpp>

namespace hqp {

class Task {
 public:
  virtual ~Task() = default;
  virtual int dim() const = 0;
  //! This tick's term into ``term`` from the model, the state updated at this tick's (q, qdot)
  //! and the time t [s]. ``data`` is not const: its frame Jacobians are made on their first read.
  void compute(const Model& model, Data& data, double t, Term& term) {
    term.acceleration.reset();
    term.has_bound = false;
    compute_term(model, data, t, term);
  }
  virtual void reset() {}
  //! an inequality task (a virtual fixture): its term carries the exact rows (Term::bound_J)
  virtual bool inequality() const { return false; }
  //! a row less than this fraction independent of the levels above is dropped
  //! (hqp.runtime.fixed_rows; Tick::drop_fixed_rows); 0: never
  virtual double min_independence() const { return 0.0; }
  virtual void set_reference(const Vec&, const Vec&, const Vec&) {
    throw std::invalid_argument("task '" + name + "' has no settable reference");
  }
  std::string name;

 protected:
  //! The task's own part of compute: every field of ``term`` but acceleration and the bound,
  //! which compute has cleared, are written.
  virtual void compute_term(const Model& model, Data& data, double t, Term& term) = 0;

  //! F = K (t_d - t) + D (tdot_d - J qdot), term.J being set: F, error, reference and value.
  void law(const Vec& value, const Target& target, const Vec& qdot, Term& term) const {
    term.error = target.value - value;
    const Vec velocity = term.J * qdot;
    const Vec rate = target.velocity ? Vec(*target.velocity - velocity) : Vec(-velocity);
    term.F = K * term.error + D * rate;
    term.reference = target.value;
    term.value = value;
  }
  Mat K, D;
};

}  // namespace hqp
