#include "tool_geometry.hpp"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace sutura::tools::detail {
namespace {

// A solid of the tool for mass properties: its volume, centre and inertia
// per unit mass about that centre (T axes).
struct Solid {
  double volume = 0.0;
  Vec3 p_TC = Vec3::Zero();
  Mat3 J_T = Mat3::Zero();
};

Solid boxSolid(const Pose& X_TS, const Vec3& h) {
  Solid s;
  s.volume = 8.0 * h.x() * h.y() * h.z();
  s.p_TC = X_TS.p_WT;
  const Vec3 h2 = h.cwiseProduct(h);
  const Mat3 J_S = (Vec3(h2.y() + h2.z(), h2.x() + h2.z(), h2.x() + h2.y()) / 3.0).asDiagonal();
  const Mat3 R = X_TS.R_WT.toRotationMatrix();
  s.J_T = R * J_S * R.transpose();
  return s;
}

// A needle segment as a solid cylinder along its chord. The hemispherical caps
// are left out: inside the chain they overlap the neighbours, and the two at the
// ends hold (4/3) r / L, about 3%, of a segment's volume.
Solid cylinderSolid(const Vec3& p_TA, const Vec3& p_TB, double r) {
  Solid s;
  const Vec3 axis = p_TB - p_TA;
  const double L = axis.norm();
  s.volume = std::numbers::pi * r * r * L;
  s.p_TC = 0.5 * (p_TA + p_TB);
  const Vec3 a = axis / L;
  const Mat3 aa = a * a.transpose();
  s.J_T = (3.0 * r * r + L * L) / 12.0 * (Mat3::Identity() - aa) + 0.5 * r * r * aa;
  return s;
}

// Uniform density: each solid gets mass in proportion to its volume.
void setMassProperties(const std::vector<Solid>& solids, double mass, ToolGeometry& g) {
  double volume = 0.0;
  Vec3 moment = Vec3::Zero();
  for (const Solid& s : solids) {
    volume += s.volume;
    moment += s.volume * s.p_TC;
  }
  const Vec3 p_TCm = moment / volume;
  Mat3 I = Mat3::Zero();
  for (const Solid& s : solids) {
    const double m = mass * s.volume / volume;
    const Vec3 d = s.p_TC - p_TCm;
    I += m * (s.J_T + (d.squaredNorm() * Mat3::Identity() - d * d.transpose()));
  }
  I = 0.5 * (I + I.transpose());
  g.mass = {mass, p_TCm, I};

  const Eigen::SelfAdjointEigenSolver<Mat3> eig(I);
  Mat3 R_TB = eig.eigenvectors();
  if (R_TB.determinant() < 0.0) R_TB.col(2) = -R_TB.col(2);  // keep B right-handed
  g.X_TB.R_WT = Eigen::Quaterniond(R_TB).normalized();
  g.X_TB.p_WT = p_TCm;
  g.principal_moments = eig.eigenvalues();
}

}  // namespace

ToolGeometry scalpelGeometry(const ScalpelDef& def) {
  ToolGeometry g;
  g.kind = ToolKind::kScalpel;
  g.boxes.push_back({ToolPart::kBlade, def.X_TBlade, def.blade_half_extents});
  g.boxes.push_back({ToolPart::kHandle, def.X_THandle, def.handle_half_extents});
  g.p_TTip = def.p_TTip;
  g.p_TEdgeA = def.p_TEdgeA;
  g.p_TEdgeB = def.p_TEdgeB;
  g.smallest_feature = std::min(def.blade_half_extents.minCoeff(), def.handle_half_extents.minCoeff());
  g.bounding_radius = 0.0;
  for (const BoxPart& b : g.boxes) {
    g.bounding_radius = std::max(g.bounding_radius, b.X_TS.p_WT.norm() + b.half_extents.norm());
  }
  setMassProperties({boxSolid(def.X_TBlade, def.blade_half_extents), boxSolid(def.X_THandle, def.handle_half_extents)},
                    def.mass, g);
  return g;
}

ToolGeometry needleGeometry(const NeedleDef& def) {
  ToolGeometry g;
  g.kind = ToolKind::kNeedle;
  const double R = def.arc_radius;
  const double sweep = 2.0 * std::numbers::pi * def.arc_fraction;
  auto p_T = [&](double angle) { return Vec3(R * std::cos(angle), R * std::sin(angle), 0.0); };
  std::vector<Solid> solids;
  for (int i = 0; i < def.segments; ++i) {
    // End points from the angle, not accumulated, so the tip is exact.
    const Vec3 a = p_T(sweep * i / def.segments);
    const Vec3 b = p_T(sweep * (i + 1) / def.segments);
    g.capsules.push_back({a, b, def.wire_radius});
    solids.push_back(cylinderSolid(a, b, def.wire_radius));
  }
  g.p_TTail = p_T(0.0);
  g.p_TTip = p_T(sweep);
  g.tip_direction_T = Vec3(-std::sin(sweep), std::cos(sweep), 0.0);
  g.smallest_feature = def.wire_radius;
  g.bounding_radius = R + def.wire_radius;
  setMassProperties(solids, def.mass, g);
  return g;
}

}  // namespace sutura::tools::detail
