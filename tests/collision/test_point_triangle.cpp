#include <sutura/collision/point_triangle.hpp>

#include "contact_cases.hpp"

#include <limits>

namespace sutura::collision {
namespace {

using namespace testing;

// For every region and every direction of its normal cone, a point at distance rho
// along d from the feature point q has q as its closest point, at distance rho.
TEST(PointTriangle, EveryRegionUnderRigidTransforms) {
  const TriangleGeom t0 = referenceTriangle();
  int checked = 0;
  for (const Feature& f : referenceFeatures()) {
    for (const Vec3& d : f.directions) {
      for (double rho : {2e-3, 0.25e-3, 1e-6}) {
        for (const Pose& X : rigidTransforms()) {
          const TriangleGeom t = transformed(X, t0);
          const Vec3 p = X.apply(f.q + rho * d);
          const PointTriangleResult r = closestPointOnTriangle(p, t);
          SCOPED_TRACE(f.name + " rho=" + std::to_string(rho));
          EXPECT_NEAR(r.distance, rho, kLength);
          EXPECT_TRUE(near(r.p_WQ, X.apply(f.q), kLength));
          EXPECT_TRUE(near(r.barycentric, f.barycentric, 1e-9));  // dimensionless, mm lever
          EXPECT_NEAR(r.barycentric.sum(), 1.0, 1e-15);
          EXPECT_EQ(r.region, f.region);
          ++checked;
        }
      }
    }
  }
  EXPECT_EQ(checked, (2 + 3 * 3 + 3 * 4) * 3 * kTransforms);
}

// A point exactly on the triangle (q itself) is its own closest point.
TEST(PointTriangle, PointOnFeatureIsItsOwnClosestPoint) {
  const TriangleGeom t0 = referenceTriangle();
  for (const Feature& f : referenceFeatures()) {
    for (const Pose& X : rigidTransforms()) {
      const PointTriangleResult r = closestPointOnTriangle(X.apply(f.q), transformed(X, t0));
      EXPECT_LE(r.distance, kLength) << f.name;
      EXPECT_TRUE(near(r.p_WQ, X.apply(f.q), kLength)) << f.name;
    }
  }
}

TEST(PointTriangle, BarycentricReconstructsThePoint) {
  const TriangleGeom t = referenceTriangle();
  const Vec3 p(2.5e-3, -1e-3, 0.7e-3);  // below edge AB, off plane
  const PointTriangleResult r = closestPointOnTriangle(p, t);
  EXPECT_EQ(r.region, TriangleRegion::kEdgeAB);
  EXPECT_TRUE(near(r.barycentric[0] * t.p_WA + r.barycentric[1] * t.p_WB + r.barycentric[2] * t.p_WC, r.p_WQ, kLength));
  EXPECT_TRUE(near(r.p_WQ, Vec3(2.5e-3, 0, 0), kLength));
  EXPECT_NEAR(r.distance, std::hypot(1e-3, 0.7e-3), kLength);
}

TEST(PointTriangle, SliverTriangleStillWorks) {
  // Apex angle ~1e-6 rad: legitimate, just thin.
  const TriangleGeom t{Vec3(0, 0, 0), Vec3(1e-3, 0, 0), Vec3(0.5e-3, 1e-9, 0)};
  const PointTriangleResult r = closestPointOnTriangle(Vec3(0.5e-3, 0.5e-3, 0.2e-3), t);
  EXPECT_EQ(r.region, TriangleRegion::kVertexC);
  EXPECT_NEAR(r.distance, (Vec3(0.5e-3, 0.5e-3, 0.2e-3) - t.p_WC).norm(), kLength);
}

TEST(PointTriangle, DegenerateInputThrows) {
  const TriangleGeom collapsed{Vec3(0, 0, 0), Vec3(1e-3, 0, 0), Vec3(2e-3, 0, 0)};
  EXPECT_THROW(closestPointOnTriangle(Vec3(0, 1e-3, 0), collapsed), InputError);
  const TriangleGeom repeated{Vec3(1e-3, 0, 0), Vec3(1e-3, 0, 0), Vec3(0, 1e-3, 0)};
  EXPECT_THROW(closestPointOnTriangle(Vec3(0, 0, 0), repeated), InputError);
  const TriangleGeom point{Vec3(1e-3, 0, 0), Vec3(1e-3, 0, 0), Vec3(1e-3, 0, 0)};
  EXPECT_THROW(closestPointOnTriangle(Vec3(0, 0, 0), point), InputError);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_THROW(closestPointOnTriangle(Vec3(nan, 0, 0), referenceTriangle()), InputError);
  EXPECT_THROW(closestPointOnTriangle(Vec3(0, inf, 0), referenceTriangle()), InputError);
  TriangleGeom bad = referenceTriangle();
  bad.p_WB.z() = nan;
  EXPECT_THROW(closestPointOnTriangle(Vec3(0, 0, 0), bad), InputError);
  try {
    closestPointOnTriangle(Vec3(0, 0, 0), collapsed);
    FAIL() << "no throw";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "TriangleGeom");
    EXPECT_NE(std::string(e.what()).find("zero-area"), std::string::npos);
  }
}

TEST(PointTriangle, NormalIsUnitAndCounterClockwise) {
  EXPECT_TRUE(near(triangleNormal(referenceTriangle()), Vec3::UnitZ(), 1e-15));
  const TriangleGeom t = referenceTriangle();
  EXPECT_TRUE(near(triangleNormal({t.p_WA, t.p_WC, t.p_WB}), -Vec3::UnitZ(), 1e-15));
}

}  // namespace
}  // namespace sutura::collision
