#include <sutura/collision/segment_segment.hpp>

#include "contact_cases.hpp"

namespace sutura::collision {
namespace {

using namespace testing;

TEST(SegmentSegment, SkewInteriorPairUnderRigidTransforms) {
  // x-axis segment and a y-direction segment 0.7 mm above it: closest at interior points.
  for (const Pose& X : rigidTransforms()) {
    const SegmentSegmentResult r = closestPointsSegmentSegment(
        X.apply(Vec3(-1e-3, 0, 0)), X.apply(Vec3(3e-3, 0, 0)),
        X.apply(Vec3(1e-3, -2e-3, 0.7e-3)), X.apply(Vec3(1e-3, 1e-3, 0.7e-3)));
    EXPECT_NEAR(r.distance, 0.7e-3, kLength);
    EXPECT_NEAR(r.s, 0.5, 1e-12);
    EXPECT_NEAR(r.t, 2.0 / 3.0, 1e-12);
    EXPECT_TRUE(near(r.p_W1, X.apply(Vec3(1e-3, 0, 0)), kLength));
    EXPECT_TRUE(near(r.p_W2, X.apply(Vec3(1e-3, 0, 0.7e-3)), kLength));
  }
}

TEST(SegmentSegment, ClampedToEndpoints) {
  const SegmentSegmentResult r = closestPointsSegmentSegment(Vec3(0, 0, 0), Vec3(1e-3, 0, 0),
                                                             Vec3(2e-3, 1e-3, 0), Vec3(2e-3, 3e-3, 0));
  EXPECT_EQ(r.s, 1.0);
  EXPECT_EQ(r.t, 0.0);
  EXPECT_NEAR(r.distance, std::sqrt(2.0) * 1e-3, kLength);
}

TEST(SegmentSegment, ParallelOverlappingReturnsAClosestPair) {
  for (const Pose& X : rigidTransforms()) {
    const Vec3 a1 = X.apply(Vec3(0, 0, 0)), b1 = X.apply(Vec3(2e-3, 0, 0));
    const Vec3 a2 = X.apply(Vec3(1e-3, 0.3e-3, 0)), b2 = X.apply(Vec3(4e-3, 0.3e-3, 0));
    const SegmentSegmentResult r = closestPointsSegmentSegment(a1, b1, a2, b2);
    EXPECT_NEAR(r.distance, 0.3e-3, kLength);
    // Any pair with both parameters in the overlap [1, 2] mm is closest.
    const Vec3 l1 = X.inverse().apply(r.p_W1), l2 = X.inverse().apply(r.p_W2);
    EXPECT_GE(l1.x(), 1e-3 - kLength);
    EXPECT_LE(l1.x(), 2e-3 + kLength);
    EXPECT_NEAR(l1.x(), l2.x(), kLength);
    EXPECT_NEAR((r.p_W1 - r.p_W2).norm(), r.distance, 1e-18);
  }
}

TEST(SegmentSegment, ParallelDisjointGivesEndGap) {
  const SegmentSegmentResult r = closestPointsSegmentSegment(Vec3(0, 0, 0), Vec3(1e-3, 0, 0),
                                                             Vec3(3e-3, 0.4e-3, 0), Vec3(5e-3, 0.4e-3, 0));
  EXPECT_NEAR(r.distance, std::hypot(2e-3, 0.4e-3), kLength);
  EXPECT_EQ(r.s, 1.0);
  EXPECT_EQ(r.t, 0.0);
}

TEST(SegmentSegment, DegenerateSegmentsArePoints) {
  const Vec3 p(1e-3, 1e-3, 1e-3);
  SegmentSegmentResult r = closestPointsSegmentSegment(p, p, Vec3(0, 0, 0), Vec3(2e-3, 0, 0));
  EXPECT_NEAR(r.distance, std::sqrt(2.0) * 1e-3, kLength);
  EXPECT_NEAR(r.t, 0.5, 1e-12);
  r = closestPointsSegmentSegment(Vec3(0, 0, 0), Vec3(2e-3, 0, 0), p, p);
  EXPECT_NEAR(r.s, 0.5, 1e-12);
  r = closestPointsSegmentSegment(p, p, Vec3(0, 0, 0), Vec3(0, 0, 0));
  EXPECT_NEAR(r.distance, std::sqrt(3.0) * 1e-3, kLength);
}

TEST(SegmentSegment, CrossingSegmentsHaveZeroDistance) {
  const SegmentSegmentResult r = closestPointsSegmentSegment(Vec3(-1e-3, 0, 0), Vec3(1e-3, 0, 0),
                                                             Vec3(0, -1e-3, 0), Vec3(0, 3e-3, 0));
  EXPECT_LE(r.distance, 1e-18);
  EXPECT_NEAR(r.s, 0.5, 1e-15);
  EXPECT_NEAR(r.t, 0.25, 1e-15);
}

}  // namespace
}  // namespace sutura::collision
