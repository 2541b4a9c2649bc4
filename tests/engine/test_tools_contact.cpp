// Tools touching the tissue through the public World API.
#include <sutura/engine/runner.hpp>
#include <sutura/engine/world.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>

namespace sutura {
namespace {

const std::string kSource = SUTURA_SOURCE_DIR;

// The needle of assets/scenes/probe.json: arc rotated 45 deg about z so that its
// tip is the lowest point, tip sphere just touching the top of the wall at
// mid-span at t = 0 and `press` metres lower from `ramp` seconds on.
std::string probeScene(double press, double ramp, const std::string& model = "surface",
                       const std::string& extra = "") {
  const double y0 = 3.2e-3, y1 = y0 - press;
  return R"({"tissue": {"mesh": {"asset": ")" + kSource + R"(/assets/vessel.obj"}, "model": ")" + model +
         R"(", "pins": [{"kind": "ends"}]},
    "tools": [{"kind": "needle", "mode": "kinematic", "keyframes": [
      {"time": 0.0, "position": [5.0e-3, )" + std::to_string(y0) + R"(, 30.0e-3], "orientation": [0.9238795325112867, 0, 0, 0.3826834323650898]},
      {"time": )" + std::to_string(ramp) + R"(, "position": [5.0e-3, )" + std::to_string(y1) + R"(, 30.0e-3], "orientation": [0.9238795325112867, 0, 0, 0.3826834323650898]}]}])" +
         extra + "}";
}

TEST(ToolsContact, SceneWithoutToolsHasNoToolStages) {
  World world = World::fromSceneJson(R"({"tissue": {"pins": [{"kind": "ends"}]}})");
  ASSERT_TRUE(world.step());
  for (const Profile::Stage& s : world.lastProfile().stages) {
    EXPECT_STRNE(s.name, "tools");
    EXPECT_STRNE(s.name, "collision");
    EXPECT_STRNE(s.name, "contact");
  }
  EXPECT_EQ(world.forces().tool_force_W.norm(), 0.0);
}

TEST(ToolsContact, StagesAndActionReaction) {
  World world = World::fromSceneJson(probeScene(0.15e-3, 0.05));
  Vec3 previous_tool_force = Vec3::Zero();
  int touching_steps = 0;
  for (int k = 0; k < 80; ++k) {
    ASSERT_TRUE(world.step());
    const ForceReadout f = world.forces();
    // The tool's force is the resultant of the tissue's reaction.
    const double scale = std::max(1e-12, f.contact_force_W.norm());
    EXPECT_LE((f.tool_force_W + f.contact_force_W).norm(), 1e-14 * scale);
    // The ToolWorld was loaded with the last step's reaction: the kinematic
    // tool's device force is exactly that.
    EXPECT_LE((f.tool_device_force_W - previous_tool_force).norm(), 1e-14 * std::max(1e-12, previous_tool_force.norm()));
    // Contact forces are not scripted loads.
    EXPECT_EQ(f.external_load_W.norm(), 0.0);
    previous_tool_force = f.tool_force_W;
    if (f.contacts > 0) ++touching_steps;
  }
  EXPECT_GT(touching_steps, 40);
  // Pressed down on the top of the wall: the tissue pushes the tool up.
  EXPECT_GT(previous_tool_force.y(), 0.0);
  std::vector<std::string> names;
  for (const Profile::Stage& s : world.lastProfile().stages) names.push_back(s.name);
  const std::vector<std::string> expected = {"loads", "tools", "collision", "contact", "solve"};
  EXPECT_EQ(names, expected);
}

TEST(ToolsContact, PressedProbeSettlesOnTheClampReaction) {
  World world = World::fromSceneJson(probeScene(0.15e-3, 0.05));
  for (int k = 0; k < 600; ++k) ASSERT_TRUE(world.step());
  const ForceReadout f = world.forces();
  const double error = (f.tool_force_W - f.clamp_reaction_W).norm() / f.tool_force_W.norm();
  std::printf("probe 0.15 mm: tool force (%.6g, %.6g, %.6g) N, clamp reaction (%.6g, %.6g, %.6g) N, error %.3g%%, "
              "indentation %.4g m, kinetic energy %.3g J\n",
              f.tool_force_W.x(), f.tool_force_W.y(), f.tool_force_W.z(), f.clamp_reaction_W.x(), f.clamp_reaction_W.y(),
              f.clamp_reaction_W.z(), 100 * error, world.maxDisplacement(), world.kineticEnergy());
  EXPECT_GT(f.tool_force_W.y(), 1e-4);
  EXPECT_LT(error, 0.01);
}

// A kinematic scalpel with its cutting edge across the vessel (tool x along
// world x, edge on the blade's -y face), lowered from just above the top of
// the wall at mid-span to `press` below it over `ramp` seconds.
std::string bladeScene(double press, double ramp, const std::string& extra) {
  const double y0 = 2.5e-3 + 3.0e-3 + 0.05e-3, y1 = y0 - 0.05e-3 - press;
  return R"({"tissue": {"mesh": {"asset": ")" + kSource + R"(/assets/vessel.obj"}, "pins": [{"kind": "ends"}]},
    "tools": [{"kind": "scalpel", "mode": "kinematic", "keyframes": [
      {"time": 0.0, "position": [-12.0e-3, )" + std::to_string(y0) + R"(, 30.0e-3], "orientation": [1, 0, 0, 0]},
      {"time": )" + std::to_string(ramp) + R"(, "position": [-12.0e-3, )" + std::to_string(y1) + R"(, 30.0e-3], "orientation": [1, 0, 0, 0]}]}])" +
         extra + "}";
}

// Implicit contact: the penalty's stiffness is in the solve, so a contact 100x
// stiffer than the lagged default (over the wall's ~20 N/m local stiffness,
// where the lagged fixed point diverges) settles without chatter, on the clamp
// reaction, with the edge sunk only force / stiffness into the wall.
TEST(ToolsContact, ImplicitStiffContactSettlesWithoutChatter) {
  const double stiffness = 3000.0, press = 0.5e-3;
  World world = World::fromSceneJson(
      bladeScene(press, 0.05, R"(, "contact": {"mode": "implicit", "stiffness": )" + std::to_string(stiffness) + "}"));
  std::vector<double> fy;
  for (int k = 0; k < 250; ++k) {
    ASSERT_TRUE(world.step());
    const ForceReadout f = world.forces();
    const double scale = std::max(1e-12, f.contact_force_W.norm());
    EXPECT_LE((f.tool_force_W + f.contact_force_W).norm(), 1e-14 * scale);
    fy.push_back(f.tool_force_W.y());
  }
  const ForceReadout f = world.forces();
  const double error = (f.tool_force_W - f.clamp_reaction_W).norm() / f.tool_force_W.norm();
  // Chatter is a period-2 flip of the force increment; the wall's own ringing
  // (first mode ~15 ms) reverses it only every several steps.
  int reversals = 0, back_to_back = 0;
  bool last_reversed = false;
  for (std::size_t k = 60; k + 1 < fy.size(); ++k) {
    // Increments under 1e-9 of the force are round-off, not motion.
    const double floor = 1e-9 * std::abs(fy[k]);
    const bool reversed = std::abs(fy[k + 1] - fy[k]) > floor && std::abs(fy[k] - fy[k - 1]) > floor &&
                          (fy[k + 1] - fy[k]) * (fy[k] - fy[k - 1]) < 0;
    reversals += reversed;
    back_to_back += reversed && last_reversed;
    last_reversed = reversed;
  }
  double spread = 0.0;
  for (std::size_t k = fy.size() - 50; k < fy.size(); ++k) spread = std::max(spread, std::abs(fy[k] - fy.back()));
  const double depth = f.tool_force_W.norm() / stiffness;
  std::printf("implicit contact k %.0f N/m, edge pressed %.2g m: tool force %.6g N, clamp error %.3g%%, depth <= %.3g m, "
              "indentation %.4g m, increment reversals after the ramp %d (back to back %d), last 50 steps within %.3g N\n",
              stiffness, press, f.tool_force_W.y(), 100 * error, depth, world.maxDisplacement(), reversals, back_to_back,
              spread);
  EXPECT_GT(f.tool_force_W.y(), 1e-3);
  EXPECT_LT(error, 0.01);
  EXPECT_LT(depth, 0.05 * press);  // the edge barely sinks: the wall moved instead
  EXPECT_GT(world.maxDisplacement(), 0.9 * press);
  EXPECT_EQ(back_to_back, 0);
  EXPECT_LT(spread, 1e-4 * f.tool_force_W.norm());
  EXPECT_LT(world.kineticEnergy(), 1e-12);
}

// The same stiff blade press on the LR and hybrid bodies: the contact springs'
// nodes count as loads, so the region forms around them and the springs are in
// the coupled solve. No clamp check: outside the region the wall is not
// simulated (LR: held at rest; hybrid: rebuilt from the centerline), so the
// full surface's spring forces at the pins are not the body's reaction.
TEST(ToolsContact, ImplicitStiffContactOnLocalizedBodies) {
  const double stiffness = 3000.0, press = 0.5e-3;
  const std::string hybrid_line = R"(, "centerline": {"node_count": 57, "stretch_stiffness": 11540.0,
      "bending_stiffness": 30830.0, "radial_stiffness": 0.04411})";
  for (const std::string model : {"lr", "hybrid"}) {
    std::string json = bladeScene(press, 0.05, R"(, "contact": {"mode": "implicit", "stiffness": )" +
                                                   std::to_string(stiffness) + "}");
    const std::string pins = R"("pins": [{"kind": "ends"}])";
    json.replace(json.find(pins), pins.size(),
                 pins + R"(, "model": ")" + model + R"(", "integrator": {"kind": "implicit_euler"})" +
                     (model == "hybrid" ? hybrid_line : std::string()));
    World world = World::fromSceneJson(json);
    std::vector<double> fy;
    for (int k = 0; k < 250; ++k) {
      ASSERT_TRUE(world.step()) << model << " step " << k;
      const ForceReadout f = world.forces();
      EXPECT_LE((f.tool_force_W + f.contact_force_W).norm(), 1e-14 * std::max(1e-12, f.contact_force_W.norm()));
      fy.push_back(f.tool_force_W.y());
    }
    int back_to_back = 0;
    bool last_reversed = false;
    for (std::size_t k = 60; k + 1 < fy.size(); ++k) {
      const double floor = 1e-9 * std::abs(fy[k]);
      const bool reversed = std::abs(fy[k + 1] - fy[k]) > floor && std::abs(fy[k] - fy[k - 1]) > floor &&
                            (fy[k + 1] - fy[k]) * (fy[k] - fy[k - 1]) < 0;
      back_to_back += reversed && last_reversed;
      last_reversed = reversed;
    }
    double spread = 0.0;
    for (std::size_t k = fy.size() - 50; k < fy.size(); ++k) spread = std::max(spread, std::abs(fy[k] - fy.back()));
    const double depth = fy.back() / stiffness;
    std::printf("%s, implicit contact k %.0f N/m, edge pressed %.2g m: tool force %.6g N, depth <= %.3g m, "
                "indentation %.4g m, back-to-back reversals %d, last 50 steps within %.3g N\n",
                model.c_str(), stiffness, press, fy.back(), depth, world.maxDisplacement(), back_to_back, spread);
    EXPECT_GT(fy.back(), 1e-3);
    EXPECT_LT(depth, 0.05 * press);
    EXPECT_GT(world.maxDisplacement(), 0.9 * press);
    EXPECT_EQ(back_to_back, 0);
    EXPECT_LT(spread, 1e-3 * fy.back());
  }
}

TEST(ToolsContact, ImplicitContactNeedsAnImplicitIntegrator) {
  for (const std::string model : {"surface", "lr", "hybrid"}) {
    try {
      parseScene(R"({"tissue": {"model": ")" + model + R"(", "integrator": {"kind": "symplectic_euler"}},
                     "contact": {"mode": "implicit"}})");
      FAIL() << model << ": implicit contact with an explicit integrator accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.where(), "/contact/mode");
    }
  }
  try {
    World::fromSceneJson(probeScene(0.1e-3, 0.05, "surface", R"(, "contact": {"mode": "sideways"})"));
    FAIL() << "unknown mode accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "/contact/mode");
  }
}

TEST(ToolsContact, LocalizedSceneFollowsTheContact) {
  World world = World::fromSceneJson(probeScene(0.15e-3, 0.05, "lr"));
  for (int k = 0; k < 100; ++k) ASSERT_TRUE(world.step());
  const ForceReadout f = world.forces();
  EXPECT_GT(f.contacts, 0);
  EXPECT_GT(world.maxDisplacement(), 1e-6);  // the region formed around the contacted vertices
  EXPECT_LE((f.tool_force_W + f.contact_force_W).norm(), 1e-14 * f.contact_force_W.norm());
}

TEST(ToolsContact, SceneErrorsNameTheField) {
  auto whereOf = [](const std::string& json) {
    try {
      parseScene(json);
    } catch (const InputError& e) {
      return std::string(e.where());
    }
    return std::string("<no error>");
  };
  const std::string head = R"({"tissue": {}, "tools": [)";
  EXPECT_EQ(whereOf(head + R"({"kind": "knife", "keyframes": []}]})"), "/tools/0/kind");
  EXPECT_EQ(whereOf(head + R"({"kind": "needle", "keyframes": []}]})"), "/tools/0/keyframes");
  EXPECT_EQ(whereOf(head + R"({"kind": "needle", "keyframes": [{"time": 0, "position": [0,0,0]}, {"time": 0, "position": [0,0,0]}]}]})"),
            "/tools/0/keyframes/1/time");
  EXPECT_EQ(whereOf(head + R"({"kind": "scalpel", "keyframes": [{"time": 0, "position": [0,0,0], "orientation": [2,0,0,0]}]}]})"),
            "/tools/0/keyframes/0/orientation");
  EXPECT_EQ(whereOf(head + R"({"kind": "scalpel", "arc_radius": 1, "keyframes": [{"time": 0, "position": [0,0,0]}]}]})"),
            "/tools/0/arc_radius");
  EXPECT_EQ(whereOf(head + R"({"kind": "needle", "wire_radius": -1, "keyframes": [{"time": 0, "position": [0,0,0]}]}]})"),
            "/tools/0/wire_radius");
  EXPECT_EQ(whereOf(head + R"({"kind": "needle", "mode": "static", "keyframes": [{"time": 0, "position": [0,0,0]}]}]})"),
            "/tools/0/mode");
  EXPECT_EQ(whereOf(R"({"tissue": {}, "contact": {"stiffness": 0}})"), "/contact/stiffness");
  EXPECT_EQ(whereOf(R"({"tissue": {}, "contact": {"stifness": 1}})"), "/contact/stifness");
  const SceneDef ok = parseScene(head + R"({"kind": "needle", "mode": "dynamic", "segments": 6,
      "keyframes": [{"time": 0, "position": [0,0,0]}, {"time": 1, "position": [0,1e-3,0], "orientation": [0,0,0,1]}]}],
      "contact": {"stiffness": 5, "damping": 0.01}})");
  ASSERT_EQ(ok.tools.size(), 1u);
  EXPECT_EQ(ok.tools[0].kind, tools::ToolKind::kNeedle);
  EXPECT_EQ(ok.tools[0].mode, tools::ToolMode::kDynamic);
  EXPECT_EQ(ok.tools[0].needle.segments, 6);
  EXPECT_EQ(ok.tools[0].keyframes[1].X_WT.R_WT.z(), 1.0);
  EXPECT_EQ(ok.contact.stiffness, 5.0);
  EXPECT_EQ(ok.contact.damping, 0.01);
  // A tools scene steps by its own frame only.
  World world = World::fromSceneJson(probeScene(0.15e-3, 0.05));
  EXPECT_THROW(world.step(0.5e-3), InputError);
}

void runAsset(const std::string& name) {
  const SceneDef scene = loadSceneFile(kSource + "/assets/scenes/" + name + ".json");
  RunOptions options;
  options.out_dir = std::string(SUTURA_BINARY_DIR) + "/test_out/" + name;
  const RunSummary s = runScene(scene, options);
  EXPECT_FALSE(s.halted) << name;
  EXPECT_EQ(s.steps, std::llround(scene.duration / scene.time_step)) << name;
  for (const Event& e : s.events) EXPECT_NE(e.kind, EventKind::kInstability) << name << ": " << e.detail;
  std::ifstream trace(s.trace_path);
  std::string header, line, last;
  std::getline(trace, header);
  EXPECT_NE(header.find(",tool_force_x_N,tool_force_y_N,tool_force_z_N,tool_torque_x_Nm"), std::string::npos);
  while (std::getline(trace, line)) last = line;
  // Columns 7..9: tool force at the last step; the wall pushes the tool up, held.
  std::vector<double> cols;
  std::size_t at = 0;
  while (at != std::string::npos) {
    const std::size_t next = last.find(',', at);
    cols.push_back(std::stod(last.substr(at, next == std::string::npos ? next : next - at)));
    at = next == std::string::npos ? next : next + 1;
  }
  ASSERT_GE(cols.size(), 13u);
  std::printf("%s: final tool force (%.5g, %.5g, %.5g) N, max displacement %.4g m, kinetic energy %.3g J\n",
              name.c_str(), cols[6], cols[7], cols[8], cols[3], cols[4]);
  EXPECT_GT(cols[7], 0.0) << name;
  EXPECT_LT(cols[4], 1e-9) << name;  // held still at the end: no chatter
}

TEST(ToolsContact, PressAndProbeScenesRunStable) {
  runAsset("press");
  runAsset("probe");
}

}  // namespace
}  // namespace sutura
