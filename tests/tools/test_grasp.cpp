// Grasp, release and regrasp (ToolWorld::release / grasp): a released tool is a free
// rigid body; a regrasped one follows the hand from where it lay, with no jump.
#include <sutura/tools/tool_world.hpp>

#include "helpers.hpp"

#include <algorithm>
#include <cmath>

namespace sutura::tools {
namespace {

using testing::makePose;

int countEvents(const ToolWorld& world, EventKind kind) {
  return static_cast<int>(std::count_if(world.events().begin(), world.events().end(),
                                        [&](const Event& e) { return e.kind == kind; }));
}

// Released, a kinematic needle falls as the implicit rigid-body step makes it fall:
// v_n = -g h n, z_n = z_0 - g h^2 n (n + 1) / 2; it does not turn, and nothing goes
// through the hand.
TEST(Grasp, ReleasedToolFallsFreely) {
  ToolWorldDef def;
  def.gravity = Vec3(0, 0, -9.81);
  ToolWorld world(def);
  const Pose X0 = makePose(Vec3(1e-3, 2e-3, 0.05), 0.3, Vec3(1, 1, 0));
  const ToolId id = world.addNeedle(NeedleDef{}, {ToolMotionDef{ToolMode::kKinematic, X0}});
  EXPECT_TRUE(world.grasped(id));
  world.step();
  EXPECT_EQ(world.pose(id).p_WT, X0.p_WT);  // held by the hand: gravity does nothing
  world.release(id);
  world.release(id);  // no-op
  EXPECT_FALSE(world.grasped(id));
  const double h = def.time_step, g = 9.81;
  for (int n = 1; n <= 200; ++n) {
    world.step();
    if (n == 1) {
      EXPECT_EQ(countEvents(world, EventKind::kToolReleased), 1);
    }
    if (n == 2) {
      EXPECT_EQ(countEvents(world, EventKind::kToolReleased), 0);
    }
    const Vec3 expected = X0.p_WT - Vec3(0, 0, g * h * h * n * (n + 1) / 2.0);
    ASSERT_NEAR((world.pose(id).p_WT - expected).norm(), 0.0, 1e-12 * (1.0 + g * h * h * n * n)) << "step " << n;
    ASSERT_NEAR(world.velocity_W(id).z(), -g * h * n, 1e-9) << "step " << n;
    ASSERT_LT(testing::angleBetween(world.pose(id).R_WT, X0.R_WT), 1e-12);
    ASSERT_EQ(world.wrenches(id).device_W.force_W, Vec3::Zero());
    ASSERT_EQ(world.wrenches(id).coupling_W.force_W, Vec3::Zero());
  }
}

// Carried (a released needle left in tissue, carried by its holes): each step puts it
// exactly where it is carried, at the matching velocity, with neither gravity nor its
// loads moving it and nothing through the hand; a step without carry() lets it fall
// again from the carried velocity. A grasped tool cannot be carried.
TEST(Grasp, ACarriedToolGoesWhereItIsCarried) {
  ToolWorldDef def;
  def.gravity = Vec3(0, 0, -9.81);
  for (ToolMode mode : {ToolMode::kKinematic, ToolMode::kDynamic}) {
    ToolWorld world(def);
    const Pose X0 = makePose(Vec3(1e-3, 2e-3, 0.05), 0.3, Vec3(1, 1, 0));
    const ToolId id = world.addNeedle(NeedleDef{}, {ToolMotionDef{mode, X0}});
    EXPECT_THROW(world.carry(id, X0), InputError);
    world.release(id);
    Pose nan = X0;
    nan.p_WT.x() = std::nan("");
    EXPECT_THROW(world.carry(id, nan), InputError);
    const Vec3 v(0.01, -0.02, 0.005);  // m/s
    const double h = def.time_step;
    for (int n = 1; n <= 20; ++n) {
      const Pose X = makePose(X0.p_WT + v * (n * h), 0.3 + 0.01 * n, Vec3(1, 1, 0));
      world.addLoad(id, {Vec3(1e-3, 0, 0), X0.p_WT});
      world.carry(id, X);
      world.step();
      ASSERT_TRUE(world.carried(id));
      ASSERT_NEAR((world.pose(id).p_WT - X.p_WT).norm(), 0.0, 1e-15) << n;
      ASSERT_LT(testing::angleBetween(world.pose(id).R_WT, X.R_WT), 1e-12) << n;
      if (n > 1) {
        ASSERT_NEAR((world.velocity_W(id) - v).norm(), 0.0, 1e-9) << n;
        ASSERT_NEAR(world.angularVelocity_W(id).norm(), 0.01 / h, 1e-6) << n;
      }
      ASSERT_EQ(world.wrenches(id).device_W.force_W, Vec3::Zero());
      ASSERT_EQ(world.wrenches(id).coupling_W.force_W, Vec3::Zero());
      ASSERT_EQ(world.wrenches(id).external_W.force_W, Vec3(1e-3, 0, 0));  // as given
    }
    // Not carried: a free body again, falling from where it was carried.
    // (The tool's origin is off its centre of mass, which turns at 10 rad/s: 1 mm/s.)
    const Vec3 v_before = world.velocity_W(id);
    world.step();
    EXPECT_FALSE(world.carried(id));
    EXPECT_NEAR(world.velocity_W(id).z(), v_before.z() - 9.81 * h, 1e-3);
    // Regrasped, carrying is refused again and the tool follows the hand.
    world.grasp(id);
    EXPECT_THROW(world.carry(id, X0), InputError);
  }
}

// Released, a load accelerates the tool by F / m, its mass being the tool's own.
TEST(Grasp, ReleasedToolMovesUnderItsLoads) {
  ToolWorld world;
  const ToolId id = world.addNeedle(NeedleDef{}, {ToolMotionDef{ToolMode::kDynamic, Pose{}}});
  world.release(id);
  const double m = world.massProperties(id).mass;
  const Vec3 F(2e-4, 0, 0);
  const MassProperties mp = world.massProperties(id);
  const Vec3 p_WCm = mp.p_TCm;  // tool at the identity pose
  for (int n = 1; n <= 50; ++n) {
    world.addLoad(id, {F, p_WCm});  // through the centre of mass: no torque
    world.step();
  }
  EXPECT_NEAR(world.velocity_W(id).x(), 50 * 1e-3 * F.x() / m, 1e-9);
  EXPECT_NEAR(world.angularVelocity_W(id).norm(), 0.0, 1e-9);
}

// Regrasped, the tool keeps the pose it had when taken and then moves rigidly with the
// hand: its pose is the hand's times the grip offset X_WH^-1 X_WT taken at the grasp.
TEST(Grasp, RegraspTakesTheToolWhereItLiesAndFollowsTheHand) {
  ToolWorldDef def;
  def.gravity = Vec3(0, 0, -9.81);
  for (ToolMode mode : {ToolMode::kKinematic, ToolMode::kDynamic}) {
    ToolWorld world(def);
    const Trajectory hand({{0.0, makePose(Vec3(0, 0, 0.01))}, {1.0, makePose(Vec3(0.01, 0, 0.01), 0.5, Vec3::UnitZ())}});
    const ToolId id = world.addNeedle(NeedleDef{}, {ToolMotionDef{mode, hand.sample(0.0)}});
    world.setTrajectory(id, hand);
    for (int n = 0; n < 10; ++n) world.step();
    world.release(id);
    for (int n = 0; n < 20; ++n) world.step();
    const Pose lying = world.pose(id);
    EXPECT_LT(lying.p_WT.z(), 0.01 - 1e-4) << toString(mode);  // it fell while released
    world.grasp(id);
    const Pose X_HT = world.gripOffset(id);
    const Pose X_WH = hand.sample(world.time());
    EXPECT_NEAR(((X_WH * X_HT).p_WT - lying.p_WT).norm(), 0.0, 1e-15);
    for (int n = 0; n < 100; ++n) {
      const Vec3 before = world.pose(id).p_WT;
      const double speed = world.velocity_W(id).norm();
      world.step();
      if (n == 0) {
      EXPECT_EQ(countEvents(world, EventKind::kToolGrasped), 1);
    }
      const Pose target = hand.sample(world.time()) * X_HT;
      // No jump: a step moves it by the hand's 10 um, or (the dynamic tool, caught
      // falling at 0.2 m/s) by no more than its speed carries it.
      EXPECT_LT((world.pose(id).p_WT - before).norm(), 2e-5 + 1e-3 * speed) << toString(mode) << " step " << n;
      if (mode == ToolMode::kKinematic) {
        EXPECT_NEAR((world.pose(id).p_WT - target.p_WT).norm(), 0.0, 1e-15);
        EXPECT_LT(testing::angleBetween(world.pose(id).R_WT, target.R_WT), 1e-12);
      }
    }
    // The dynamic tool's coupling pulls it onto the offset target too (it sags by
    // m g / k under gravity: 1.7e-7 N over 1000 N/m).
    EXPECT_NEAR((world.pose(id).p_WT - (hand.sample(world.time()) * X_HT).p_WT).norm(), 0.0, 1e-6) << toString(mode);
  }
}

}  // namespace
}  // namespace sutura::tools
