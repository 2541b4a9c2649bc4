#include <sutura/collision/box_triangle.hpp>

#include <sutura/collision/point_triangle.hpp>
#include <sutura/collision/segment_segment.hpp>

#include "checks.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <sstream>

namespace sutura::collision {

namespace {

struct BoxFrame {
  Vec3 c = Vec3::Zero();  // centre, W
  Mat3 R = Mat3::Identity();  // columns: box axes in W
  Vec3 h = Vec3::Zero();
  std::array<Vec3, 8> corners;  // corner i has signs (bit0, bit1, bit2) on the three axes
};

BoxFrame makeFrame(const Box& box) {
  BoxFrame f;
  f.c = box.X_WB.p_WT;
  f.R = box.X_WB.R_WT.normalized().toRotationMatrix();
  f.h = box.half_extents;
  for (int i = 0; i < 8; ++i) {
    const Vec3 sign((i & 1) ? 1.0 : -1.0, (i & 2) ? 1.0 : -1.0, (i & 4) ? 1.0 : -1.0);
    f.corners[i] = f.c + f.R * sign.cwiseProduct(f.h);
  }
  return f;
}

struct Pair {
  double distance = std::numeric_limits<double>::infinity();
  Vec3 p_WS = Vec3::Zero();  // on the box
  Vec3 p_WT = Vec3::Zero();  // on the triangle
  Vec3 barycentric = Vec3::Zero();
  TriangleRegion region = TriangleRegion::kFace;
};

TriangleRegion vertexRegion(int k) {
  return static_cast<TriangleRegion>(static_cast<int>(TriangleRegion::kVertexA) + k);
}

// Exact distance between a box and a triangle that do not overlap: for two convex
// polytopes the closest pair is carried by a vertex-face or an edge-edge pair.
Pair featureDistance(const BoxFrame& f, const TriangleGeom& tri) {
  Pair best;
  auto take = [&](double d, const Vec3& s, const Vec3& t, const Vec3& bary, TriangleRegion region) {
    if (d < best.distance) {
      best.distance = d;
      best.p_WS = s;
      best.p_WT = t;
      best.barycentric = bary;
      best.region = region;
    }
  };
  for (const Vec3& corner : f.corners) {
    const PointTriangleResult q = closestPointOnTriangle(corner, tri);
    take(q.distance, corner, q.p_WQ, q.barycentric, q.region);
  }
  const Vec3* v[3] = {&tri.p_WA, &tri.p_WB, &tri.p_WC};
  for (int k = 0; k < 3; ++k) {
    const Vec3 local = f.R.transpose() * (*v[k] - f.c);
    const Vec3 clamped = local.cwiseMax(-f.h).cwiseMin(f.h);
    const Vec3 s = f.c + f.R * clamped;
    take((*v[k] - s).norm(), s, *v[k], Vec3::Unit(k), vertexRegion(k));
  }
  // The 12 box edges: corners differing in exactly one sign bit.
  for (int i = 0; i < 8; ++i) {
    for (int axis = 0; axis < 3; ++axis) {
      const int j = i | (1 << axis);
      if (j == i) continue;
      for (int k = 0; k < 3; ++k) {
        const SegmentSegmentResult e = closestPointsSegmentSegment(f.corners[i], f.corners[j], *v[k], *v[(k + 1) % 3]);
        Vec3 bary = Vec3::Zero();
        bary[k] = 1.0 - e.t;
        bary[(k + 1) % 3] = e.t;
        const TriangleRegion region =
            e.t <= 0.0   ? vertexRegion(k)
            : e.t >= 1.0 ? vertexRegion((k + 1) % 3)
                         : static_cast<TriangleRegion>(static_cast<int>(TriangleRegion::kEdgeAB) + k);
        take(e.distance, e.p_W1, e.p_W2, bary, region);
      }
    }
  }
  return best;
}

struct Mtd {
  Vec3 u = Vec3::UnitZ();
  double overlap = std::numeric_limits<double>::infinity();
  bool separated = false;  // some axis showed a gap larger than rounding
};

Mtd boxTriangleMtd(const BoxFrame& f, const TriangleGeom& tri, const Vec3& n, double tol) {
  const Vec3 a = tri.p_WA;
  const Vec3 v[3] = {Vec3::Zero(), tri.p_WB - a, tri.p_WC - a};
  const Vec3 e[3] = {(v[1] - v[0]).normalized(), (v[2] - v[1]).normalized(), (v[0] - v[2]).normalized()};
  const Vec3 c = f.c - a;
  Mtd best;
  auto consider = [&](const Vec3& axis) {
    const double len = axis.norm();
    if (!(len > 1e-12)) return;  // parallel edges: no such facet
    const Vec3 u = axis / len;
    const double radius = f.h.dot((f.R.transpose() * u).cwiseAbs());
    const double centre = u.dot(c);
    const double tmax = std::max({u.dot(v[0]), u.dot(v[1]), u.dot(v[2])});
    const double tmin = std::min({u.dot(v[0]), u.dot(v[1]), u.dot(v[2])});
    // Along +u the box must move tmax - (centre - radius); along -u, (centre + radius) - tmin.
    const double over[2] = {tmax - (centre - radius), (centre + radius) - tmin};
    for (int s = 0; s < 2; ++s) {
      if (over[s] < -tol) best.separated = true;
      if (over[s] < best.overlap - tol) {
        best.overlap = over[s];
        best.u = s == 0 ? u : Vec3(-u);
      }
    }
  };
  consider(n);
  for (int i = 0; i < 3; ++i) consider(f.R.col(i));
  for (int i = 0; i < 3; ++i)
    for (int k = 0; k < 3; ++k) consider(f.R.col(i).cross(e[k]));
  for (int k = 0; k < 3; ++k) consider(n.cross(e[k]));
  return best;
}

}  // namespace

TriangleContact boxTriangle(const Box& box, const TriangleGeom& triangle) {
  const Vec3 n = detail::checkTriangle(triangle);
  detail::checkBox(box);
  const BoxFrame f = makeFrame(box);
  const double tol = detail::roundingTolerance(
      {detail::magnitude(triangle), f.c.cwiseAbs().maxCoeff() + f.h.sum()});

  const Mtd mtd = boxTriangleMtd(f, triangle, n, tol);
  TriangleContact c;
  bool done = false;
  if (mtd.separated) {
    const Pair pair = featureDistance(f, triangle);
    if (pair.distance > tol) {
      c.signed_distance = pair.distance;
      c.normal_W = (pair.p_WS - pair.p_WT) / pair.distance;
      c.p_WS = pair.p_WS;
      c.p_WT = pair.p_WT;
      c.barycentric = pair.barycentric;
      c.region = pair.region;
      c.side = detail::sideOfGap(pair.p_WS - pair.p_WT, n, tol);
      done = true;
    }
  }
  if (!done) {
    // Overlapping or touching: translate the box out along the minimum axis, where
    // it touches the triangle, and read the touching pair there.
    const Vec3 shift = mtd.overlap * mtd.u;
    BoxFrame moved = f;
    moved.c += shift;
    for (Vec3& corner : moved.corners) corner += shift;
    const Pair pair = featureDistance(moved, triangle);
    c.signed_distance = -mtd.overlap;
    c.normal_W = mtd.u;
    c.p_WS = pair.p_WS - shift;
    c.p_WT = pair.p_WT;
    c.barycentric = pair.barycentric;
    c.region = detail::regionOf(pair.barycentric);
    c.side = detail::sideOf(c.normal_W, n);
  }
  return c;
}

}  // namespace sutura::collision
