// The controller's robot model from a robot's MJCF (robots/<name>/<name>.xml) in C++: what
// robots/__init__.py's load_robot builds with Pinocchio, set up the same way, so that a C++
// program needs no Python to get it. The reference is robots/assemble.py (_mount_tool,
// _build_pinocchio, _pinocchio_model). It reads a model that follows the loader's conventions
// only (robots/contract.py's defaults: a site named "flange", the velocity limits as a
// <numeric>, one torque motor per joint; every joint the arm's, no <include>), as iiwa7.xml
// does, not a robot.yaml:
//
// - Pinocchio's MJCF parser, which ignores the pose of the first body under <worldbody>: the
//   base placement (position, roll-pitch-yaw) is applied to the first joints, to the frames on
//   the universe and to its inertia, as _pinocchio_model does;
// - the tool tip: a frame "tool_tip" tool_length beyond the "flange" site along its +z, parallel
//   to it (the Python loader adds it as a site of the flange's body; the flange carries no
//   rotation of its own there either);
// - the armature (reflected rotor inertia) on M's diagonal, the MJCF's gravity, and the limits
//   the loader reads through MuJoCo: joint ranges, <custom><numeric name="velocity_limits">,
//   and the torque limits from the symmetric ctrlranges of the actuators.
//
// Header-only, Python-free; a program that includes it links pinocchio::pinocchio_parsers (the
// MJCF parser's compiled part) besides pinocchio::pinocchio_default.
#pragma once

#include <boost/property_tree/ptree.hpp>
#include <boost/property_tree/xml_parser.hpp>
#include <cmath>
#include <map>
#include <optional>
#include <pinocchio/math.hpp>
#include <pinocchio/parsers/mjcf.hpp>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <hqp/model.hpp>

namespace hqp {

inline constexpr const char* kFlange = "flange";

//! How to set the robot up (robots.load_robot's arguments, in SI units and radians).
struct RobotOptions {
  Vec3 base_position = Vec3::Zero();  // [m], origin of the base body in the world
  Vec3 base_rpy = Vec3::Zero();       // [rad], R = Rz(yaw) Ry(pitch) Rx(roll)
  double tool_length = 0.1742;        // [m], flange to tool tip along flange +z
  Vec armature;                       // (n,) [kg m^2]; empty: none
  // the controller's model error (hqp.build.controller_model): link masses and inertias scaled
  double mass_scale = 1.0, inertia_scale = 1.0;
};

//! The robot in the world with its tool (robots.RobotDescription's C++ part).
struct Robot {
  pinocchio::Model model;
  std::vector<std::string> joint_names;  // in the order of q
  Vec q_lower, q_upper;                  // (n,) [rad]
  Vec velocity_limits;                   // (n,) [rad/s]
  Vec torque_limits;                     // (n,) [N m], |tau| <= limit
  double tool_length = 0.0;              // [m]
};

namespace detail {

inline std::vector<double> numbers(const std::string& text, const std::string& what) {
  std::istringstream in(text);
  std::vector<double> out;
  double x;
  while (in >> x) out.push_back(x);
  if (!in.eof()) throw std::invalid_argument("the robot's MJCF: " + what + " is not a list of numbers: '" + text + "'");
  return out;
}

inline std::optional<std::string> attribute(const boost::property_tree::ptree& element, const std::string& name) {
  if (auto value = element.get_optional<std::string>("<xmlattr>." + name)) return *value;
  return std::nullopt;
}

//! What the loader reads through MuJoCo and Pinocchio's parser does not: the gravity, the
//! velocity limits, the actuators' ctrlranges (by joint) and the name of the base body.
struct MjcfExtras {
  Vec3 gravity = Vec3(0.0, 0.0, -9.81);  // MuJoCo's default
  std::vector<double> velocity;
  std::map<std::string, std::vector<double>> ctrlrange;
  std::string base_body;
};

inline MjcfExtras read_extras(const std::string& path) {
  namespace pt = boost::property_tree;
  pt::ptree tree;
  try {
    pt::read_xml(path, tree);
  } catch (const pt::xml_parser_error& error) {
    throw std::invalid_argument(std::string("cannot read the robot's MJCF: ") + error.what());
  }
  const auto root = tree.get_child_optional("mujoco");
  if (!root) throw std::invalid_argument("the robot's MJCF has no <mujoco> element: " + path);
  MjcfExtras extras;
  for (const auto& [tag, element] : *root) {
    if (tag == "option") {
      if (auto g = attribute(element, "gravity")) {
        const auto v = numbers(*g, "option gravity");
        if (v.size() != 3) throw std::invalid_argument("the robot's MJCF: option gravity needs 3 numbers");
        extras.gravity = Vec3(v[0], v[1], v[2]);
      }
    } else if (tag == "custom") {
      for (const auto& [kind, numeric] : element)
        if (kind == "numeric" && attribute(numeric, "name") == std::optional<std::string>("velocity_limits"))
          extras.velocity = numbers(attribute(numeric, "data").value_or(""), "velocity_limits");
    } else if (tag == "actuator") {
      for (const auto& [kind, actuator] : element) {
        if (kind == "<xmlattr>" || kind == "<xmlcomment>") continue;
        const auto joint = attribute(actuator, "joint");
        const auto range = attribute(actuator, "ctrlrange");
        if (joint && range) extras.ctrlrange[*joint] = numbers(*range, "ctrlrange of " + *joint);
      }
    } else if (tag == "worldbody" && extras.base_body.empty()) {
      for (const auto& [kind, body] : element)
        if (kind == "body") {
          extras.base_body = attribute(body, "name").value_or("");
          break;
        }
    }
  }
  if (extras.base_body.empty())
    throw std::invalid_argument("the robot's MJCF has no named base body under <worldbody>");
  return extras;
}

}  // namespace detail

//! The robot of the MJCF at ``path`` set up as ``options`` say (robots.load_robot).
inline Robot load_robot(const std::string& path, const RobotOptions& options) {
  if (!(options.tool_length > 0.0 && std::isfinite(options.tool_length)))
    throw std::invalid_argument("tool_length must be a positive number of metres");
  const detail::MjcfExtras extras = detail::read_extras(path);
  Robot robot;
  pinocchio::Model& model = robot.model;
  pinocchio::mjcf::buildModel(path, model);
  const int n = model.nv;
  for (pinocchio::JointIndex j = 1; j < static_cast<pinocchio::JointIndex>(model.njoints); ++j)
    robot.joint_names.push_back(model.names[j]);
  if (model.nq != n || static_cast<int>(robot.joint_names.size()) != n)
    throw std::invalid_argument("the loader expects a fixed base and revolute joints (nq = nv = joints)");

  // The base: Pinocchio's parser ignores the pose of the first body; the correction (the
  // wanted base pose times the inverse of the parsed one) goes on everything attached to the
  // universe.
  if (!model.existFrame(extras.base_body))
    throw std::invalid_argument("no frame for the base body " + extras.base_body);
  const pinocchio::SE3 base(pinocchio::rpy::rpyToMatrix(options.base_rpy(0), options.base_rpy(1), options.base_rpy(2)),
                            options.base_position);
  const pinocchio::SE3 fix = base * model.frames[model.getFrameId(extras.base_body)].placement.inverse();
  for (pinocchio::JointIndex j = 1; j < static_cast<pinocchio::JointIndex>(model.njoints); ++j)
    if (model.parents[j] == 0) model.jointPlacements[j] = fix * model.jointPlacements[j];
  for (size_t i = 1; i < model.frames.size(); ++i)  // (frame 0 is the universe itself)
    if (model.frames[i].parentJoint == 0) model.frames[i].placement = fix * model.frames[i].placement;
  model.inertias[0] = fix.act(model.inertias[0]);

  // The tool tip on the flange.
  if (!model.existFrame(kFlange)) throw std::invalid_argument("the robot's MJCF has no site named 'flange'");
  const pinocchio::Frame& flange = model.frames[model.getFrameId(kFlange)];
  const pinocchio::SE3 tip = flange.placement * pinocchio::SE3(Mat3::Identity(), Vec3(0.0, 0.0, options.tool_length));
  model.addFrame(pinocchio::Frame(kToolTip, flange.parentJoint, flange.parentFrame, tip, pinocchio::OP_FRAME));
  robot.tool_length = options.tool_length;

  // Limits, armature, gravity.
  robot.q_lower = model.lowerPositionLimit;
  robot.q_upper = model.upperPositionLimit;
  if (static_cast<int>(extras.velocity.size()) != n)
    throw std::invalid_argument("the robot's MJCF needs " + std::to_string(n) + " velocity_limits");
  robot.velocity_limits = Eigen::Map<const Vec>(extras.velocity.data(), n);
  robot.torque_limits.resize(n);
  for (int j = 0; j < n; ++j) {
    const auto range = extras.ctrlrange.find(robot.joint_names[j]);
    if (range == extras.ctrlrange.end() || range->second.size() != 2 || range->second[0] != -range->second[1])
      throw std::invalid_argument("the robot's MJCF needs a symmetric ctrlrange for joint " + robot.joint_names[j]);
    robot.torque_limits(j) = range->second[1];
  }
  model.velocityLimit = robot.velocity_limits;
  model.effortLimit = robot.torque_limits;
  if (options.armature.size() == 0) {
    model.armature = Vec::Zero(n);
  } else {
    if (options.armature.size() != n || !options.armature.allFinite() || (options.armature.array() < 0.0).any())
      throw std::invalid_argument("armature must be " + std::to_string(n) + " non-negative numbers");
    model.armature = options.armature;
  }
  model.gravity = pinocchio::Motion(extras.gravity, Vec3::Zero());

  // The controller's model error, if any (hqp.build.controller_model).
  if (options.mass_scale != 1.0 || options.inertia_scale != 1.0)
    for (pinocchio::JointIndex j = 1; j < static_cast<pinocchio::JointIndex>(model.njoints); ++j) {
      const pinocchio::Inertia& inertia = model.inertias[j];
      const Mat3 rotational = options.inertia_scale * inertia.inertia().matrix();
      model.inertias[j] =
          pinocchio::Inertia(options.mass_scale * inertia.mass(), inertia.lever(), pinocchio::Symmetric3(rotational));
    }
  return robot;
}

}  // namespace hqp
