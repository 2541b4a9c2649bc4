// Def structs: defaults are valid, each bad field is rejected by name and value.
#include <sutura/tools/tool_world.hpp>

#include "helpers.hpp"

#include <limits>

namespace sutura::tools {
namespace {

using testing::inputErrorMessage;
using testing::inputErrorWhere;

const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

TEST(ToolDefs, DefaultsAreValid) {
  EXPECT_NO_THROW(validate(ScalpelDef{}));
  EXPECT_NO_THROW(validate(NeedleDef{}));
  EXPECT_NO_THROW(validate(ToolWorldDef{}));
  EXPECT_NO_THROW(validate(CouplingDef{}));
}

TEST(ToolDefs, NeedleFieldsNamedWithValue) {
  auto bad = [](auto edit) {
    NeedleDef d;
    edit(d);
    return inputErrorWhere([&] { validate(d); });
  };
  EXPECT_EQ(bad([](NeedleDef& d) { d.arc_radius = -1e-3; }), "NeedleDef::arc_radius");
  EXPECT_EQ(bad([](NeedleDef& d) { d.arc_radius = kNaN; }), "NeedleDef::arc_radius");
  EXPECT_EQ(bad([](NeedleDef& d) { d.wire_radius = 0.0; }), "NeedleDef::wire_radius");
  EXPECT_EQ(bad([](NeedleDef& d) { d.wire_radius = -0.1e-3; }), "NeedleDef::wire_radius");
  EXPECT_EQ(bad([](NeedleDef& d) { d.wire_radius = 6e-3; }), "NeedleDef::wire_radius");
  EXPECT_EQ(bad([](NeedleDef& d) { d.arc_fraction = 0.0; }), "NeedleDef::arc_fraction");
  EXPECT_EQ(bad([](NeedleDef& d) { d.arc_fraction = 1.0; }), "NeedleDef::arc_fraction");
  EXPECT_EQ(bad([](NeedleDef& d) { d.arc_fraction = kInf; }), "NeedleDef::arc_fraction");
  EXPECT_EQ(bad([](NeedleDef& d) { d.segments = 0; }), "NeedleDef::segments");
  EXPECT_EQ(bad([](NeedleDef& d) { d.segments = -3; }), "NeedleDef::segments");
  EXPECT_EQ(bad([](NeedleDef& d) { d.mass = 0.0; }), "NeedleDef::mass");
  EXPECT_EQ(bad([](NeedleDef& d) { d.coupling.linear_stiffness = kNaN; }), "NeedleDef::coupling.linear_stiffness");
  EXPECT_EQ(bad([](NeedleDef& d) { d.coupling.angular_stiffness = 0.0; }), "NeedleDef::coupling.angular_stiffness");
  EXPECT_EQ(bad([](NeedleDef& d) { d.coupling.damping_ratio = -0.5; }), "NeedleDef::coupling.damping_ratio");

  // The message carries the value as given.
  NeedleDef d;
  d.wire_radius = -0.00015;
  EXPECT_NE(inputErrorMessage([&] { validate(d); }).find("-0.00015"), std::string::npos);
  d = NeedleDef{};
  d.segments = 0;
  EXPECT_NE(inputErrorMessage([&] { validate(d); }).find("got 0"), std::string::npos);
  d = NeedleDef{};
  d.arc_radius = kNaN;
  EXPECT_NE(inputErrorMessage([&] { validate(d); }).find("nan"), std::string::npos);
}

TEST(ToolDefs, ScalpelFieldsNamedWithValue) {
  auto bad = [](auto edit) {
    ScalpelDef d;
    edit(d);
    return inputErrorWhere([&] { validate(d); });
  };
  EXPECT_EQ(bad([](ScalpelDef& d) { d.blade_half_extents.z() = -0.2e-3; }), "ScalpelDef::blade_half_extents");
  EXPECT_EQ(bad([](ScalpelDef& d) { d.blade_half_extents.z() = 0.0; }), "ScalpelDef::blade_half_extents");
  EXPECT_EQ(bad([](ScalpelDef& d) { d.handle_half_extents.x() = kInf; }), "ScalpelDef::handle_half_extents");
  EXPECT_EQ(bad([](ScalpelDef& d) { d.X_TBlade.p_WT.x() = kNaN; }), "ScalpelDef::X_TBlade.p_WT");
  EXPECT_EQ(bad([](ScalpelDef& d) { d.X_THandle.R_WT.coeffs() << 0, 0, 0, 0; }), "ScalpelDef::X_THandle.R_WT");
  // Edge and tip must be on the blade.
  EXPECT_EQ(bad([](ScalpelDef& d) { d.p_TEdgeA.y() = -2.6e-3; }), "ScalpelDef::p_TEdgeA");
  EXPECT_EQ(bad([](ScalpelDef& d) { d.p_TEdgeB = Vec3(25e-3, 0, 0); }), "ScalpelDef::p_TEdgeB");
  EXPECT_EQ(bad([](ScalpelDef& d) { d.p_TTip = Vec3(kNaN, 0, 0); }), "ScalpelDef::p_TTip");
  EXPECT_EQ(bad([](ScalpelDef& d) { d.p_TEdgeB = d.p_TEdgeA; }), "ScalpelDef::p_TEdgeB");
  EXPECT_EQ(bad([](ScalpelDef& d) { d.mass = -0.02; }), "ScalpelDef::mass");
  EXPECT_EQ(bad([](ScalpelDef& d) { d.coupling.linear_stiffness = -1.0; }), "ScalpelDef::coupling.linear_stiffness");
  ScalpelDef d;
  d.mass = -0.02;
  EXPECT_NE(inputErrorMessage([&] { validate(d); }).find("-0.02"), std::string::npos);
}

TEST(ToolDefs, WorldAndMotionDefs) {
  auto bad = [](auto edit) {
    ToolWorldDef d;
    edit(d);
    return inputErrorWhere([&] { ToolWorld w(d); });
  };
  EXPECT_EQ(bad([](ToolWorldDef& d) { d.time_step = 0.0; }), "ToolWorldDef::time_step");
  EXPECT_EQ(bad([](ToolWorldDef& d) { d.time_step = kNaN; }), "ToolWorldDef::time_step");
  EXPECT_EQ(bad([](ToolWorldDef& d) { d.substeps = 0; }), "ToolWorldDef::substeps");
  EXPECT_EQ(bad([](ToolWorldDef& d) { d.gravity.z() = kInf; }), "ToolWorldDef::gravity");

  ToolWorld world;
  ToolMotionDef motion;
  motion.X_WT.p_WT.x() = kNaN;
  EXPECT_EQ(inputErrorWhere([&] { world.addNeedle(NeedleDef{}, motion); }), "ToolMotionDef::X_WT.p_WT");
  NeedleDef needle;
  needle.segments = 0;
  EXPECT_EQ(inputErrorWhere([&] { world.addNeedle(needle); }), "NeedleDef::segments");
  EXPECT_TRUE(world.tools().empty());  // nothing half-built is left behind
}

TEST(ToolDefs, GenerationalIds) {
  ToolWorld world;
  const ToolId a = world.addNeedle(NeedleDef{});
  world.removeTool(a);
  const ToolId b = world.addScalpel(ScalpelDef{});
  EXPECT_EQ(a.index, b.index);  // slot reused
  EXPECT_FALSE(world.contains(a));
  EXPECT_TRUE(world.contains(b));
  EXPECT_THROW(world.pose(a), std::out_of_range);
  EXPECT_EQ(world.kind(b), ToolKind::kScalpel);
  EXPECT_THROW(world.needleView(b), std::invalid_argument);
}

}  // namespace
}  // namespace sutura::tools
