// Non-finite input is rejected before it reaches the state; a state that
// turns non-finite is rolled back and reported, never left as NaN.
#include <sutura/tools/tool_world.hpp>

#include "helpers.hpp"

#include <limits>

namespace sutura::tools {
namespace {

using testing::inputErrorWhere;
using testing::makePose;
const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

TEST(NonFinite, TargetPosesRejected) {
  ToolWorld world;
  const ToolId id = world.addNeedle(NeedleDef{}, {ToolMode::kDynamic, Pose{}});
  Pose bad;
  bad.p_WT.z() = kNaN;
  EXPECT_EQ(inputErrorWhere([&] { world.setTargetPose(id, bad); }), "ToolWorld::setTargetPose X_WT.p_WT");
  bad = Pose{};
  bad.R_WT.coeffs() << kInf, 0, 0, 1;
  EXPECT_EQ(inputErrorWhere([&] { world.setTargetPose(id, bad); }), "ToolWorld::setTargetPose X_WT.R_WT");
  bad.R_WT.coeffs() << 0, 0, 0, 0;  // not a rotation
  EXPECT_EQ(inputErrorWhere([&] { world.setTargetPose(id, bad); }), "ToolWorld::setTargetPose X_WT.R_WT");
  world.step();
  EXPECT_TRUE(world.pose(id).isFinite());
}

TEST(NonFinite, DeviceInputRejectedAndNothingChanges) {
  ToolWorld world;
  const ToolId a = world.addNeedle(NeedleDef{}, {ToolMode::kDynamic, Pose{}});
  const ToolId b = world.addScalpel(ScalpelDef{}, {ToolMode::kKinematic, Pose{}});
  world.setTargetPose(a, makePose(Vec3(1e-3, 0, 0)));
  world.step();
  const Pose before_a = world.pose(a), before_b = world.pose(b);
  const double t_before = world.time();
  int calls = 0;
  world.setDeviceInput(b, [&](double t) {
    ++calls;
    return t > 0.0015 ? makePose(Vec3(kNaN, 0, 0)) : makePose(Vec3(t, 0, 0));
  });
  const std::string where = inputErrorWhere([&] { world.step(); });
  EXPECT_NE(where.find("device input"), std::string::npos);
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(world.time(), t_before);
  EXPECT_EQ(world.pose(a).p_WT, before_a.p_WT);
  EXPECT_EQ(world.pose(b).p_WT, before_b.p_WT);
}

TEST(NonFinite, LoadsRejected) {
  ToolWorld world;
  const ToolId id = world.addNeedle(NeedleDef{}, {ToolMode::kDynamic, Pose{}});
  EXPECT_EQ(inputErrorWhere([&] { world.addLoad(id, {Vec3(kNaN, 0, 0), Vec3::Zero(), Vec3::Zero(), Mat3::Zero()}); }),
            "ExternalLoad::force_W");
  EXPECT_EQ(inputErrorWhere([&] { world.addLoad(id, {Vec3::Zero(), Vec3(0, kInf, 0), Vec3::Zero(), Mat3::Zero()}); }),
            "ExternalLoad::p_WQ");
  Mat3 K = Mat3::Zero();
  K(1, 2) = kNaN;
  EXPECT_EQ(inputErrorWhere([&] { world.addLoad(id, {Vec3::Zero(), Vec3::Zero(), Vec3::Zero(), K}); }),
            "ExternalLoad::stiffness_W");
}

TEST(NonFinite, OverflowingLoadIsRolledBackAndReported) {
  ToolWorld world;
  const Pose X = makePose(Vec3(1e-3, 2e-3, 3e-3), 0.2);
  const ToolId id = world.addNeedle(NeedleDef{}, {ToolMode::kDynamic, X});
  world.step();
  const Pose before = world.pose(id);
  // Finite, but 1e308 N on 17 mg overflows the velocity in one step.
  world.addLoad(id, {Vec3(0, 0, 1e308), world.needleView(id).p_WTip, Vec3::Zero(), Mat3::Zero()});
  world.step();
  ASSERT_EQ(world.events().size(), 1u);
  EXPECT_EQ(world.events()[0].kind, EventKind::kInstability);
  EXPECT_EQ(world.events()[0].where, static_cast<int>(id.index));
  EXPECT_LT((world.pose(id).p_WT - before.p_WT).norm(), 1e-15);
  EXPECT_TRUE(world.pose(id).isFinite());
  EXPECT_TRUE(world.velocity_W(id).allFinite());
  EXPECT_TRUE(world.wrenches(id).coupling_W.force_W.allFinite());
  for (const auto& c : world.needleView(id).shaft) EXPECT_TRUE(c.p_WA.allFinite());
  // The next ordinary step runs normally.
  world.step();
  EXPECT_TRUE(world.events().empty());
  EXPECT_TRUE(world.pose(id).isFinite());
}

}  // namespace
}  // namespace sutura::tools
