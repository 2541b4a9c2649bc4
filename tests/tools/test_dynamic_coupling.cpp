// Dynamic tools: the virtual coupling holds the tool against a constant
// external load; at rest the coupling wrench balances the load.
#include <sutura/tools/tool_world.hpp>

#include "helpers.hpp"

namespace sutura::tools {
namespace {

using testing::makePose;

struct Settled {
  int steps_to_1_percent = -1;
  double force_error = 0.0;   // |coupling + external| / |external|
  double torque_error = 0.0;  // same, torques about p_WT
};

// Holds the tool's target fixed and applies `force` at the tool-frame point
// p_TQ (carried with the tool) every step.
Settled holdAgainst(ToolWorld& world, ToolId id, const Vec3& force, const Vec3& p_TQ, int steps) {
  Settled out;
  for (int i = 0; i < steps; ++i) {
    world.addLoad(id, {force, world.pose(id).apply(p_TQ), Vec3::Zero(), Mat3::Zero()});
    world.step();
    EXPECT_TRUE(world.events().empty());
    const ToolWrenches& w = world.wrenches(id);
    const double err = (w.coupling_W.force_W + w.external_W.force_W).norm() / force.norm();
    if (out.steps_to_1_percent < 0 && err < 0.01) out.steps_to_1_percent = i + 1;
    if (out.steps_to_1_percent >= 0 && err >= 0.01) out.steps_to_1_percent = -1;  // must stay settled
  }
  const ToolWrenches& w = world.wrenches(id);
  out.force_error = (w.coupling_W.force_W + w.external_W.force_W).norm() / force.norm();
  out.torque_error = (w.coupling_W.torque_W + w.external_W.torque_W).norm() / w.external_W.torque_W.norm();
  return out;
}

TEST(DynamicTool, NeedleSettlesAgainstConstantForceAtTip) {
  ToolWorld world;
  const Pose X = makePose(Vec3(2e-3, -1e-3, 4e-3), 0.5, Vec3(1, 1, 0));
  const NeedleDef def;
  const ToolId id = world.addNeedle(def, {ToolMode::kDynamic, X});
  const Vec3 p_TTip = X.inverse().apply(world.needleView(id).p_WTip);
  const Vec3 force(0.02, -0.05, 0.1);  // N, of the order of a piercing force
  const Settled s = holdAgainst(world, id, force, p_TTip, 400);
  EXPECT_LT(s.force_error, 0.01);
  EXPECT_LT(s.torque_error, 0.01);
  ASSERT_GT(s.steps_to_1_percent, 0);
  RecordProperty("needle_steps_to_1_percent", s.steps_to_1_percent);
  RecordProperty("needle_force_error", testing::sig3(s.force_error));
  // At rest the coupling force is the spring alone: k (p_target - p_T).
  const Vec3 spring = def.coupling.linear_stiffness * (X.p_WT - world.pose(id).p_WT);
  EXPECT_LT((spring - world.wrenches(id).coupling_W.force_W).norm(), 0.01 * force.norm());
  EXPECT_LT((world.wrenches(id).device_W.force_W - force).norm(), 0.01 * force.norm());
}

TEST(DynamicTool, ScalpelSettlesAgainstConstantForceOnEdge) {
  ToolWorld world;
  const ScalpelDef def;
  const ToolId id = world.addScalpel(def, {ToolMode::kDynamic, makePose(Vec3(0, 0, 0.01), 0.3, Vec3::UnitY())});
  const Vec3 mid_edge = 0.5 * (def.p_TEdgeA + def.p_TEdgeB);
  const Vec3 force(-0.3, 0.5, 0.0);  // N, cutting resistance and tissue push-back
  const Settled s = holdAgainst(world, id, force, mid_edge, 1000);
  EXPECT_LT(s.force_error, 0.01);
  EXPECT_LT(s.torque_error, 0.01);
  ASSERT_GT(s.steps_to_1_percent, 0);
  RecordProperty("scalpel_steps_to_1_percent", s.steps_to_1_percent);
}

TEST(DynamicTool, SubstepsReachTheSameEquilibrium) {
  for (int substeps : {1, 4}) {
    ToolWorldDef wd;
    wd.substeps = substeps;
    ToolWorld world(wd);
    const ToolId id = world.addNeedle(NeedleDef{}, {ToolMode::kDynamic, Pose{}});
    const Settled s = holdAgainst(world, id, Vec3(0, 0, -0.05), Vec3(5e-3, 0, 0), 300);
    EXPECT_LT(s.force_error, 1e-3) << substeps << " substeps";
  }
}

TEST(DynamicTool, GravitySagIsWeightOverStiffness) {
  ToolWorldDef wd;
  wd.gravity = Vec3(0, 0, -9.81);
  ToolWorld world(wd);
  const NeedleDef def;
  const ToolId id = world.addNeedle(def, {ToolMode::kDynamic, Pose{}});
  for (int i = 0; i < 300; ++i) world.step();
  // Held at the arc centre, off the centre of mass, it sags and tilts; the
  // coupling force still carries exactly the weight.
  const Vec3 weight = def.mass * wd.gravity;
  EXPECT_LT((world.wrenches(id).coupling_W.force_W + weight).norm(), 1e-3 * weight.norm());
  EXPECT_LT(world.pose(id).p_WT.norm(), 2.0 * weight.norm() / def.coupling.linear_stiffness);
}

TEST(DynamicTool, TracksAMovingTarget) {
  ToolWorld world;
  const ToolId id = world.addNeedle(NeedleDef{}, {ToolMode::kDynamic, Pose{}});
  const double speed = 0.01;  // m/s
  world.setDeviceInput(id, [&](double t) { return makePose(Vec3(speed * t, 0, 0), 2.0 * t); });
  for (int i = 0; i < 200; ++i) world.step();
  // Velocity-matched damping: no steady lag beyond rounding for a constant-speed target.
  EXPECT_LT((world.pose(id).p_WT - world.targetPose(id).p_WT).norm(), 1e-6);
  EXPECT_LT(testing::angleBetween(world.pose(id).R_WT, world.targetPose(id).R_WT), 1e-4);
  EXPECT_NEAR(world.velocity_W(id).x(), speed, 1e-4);
}

}  // namespace
}  // namespace sutura::tools
