#include <sutura/collision/capsule_triangle.hpp>
#include <sutura/collision/sphere_triangle.hpp>

#include "contact_cases.hpp"

#include <limits>

namespace sutura::collision {
namespace {

using namespace testing;

constexpr double kRadius = 0.4e-3;
constexpr double kLengthS = 2.5e-3;  // capsule segment length

Side sideFor(const Vec3& d) { return d.z() < -kSideTolerance ? Side::kBack : Side::kFront; }

void checkAllPoses(const Capsule& c0, const Expected& e, TriangleRegion region, bool check_region,
                   const std::string& what) {
  const TriangleGeom t0 = referenceTriangle();
  for (const Pose& X : rigidTransforms()) {
    const TriangleGeom t = transformed(X, t0);
    SCOPED_TRACE(what);
    const TriangleContact r = capsuleTriangle(transformed(X, c0), t);
    expectContact(r, e, X, t);
    if (check_region) {
      EXPECT_EQ(r.region, region);
    }
  }
}

// End-on: the segment runs from q + rho d outward along d, so its near end carries
// the closest pair (q, q + rho d): distance rho - r in every region.
TEST(CapsuleTriangle, EndOnInEveryRegion) {
  for (const Feature& f : referenceFeatures()) {
    for (const Vec3& d : f.directions) {
      for (double rho : {2 * kRadius, kRadius, 0.3 * kRadius}) {
        const Vec3 p = f.q + rho * d;
        const Capsule c{p, p + kLengthS * d, kRadius};
        checkAllPoses(c, {rho - kRadius, f.q, p - kRadius * d, d, sideFor(d)}, f.region, true,
                      "end-on " + f.name + " rho/r=" + std::to_string(rho / kRadius));
      }
    }
  }
}

// Skew: the segment lies in the plane d . (x - q) = rho, crossing q + rho d in a
// direction w perpendicular to d. The triangle lies in d . (x - q) <= 0 and
// touches that plane's parallel at q only (edge or vertex regions, w not along the
// edge), so the pair (q, q + rho d) is unique and exact.
TEST(CapsuleTriangle, SkewAcrossEdgesAndVertices) {
  const TriangleGeom t0 = referenceTriangle();
  for (const Feature& f : referenceFeatures()) {
    if (f.region == TriangleRegion::kFace) continue;
    for (const Vec3& d : f.directions) {
      for (double angle : {0.3, 1.9}) {
        const Vec3 w = perpendicular(d, angle);
        if (f.region <= TriangleRegion::kEdgeCA) {
          const int k = static_cast<int>(f.region) - static_cast<int>(TriangleRegion::kEdgeAB);
          const Vec3 e = (vertexOf(t0, (k + 1) % 3) - vertexOf(t0, k)).normalized();
          ASSERT_LT(std::abs(w.dot(e)), 0.999);  // not the parallel case
        }
        for (double rho : {1.5 * kRadius, kRadius, 0.5 * kRadius}) {
          const Vec3 p = f.q + rho * d;
          const Capsule c{p - 1.0e-3 * w, p + 1.5e-3 * w, kRadius};
          checkAllPoses(c, {rho - kRadius, f.q, p - kRadius * d, d, sideFor(d)}, f.region, true,
                        "skew " + f.name + " rho/r=" + std::to_string(rho / kRadius));
        }
      }
    }
  }
}

// Parallel to the face, above or below it: closest pairs fill a segment, so
// check the distance, normal, side and that the pair returned is a closest pair.
TEST(CapsuleTriangle, ParallelToTheFace) {
  const Vec3 q = referenceFeatures()[0].q;
  for (double h : {1.5 * kRadius, kRadius, 0.6 * kRadius, -0.6 * kRadius, -2 * kRadius}) {
    const Vec3 n = h > 0 ? Vec3::UnitZ() : Vec3(-Vec3::UnitZ());
    const Capsule c{q + Vec3(-0.5e-3, -0.2e-3, h), q + Vec3(0.6e-3, 0.3e-3, h), kRadius};
    checkAllPoses(c, {std::abs(h) - kRadius, {}, {}, n, h > 0 ? Side::kFront : Side::kBack, false},
                  TriangleRegion::kFace, true, "parallel to face h=" + std::to_string(h));
  }
}

// Parallel to an edge, outside it: the overlap with the edge is a closest set.
TEST(CapsuleTriangle, ParallelToAnEdge) {
  const TriangleGeom t0 = referenceTriangle();
  for (const Feature& f : referenceFeatures()) {
    if (f.region < TriangleRegion::kEdgeAB || f.region > TriangleRegion::kEdgeCA) continue;
    const int k = static_cast<int>(f.region) - static_cast<int>(TriangleRegion::kEdgeAB);
    const Vec3 e = (vertexOf(t0, (k + 1) % 3) - vertexOf(t0, k)).normalized();
    for (const Vec3& d : f.directions) {
      for (double rho : {2 * kRadius, 0.5 * kRadius}) {
        const Vec3 p = f.q + rho * d;
        const Capsule c{p - 0.8e-3 * e, p + 0.5e-3 * e, kRadius};
        checkAllPoses(c, {rho - kRadius, {}, {}, d, sideFor(d), false}, f.region, true,
                      "parallel to " + f.name);
      }
    }
  }
}

// Within 1e-6 rad of the triangle normal, above the incentre: the lower end carries
// the pair. Crossing the face at the same tilt, the minimum translation is along n
// and equals the lower end's depth a cos(eps) plus the radius, because the
// incentre lies 1.05 mm (the inradius) from every edge, far more than a.
TEST(CapsuleTriangle, NearlyAlongTheNormal) {
  const Vec3 q = referenceFeatures()[0].q;
  for (double eps : {1e-6, 0.0, -1e-6}) {
    const Vec3 w = std::cos(eps) * Vec3::UnitZ() + std::sin(eps) * Vec3(0.6, 0.8, 0);
    for (double h : {2 * kRadius, kRadius, 0.25 * kRadius}) {
      const Capsule c{q + h * Vec3::UnitZ(), q + h * Vec3::UnitZ() + kLengthS * w, kRadius};
      checkAllPoses(c, {h - kRadius, q, q + (h - kRadius) * Vec3::UnitZ(), Vec3::UnitZ(), Side::kFront},
                    TriangleRegion::kFace, true, "near-normal above, eps=" + std::to_string(eps));
    }
    const double a = 0.2e-3;
    const Vec3 lower = q - a * w;
    const Capsule through{lower, lower + kLengthS * w, kRadius};
    const double depth = a * std::cos(eps) + kRadius;
    checkAllPoses(through,
                  {-depth, lower + a * std::cos(eps) * Vec3::UnitZ(), lower - kRadius * Vec3::UnitZ(),
                   Vec3::UnitZ(), Side::kFront},
                  TriangleRegion::kFace, true, "near-normal through, eps=" + std::to_string(eps));
  }
}

// Tilted 30 degrees through the face: still the lower end's depth along n (the
// facets e_k x s lie at least inradius * cos(30 deg) = 0.91 mm away).
TEST(CapsuleTriangle, TiltedThroughTheFace) {
  const Vec3 q = referenceFeatures()[0].q;
  const double beta = 30.0 * kPi / 180.0;
  const Vec3 tdir = Vec3(0.6, -0.8, 0);
  for (double sign : {1.0, -1.0}) {
    const Vec3 w = sign * (std::cos(beta) * Vec3::UnitZ() + std::sin(beta) * tdir);
    const Vec3 n = sign * Vec3::UnitZ();
    const double a = 0.15e-3;
    const Vec3 lower = q - a * w;
    const Capsule c{lower, lower + 2e-3 * w, kRadius};
    checkAllPoses(c,
                  {-(a * std::cos(beta) + kRadius), lower + a * std::cos(beta) * n, lower - kRadius * n, n,
                   sign > 0 ? Side::kFront : Side::kBack},
                  TriangleRegion::kFace, true, "tilted through");
  }
}

// The core touching the face (end exactly on it): depth = radius along +n.
TEST(CapsuleTriangle, EndExactlyOnTheFace) {
  for (const Feature& f : referenceFeatures()) {
    if (f.region != TriangleRegion::kFace) continue;
    const Capsule c{f.q, f.q + kLengthS * Vec3::UnitZ(), kRadius};
    checkAllPoses(c, {-kRadius, f.q, f.q - kRadius * Vec3::UnitZ(), Vec3::UnitZ(), Side::kFront}, f.region, true,
                  "end on face");
  }
}

// Crossing near an edge: the segment along n pierces the face 0.1 mm inside edge
// AB, with 0.3 mm below and 1 mm above. The cheapest way out is sideways through
// that edge: facet e_AB x s, an in-plane push of 0.1 mm along the outward edge normal.
TEST(CapsuleTriangle, CrossingNearAnEdgeExitsSideways) {
  const Vec3 m = Vec3(0, -1, 0);  // outward normal of AB
  const Vec3 pierce(2e-3, 0.1e-3, 0);
  const Capsule c{pierce - 0.3e-3 * Vec3::UnitZ(), pierce + 1e-3 * Vec3::UnitZ(), kRadius};
  // After the push the vertical segment touches edge AB at (2, 0, 0) mm only.
  checkAllPoses(c, {-(0.1e-3 + kRadius), Vec3(2e-3, 0, 0), Vec3(2e-3, 0.1e-3 + kRadius, 0), m, Side::kFront},
                TriangleRegion::kEdgeAB, true, "crossing near edge");
}

TEST(CapsuleTriangle, ZeroLengthCapsuleIsASphere) {
  const TriangleGeom t = referenceTriangle();
  for (const Feature& f : referenceFeatures()) {
    for (const Vec3& d : f.directions) {
      for (double rho : {2 * kRadius, 0.5 * kRadius, 0.0}) {
        const Vec3 p = f.q + rho * d;
        const TriangleContact a = capsuleTriangle({p, p, kRadius}, t);
        const TriangleContact b = sphereTriangle({p, kRadius}, t);
        EXPECT_NEAR(a.signed_distance, b.signed_distance, kLength) << f.name;
        EXPECT_TRUE(near(a.normal_W, b.normal_W, kNormal)) << f.name;
        EXPECT_TRUE(near(a.p_WT, b.p_WT, kLength)) << f.name;
        EXPECT_TRUE(near(a.p_WS, b.p_WS, kLength)) << f.name;
        EXPECT_EQ(a.side, b.side);
      }
    }
  }
}

TEST(CapsuleTriangle, BadInputThrowsNamingTheField) {
  const TriangleGeom t = referenceTriangle();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto where = [&](const Capsule& c, const TriangleGeom& tri) -> std::string {
    try {
      capsuleTriangle(c, tri);
    } catch (const InputError& e) {
      return e.where();
    }
    return "no throw";
  };
  EXPECT_EQ(where({Vec3(0, 0, 1e-3), Vec3(0, 0, 2e-3), -1e-4}, t), "Capsule::radius");
  EXPECT_EQ(where({Vec3(0, 0, nan), Vec3(0, 0, 2e-3), 1e-4}, t), "Capsule::p_WA");
  EXPECT_EQ(where({Vec3(0, 0, 1e-3), Vec3(nan, 0, 2e-3), 1e-4}, t), "Capsule::p_WB");
  EXPECT_EQ(where({Vec3(0, 0, 1e-3), Vec3(0, 0, 2e-3), 1e-4}, {t.p_WA, t.p_WB, t.p_WA + 2 * (t.p_WB - t.p_WA)}),
            "TriangleGeom");
}

}  // namespace
}  // namespace sutura::collision
