// Private: one linearly implicit (backward Euler) velocity update of a rigid
// tool under its virtual coupling, gravity and external loads.
//
// Generalised velocity u = (v, w): centre-of-mass velocity and angular velocity,
// world frame. Every force f(x, u) is linearised about the current state, with
// stiffness K = -df/dx and damping D = -df/du, and the update solves
//     (M + dt D + dt^2 K) u' = M u + dt f(x, u) + dt D u,
// i.e. M (u' - u) = dt f(x + dt u', u') to first order. For positive (semi-)
// definite K and D this is stable for any dt: the coupling and a contact whose
// stiffness is supplied never impose a step limit. The nonlinear rotation error
// and the moving lever arms are only linearised, which costs accuracy on large
// motions per step, not stability at equilibrium.
#pragma once

#include <sutura/core/types.hpp>

#include <vector>

namespace sutura::tools::detail {

struct LoadNow {
  Vec3 force_W = Vec3::Zero();   // N, the load's force at the current configuration
  Vec3 p_WQ = Vec3::Zero();      // m, its point now
  Vec3 torque_W = Vec3::Zero();  // N m, free couple
  Mat3 stiffness_W = Mat3::Zero();  // N/m, dF/dp_Q = -stiffness_W
  Mat3 damping_W = Mat3::Zero();    // N s/m, dF/dv_Q = -damping_W (force_W at the current velocity)
};

struct ImplicitStepInput {
  double dt = 0.0;
  double mass = 0.0;
  Mat3 I_W = Mat3::Zero();  // inertia about the centre of mass, world axes
  Vec3 p_WCm = Vec3::Zero();
  Vec3 v_WCm = Vec3::Zero();
  Vec3 w_W = Vec3::Zero();
  Vec3 p_WT = Vec3::Zero();  // coupling point (the tool origin) now
  Eigen::Quaterniond R_WT = Eigen::Quaterniond::Identity();
  // Target and its velocity (the coupling's other end).
  Vec3 p_WTarget = Vec3::Zero();
  Eigen::Quaterniond R_WTarget = Eigen::Quaterniond::Identity();
  Vec3 v_WTarget = Vec3::Zero();
  Vec3 w_WTarget = Vec3::Zero();
  double k_linear = 0.0, d_linear = 0.0;  // N/m, N s/m
  double k_angular = 0.0;                 // N m/rad
  Mat3 D_angular_W = Mat3::Zero();        // N m s/rad
  Vec3 gravity = Vec3::Zero();
  std::vector<LoadNow> loads;
};

struct ImplicitStepResult {
  Vec3 v_WCm = Vec3::Zero();  // u' = (v, w) after the step
  Vec3 w_W = Vec3::Zero();
};

// Rotation vector (axis times angle, angle in [0, pi]) of a unit quaternion.
Vec3 rotationVector(const Eigen::Quaterniond& q);

// Coupling wrench on the tool at a given state: force at the tool origin and
// torque of the angular spring-damper.
void couplingWrench(const ImplicitStepInput& in, const Vec3& v_WT, const Vec3& w_W, Vec3& force_W, Vec3& torque_W);

ImplicitStepResult implicitStep(const ImplicitStepInput& in);

}  // namespace sutura::tools::detail
