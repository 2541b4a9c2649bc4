#include <sutura/engine/world.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

namespace sutura {
namespace {

// A small, fast scene written inline: fast implicit so each test step is cheap.
std::string smallScene(const std::string& loads, const std::string& integrator = R"({"kind": "fast_implicit"})") {
  return R"({
    "name": "small",
    "tissue": {
      "mesh": { "vessel": { "radius": 0.003, "length": 0.03, "rings": 15, "around": 12 } },
      "integrator": )" + integrator + R"(,
      "pins": [ { "kind": "ends" } ]
    },
    "time_step": 0.001,
    "loads": )" + loads + "}";
}

TEST(World, BuildsOnlyTheDeclaredTissueAndStepsTime) {
  World world = World::fromSceneJson(smallScene("[]"));
  EXPECT_EQ(world.vertexCount(), 15 * 12 + 2);
  for (int k = 0; k < 5; ++k) ASSERT_TRUE(world.step());
  EXPECT_NEAR(world.time(), 0.005, 1e-15);
  EXPECT_EQ(world.stepCount(), 5);
  // Unloaded: nothing moves and no event fires.
  EXPECT_EQ(world.maxDisplacement(), 0.0);
  EXPECT_TRUE(world.takeEvents().empty());
  const Profile& p = world.lastProfile();
  ASSERT_GE(p.stages.size(), 2u);
  double sum = 0.0;
  for (const Profile::Stage& s : p.stages) sum += s.microseconds;
  EXPECT_LE(sum, p.total_us * 1.0001 + 1.0);
}

TEST(World, StepLoadIsBalancedByTheClampsAtEquilibrium) {
  World world = World::fromSceneJson(
      smallScene(R"([{"target": "random_vertices", "count": 4, "seed": 1, "direction": [0, -1, 0], "force": 0.004}])",
                 R"({"kind": "implicit_euler"})"));
  for (int k = 0; k < 300; ++k) ASSERT_TRUE(world.step());
  const ForceReadout f = world.forces();
  EXPECT_NEAR(f.external_load_W.y(), -0.004, 1e-15);
  // Settled: the clamps push back with the whole load (Newton's third law through the wall).
  EXPECT_NEAR(f.clamp_reaction_W.y(), 0.004, 1e-6);
  EXPECT_NEAR(f.clamp_reaction_W.x(), 0.0, 1e-6);
  EXPECT_LT(world.kineticEnergy(), 1e-12);
  EXPECT_GT(world.elasticEnergy(), 0.0);
}

TEST(World, RampLoadRisesLinearly) {
  World world = World::fromSceneJson(
      smallScene(R"([{"target": "vertex_normal", "vertex": 90, "force": 0.01, "profile": "ramp", "ramp_time": 0.01}])"));
  ASSERT_TRUE(world.step());
  EXPECT_NEAR(world.forces().external_load_W.norm(), 0.001, 1e-12);  // evaluated at t = 1 ms
  for (int k = 0; k < 20; ++k) ASSERT_TRUE(world.step());
  EXPECT_NEAR(world.forces().external_load_W.norm(), 0.01, 1e-12);
}

TEST(World, UserLoadsAddToScriptedLoads) {
  World world = World::fromSceneJson(smallScene("[]"));
  world.setUserLoad(90, Vec3(0, 0, 1e-3));
  ASSERT_TRUE(world.step());
  EXPECT_NEAR(world.forces().external_load_W.z(), 1e-3, 1e-15);
  EXPECT_GT(world.maxDisplacement(), 0.0);
  world.clearUserLoads();
  ASSERT_TRUE(world.step());
  EXPECT_EQ(world.forces().external_load_W.norm(), 0.0);
  EXPECT_THROW(world.setUserLoad(-1, Vec3::Zero()), InputError);
  EXPECT_THROW(world.setUserLoad(0, Vec3(NAN, 0, 0)), InputError);
}

TEST(World, RenderDataIsConsistent) {
  World world = World::fromSceneJson(smallScene("[]"));
  const RenderData r = world.renderData();
  ASSERT_NE(r.positions, nullptr);
  ASSERT_NE(r.triangles, nullptr);
  EXPECT_EQ(r.positions->cols(), world.vertexCount());
  EXPECT_EQ(r.normals.cols(), world.vertexCount());
  EXPECT_EQ(r.triangles->size(), 2u * 12 * 14 + 2 * 12);
  EXPECT_GE(r.topology_version, 1u);
  for (Eigen::Index i = 0; i < r.normals.cols(); ++i) EXPECT_NEAR(r.normals.col(i).norm(), 1.0, 1e-12);
}

TEST(World, ExplicitStepOverTheLimitIsReportedNotNaN) {
  // Symplectic Euler at 1 ms on this wall is ~40x over its stability limit.
  World world = World::fromSceneJson(smallScene(R"([{"target": "vertex_normal", "vertex": 90, "force": 0.001}])",
                                                R"({"kind": "symplectic_euler"})"));
  bool ok = true;
  for (int k = 0; k < 100 && ok; ++k) ok = world.step();
  EXPECT_FALSE(ok);
  EXPECT_TRUE(world.halted());
  const auto events = world.takeEvents();
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, EventKind::kInstability);
  EXPECT_TRUE(std::isfinite(world.kineticEnergy()));
  EXPECT_TRUE(world.renderData().positions->allFinite());
  EXPECT_FALSE(world.step());  // halted worlds do not advance
}

// A period-2 cycle is reported, not left silent: 20 mN outward on this small
// vessel under fast implicit at one substep (its rest matrix lags the dented
// wall's tangent) alternates step to step and stays 7% short of the static
// state; one kPeriodTwo event says so. Two substeps or implicit Euler settle,
// with no event.
TEST(World, PeriodTwoCycleIsReportedOnce) {
  const std::string load = R"([{"target": "vertex_normal", "vertex": 90, "force": 0.02}])";
  auto run = [&](const std::string& integrator, double* displacement) {
    World world = World::fromSceneJson(smallScene(load, integrator));
    std::vector<Event> cycles;
    for (int k = 0; k < 400; ++k) {
      EXPECT_TRUE(world.step()) << integrator << " step " << k;
      for (Event& e : world.takeEvents())
        if (e.kind == EventKind::kPeriodTwo) cycles.push_back(std::move(e));
    }
    *displacement = world.maxDisplacement();
    return cycles;
  };
  double cycling = 0.0, settled = 0.0, implicit = 0.0;
  const std::vector<Event> one = run(R"({"kind": "fast_implicit"})", &cycling);
  ASSERT_EQ(one.size(), 1u);
  EXPECT_LT(one[0].time, 0.1);
  EXPECT_NE(one[0].detail.find("fast_implicit"), std::string::npos) << one[0].detail;
  EXPECT_STREQ(toString(EventKind::kPeriodTwo), "period_two");
  EXPECT_TRUE(run(R"({"kind": "fast_implicit", "substeps": 2})", &settled).empty());
  EXPECT_TRUE(run(R"({"kind": "implicit_euler"})", &implicit).empty());
  std::printf("max displacement: fast implicit x1 %.4f mm (cycling), x2 %.4f mm, implicit Euler %.4f mm\n", cycling * 1e3,
              settled * 1e3, implicit * 1e3);
  EXPECT_NEAR(settled, implicit, 0.01 * implicit);
  EXPECT_LT(cycling, 0.97 * implicit);  // the cycle is not the answer
}

TEST(World, BadInputNamesTheField) {
  auto whereOf = [](const std::string& json) {
    try {
      World::fromSceneJson(json);
    } catch (const InputError& e) {
      return e.where();
    }
    return std::string("(no error)");
  };
  EXPECT_EQ(whereOf(smallScene(R"([{"target": "vertex_normal", "vertex": 100000, "force": 0.01}])")), "/loads/0/vertex");
  EXPECT_EQ(whereOf(smallScene(R"([{"target": "vertex_normal", "vertex": 0, "force": 0.01}])")), "/loads/0/vertex");  // pinned
  EXPECT_EQ(whereOf(smallScene(R"([{"target": "random_vertices", "count": 100000, "force": 0.01}])")), "/loads/0/count");
  EXPECT_EQ(whereOf(R"({"tissue": {"mesh": {"asset": "/nonexistent.obj"}}})"), "/nonexistent.obj");
  EXPECT_EQ(whereOf(R"({"tissue": {"pins": [{"kind": "vertices", "vertices": [5, 99999]}]}})"), "/tissue/pins/0/vertices/1");
  World world = World::fromSceneJson(smallScene("[]"));
  EXPECT_THROW(world.step(-1.0), InputError);
  EXPECT_THROW(world.step(std::numeric_limits<double>::infinity()), InputError);
}

TEST(World, BrokenMeshAssetsNameTheElement) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / "sutura_world_meshes";
  fs::create_directories(dir);
  // A tetrahedron missing one face (open), and one with a collapsed face.
  std::ofstream(dir / "open.obj") << "v 0 0 0\nv 0.001 0 0\nv 0 0.001 0\nv 0 0 0.001\nf 1 3 2\nf 1 2 4\nf 2 3 4\n";
  std::ofstream(dir / "degenerate.obj") << "v 0 0 0\nv 0.001 0 0\nv 0.002 0 0\nv 0 0 0.001\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n";
  auto message = [&](const std::string& file) {
    try {
      World::fromSceneJson(R"({"tissue": {"mesh": {"asset": ")" + (dir / file).string() + R"("}}})");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_NE(message("open.obj").find("boundary edge"), std::string::npos) << message("open.obj");
  EXPECT_NE(message("degenerate.obj").find("triangle 0"), std::string::npos) << message("degenerate.obj");
  // Declared open, the same mesh loads (and a broken one still names its element).
  auto openMessage = [&](const std::string& file) {
    try {
      World::fromSceneJson(R"({"tissue": {"mesh": {"asset": ")" + (dir / file).string() + R"(", "open": true}}})");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_EQ(openMessage("open.obj"), "(no error)");
  EXPECT_NE(openMessage("degenerate.obj").find("triangle 0"), std::string::npos) << openMessage("degenerate.obj");
  fs::remove_all(dir);
}

TEST(World, HybridAndLRScenesBuildAndStep) {
  for (const char* model : {"lr", "hybrid"}) {
    World world = World::fromSceneJson(std::string(R"({
      "tissue": {
        "model": ")") + model + R"(",
        "pins": [ { "kind": "ends" } ],
        "centerline": { "stretch_stiffness": 1.154e4, "bending_stiffness": 3.083e4, "radial_stiffness": 0.044 }
      },
      "loads": [ { "target": "vertex_normal", "vertex": 570, "force": 0.005 } ]
    })");
    for (int k = 0; k < 10; ++k) ASSERT_TRUE(world.step()) << model;
    EXPECT_GT(world.maxDisplacement(), 1e-6) << model;
    bool rebuilt = false;
    for (const Event& e : world.takeEvents()) rebuilt |= e.kind == EventKind::kRegionRebuilt;
    EXPECT_TRUE(rebuilt) << model;
  }
}

}  // namespace
}  // namespace sutura
