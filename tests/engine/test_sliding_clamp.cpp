// Sliding clamps in a scene (a pin entry with "slide"; tissue/clamp.hpp): a vessel
// held only by a clamp on one end ring, loaded along the clamp's axis, comes to rest
// where the clamp's spring carries the whole load; the scene checker refuses the
// combinations the clamp does not support, naming the field.
#include <sutura/engine/world.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

namespace sutura {
namespace {

std::string sceneJson(const std::string& slide, const std::string& tissue_extra = "",
                      const std::string& integrator = R"({"kind": "implicit_euler", "substeps": 1})") {
  return R"({
    "tissue": {
      "mesh": {"vessel": {"radius": 0.0015, "length": 0.01, "rings": 11, "around": 8}},
      "integrator": )" + integrator + R"(,
      "pins": [{"kind": "box", "box_min": [-1, -1, -1], "box_max": [1, 1, 1e-6], "slide": )" + slide + R"(}])" +
         tissue_extra + R"(
    },
    "gravity": [0, 0, 0],
    "time_step": 0.001,
    "loads": [{"target": "random_vertices", "count": 10, "seed": 3, "direction": [0, 0, 1], "force": 0.05}]
  })";
}

// The load (50 mN along +z) reaches the clamp only through the wall; at rest the
// clamp's spring (50 N/m) carries all of it: travel F / k = 1 mm, the tissue's pull on
// the clamp F, the clamps' reaction on the tissue -F.
TEST(SlidingClampScene, ComesToRestWhereItsSpringCarriesTheLoad) {
  World world = World::fromSceneJson(sceneJson(R"({"axis": [0, 0, 1], "mass": 0.005, "damping": 1.0, "stiffness": 50.0})"));
  ASSERT_EQ(world.clamps().size(), 1u);
  EXPECT_EQ(world.clamps()[0].pin, 0);
  for (int k = 0; k < 1500; ++k) ASSERT_TRUE(world.step());
  const ClampReadout c = world.clamps()[0];
  EXPECT_NEAR(c.travel, 1e-3, 1e-5);
  EXPECT_NEAR(c.tissue_force, 0.05, 5e-4);
  EXPECT_NEAR(c.speed, 0.0, 1e-6);
  const ForceReadout f = world.forces();
  EXPECT_NEAR(f.clamp_reaction_W.z(), -0.05, 5e-4);
  EXPECT_NEAR(f.clamp_reaction_W.x(), 0.0, 1e-9);  // lateral: the load has none
  // The clamp's nodes moved with it, rigidly: every one by the travel along z.
  const Points3& x = *world.renderData().positions;
  int on_clamp = 0;
  for (int i = 0; i < x.cols(); ++i) on_clamp += std::abs(x(2, i) - c.travel) < 1e-12;
  EXPECT_GE(on_clamp, 8);
}

// With friction above the load the clamp does not move at all; below it, it slides to
// where spring and friction balance the load (k u = F - F_f).
TEST(SlidingClampScene, FrictionHoldsTheLoadOrSetsWhereItStops) {
  World held = World::fromSceneJson(sceneJson(R"({"mass": 0.005, "damping": 1.0, "stiffness": 50.0, "friction": 0.06})"));
  for (int k = 0; k < 500; ++k) ASSERT_TRUE(held.step());
  EXPECT_EQ(held.clamps()[0].travel, 0.0);
  World slides = World::fromSceneJson(sceneJson(R"({"mass": 0.005, "damping": 1.0, "stiffness": 50.0, "friction": 0.02})"));
  for (int k = 0; k < 1500; ++k) ASSERT_TRUE(slides.step());
  // It stops once |F - k u| <= F_f, approaching from below: u within [(F - F_f)/k, F/k].
  const double u = slides.clamps()[0].travel;
  EXPECT_GT(u, (0.05 - 0.02) / 50.0 - 1e-6);
  EXPECT_LT(u, 0.05 / 50.0);
}

// The same on the hybrid body: the clamp carries the ring's pinned vertices and
// the centerline's clamped end, and at rest its spring carries the whole load
// (the pull is what the coupled system exerts on the clamped nodes).
TEST(SlidingClampScene, HybridComesToRestWhereItsSpringCarriesTheLoad) {
  const std::string hybrid = R"(, "model": "hybrid",
      "centerline": {"stretch_stiffness": 2000, "bending_stiffness": 5000, "radial_stiffness": 0.05})";
  World world = World::fromSceneJson(
      sceneJson(R"({"axis": [0, 0, 1], "mass": 0.005, "damping": 1.0, "stiffness": 50.0})", hybrid));
  for (int k = 0; k < 1500; ++k) ASSERT_TRUE(world.step()) << "step " << k;
  const ClampReadout c = world.clamps()[0];
  std::printf("hybrid sliding clamp: travel %.6f mm, tissue pull %.6f N, speed %.2e m/s\n", c.travel * 1e3, c.tissue_force, c.speed);
  EXPECT_NEAR(c.travel, 1e-3, 1e-5);
  EXPECT_NEAR(c.tissue_force, 0.05, 5e-4);
  EXPECT_NEAR(c.speed, 0.0, 1e-6);
  const Points3& x = *world.renderData().positions;
  int on_clamp = 0;
  for (int i = 0; i < x.cols(); ++i) on_clamp += std::abs(x(2, i) - c.travel) < 1e-12;
  EXPECT_GE(on_clamp, 8);  // the clamped ring moved with it, rigidly
}

// Sliding under a steady load, the clamp reaches the speed its damping sets,
// v = (F - F_f) / c, and reads the tissue's pull as the load: a rigidly
// translating vessel's springs carry no damping force. The hybrid the same as
// the surface model (its pull was once read with the clamped nodes at rest,
// which turned the damping of the springs at the clamp into a drag along the slide).
TEST(SlidingClampScene, SlidesAtTheSpeedItsDampingSetsOnBothModels) {
  const std::string clamp = R"({"axis": [0, 0, 1], "mass": 0.005, "damping": 5.0, "friction": 0.02})";
  const std::string hybrid = R"(, "model": "hybrid",
      "centerline": {"stretch_stiffness": 2000, "bending_stiffness": 5000, "radial_stiffness": 0.05})";
  for (const std::string& extra : {std::string(), hybrid}) {
    World world = World::fromSceneJson(sceneJson(clamp, extra));
    for (int k = 0; k < 400; ++k) ASSERT_TRUE(world.step()) << "step " << k;
    const ClampReadout c = world.clamps()[0];
    const double v = (0.05 - 0.02) / 5.0;
    EXPECT_NEAR(c.speed, v, 0.01 * v) << (extra.empty() ? "surface" : "hybrid");
    EXPECT_NEAR(c.tissue_force, 0.05, 5e-4) << (extra.empty() ? "surface" : "hybrid");
  }
}

TEST(SlidingClampScene, BadInputNamesTheField) {
  auto where = [](const std::string& json) {
    try {
      World world = World::fromSceneJson(json);
    } catch (const InputError& e) {
      return e.where();
    }
    return std::string("accepted");
  };
  EXPECT_EQ(where(sceneJson(R"({"mass": 0.005})")), "accepted");
  EXPECT_EQ(where(sceneJson(R"({"mass": -1})")), "/tissue/pins/0/slide/mass");
  EXPECT_EQ(where(sceneJson(R"({"axis": [0, 0, 0]})")), "/tissue/pins/0/slide/axis");
  EXPECT_EQ(where(sceneJson(R"({"friction": -0.1})")), "/tissue/pins/0/slide/friction");
  EXPECT_EQ(where(sceneJson(R"({"dampin": 1})")), "/tissue/pins/0/slide/dampin");
  EXPECT_EQ(where(R"({"tissue": {"pins": [{"kind": "ends", "stiffness": 10, "slide": {}}]}})"), "/tissue/pins/0/slide");
  EXPECT_EQ(where(sceneJson(R"(3)")), "/tissue/pins/0/slide");
  EXPECT_EQ(where(sceneJson(R"({})", R"(, "model": "lr")")), "/tissue/pins/0/slide");
  EXPECT_EQ(where(sceneJson(R"({})", "", R"({"kind": "implicit_euler", "substeps": 2})")), "/tissue/pins/0/slide");
  EXPECT_EQ(where(sceneJson(R"({})", "", R"({"kind": "symplectic_euler", "substeps": 1})")), "/tissue/pins/0/slide");
  // A second clamp on the same vertices.
  const std::string twice = R"({
    "tissue": {
      "mesh": {"vessel": {"radius": 0.0015, "length": 0.01, "rings": 11, "around": 8}},
      "pins": [{"kind": "box", "box_min": [-1, -1, -1], "box_max": [1, 1, 1e-6], "slide": {}},
               {"kind": "box", "box_min": [-1, -1, -1], "box_max": [1, 1, 2e-3], "slide": {}}]
    }
  })";
  EXPECT_EQ(where(twice), "/tissue/pins/1");
}

}  // namespace
}  // namespace sutura
