#include <sutura/collision/capsule_triangle.hpp>

#include <sutura/collision/segment_segment.hpp>
#include <sutura/collision/segment_triangle.hpp>

#include "checks.hpp"

#include <algorithm>
#include <limits>

namespace sutura::collision {

namespace {

// Minimum translation of segment [p, q] out of the triangle, over the facet
// normals of their Minkowski difference. All projections are taken relative to
// vertex A so the world offset cancels first.
struct Mtd {
  Vec3 u = Vec3::UnitZ();
  double overlap = std::numeric_limits<double>::infinity();
};

Mtd segmentTriangleMtd(const Vec3& p, const Vec3& q, const TriangleGeom& tri, const Vec3& n,
                       double tie_tolerance) {
  const Vec3 a = tri.p_WA;
  const Vec3 v[3] = {Vec3::Zero(), tri.p_WB - a, tri.p_WC - a};
  const Vec3 sp = p - a;
  const Vec3 sq = q - a;
  const Vec3 s = q - p;
  const Vec3 e[3] = {v[1] - v[0], v[2] - v[1], v[0] - v[2]};

  Mtd best;
  auto consider = [&](const Vec3& axis) {
    const double len = axis.norm();
    // A (near-)zero cross product means parallel directions: that facet does not
    // exist, and its rounding-noise direction must not compete.
    if (!(len > 1e-12)) return;
    const Vec3 u = axis / len;
    for (double sign : {1.0, -1.0}) {
      const Vec3 w = sign * u;
      const double maxT = std::max({w.dot(v[0]), w.dot(v[1]), w.dot(v[2])});
      const double minS = std::min(w.dot(sp), w.dot(sq));
      const double overlap = maxT - minS;
      // A later axis must win by more than rounding, so ties go to +n.
      if (overlap < best.overlap - tie_tolerance) {
        best.overlap = overlap;
        best.u = w;
      }
    }
  };
  consider(n);
  const double slen = s.norm();
  for (int k = 0; k < 3; ++k) {
    const Vec3 ek = e[k].normalized();
    if (slen > kPointSegmentLength) {
      consider(ek.cross(s / slen));
    }
    consider(n.cross(ek));
  }
  if (slen > kPointSegmentLength) consider(n.cross(s / slen));
  return best;
}

}  // namespace

TriangleContact capsuleTriangle(const Capsule& capsule, const TriangleGeom& triangle) {
  const Vec3 n = detail::checkTriangle(triangle);
  detail::checkFinite(capsule.p_WA, "Capsule::p_WA");
  detail::checkFinite(capsule.p_WB, "Capsule::p_WB");
  detail::checkRadius(capsule.radius, "Capsule::radius");

  const double tol = detail::roundingTolerance(
      {detail::magnitude(triangle), capsule.p_WA.cwiseAbs().maxCoeff(), capsule.p_WB.cwiseAbs().maxCoeff(),
       capsule.radius});
  // A segment below the point length is a sphere at p_WA (documented).
  const Vec3 p_WB = (capsule.p_WB - capsule.p_WA).norm() > kPointSegmentLength ? capsule.p_WB : capsule.p_WA;

  const SegmentTriangleResult st = closestPointsSegmentTriangle(capsule.p_WA, p_WB, triangle);
  TriangleContact c;
  if (st.distance > tol) {
    // Separated core: the closest-pair direction is unique even when the pair is not.
    c.normal_W = (st.p_WS - st.p_WT) / st.distance;
    c.signed_distance = st.distance - capsule.radius;
    c.p_WT = st.p_WT;
    c.barycentric = st.barycentric;
    c.region = st.region;
    c.p_WS = st.p_WS - capsule.radius * c.normal_W;
    c.side = detail::sideOfGap(st.p_WS - st.p_WT, n, tol);
  } else {
    const Mtd mtd = segmentTriangleMtd(capsule.p_WA, p_WB, triangle, n, tol);
    // The overlap is >= 0 up to rounding here; keep its sign rather than clamp,
    // so a just-touching core reports its true (rounding-level) gap.
    const Vec3 shift = mtd.overlap * mtd.u;
    const SegmentTriangleResult touch =
        closestPointsSegmentTriangle(capsule.p_WA + shift, p_WB + shift, triangle);
    c.normal_W = mtd.u;
    c.signed_distance = -(mtd.overlap + capsule.radius);
    c.p_WT = touch.p_WT;
    c.barycentric = touch.barycentric;
    c.region = detail::regionOf(touch.barycentric);
    c.p_WS = touch.p_WS - shift - capsule.radius * mtd.u;
    c.side = detail::sideOf(c.normal_W, n);
  }
  return c;
}

}  // namespace sutura::collision
