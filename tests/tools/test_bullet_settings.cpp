// Every Bullet threshold of a tool body is at millimetre scale, read back
// from Bullet itself.
#include <sutura/tools/detail/bullet_inspect.hpp>

#include "helpers.hpp"

namespace sutura::tools {
namespace {

TEST(BulletSettings, NeedleAndScalpelBodies) {
  ToolWorld world;
  const ToolId needle = world.addNeedle(NeedleDef{}, {ToolMode::kDynamic, Pose{}});
  const ToolId scalpel = world.addScalpel(ScalpelDef{}, {ToolMode::kKinematic, Pose{}});
  const auto n = detail::inspectBullet(world, needle);
  const auto s = detail::inspectBullet(world, scalpel);

  EXPECT_FALSE(n.kinematic);
  EXPECT_TRUE(s.kinematic);
  EXPECT_NEAR(n.inverse_mass, 1.0 / 17e-6, 1e-6);
  EXPECT_EQ(s.inverse_mass, 0.0);
  EXPECT_GT(n.local_inertia.minCoeff(), 0.0);
  for (const auto& b : {n, s}) {
    EXPECT_TRUE(b.deactivation_disabled);
    EXPECT_EQ(b.linear_sleeping_threshold, 0.0);
    EXPECT_EQ(b.angular_sleeping_threshold, 0.0);
    EXPECT_EQ(b.compound_margin, 0.0);
    EXPECT_EQ(b.contact_processing_threshold, 0.2e-3);
    EXPECT_EQ(b.contact_breaking_threshold, 0.2e-3);
    EXPECT_EQ(b.ccd_motion_threshold, 0.1e-3);
    EXPECT_NEAR(b.ccd_swept_sphere_radius, 0.16e-3, 1e-18);
    EXPECT_EQ(b.linear_damping, 0.0);
    EXPECT_EQ(b.angular_damping, 0.0);
    EXPECT_EQ(b.restitution, 0.0);
    EXPECT_TRUE(b.gyroscopic_implicit);
    EXPECT_TRUE(b.world_gravity_disabled);
    EXPECT_EQ(b.split_impulse_penetration_threshold, -1e-5);
    EXPECT_EQ(b.solver_iterations, 20);
  }
  // Capsule margin is its radius; box margins are 10 um inside the faces,
  // which stay at the def's half extents.
  ASSERT_EQ(n.capsule_radii.size(), 12u);
  for (double r : n.capsule_radii) EXPECT_EQ(r, 0.2e-3);
  ASSERT_EQ(s.box_half_extents.size(), 2u);
  EXPECT_LT((s.box_half_extents[0] - ScalpelDef{}.blade_half_extents).norm(), 1e-17);
  EXPECT_LT((s.box_half_extents[1] - ScalpelDef{}.handle_half_extents).norm(), 1e-17);
  for (double m : s.child_margins) EXPECT_EQ(m, 1e-5);
}

}  // namespace
}  // namespace sutura::tools
