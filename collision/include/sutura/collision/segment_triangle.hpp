// Closest points between a segment and a triangle: zero with the crossing point
// when the segment passes through the triangle, else the best of the two endpoint-
// triangle and three segment-edge pairs (a standard result for convex polytopes).
#pragma once

#include <sutura/collision/contact.hpp>
#include <sutura/collision/shapes.hpp>

namespace sutura::collision {

struct SegmentTriangleResult {
  double distance = 0.0;            // m; exactly 0 when the segment meets the triangle
  double s = 0.0;                   // p_WS = p_WA + s (p_WB - p_WA)
  Vec3 p_WS = Vec3::Zero();         // on the segment
  Vec3 p_WT = Vec3::Zero();         // on the triangle
  Vec3 barycentric = Vec3::Zero();  // of p_WT
  TriangleRegion region = TriangleRegion::kFace;
  bool crosses = false;             // segment passes through the triangle's interior plane crossing
};

// Where closest points are not unique (segment parallel to the face or to an
// edge), one closest pair is returned; the distance is exact.
// @throws InputError on non-finite points or a zero-area triangle.
SegmentTriangleResult closestPointsSegmentTriangle(const Vec3& p_WA, const Vec3& p_WB,
                                                   const TriangleGeom& triangle);

}  // namespace sutura::collision
