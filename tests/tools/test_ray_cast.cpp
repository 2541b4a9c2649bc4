// Ray cast for picking: hits at the analytic point on the blade box and on the
// needle arc, in several poses; Bullet's own ray test is characterised beside it.
#include <sutura/tools/tool_world.hpp>

#include "helpers.hpp"

#include <btBulletCollisionCommon.h>

#include <numbers>

namespace sutura::tools {
namespace {

using testing::makePose;
constexpr double kPi = std::numbers::pi;

class RayCast : public ::testing::TestWithParam<int> {
 protected:
  Pose X_WT() const {
    const int k = GetParam();
    return makePose(Vec3(0.02 * k, 0.01, -0.003 * k), 0.9 * k + 0.1, Vec3(0.3, 1, -0.2 * k));
  }
};

TEST_P(RayCast, HitsBladeFaceAtAnalyticPoint) {
  const ScalpelDef def;
  ToolWorld world;
  const Pose X = X_WT();
  const ToolId id = world.addScalpel(def, {ToolMode::kKinematic, X});
  // Straight down onto the blade's +z face at a point of the face.
  const Vec3 p_TFace(14e-3, 1e-3, def.blade_half_extents.z());
  const Vec3 n_W = X.rotate(Vec3::UnitZ());
  const Vec3 expected = X.apply(p_TFace);
  const auto hit = world.rayCast(expected + 0.05 * n_W, expected - 0.05 * n_W);
  ASSERT_TRUE(hit.has_value());
  EXPECT_EQ(hit->tool, id);
  EXPECT_EQ(hit->part, ToolPart::kBlade);
  EXPECT_EQ(hit->shape, 0);
  EXPECT_LT((hit->p_W - expected).norm(), 1e-15);
  EXPECT_LT((hit->normal_W - n_W).norm(), 1e-14);
  EXPECT_NEAR(hit->fraction, 0.5, 1e-13);

  // Obliquely onto the cutting edge face (-y of the blade).
  const Vec3 p_TEdgeFace(8e-3, -def.blade_half_extents.y(), 0.1e-3);
  const Vec3 dir_T = Vec3(0.3, 1.0, 0.2).normalized();
  const Vec3 from = X.apply(p_TEdgeFace - 0.01 * dir_T);
  const auto edge_hit = world.rayCast(from, X.apply(p_TEdgeFace + 0.01 * dir_T));
  ASSERT_TRUE(edge_hit.has_value());
  EXPECT_LT((edge_hit->p_W - X.apply(p_TEdgeFace)).norm(), 1e-15);
  EXPECT_LT((edge_hit->normal_W - X.rotate(-Vec3::UnitY())).norm(), 1e-14);
}

TEST_P(RayCast, HitsNeedleArcAtAnalyticPoint) {
  const NeedleDef def;
  ToolWorld world;
  const Pose X = X_WT();
  const ToolId id = world.addNeedle(def, {ToolMode::kKinematic, X});
  const double R = def.arc_radius, r = def.wire_radius;
  const double dtheta = 2 * kPi * def.arc_fraction / def.segments;
  // Radially inward in the arc plane at a chain vertex: the outer surface at R + r.
  const double theta = 5 * dtheta;
  const Vec3 radial_T(std::cos(theta), std::sin(theta), 0);
  auto hit = world.rayCast(X.apply(3 * R * radial_T), X.p_WT);
  ASSERT_TRUE(hit.has_value());
  EXPECT_EQ(hit->tool, id);
  EXPECT_EQ(hit->part, ToolPart::kNeedleShaft);
  EXPECT_LT((hit->p_W - X.apply((R + r) * radial_T)).norm(), 1e-15);
  EXPECT_LT((hit->normal_W - X.rotate(radial_T)).norm(), 1e-12);

  // From above (T +z) onto a vertex: the wire's top at height r.
  const Vec3 on_arc = X.apply(R * radial_T);
  const Vec3 up = X.rotate(Vec3::UnitZ());
  hit = world.rayCast(on_arc + 0.01 * up, on_arc - 0.01 * up);
  ASSERT_TRUE(hit.has_value());
  EXPECT_LT((hit->p_W - (on_arc + r * up)).norm(), 1e-15);
  EXPECT_LT((hit->normal_W - up).norm(), 1e-12);

  // Mid-segment the chord is R cos(dtheta / 2) from the centre: the chain's
  // sag below the true arc, 24 um for the default needle.
  const double mid = 5.5 * dtheta;
  const Vec3 mid_T(std::cos(mid), std::sin(mid), 0);
  hit = world.rayCast(X.apply(3 * R * mid_T), X.p_WT);
  ASSERT_TRUE(hit.has_value());
  EXPECT_LT((hit->p_W - X.apply((R * std::cos(dtheta / 2) + r) * mid_T)).norm(), 1e-15);
  RecordProperty("chord_sag_m", testing::sig3(R * (1 - std::cos(dtheta / 2))));
}

INSTANTIATE_TEST_SUITE_P(Poses, RayCast, ::testing::Range(0, 4));

TEST(RayCastEdges, MissesInsideStartsAndNearestTool) {
  ToolWorld world;
  const ToolId near_needle = world.addNeedle(NeedleDef{}, {ToolMode::kKinematic, makePose(Vec3(0, 0, 0.01))});
  const ToolId far_needle = world.addNeedle(NeedleDef{}, {ToolMode::kKinematic, makePose(Vec3(0, 0, 0.0))});
  const Vec3 on_arc(5e-3, 0.0, 0.0);  // tail of both needles, in x
  // Down through both: the upper (nearer) needle is hit.
  auto hit = world.rayCast(on_arc + Vec3(0, 0, 0.05), on_arc - Vec3(0, 0, 0.05));
  ASSERT_TRUE(hit.has_value());
  EXPECT_EQ(hit->tool, near_needle);
  // 1e-13 of the 0.1 m ray.
  EXPECT_NEAR(hit->p_W.z(), 0.01 + 0.2e-3, 1e-14);
  // Starting inside the upper needle's wire, it only enters the lower one.
  hit = world.rayCast(on_arc + Vec3(0, 0, 0.01), on_arc - Vec3(0, 0, 0.05));
  ASSERT_TRUE(hit.has_value());
  EXPECT_EQ(hit->tool, far_needle);
  // Too short, and beside the tools: misses.
  EXPECT_FALSE(world.rayCast(on_arc + Vec3(0, 0, 0.05), on_arc + Vec3(0, 0, 0.02)).has_value());
  EXPECT_FALSE(world.rayCast(Vec3(0.1, 0.1, 0.05), Vec3(0.1, 0.1, -0.05)).has_value());
  // The ray sees tools where the last step left them.
  world.setTargetPose(near_needle, makePose(Vec3(0.05, 0, 0.01)));
  world.step();
  hit = world.rayCast(on_arc + Vec3(0, 0, 0.05), on_arc - Vec3(0, 0, 0.05));
  ASSERT_TRUE(hit.has_value());
  EXPECT_EQ(hit->tool, far_needle);
  EXPECT_THROW(world.rayCast(Vec3(std::nan(""), 0, 0), Vec3::Zero()), InputError);
}

// Characterisation, not a requirement: Bullet's btCollisionWorld::rayTest on a
// blade-sized box (subsimplex convex cast, fixed 1e-4 m^2 stopping tolerance),
// which is why ToolWorld only uses Bullet to cull. Records the error measured.
TEST(RayCastEdges, BulletNativeRayTestErrorAtMillimetreScale) {
  btDefaultCollisionConfiguration config;
  btCollisionDispatcher dispatcher(&config);
  btDbvtBroadphase broadphase;
  btCollisionWorld cw(&dispatcher, &broadphase, &config);
  btBoxShape box(btVector3(10e-3, 2.5e-3, 0.2e-3));
  box.setMargin(1e-5);
  btCollisionObject obj;
  obj.setCollisionShape(&box);
  cw.addCollisionObject(&obj);
  cw.updateAabbs();
  double worst = 0.0;
  int misses = 0;
  for (int i = 0; i < 21; ++i) {
    const double x = -9e-3 + 18e-3 * i / 20.0;
    const btVector3 from(x, 0.5e-3, 0.05), to(x + 2e-3, 0.5e-3, -0.05);
    btCollisionWorld::ClosestRayResultCallback cb(from, to);
    cw.rayTest(from, to, cb);
    if (!cb.hasHit()) {
      ++misses;
      continue;
    }
    const double z_exact = 0.2e-3;  // the box's top face
    worst = std::max(worst, std::abs(cb.m_hitPointWorld.z() - z_exact));
  }
  cw.removeCollisionObject(&obj);
  RecordProperty("bullet_raytest_worst_error_m", testing::sig3(worst));
  RecordProperty("bullet_raytest_misses", misses);
  std::printf("Bullet native rayTest on a 0.4 mm thick blade: worst error %.3g m, %d misses of 21\n", worst, misses);
  SUCCEED();
}

}  // namespace
}  // namespace sutura::tools
