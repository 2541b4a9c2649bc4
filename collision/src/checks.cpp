#include "checks.hpp"

#include <algorithm>
#include <cmath>
#include <cmath>
#include <limits>
#include <sstream>

namespace sutura::collision::detail {

namespace {
std::string format(const Vec3& p) {
  std::ostringstream s;
  s.precision(17);
  s << "(" << p.x() << ", " << p.y() << ", " << p.z() << ")";
  return s.str();
}
}  // namespace

void checkFinite(const Vec3& p, const char* where) {
  if (!p.allFinite()) throw InputError(where, "non-finite point " + format(p));
}

void checkRadius(double radius, const char* where) {
  if (!std::isfinite(radius) || radius < 0.0) {
    std::ostringstream s;
    s << "radius must be finite and >= 0 m, got " << radius;
    throw InputError(where, s.str());
  }
}

Vec3 checkTriangle(const TriangleGeom& triangle) {
  checkFinite(triangle.p_WA, "TriangleGeom::p_WA");
  checkFinite(triangle.p_WB, "TriangleGeom::p_WB");
  checkFinite(triangle.p_WC, "TriangleGeom::p_WC");
  const Vec3 ab = triangle.p_WB - triangle.p_WA;
  const Vec3 ac = triangle.p_WC - triangle.p_WA;
  const Vec3 bc = triangle.p_WC - triangle.p_WB;
  const Vec3 cross = ab.cross(ac);
  const double longest2 = std::max({ab.squaredNorm(), ac.squaredNorm(), bc.squaredNorm()});
  // Relative test, so a sliver of 1e-6 rad still passes while a collapsed
  // triangle (whose normal would be rounding noise) is refused.
  if (!(cross.norm() > 1e-14 * longest2)) {
    std::ostringstream s;
    s.precision(17);
    s << "zero-area triangle A=" << format(triangle.p_WA) << " B=" << format(triangle.p_WB)
      << " C=" << format(triangle.p_WC) << " (|AB x AC| = " << cross.norm() << " m^2)";
    throw InputError("TriangleGeom", s.str());
  }
  return cross.normalized();
}

void checkBox(const Box& box) {
  if (!box.X_WB.isFinite()) throw InputError("Box::X_WB", "non-finite pose");
  const double qn = box.X_WB.R_WT.norm();
  if (std::abs(qn - 1.0) > 1e-9) {
    std::ostringstream s;
    s.precision(17);
    s << "rotation quaternion must be unit, |q| = " << qn;
    throw InputError("Box::X_WB", s.str());
  }
  if (!box.half_extents.allFinite() || (box.half_extents.array() < 0.0).any()) {
    std::ostringstream s;
    s << "half extents must be finite and >= 0 m, got (" << box.half_extents.transpose() << ")";
    throw InputError("Box::half_extents", s.str());
  }
}


double roundingTolerance(std::initializer_list<double> magnitudes) {
  double m = 0.0;
  for (double v : magnitudes) m = std::max(m, std::abs(v));
  return 64.0 * std::numeric_limits<double>::epsilon() * m;
}

double magnitude(const TriangleGeom& triangle) {
  return std::max({triangle.p_WA.cwiseAbs().maxCoeff(), triangle.p_WB.cwiseAbs().maxCoeff(),
                   triangle.p_WC.cwiseAbs().maxCoeff()});
}

Side sideOfGap(const Vec3& gap_W, const Vec3& n_triangle, double tolerance) {
  return gap_W.dot(n_triangle) >= -tolerance ? Side::kFront : Side::kBack;
}

TriangleRegion regionOf(const Vec3& barycentric, double zero) {
  const bool z0 = barycentric[0] <= zero, z1 = barycentric[1] <= zero, z2 = barycentric[2] <= zero;
  if (z1 && z2) return TriangleRegion::kVertexA;
  if (z0 && z2) return TriangleRegion::kVertexB;
  if (z0 && z1) return TriangleRegion::kVertexC;
  if (z2) return TriangleRegion::kEdgeAB;
  if (z0) return TriangleRegion::kEdgeBC;
  if (z1) return TriangleRegion::kEdgeCA;
  return TriangleRegion::kFace;
}

Side sideOf(const Vec3& normal_W, const Vec3& n_triangle) {
  return normal_W.dot(n_triangle) >= -kSideTolerance ? Side::kFront : Side::kBack;
}

void checkShape(const Sphere& s) {
  checkFinite(s.p_WC, "Sphere::p_WC");
  checkRadius(s.radius, "Sphere::radius");
}

void checkShape(const Capsule& c) {
  checkFinite(c.p_WA, "Capsule::p_WA");
  checkFinite(c.p_WB, "Capsule::p_WB");
  checkRadius(c.radius, "Capsule::radius");
}

}  // namespace sutura::collision::detail
