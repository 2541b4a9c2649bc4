// Tool geometry: mass properties against analytic values, posed collision
// shapes, blade view and needle features in several poses.
#include <sutura/tools/tool_world.hpp>

#include "helpers.hpp"

#include <numbers>

namespace sutura::tools {
namespace {

using testing::makePose;
constexpr double kPi = std::numbers::pi;

// Thin circular arc of radius R through angles [0, phi], uniform: centre of
// mass and inertia about the arc centre (T origin), T axes.
void analyticArc(double m, double R, double phi, Vec3& com, Mat3& I_O) {
  com = R / phi * Vec3(std::sin(phi), 1.0 - std::cos(phi), 0.0);
  const double Ixx = m * R * R / phi * (phi / 2 - std::sin(2 * phi) / 4);  // m R^2 <sin^2>
  const double Iyy = m * R * R / phi * (phi / 2 + std::sin(2 * phi) / 4);  // m R^2 <cos^2>
  const double Ixy = -m * R * R / phi * (std::sin(phi) * std::sin(phi) / 2);
  I_O << Ixx, Ixy, 0, Ixy, Iyy, 0, 0, 0, m * R * R;
}

TEST(ToolGeometry, NeedleMassPropertiesMatchTheArc) {
  // A fine chain of a very thin wire converges to the thin-arc formulas.
  NeedleDef def;
  def.segments = 400;
  def.wire_radius = 1e-6;
  ToolWorld world;
  const ToolId id = world.addNeedle(def);
  const MassProperties mp = world.massProperties(id);
  Vec3 com;
  Mat3 I_O;
  const double phi = 2 * kPi * def.arc_fraction;
  analyticArc(def.mass, def.arc_radius, phi, com, I_O);
  const Mat3 I_com = I_O - def.mass * (com.squaredNorm() * Mat3::Identity() - com * com.transpose());
  EXPECT_EQ(mp.mass, def.mass);
  EXPECT_LT((mp.p_TCm - com).norm(), 1e-5 * def.arc_radius);
  EXPECT_LT((mp.I_TCm_T - I_com).norm(), 1e-4 * I_com.norm());

  // The default 12-segment chain is within a percent of the arc (chords sit
  // inside the arc by up to R (1 - cos(pi f / n)), 24 um).
  const ToolId coarse = world.addNeedle(NeedleDef{});
  const MassProperties mc = world.massProperties(coarse);
  analyticArc(17e-6, 5e-3, 0.75 * kPi, com, I_O);
  const Mat3 I_com_default = I_O - 17e-6 * (com.squaredNorm() * Mat3::Identity() - com * com.transpose());
  const double com_err = (mc.p_TCm - com).norm();
  const double inertia_err = (mc.I_TCm_T - I_com_default).norm() / I_com_default.norm();
  EXPECT_LT(com_err, 0.01 * def.arc_radius);
  EXPECT_LT(inertia_err, 0.01);
  RecordProperty("default_needle_com_error_m", testing::sig3(com_err));
  RecordProperty("default_needle_inertia_rel_error", testing::sig3(inertia_err));
}

TEST(ToolGeometry, ScalpelMassPropertiesFromTwoBoxes) {
  const ScalpelDef def;
  ToolWorld world;
  const MassProperties mp = world.massProperties(world.addScalpel(def));
  const double v_blade = 8 * def.blade_half_extents.prod();
  const double v_handle = 8 * def.handle_half_extents.prod();
  const double m_b = def.mass * v_blade / (v_blade + v_handle), m_h = def.mass - m_b;
  const Vec3 c_b = def.X_TBlade.p_WT, c_h = def.X_THandle.p_WT;
  const Vec3 com = (m_b * c_b + m_h * c_h) / def.mass;
  EXPECT_LT((mp.p_TCm - com).norm(), 1e-15);
  // Izz: boxes about their own z plus parallel axis along x.
  auto izz = [](double m, const Vec3& h) { return m * (h.x() * h.x() + h.y() * h.y()) / 3; };
  const double Izz = izz(m_b, def.blade_half_extents) + izz(m_h, def.handle_half_extents) +
                     m_b * (c_b - com).squaredNorm() + m_h * (c_h - com).squaredNorm();
  EXPECT_NEAR(mp.I_TCm_T(2, 2), Izz, 1e-12 * Izz);
  EXPECT_NEAR(mp.I_TCm_T(0, 1), 0.0, 1e-15 * Izz);
}

class PosedTools : public ::testing::TestWithParam<int> {
 protected:
  Pose X_WT() const {
    const int k = GetParam();
    return makePose(Vec3(0.01 * k, -0.02, 0.005 * k), 0.7 * k, Vec3(1, -2, 0.5 + k));
  }
};

TEST_P(PosedTools, NeedleShapesAndFeatures) {
  const NeedleDef def;
  ToolWorld world;
  ToolMotionDef motion;
  motion.X_WT = X_WT();
  const ToolId id = world.addNeedle(def, motion);
  const NeedleView v = world.needleView(id);
  ASSERT_EQ(v.shaft.size(), 12u);
  const double phi = 0.75 * kPi;
  const Vec3 tail = motion.X_WT.apply(Vec3(def.arc_radius, 0, 0));
  const Vec3 tip = motion.X_WT.apply(def.arc_radius * Vec3(std::cos(phi), std::sin(phi), 0));
  EXPECT_LT((v.p_WTail - tail).norm(), 1e-15);
  EXPECT_LT((v.p_WTip - tip).norm(), 1e-15);
  EXPECT_LT((v.shaft.front().p_WA - tail).norm(), 1e-15);
  EXPECT_LT((v.shaft.back().p_WB - tip).norm(), 1e-15);
  // Tip direction: the arc's tangent, counter-clockwise about T z.
  const Vec3 tangent = motion.X_WT.rotate(Vec3(-std::sin(phi), std::cos(phi), 0));
  EXPECT_LT((v.tip_direction_W - tangent).norm(), 1e-15);
  for (std::size_t i = 0; i < v.shaft.size(); ++i) {
    EXPECT_EQ(v.shaft[i].radius, def.wire_radius);
    // Chain vertices lie on the arc.
    EXPECT_NEAR((v.shaft[i].p_WA - motion.X_WT.p_WT).norm(), def.arc_radius, 1e-15);
    if (i > 0) {
      EXPECT_EQ(v.shaft[i].p_WA, v.shaft[i - 1].p_WB);
    }
  }
  EXPECT_TRUE(world.shapes(id).boxes.empty());
}

TEST_P(PosedTools, ScalpelShapesAndBladeView) {
  const ScalpelDef def;
  ToolWorld world;
  ToolMotionDef motion;
  motion.X_WT = X_WT();
  const ToolId id = world.addScalpel(def, motion);
  const ScalpelView v = world.scalpelView(id);
  EXPECT_LT((v.blade.X_WB.p_WT - motion.X_WT.apply(def.X_TBlade.p_WT)).norm(), 1e-15);
  EXPECT_EQ(v.blade.half_extents, def.blade_half_extents);
  EXPECT_EQ(v.handle.half_extents, def.handle_half_extents);
  EXPECT_LT((v.edge.end.p_WA - motion.X_WT.apply(def.p_TEdgeA)).norm(), 1e-15);
  EXPECT_LT((v.edge.end.p_WB - motion.X_WT.apply(def.p_TEdgeB)).norm(), 1e-15);
  EXPECT_LT((v.edge.p_WTip - motion.X_WT.apply(def.p_TTip)).norm(), 1e-15);
  EXPECT_LT((v.edge.normal_W - motion.X_WT.rotate(Vec3::UnitZ())).norm(), 1e-15);
  // Before any step, start and end coincide.
  EXPECT_EQ(v.edge.start.p_WA, v.edge.end.p_WA);
  const ToolShapes s = world.shapes(id);
  ASSERT_EQ(s.boxes.size(), 2u);
  EXPECT_TRUE(s.capsules.empty());
}

INSTANTIATE_TEST_SUITE_P(Poses, PosedTools, ::testing::Range(0, 4));

}  // namespace
}  // namespace sutura::tools
