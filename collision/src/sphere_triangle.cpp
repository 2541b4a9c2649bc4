#include <sutura/collision/sphere_triangle.hpp>

#include <sutura/collision/point_triangle.hpp>

#include "checks.hpp"

namespace sutura::collision {

TriangleContact sphereTriangle(const Sphere& sphere, const TriangleGeom& triangle) {
  const Vec3 n = detail::checkTriangle(triangle);
  detail::checkFinite(sphere.p_WC, "Sphere::p_WC");
  detail::checkRadius(sphere.radius, "Sphere::radius");

  const PointTriangleResult q = closestPointOnTriangle(sphere.p_WC, triangle);
  const double tol = detail::roundingTolerance(
      {detail::magnitude(triangle), sphere.p_WC.cwiseAbs().maxCoeff(), sphere.radius});

  TriangleContact c;
  c.p_WT = q.p_WQ;
  c.barycentric = q.barycentric;
  c.region = q.region;
  if (q.distance > tol) {
    c.normal_W = (sphere.p_WC - q.p_WQ) / q.distance;
    c.signed_distance = q.distance - sphere.radius;
  } else {
    // Centre on the triangle: every direction of the normal cone separates after
    // moving by the radius; +n is the documented choice.
    c.normal_W = n;
    c.signed_distance = -sphere.radius;
    c.region = detail::regionOf(q.barycentric);
  }
  if (q.region == TriangleRegion::kFace && q.distance > tol) {
    // In the face region c - q is parallel to n; using n itself keeps the normal
    // exact instead of carrying the rounding of the subtraction.
    c.normal_W = n.dot(sphere.p_WC - q.p_WQ) >= 0.0 ? n : Vec3(-n);
  }
  c.p_WS = sphere.p_WC - sphere.radius * c.normal_W;
  c.side = q.distance > tol ? detail::sideOfGap(sphere.p_WC - q.p_WQ, n, tol) : Side::kFront;
  return c;
}

}  // namespace sutura::collision
