// Kinematic tools: the pose is the target, exactly, every step; contact loads
// are only summed into the reported wrench.
#include <sutura/tools/tool_world.hpp>

#include "helpers.hpp"

#include <numbers>

namespace sutura::tools {
namespace {

using testing::makePose;

Trajectory incision() {
  // A 10 mm stroke along x with a 30 degree roll, then a lift.
  return Trajectory({{0.0, makePose(Vec3(0, 0, 1e-3), 0.0, Vec3::UnitX())},
                     {0.05, makePose(Vec3(10e-3, 0, -0.5e-3), std::numbers::pi / 6, Vec3::UnitX())},
                     {0.08, makePose(Vec3(12e-3, 1e-3, 5e-3), 0.2, Vec3(0, 1, 1))}});
}

TEST(KinematicTool, FollowsTrajectoryExactly) {
  ToolWorld world;
  const Trajectory traj = incision();
  ToolMotionDef motion;
  motion.X_WT = traj.sample(0.0);
  const ToolId scalpel = world.addScalpel(ScalpelDef{}, motion);
  const ToolId needle = world.addNeedle(NeedleDef{}, motion);
  world.setTrajectory(scalpel, traj);
  world.setTrajectory(needle, traj);
  for (int i = 0; i < 100; ++i) {
    world.step();
    const Pose expected = traj.sample(world.time());
    for (ToolId id : {scalpel, needle}) {
      const Pose X = world.pose(id);
      EXPECT_EQ(X.p_WT, expected.p_WT) << "step " << i;
      EXPECT_EQ(X.R_WT.coeffs(), expected.R_WT.coeffs()) << "step " << i;
    }
  }
  EXPECT_NEAR(world.time(), 0.1, 1e-15);
}

TEST(KinematicTool, DeviceInputVelocityAndBladeSweep) {
  ToolWorld world;
  const ToolId id = world.addScalpel(ScalpelDef{});
  const double speed = 0.02;  // m/s, a steady incision
  world.setDeviceInput(id, [&](double t) { return makePose(Vec3(speed * t, 0, 0)); });
  for (int i = 0; i < 10; ++i) world.step();
  EXPECT_NEAR(world.pose(id).p_WT.x(), speed * world.time(), 1e-18);
  EXPECT_NEAR((world.velocity_W(id) - Vec3(speed, 0, 0)).norm(), 0.0, 1e-12);
  // The blade view spans the last step: the edge moved by speed * h.
  const ScalpelView v = world.scalpelView(id);
  EXPECT_NEAR((v.edge.end.p_WA - v.edge.start.p_WA - Vec3(speed * 1e-3, 0, 0)).norm(), 0.0, 1e-15);
  EXPECT_NEAR((v.edge.end.p_WB - v.edge.start.p_WB - Vec3(speed * 1e-3, 0, 0)).norm(), 0.0, 1e-15);
}

TEST(KinematicTool, ReportsResultantOfAppliedLoads) {
  ToolWorld world;
  const Pose X = makePose(Vec3(1e-3, 2e-3, 3e-3), 0.4, Vec3(0, 0, 1));
  const ToolId id = world.addNeedle(NeedleDef{}, {ToolMotionDef{ToolMode::kKinematic, X}});
  const NeedleView v = world.needleView(id);
  const Vec3 F1(0, 0, 0.08), F2(-0.01, 0.02, 0);
  const Vec3 tau(0, 0, 1e-5);
  world.addLoad(id, {F1, v.p_WTip, Vec3::Zero(), Mat3::Identity() * 300.0});
  world.addLoad(id, {F2, v.p_WTail, tau, Mat3::Zero()});
  world.step();
  const ToolWrenches& w = world.wrenches(id);
  EXPECT_LT((w.external_W.force_W - (F1 + F2)).norm(), 1e-15);
  const Vec3 torque = (v.p_WTip - X.p_WT).cross(F1) + (v.p_WTail - X.p_WT).cross(F2) + tau;
  EXPECT_LT((w.external_W.torque_W - torque).norm(), 1e-15);
  EXPECT_EQ(w.coupling_W.force_W, Vec3::Zero());
  EXPECT_EQ(w.device_W.force_W, w.external_W.force_W);
  // The tool did not move and the loads are cleared after the step.
  EXPECT_EQ(world.pose(id).p_WT, X.p_WT);
  world.step();
  EXPECT_EQ(world.wrenches(id).external_W.force_W, Vec3::Zero());
}

}  // namespace
}  // namespace sutura::tools
