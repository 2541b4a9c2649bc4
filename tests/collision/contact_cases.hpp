// Shared fixtures for the contact-accuracy tests: a reference triangle, its
// Voronoi features with directions in each feature's normal cone, and fixed-seed
// rigid transforms. Header only, so the test glob does not compile it on its own.
#pragma once

#include <sutura/collision/contact.hpp>
#include <sutura/collision/shapes.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

namespace sutura::collision::testing {

// Tolerances. Geometry is millimetre sized and the transforms move it up to 0.1 m,
// where one ulp is 1.4e-17 m; the kernels lose a few ulp per operation, so errors
// are ~1e-16 m. kLength = 1e-12 m leaves four orders of headroom while staying nine
// orders below the geometry. Normals come from differences of millimetre vectors,
// so their rounding is ~1e-16 / 1e-4 relative at worst: kNormal = 1e-10.
inline constexpr double kLength = 1e-12;  // m
inline constexpr double kNormal = 1e-10;  // on unit vectors
inline constexpr double kPi = 3.14159265358979323846;
inline constexpr int kTransforms = 24;

// Scalene, non-right triangle in the z = 0 plane, counter-clockwise from +z.
inline TriangleGeom referenceTriangle() {
  return {Vec3(0, 0, 0), Vec3(4e-3, 0, 0), Vec3(1e-3, 3e-3, 0)};
}

inline Vec3 vertexOf(const TriangleGeom& t, int k) { return k == 0 ? t.p_WA : k == 1 ? t.p_WB : t.p_WC; }

// A point q on the triangle, its region, barycentric coordinates, and the
// directions d for which q is the closest point of q + rho d (the normal cone).
struct Feature {
  std::string name;
  TriangleRegion region;
  Vec3 barycentric;
  Vec3 q;
  std::vector<Vec3> directions;  // unit
};

inline Vec3 incentreBarycentric(const TriangleGeom& t) {
  const double a = (t.p_WC - t.p_WB).norm();
  const double b = (t.p_WA - t.p_WC).norm();
  const double c = (t.p_WB - t.p_WA).norm();
  return Vec3(a, b, c) / (a + b + c);
}

// Outward in-plane normal of edge k (k = 0: AB, 1: BC, 2: CA) of a z = 0 triangle.
inline Vec3 edgeOutward(const TriangleGeom& t, int k) {
  const Vec3 e = (vertexOf(t, (k + 1) % 3) - vertexOf(t, k)).normalized();
  return e.cross(Vec3::UnitZ());
}

// All seven regions of the reference triangle. Angles lean the edge and vertex
// directions out of plane on both sides so front and back are both covered.
inline std::vector<Feature> referenceFeatures() {
  const TriangleGeom t = referenceTriangle();
  std::vector<Feature> out;
  const Vec3 bi = incentreBarycentric(t);
  out.push_back({"face", TriangleRegion::kFace, bi, bi[0] * t.p_WA + bi[1] * t.p_WB + bi[2] * t.p_WC,
                 {Vec3::UnitZ(), -Vec3::UnitZ()}});
  const double alphas[] = {0.0, 40.0 * kPi / 180.0, -60.0 * kPi / 180.0};
  const char* edge_names[] = {"edge_ab", "edge_bc", "edge_ca"};
  for (int k = 0; k < 3; ++k) {
    Vec3 b = Vec3::Zero();
    b[k] = 0.6;
    b[(k + 1) % 3] = 0.4;
    Feature f{edge_names[k], static_cast<TriangleRegion>(static_cast<int>(TriangleRegion::kEdgeAB) + k), b,
              0.6 * vertexOf(t, k) + 0.4 * vertexOf(t, (k + 1) % 3), {}};
    for (double a : alphas) f.directions.push_back(std::cos(a) * edgeOutward(t, k) + std::sin(a) * Vec3::UnitZ());
    out.push_back(f);
  }
  const char* vertex_names[] = {"vertex_a", "vertex_b", "vertex_c"};
  for (int k = 0; k < 3; ++k) {
    const Vec3 v = vertexOf(t, k);
    const Vec3 out1 = (v - vertexOf(t, (k + 1) % 3)).normalized();
    const Vec3 out2 = (v - vertexOf(t, (k + 2) % 3)).normalized();
    const Vec3 bisector = (out1 + out2).normalized();  // d . (x - v) < 0 for x in T \ {v}
    Feature f{vertex_names[k], static_cast<TriangleRegion>(static_cast<int>(TriangleRegion::kVertexA) + k),
              Vec3::Unit(k), v, {}};
    for (double a : alphas) f.directions.push_back(std::cos(a) * bisector + std::sin(a) * Vec3::UnitZ());
    // Off the bisector, still inside the cone: 0.7 out1 + 0.3 out2 keeps d . edges < 0.
    f.directions.push_back((0.7 * out1 + 0.3 * out2 + 0.5 * Vec3::UnitZ()).normalized());
    out.push_back(f);
  }
  return out;
}

// A unit vector perpendicular to d, turned by `angle` about d (deterministic).
inline Vec3 perpendicular(const Vec3& d, double angle) {
  const Vec3 seed = std::abs(d.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  const Vec3 p1 = d.cross(seed).normalized();
  const Vec3 p2 = d.cross(p1);
  return std::cos(angle) * p1 + std::sin(angle) * p2;
}

// Identity first, then fixed-seed uniform rotations and translations up to 0.1 m.
inline std::vector<Pose> rigidTransforms(int count = kTransforms, unsigned seed = 20240611u) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<Pose> out(1);
  while (static_cast<int>(out.size()) < count) {
    Pose X;
    X.R_WT = Eigen::Quaterniond(normal(rng), normal(rng), normal(rng), normal(rng)).normalized();
    const Vec3 dir = Vec3(normal(rng), normal(rng), normal(rng)).normalized();
    X.p_WT = 0.1 * unit(rng) * dir;
    out.push_back(X);
  }
  return out;
}

inline TriangleGeom transformed(const Pose& X, const TriangleGeom& t) {
  return {X.apply(t.p_WA), X.apply(t.p_WB), X.apply(t.p_WC)};
}
inline Sphere transformed(const Pose& X, const Sphere& s) { return {X.apply(s.p_WC), s.radius}; }
inline Capsule transformed(const Pose& X, const Capsule& c) { return {X.apply(c.p_WA), X.apply(c.p_WB), c.radius}; }
inline Box transformed(const Pose& X, const Box& b) { return {X * b.X_WB, b.half_extents}; }

inline ::testing::AssertionResult near(const Vec3& actual, const Vec3& expected, double tol) {
  const double err = (actual - expected).norm();
  if (err <= tol) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "|(" << actual.transpose() << ") - (" << expected.transpose()
                                       << ")| = " << err << " > " << tol;
}

}  // namespace sutura::collision::testing

namespace sutura::collision::testing {

// Closed-form expectation in the reference frame; checked after posing by X.
struct Expected {
  double signed_distance;
  Vec3 p_T;  // on the triangle
  Vec3 p_S;  // on the shape
  Vec3 normal;
  Side side;
  bool unique_pair = true;  // false: only the distance, normal and pair validity are checked
};

// Checks a kernel result posed by X against the closed form. When the pair is
// not unique, checks that it is *a* closest pair: p_T on the triangle, and
// p_S - p_T = signed_distance * normal (penetration: the same relation holds with
// a negative signed distance, see docs/contact.md).
inline void expectContact(const TriangleContact& c, const Expected& e, const Pose& X, const TriangleGeom& t_W) {
  EXPECT_NEAR(c.signed_distance, e.signed_distance, kLength);
  EXPECT_NEAR(c.depth(), -e.signed_distance, kLength);
  EXPECT_TRUE(near(c.normal_W, X.rotate(e.normal), kNormal));
  EXPECT_NEAR(c.normal_W.norm(), 1.0, 1e-15);
  EXPECT_EQ(c.side, e.side);
  const Vec3 recon = c.barycentric[0] * t_W.p_WA + c.barycentric[1] * t_W.p_WB + c.barycentric[2] * t_W.p_WC;
  EXPECT_TRUE(near(recon, c.p_WT, kLength)) << "barycentric does not reproduce point_W";
  EXPECT_GE(c.barycentric.minCoeff(), -1e-12);
  EXPECT_NEAR(c.barycentric.sum(), 1.0, 1e-12);
  EXPECT_TRUE(near(c.p_WS - c.p_WT, c.signed_distance * c.normal_W, kLength)) << "witness pair inconsistent";
  if (e.unique_pair) {
    EXPECT_TRUE(near(c.p_WT, X.apply(e.p_T), kLength)) << "point on triangle";
    EXPECT_TRUE(near(c.p_WS, X.apply(e.p_S), kLength)) << "point on shape";
  }
}

}  // namespace sutura::collision::testing
