#include <sutura/collision/point_triangle.hpp>

#include "checks.hpp"

namespace sutura::collision {

Vec3 triangleNormal(const TriangleGeom& triangle) { return detail::checkTriangle(triangle); }

PointTriangleResult closestPointOnTriangle(const Vec3& p_WP, const TriangleGeom& triangle) {
  const Vec3 n = detail::checkTriangle(triangle);
  detail::checkFinite(p_WP, "closestPointOnTriangle: p_WP");
  return detail::closestPointOnCheckedTriangle(p_WP, triangle, n);
}

namespace detail {

PointTriangleResult closestPointOnCheckedTriangle(const Vec3& p_WP, const TriangleGeom& triangle, const Vec3& n) {
  const Vec3& a = triangle.p_WA;
  const Vec3& b = triangle.p_WB;
  const Vec3& c = triangle.p_WC;
  // Work in vectors relative to the vertices so that the large world offset
  // (up to 0.1 m) cancels before any product is formed.
  const Vec3 ab = b - a;
  const Vec3 ac = c - a;
  const Vec3 ap = p_WP - a;

  PointTriangleResult r;
  auto finish = [&](const Vec3& q, const Vec3& bary, TriangleRegion region) {
    r.p_WQ = q;
    r.barycentric = bary;
    r.region = region;
    r.distance = (p_WP - q).norm();
    return r;
  };

  const double d1 = ab.dot(ap);
  const double d2 = ac.dot(ap);
  if (d1 <= 0.0 && d2 <= 0.0) return finish(a, Vec3(1, 0, 0), TriangleRegion::kVertexA);

  const Vec3 bp = p_WP - b;
  const double d3 = ab.dot(bp);
  const double d4 = ac.dot(bp);
  if (d3 >= 0.0 && d4 <= d3) return finish(b, Vec3(0, 1, 0), TriangleRegion::kVertexB);

  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double v = d1 / (d1 - d3);
    return finish(a + v * ab, Vec3(1 - v, v, 0), TriangleRegion::kEdgeAB);
  }

  const Vec3 cp = p_WP - c;
  const double d5 = ab.dot(cp);
  const double d6 = ac.dot(cp);
  if (d6 >= 0.0 && d5 <= d6) return finish(c, Vec3(0, 0, 1), TriangleRegion::kVertexC);

  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double w = d2 / (d2 - d6);
    return finish(a + w * ac, Vec3(1 - w, 0, w), TriangleRegion::kEdgeCA);
  }

  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return finish(b + w * (c - b), Vec3(0, 1 - w, w), TriangleRegion::kEdgeBC);
  }

  const double denom = 1.0 / (va + vb + vc);
  const double v = vb * denom;
  const double w = vc * denom;
  // Inside the face: the orthogonal projection is more accurate than the
  // barycentric recombination (one dot product instead of three products).
  const Vec3 q = p_WP - n * n.dot(ap);
  return finish(q, Vec3(1 - v - w, v, w), TriangleRegion::kFace);
}

}  // namespace detail
}  // namespace sutura::collision
