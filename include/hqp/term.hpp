// What a task gives the solvers and the log: its term (tasks.TaskTerm).
#pragma once

#include <optional>

#include <hqp/types.hpp>

namespace hqp {

//! What a task gives the solver and the log (tasks.TaskTerm).
struct Term {
  Mat J;
  Vec F, error, reference, value;
  std::optional<Vec> acceleration;
  //! an inequality task's exact rows bound_J qddot >= bound_lower (hqp.core.contract.TaskBound), for
  //! the cascade; has_bound false for an equality task
  bool has_bound = false;
  Mat bound_J;
  Vec bound_lower;
};

}  // namespace hqp
