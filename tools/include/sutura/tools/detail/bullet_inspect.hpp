// Private: reads back the Bullet settings of a tool body as plain numbers, so
// tests can check that every threshold really is at millimetre scale.
#pragma once

#include <sutura/tools/tool_world.hpp>

#include <vector>

namespace sutura::tools::detail {

struct BulletBodySettings {
  bool kinematic = false;
  bool deactivation_disabled = false;
  double inverse_mass = 0.0;
  Vec3 local_inertia = Vec3::Zero();            // principal moments, kg m^2
  double compound_margin = 0.0;                 // m
  std::vector<double> child_margins;            // m, per compound child
  std::vector<Vec3> box_half_extents;           // m, with margin, per box child
  std::vector<double> capsule_radii;            // m, per capsule child
  double ccd_motion_threshold = 0.0;            // m
  double ccd_swept_sphere_radius = 0.0;         // m
  double linear_sleeping_threshold = 0.0;       // m/s
  double angular_sleeping_threshold = 0.0;      // rad/s
  double contact_processing_threshold = 0.0;    // m
  double contact_breaking_threshold = 0.0;      // m, as the dispatcher computes it
  double linear_damping = 0.0, angular_damping = 0.0;
  double friction = 0.0, restitution = 0.0;
  bool gyroscopic_implicit = false;
  bool world_gravity_disabled = false;
  double split_impulse_penetration_threshold = 0.0;  // m, world solver
  int solver_iterations = 0;
};

}  // namespace sutura::tools::detail
