// Closest point on a triangle to a point (Ericson, Real-Time Collision Detection,
// sec. 5.1.5): classification into the seven Voronoi regions, exact in double.
#pragma once

#include <sutura/collision/contact.hpp>
#include <sutura/collision/shapes.hpp>

namespace sutura::collision {

struct PointTriangleResult {
  Vec3 p_WQ = Vec3::Zero();         // closest point on the triangle, m
  Vec3 barycentric = Vec3::Zero();  // of p_WQ (weights of A, B, C)
  TriangleRegion region = TriangleRegion::kFace;
  double distance = 0.0;            // |p_WP - p_WQ|, m
};

// @pre nothing: validates its input.
// @throws InputError if a point is non-finite or the triangle has zero area
//         (|AB x AC| below 1e-14 |longest edge|^2, i.e. an angle under ~1e-14 rad).
PointTriangleResult closestPointOnTriangle(const Vec3& p_WP, const TriangleGeom& triangle);

// Unit outward normal (B - A) x (C - A) / |...|. @throws InputError as above.
Vec3 triangleNormal(const TriangleGeom& triangle);

}  // namespace sutura::collision
