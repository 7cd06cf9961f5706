// The constant part of what a tick reads of the robot (Pinocchio's Model, as against its Data):
// the controller's robot model, the frames the tasks read, the tool and the trocar. Built once;
// nothing in the tick changes it. The per-tick part is state.hpp's Data.
#pragma once

#include <coal/shape/geometric_shapes.h>

#include <map>
#include <memory>
#include <optional>
#include <pinocchio/multibody/model.hpp>
#include <stdexcept>
#include <string>
#include <vector>

#include <hqp/types.hpp>

namespace hqp {

inline constexpr const char* kToolTip = "tool_tip";

class Model {
 public:
  //! A frame a task reads: its Pinocchio index and its slot in Data::jacobians.
  struct Frame {
    pinocchio::FrameIndex id = 0;
    size_t slot = 0;
  };

  //! ``frames``: those the tasks read (the tool tip is added); ``trocar``: the RCM's point in W
  //! [m], or none; ``tool_length``: flange to tool tip [m] (> 0 where there is a trocar).
  Model(pinocchio::Model robot_model, const std::vector<std::string>& frames, double tool_length,
        std::optional<Vec3> trocar)
      : robot(std::move(robot_model)), n(robot.nv), tool_length(tool_length), trocar(trocar) {
    if (n < 1 || n > kMaxSize)
      throw std::invalid_argument("the compiled tick takes 1 to " + std::to_string(kMaxSize) +
                                  " joints, the model has " + std::to_string(n));
    std::vector<std::string> names = frames;
    names.push_back(kToolTip);
    for (const auto& name : names) {
      if (!robot.existFrame(name)) throw std::invalid_argument("frame '" + name + "' is not in the robot model");
      const size_t slot = frames_.size();
      frames_.emplace(name, Frame{robot.getFrameId(name), slot});  // (a repeated name: its first slot)
    }
    if (trocar) {
      if (!(tool_length > 0.0)) throw std::invalid_argument("the RCM needs the tool length (> 0 m)");
      shaft = std::make_shared<const coal::Capsule>(0.0, tool_length);
      point = std::make_shared<const coal::Sphere>(0.0);
    }
  }

  pinocchio::Model robot;      // the controller's model of the robot (not the plant's)
  int n;                       // joints: nq = nv
  double tool_length;          // [m]
  std::optional<Vec3> trocar;  // [m] in W
  //! the tool shaft as Coal's capsule (radius 0, centred on its frame, along its z) and the
  //! trocar as a point, where there is a trocar (shared: a moved Model keeps them in place)
  std::shared_ptr<const coal::Capsule> shaft;
  std::shared_ptr<const coal::Sphere> point;

  const Frame& frame(const std::string& name) const { return frames_.at(name); }
  bool has_frame(const std::string& name) const { return frames_.count(name) > 0; }
  size_t frame_count() const { return frames_.size(); }

 private:
  std::map<std::string, Frame> frames_;
};

}  // namespace hqp
