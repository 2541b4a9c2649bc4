#include "implicit_coupling.hpp"

#include <Eigen/LU>

#include <cmath>

namespace sutura::tools::detail {
namespace {

using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Jac = Eigen::Matrix<double, 3, 6>;

Mat3 skew(const Vec3& r) {
  Mat3 S;
  S << 0.0, -r.z(), r.y(), r.z(), 0.0, -r.x(), -r.y(), r.x(), 0.0;
  return S;
}

// Velocity of a point at lever arm r from the centre of mass: v + w x r = J u.
Jac pointJacobian(const Vec3& r) {
  Jac J;
  J.leftCols<3>() = Mat3::Identity();
  J.rightCols<3>() = -skew(r);
  return J;
}

}  // namespace

Vec3 rotationVector(const Eigen::Quaterniond& q_in) {
  // q and -q are the same rotation; w >= 0 picks the angle in [0, pi].
  const Eigen::Quaterniond q = q_in.w() < 0.0 ? Eigen::Quaterniond(-q_in.coeffs()) : q_in;
  const double s = q.vec().norm();
  if (s < 1.0e-12) return 2.0 * q.vec();  // small angle: 2 sin(a/2) ~ a
  return q.vec() * (2.0 * std::atan2(s, q.w()) / s);
}

void couplingWrench(const ImplicitStepInput& in, const Vec3& v_WT, const Vec3& w_W, Vec3& force_W, Vec3& torque_W) {
  force_W = in.k_linear * (in.p_WTarget - in.p_WT) + in.d_linear * (in.v_WTarget - v_WT);
  torque_W = in.k_angular * rotationVector(in.R_WTarget * in.R_WT.conjugate()) + in.D_angular_W * (in.w_WTarget - w_W);
}

ImplicitStepResult implicitStep(const ImplicitStepInput& in) {
  Mat6 M = Mat6::Zero();
  M.topLeftCorner<3, 3>() = in.mass * Mat3::Identity();
  M.bottomRightCorner<3, 3>() = in.I_W;
  Vec6 u;
  u << in.v_WCm, in.w_W;

  Mat6 K = Mat6::Zero();
  Mat6 D = Mat6::Zero();
  Vec6 f = Vec6::Zero();

  // Linear coupling: spring-damper at the tool origin.
  const Jac J_T = pointJacobian(in.p_WT - in.p_WCm);
  Vec3 F_c, tau_c;
  couplingWrench(in, J_T * u, in.w_W, F_c, tau_c);
  f += J_T.transpose() * F_c;
  K += in.k_linear * J_T.transpose() * J_T;
  D += in.d_linear * J_T.transpose() * J_T;
  // Angular coupling: the error log(R_target R^T) falls by dt w' over the
  // step, to first order, so its stiffness is k_w on the rotation block.
  f.tail<3>() += tau_c;
  K.bottomRightCorner<3, 3>() += in.k_angular * Mat3::Identity();
  D.bottomRightCorner<3, 3>() += in.D_angular_W;

  f.head<3>() += in.mass * in.gravity;

  for (const LoadNow& load : in.loads) {
    const Jac J_Q = pointJacobian(load.p_WQ - in.p_WCm);
    f += J_Q.transpose() * load.force_W;
    f.tail<3>() += load.torque_W;
    K += J_Q.transpose() * load.stiffness_W * J_Q;
    D += J_Q.transpose() * load.damping_W * J_Q;
  }

  const Mat6 A = M + in.dt * D + in.dt * in.dt * K;
  const Vec6 b = M * u + in.dt * f + in.dt * (D * u);
  // K from a user stiffness need not be symmetric, so LU rather than LDLT.
  const Vec6 u_next = A.partialPivLu().solve(b);
  return {u_next.head<3>(), u_next.tail<3>()};
}

}  // namespace sutura::tools::detail
