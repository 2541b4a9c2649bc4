#include <sutura/collision/segment_triangle.hpp>

#include "contact_cases.hpp"

namespace sutura::collision {
namespace {

using namespace testing;

TEST(SegmentTriangle, CrossingTheFaceIsDistanceZeroAtTheCrossingPoint) {
  const TriangleGeom t0 = referenceTriangle();
  const Vec3 q = referenceFeatures()[0].q;
  const Vec3 w = Vec3(0.3, -0.2, 1.0).normalized();
  for (const Pose& X : rigidTransforms()) {
    const SegmentTriangleResult r =
        closestPointsSegmentTriangle(X.apply(q - 0.4e-3 * w), X.apply(q + 1.2e-3 * w), transformed(X, t0));
    EXPECT_TRUE(r.crosses);
    EXPECT_EQ(r.distance, 0.0);
    EXPECT_NEAR(r.s, 0.25, 1e-12);
    EXPECT_TRUE(near(r.p_WS, X.apply(q), kLength));
    EXPECT_TRUE(near(r.p_WT, X.apply(q), kLength));
    EXPECT_EQ(r.region, TriangleRegion::kFace);
  }
}

TEST(SegmentTriangle, PassingOutsideAnEdgeUsesTheEdge) {
  // Vertical segment beside edge AB: closest to the edge at the plane.
  const TriangleGeom t0 = referenceTriangle();
  for (const Pose& X : rigidTransforms()) {
    const SegmentTriangleResult r = closestPointsSegmentTriangle(X.apply(Vec3(1.5e-3, -0.7e-3, -1e-3)),
                                                                 X.apply(Vec3(1.5e-3, -0.7e-3, 2e-3)),
                                                                 transformed(X, t0));
    EXPECT_FALSE(r.crosses);
    EXPECT_NEAR(r.distance, 0.7e-3, kLength);
    EXPECT_TRUE(near(r.p_WT, X.apply(Vec3(1.5e-3, 0, 0)), kLength));
    EXPECT_TRUE(near(r.p_WS, X.apply(Vec3(1.5e-3, -0.7e-3, 0)), kLength));
    EXPECT_EQ(r.region, TriangleRegion::kEdgeAB);
    EXPECT_NEAR(r.s, 1.0 / 3.0, 1e-12);
  }
}

TEST(SegmentTriangle, InPlaneSegmentsTouchOrMiss) {
  const TriangleGeom t = referenceTriangle();
  // Lying in the plane across edge CA: meets the triangle.
  SegmentTriangleResult r = closestPointsSegmentTriangle(Vec3(-1e-3, 1e-3, 0), Vec3(1e-3, 1e-3, 0), t);
  EXPECT_LE(r.distance, kLength);
  // Lying wholly inside the face.
  r = closestPointsSegmentTriangle(Vec3(1.2e-3, 0.5e-3, 0), Vec3(2e-3, 0.6e-3, 0), t);
  EXPECT_LE(r.distance, kLength);
  // In the plane beyond vertex B.
  r = closestPointsSegmentTriangle(Vec3(5e-3, -1e-3, 0), Vec3(5e-3, 1e-3, 0), t);
  EXPECT_NEAR(r.distance, 1e-3, kLength);
  EXPECT_EQ(r.region, TriangleRegion::kVertexB);
}

TEST(SegmentTriangle, EndpointInTheFaceRegion) {
  const TriangleGeom t = referenceTriangle();
  const SegmentTriangleResult r = closestPointsSegmentTriangle(Vec3(2e-3, 1e-3, 0.3e-3), Vec3(2.5e-3, 1e-3, 3e-3), t);
  EXPECT_NEAR(r.distance, 0.3e-3, kLength);
  EXPECT_EQ(r.s, 0.0);
  EXPECT_EQ(r.region, TriangleRegion::kFace);
  EXPECT_TRUE(near(r.barycentric[0] * t.p_WA + r.barycentric[1] * t.p_WB + r.barycentric[2] * t.p_WC,
                   Vec3(2e-3, 1e-3, 0), kLength));
}

TEST(SegmentTriangle, DegenerateTriangleThrows) {
  const TriangleGeom t{Vec3(0, 0, 0), Vec3(1e-3, 1e-3, 1e-3), Vec3(2e-3, 2e-3, 2e-3)};
  EXPECT_THROW(closestPointsSegmentTriangle(Vec3(0, 0, 1e-3), Vec3(1e-3, 0, 1e-3), t), InputError);
}

}  // namespace
}  // namespace sutura::collision
