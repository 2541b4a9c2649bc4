#include <sutura/collision/segment_triangle.hpp>

#include <sutura/collision/point_triangle.hpp>
#include <sutura/collision/segment_segment.hpp>

#include "checks.hpp"

#include <limits>

namespace sutura::collision {

SegmentTriangleResult closestPointsSegmentTriangle(const Vec3& p_WA, const Vec3& p_WB,
                                                   const TriangleGeom& triangle) {
  const Vec3 n = detail::checkTriangle(triangle);
  detail::checkFinite(p_WA, "segment: p_WA");
  detail::checkFinite(p_WB, "segment: p_WB");
  const Vec3& a = triangle.p_WA;

  SegmentTriangleResult best;
  // Transversal crossing: the only configuration in which neither an endpoint
  // nor a triangle edge carries the closest pair.
  const double hA = n.dot(p_WA - a);
  const double hB = n.dot(p_WB - a);
  if ((hA < 0.0 && hB > 0.0) || (hA > 0.0 && hB < 0.0)) {
    const double s = hA / (hA - hB);
    const Vec3 x = p_WA + s * (p_WB - p_WA);
    const PointTriangleResult q = closestPointOnTriangle(x, triangle);
    if (q.region == TriangleRegion::kFace) {
      best.distance = 0.0;
      best.s = s;
      best.p_WS = x;
      best.p_WT = q.p_WQ;
      best.barycentric = q.barycentric;
      best.region = q.region;
      best.crosses = true;
      return best;
    }
  }

  // Endpoints against the triangle.
  best.distance = std::numeric_limits<double>::infinity();
  for (int end = 0; end < 2; ++end) {
    const Vec3& p = end == 0 ? p_WA : p_WB;
    const PointTriangleResult q = closestPointOnTriangle(p, triangle);
    if (q.distance < best.distance) {
      best.distance = q.distance;
      best.s = end;
      best.p_WS = p;
      best.p_WT = q.p_WQ;
      best.barycentric = q.barycentric;
      best.region = q.region;
    }
  }
  // The segment against each edge.
  const Vec3* v[3] = {&triangle.p_WA, &triangle.p_WB, &triangle.p_WC};
  for (int k = 0; k < 3; ++k) {
    const SegmentSegmentResult e = closestPointsSegmentSegment(p_WA, p_WB, *v[k], *v[(k + 1) % 3]);
    if (e.distance < best.distance) {
      best.distance = e.distance;
      best.s = e.s;
      best.p_WS = e.p_W1;
      best.p_WT = e.p_W2;
      Vec3 bary = Vec3::Zero();
      bary[k] = 1.0 - e.t;
      bary[(k + 1) % 3] = e.t;
      best.barycentric = bary;
      // Edge interiors are edges; ends of an edge are vertices.
      if (e.t <= 0.0) {
        best.region = static_cast<TriangleRegion>(static_cast<int>(TriangleRegion::kVertexA) + k);
      } else if (e.t >= 1.0) {
        best.region = static_cast<TriangleRegion>(static_cast<int>(TriangleRegion::kVertexA) + (k + 1) % 3);
      } else {
        best.region = static_cast<TriangleRegion>(static_cast<int>(TriangleRegion::kEdgeAB) + k);
      }
    }
  }
  return best;
}

}  // namespace sutura::collision
