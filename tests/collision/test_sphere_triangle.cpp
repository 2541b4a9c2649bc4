#include <sutura/collision/sphere_triangle.hpp>

#include "contact_cases.hpp"

#include <limits>

namespace sutura::collision {
namespace {

using namespace testing;

constexpr double kRadius = 0.5e-3;

Side sideFor(const Vec3& d) { return d.z() < -kSideTolerance ? Side::kBack : Side::kFront; }

// Centre at q + rho d in every region: rho = 2r separated, r touching, r/2 and
// r/10 penetrating. Closed form: distance rho - r along d, witness q and c - r d.
TEST(SphereTriangle, EveryRegionSeparatedTouchingPenetrating) {
  const TriangleGeom t0 = referenceTriangle();
  int cases = 0;
  for (const Feature& f : referenceFeatures()) {
    for (const Vec3& d : f.directions) {
      for (double rho : {2 * kRadius, kRadius, 0.5 * kRadius, 0.1 * kRadius}) {
        const Vec3 c = f.q + rho * d;
        const Expected e{rho - kRadius, f.q, c - kRadius * d, d, sideFor(d)};
        for (const Pose& X : rigidTransforms()) {
          const TriangleGeom t = transformed(X, t0);
          SCOPED_TRACE(f.name + " rho/r=" + std::to_string(rho / kRadius));
          const TriangleContact r = sphereTriangle(transformed(X, Sphere{c, kRadius}), t);
          expectContact(r, e, X, t);
          EXPECT_EQ(r.region, f.region);
          EXPECT_TRUE(near(r.barycentric, f.barycentric, 1e-9));
        }
        ++cases;
      }
    }
  }
  EXPECT_EQ(cases, 23 * 4);
}

// Centre exactly on the face, an edge or a vertex: documented convention +n,
// depth = radius (moving the sphere by r along n separates it; nothing shorter does).
TEST(SphereTriangle, CentreExactlyOnEachFeature) {
  const TriangleGeom t0 = referenceTriangle();
  for (const Feature& f : referenceFeatures()) {
    for (const Pose& X : rigidTransforms()) {
      const TriangleGeom t = transformed(X, t0);
      SCOPED_TRACE(f.name);
      const TriangleContact r = sphereTriangle(transformed(X, Sphere{f.q, kRadius}), t);
      expectContact(r, {-kRadius, f.q, f.q - kRadius * Vec3::UnitZ(), Vec3::UnitZ(), Side::kFront}, X, t);
    }
  }
}

// A needle tip below the face is on the back side, whatever the depth.
TEST(SphereTriangle, BackSideIsReported) {
  const TriangleGeom t = referenceTriangle();
  const Vec3 q = referenceFeatures()[0].q;
  for (double h : {-2e-3, -0.3e-3}) {
    const TriangleContact r = sphereTriangle({q + h * Vec3::UnitZ(), kRadius}, t);
    EXPECT_EQ(r.side, Side::kBack);
    EXPECT_TRUE(near(r.normal_W, -Vec3::UnitZ(), 0.0));  // exact: the face normal itself
  }
}

TEST(SphereTriangle, ZeroRadiusIsAPointQuery) {
  const TriangleGeom t = referenceTriangle();
  const TriangleContact r = sphereTriangle({Vec3(5e-3, -1e-3, 2e-3), 0.0}, t);
  EXPECT_EQ(r.region, TriangleRegion::kVertexB);
  EXPECT_NEAR(r.signed_distance, (Vec3(5e-3, -1e-3, 2e-3) - t.p_WB).norm(), kLength);
  EXPECT_TRUE(near(r.p_WS, Vec3(5e-3, -1e-3, 2e-3), kLength));
}

TEST(SphereTriangle, BadInputThrowsNamingTheField) {
  const TriangleGeom t = referenceTriangle();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto where = [&](const Sphere& s, const TriangleGeom& tri) -> std::string {
    try {
      sphereTriangle(s, tri);
    } catch (const InputError& e) {
      return e.where();
    }
    return "no throw";
  };
  EXPECT_EQ(where({Vec3(0, 0, 1e-3), -1e-4}, t), "Sphere::radius");
  EXPECT_EQ(where({Vec3(0, 0, 1e-3), nan}, t), "Sphere::radius");
  EXPECT_EQ(where({Vec3(0, nan, 1e-3), 1e-4}, t), "Sphere::p_WC");
  EXPECT_EQ(where({Vec3(0, 0, 1e-3), 1e-4}, {t.p_WA, t.p_WA, t.p_WC}), "TriangleGeom");
  EXPECT_EQ(where({Vec3(0, 0, 1e-3), std::numeric_limits<double>::infinity()}, t), "Sphere::radius");
}

TEST(SphereTriangle, HugeButFiniteInputStaysFinite) {
  const TriangleGeom t = referenceTriangle();
  const TriangleContact r = sphereTriangle({Vec3(1e6, -2e6, 3e6), 1.0}, t);
  EXPECT_TRUE(std::isfinite(r.signed_distance));
  EXPECT_TRUE(r.normal_W.allFinite());
  EXPECT_EQ(r.region, TriangleRegion::kVertexB);
  EXPECT_NEAR(r.signed_distance, (Vec3(1e6, -2e6, 3e6) - t.p_WB).norm() - 1.0, 1e-6);
}

}  // namespace
}  // namespace sutura::collision
