// A dynamic needle pressed into a stand-in penalty contact: a plane spring of
// 300 N/m acting at the tip. Explicitly integrated, a 17 mg tip on 300 N/m is
// stable only below h = 2 sqrt(m / k) = 0.476 ms; the tool world runs at 1 ms.
#include <sutura/tools/tool_world.hpp>

#include "helpers.hpp"

#include <algorithm>

namespace sutura::tools {
namespace {

constexpr double kContactStiffness = 300.0;  // N/m

struct PlaneContact {
  Vec3 p_WO;  // a point of the plane
  Vec3 n_W;   // outward normal (tissue on the -n side)
  // Reaction on the tip: k * penetration along n, zero when not touching.
  Vec3 force(const Vec3& p_WTip) const {
    const double depth = -(p_WTip - p_WO).dot(n_W);
    return depth > 0.0 ? Vec3(kContactStiffness * depth * n_W) : Vec3(Vec3::Zero());
  }
};

struct PressRun {
  double force_error = 0.0;     // |coupling + contact| / |contact| at the end
  double depth = 0.0;           // m, final penetration
  double depth_spread = 0.0;    // m, max - min penetration over the last 100 steps
  double max_tip_speed_late = 0.0;  // m/s over the last 100 steps
  int steps_to_1_percent = -1;
};

// The needle starts with its tip on the plane; its target is pushed `press`
// metres further along the tip direction.
PressRun pressIntoPlane(bool give_stiffness, const NeedleDef& def, int steps, double press = 1e-3) {
  ToolWorld world;  // 1 ms step
  const Pose X0 = testing::makePose(Vec3(1e-3, 2e-3, 3e-3), 0.3, Vec3(1, 0, 1));
  const ToolId id = world.addNeedle(def, {ToolMode::kDynamic, X0});
  const NeedleView v0 = world.needleView(id);
  const PlaneContact plane{v0.p_WTip, -v0.tip_direction_W};
  Pose target = X0;
  target.p_WT += press * v0.tip_direction_W;
  world.setTargetPose(id, target);

  PressRun run;
  double lo = 1e9, hi = -1e9;
  for (int i = 0; i < steps; ++i) {
    const Vec3 tip = world.needleView(id).p_WTip;
    const bool touching = -(tip - plane.p_WO).dot(plane.n_W) > 0.0;
    const Mat3 K = give_stiffness && touching ? Mat3(kContactStiffness * plane.n_W * plane.n_W.transpose())
                                              : Mat3(Mat3::Zero());
    world.addLoad(id, {plane.force(tip), tip, Vec3::Zero(), K});
    world.step();
    EXPECT_TRUE(world.events().empty()) << "step " << i;
    const Vec3 tip_after = world.needleView(id).p_WTip;
    const double depth = -(tip_after - plane.p_WO).dot(plane.n_W);
    // Compare with the reaction the plane produces at the new tip position:
    // that is the contact the next step will feel.
    const Vec3 reaction = plane.force(tip_after);
    const double err = reaction.norm() > 0.0
                           ? (world.wrenches(id).coupling_W.force_W + reaction).norm() / reaction.norm()
                           : 1.0;
    if (run.steps_to_1_percent < 0 && err < 0.01) run.steps_to_1_percent = i + 1;
    if (run.steps_to_1_percent >= 0 && err >= 0.01) run.steps_to_1_percent = -1;
    if (i >= steps - 100) {
      lo = std::min(lo, depth);
      hi = std::max(hi, depth);
      const double speed = (tip_after - tip).norm() / world.def().time_step;
      run.max_tip_speed_late = std::max(run.max_tip_speed_late, speed);
    }
    run.force_error = err;
    run.depth = depth;
  }
  run.depth_spread = hi - lo;
  return run;
}

TEST(NeedleContact, ExplicitLimitIsBelowTheFrame) {
  const double m = NeedleDef{}.mass;
  const double h_explicit = 2.0 * std::sqrt(m / kContactStiffness);
  EXPECT_NEAR(h_explicit, 0.476e-3, 0.001e-3);
  EXPECT_LT(h_explicit, ToolWorldDef{}.time_step);
  RecordProperty("explicit_limit_s", testing::sig3(h_explicit));
}

TEST(NeedleContact, SettlesWithStiffnessGiven) {
  const PressRun r = pressIntoPlane(true, NeedleDef{}, 500);
  EXPECT_LT(r.force_error, 0.01);
  ASSERT_GT(r.steps_to_1_percent, 0);
  // Pressed 1 mm against springs in series: it sinks in, but less than 1 mm.
  EXPECT_GT(r.depth, 0.1e-3);
  EXPECT_LT(r.depth, 1e-3);
  EXPECT_LT(r.depth_spread, 1e-9);
  EXPECT_LT(r.max_tip_speed_late, 1e-6);
  RecordProperty("steps_to_1_percent", r.steps_to_1_percent);
  RecordProperty("depth_m", testing::sig3(r.depth));
  RecordProperty("force_error", testing::sig3(r.force_error));
}

TEST(NeedleContact, SettlesWithForceOnlyUnderTheCouplingRule) {
  // Contact force held constant over each step (staggered, as the engine gives
  // it): stable because the implicit coupling's per-step stiffness
  // 4 m / h^2 + 2 d / h + k = 68 + 522 + 1000 N/m exceeds 300 N/m.
  const PressRun r = pressIntoPlane(false, NeedleDef{}, 500);
  EXPECT_LT(r.force_error, 0.01);
  ASSERT_GT(r.steps_to_1_percent, 0);
  EXPECT_GT(r.depth, 0.1e-3);
  EXPECT_LT(r.depth, 1e-3);
  EXPECT_LT(r.depth_spread, 1e-9);
  RecordProperty("steps_to_1_percent", r.steps_to_1_percent);
  RecordProperty("depth_m", testing::sig3(r.depth));
}

TEST(NeedleContact, RuleIsSharpForForceOnlyContact) {
  // A soft, undamped coupling: 4 m / h^2 + k = 68 + 10 N/m < 300 N/m, so the
  // staggered contact must not settle; with the stiffness given it does.
  NeedleDef soft;
  soft.coupling = {10.0, 10.0 * 25e-6, 0.0};
  const PressRun unstable = pressIntoPlane(false, soft, 500);
  EXPECT_GT(unstable.depth_spread, 1e-5);  // keeps bouncing by more than 10 um
  const PressRun stable = pressIntoPlane(true, soft, 2000);
  EXPECT_LT(stable.force_error, 0.01);
  RecordProperty("unstable_depth_spread_m", testing::sig3(unstable.depth_spread));
}

}  // namespace
}  // namespace sutura::tools
