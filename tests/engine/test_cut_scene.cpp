// Cutting through the public World API: the force phases of Fig 2 / Fig 7 on a
// short vessel (20 mm, 382 vertices) so each run takes a few seconds.
#include <sutura/engine/world.hpp>
#include <sutura/tissue/mesh.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <random>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace sutura {
namespace {

struct CutParams {
  double K = 0.05;             // N
  double F = 0.01;             // N
  double youngs = 1.0e6;       // Pa
  double y_end = -6.4e-3;      // tool origin at the end of the descent (edge 2.5 mm lower)
  double t_end = 0.4;          // s, end of the descent from y = 5.6 mm
  double duration = 0.5;       // s
};

std::string cutScene(const CutParams& p) {
  char buf[2048];
  std::snprintf(buf, sizeof buf, R"({
    "tissue": {"mesh": {"vessel": {"radius": 3.0e-3, "length": 20.0e-3, "rings": 19, "around": 20}},
               "material": {"youngs_modulus": %.17g},
               "integrator": {"kind": "implicit_euler", "newton_tolerance": 1e-6},
               "pins": [{"kind": "ends"}]},
    "duration": %.17g,
    "tools": [{"kind": "scalpel", "mode": "kinematic", "keyframes": [
      {"time": 0.0, "position": [-12.0e-3, 5.6e-3, 10.25e-3], "orientation": [1, 0, 0, 0]},
      {"time": %.17g, "position": [-12.0e-3, %.17g, 10.25e-3], "orientation": [1, 0, 0, 0]}]}],
    "contact": {"mode": "implicit", "stiffness": 3000.0},
    "cutting": {"fracture_threshold": %.17g, "friction": %.17g}})",
                p.youngs, p.duration, p.t_end, p.y_end, p.K, p.F);
  return buf;
}

struct Sample {
  double time = 0.0;
  Vec3 tool = Vec3::Zero(), friction = Vec3::Zero(), contact_on_tissue = Vec3::Zero();
  double tension = 0.0;
  CutReadout cut;
  int vertices = 0;
  double mass = 0.0;
  double energy = 0.0;  // elastic + kinetic, J
};

struct CutRun {
  std::vector<Sample> samples;
  std::vector<Event> events;
  int fractureStep() const {
    for (std::size_t k = 0; k < samples.size(); ++k)
      if (samples[k].cut.fractures > 0) return static_cast<int>(k);
    return -1;
  }
  int count(EventKind kind) const {
    return static_cast<int>(std::count_if(events.begin(), events.end(), [&](const Event& e) { return e.kind == kind; }));
  }
};

// Steps the scene, checking after every step the invariants every cut must keep.
CutRun runCut(World& world, double duration) {
  CutRun run;
  const double mass0 = world.totalMass();
  const int triangles0 = static_cast<int>(world.renderData().triangles->size());
  const int steps = static_cast<int>(std::lround(duration / world.scene().time_step));
  for (int k = 0; k < steps; ++k) {
    EXPECT_TRUE(world.step()) << "halted at step " << k;
    if (world.halted()) break;
    const ForceReadout f = world.forces();
    Sample s;
    s.time = world.time();
    s.tool = f.tool_force_W;
    s.friction = f.tool_friction_force_W;
    s.contact_on_tissue = f.contact_force_W;
    s.tension = f.surface_tension;
    s.cut = world.cutting();
    s.vertices = world.vertexCount();
    s.mass = world.totalMass();
    s.energy = world.elasticEnergy() + world.kineticEnergy();
    // Newton's third law: the blade gets the contacts' reaction plus the friction's.
    EXPECT_LE((f.tool_force_W + f.contact_force_W - f.tool_friction_force_W).norm(),
              1e-13 * std::max(1e-9, f.tool_force_W.norm()));
    if (s.cut.edited_this_step) {
      const RenderData r = world.renderData();
      EXPECT_EQ(static_cast<int>(r.triangles->size()), triangles0);
      EXPECT_NEAR(s.mass, mass0, 1e-12 * mass0);
      EXPECT_GE(s.cut.min_angle_deg, 5.0);
      EXPECT_GE(s.cut.min_area_fraction, 0.01);
      tissue::MeshCheckOptions open;
      open.require_closed = false;
      EXPECT_NO_THROW(tissue::validateMesh(tissue::TriangleMesh{*r.positions, *r.triangles}, "cut mesh", open));
      EXPECT_TRUE(r.positions->allFinite());
    }
    run.samples.push_back(s);
    for (Event& e : world.takeEvents()) run.events.push_back(std::move(e));
  }
  return run;
}

CutRun runCut(const CutParams& p) {
  World world = World::fromSceneJson(cutScene(p));
  return runCut(world, p.duration);
}

double maxToolY(const CutRun& r, int begin, int end) {
  double m = 0.0;
  for (int k = begin; k < end; ++k) m = std::max(m, r.samples[k].tool.y());
  return m;
}

TEST(CutScene, BelowKNothingIsCut) {
  CutParams p;
  p.K = 10.0;  // far over what a 1.5 mm press of the wall builds
  p.y_end = 5.6e-3 - 1.6e-3;
  p.t_end = 0.15;
  p.duration = 0.2;
  const CutRun r = runCut(p);
  EXPECT_EQ(r.fractureStep(), -1);
  EXPECT_EQ(r.count(EventKind::kFracture), 0);
  EXPECT_EQ(r.count(EventKind::kTopologyChanged), 0);
  EXPECT_EQ(r.samples.back().vertices, r.samples.front().vertices);
  EXPECT_EQ(r.samples.back().cut.phase, tissue::CutPhase::kSurfaceTension);
  EXPECT_GT(r.samples.back().tension, 0.02);  // it did press
  EXPECT_LT(r.samples.back().tension, p.K);
}

// Fig 7: the tension rises to K, fractures within one step, drops, a friction
// plateau of F while the blade cuts through, nothing after it leaves; the vessel
// ends in two pieces. The blade moves until `moving_until` (s); a blade come to
// rest in its cut gets no friction.
void expectFig7Shape(const CutRun& r, double K, double F, double moving_until) {
  const int kf = r.fractureStep();
  ASSERT_GT(kf, 1);
  EXPECT_EQ(r.count(EventKind::kFracture), 1);
  EXPECT_EQ(r.count(EventKind::kSurfaceTension), 1);
  // Fracture on the first step T reaches K.
  EXPECT_LT(r.samples[kf - 1].tension, K);
  const Event& fracture = *std::find_if(r.events.begin(), r.events.end(), [](const Event& e) { return e.kind == EventKind::kFracture; });
  EXPECT_GE(fracture.force_W.norm(), K);
  // The peak of the tool force is K within one step's increment (the tool force is
  // the contacts' reaction, T the tissue's internal force: equal when quasi-static).
  const double peak = maxToolY(r, 0, kf + 1);
  const double increment = r.samples[kf - 1].tool.y() - r.samples[kf - 2].tool.y();
  std::printf("fracture at t = %.3f s: T %.6f N, peak tool force %.6f N, increment %.3g N\n", r.samples[kf].time,
              fracture.force_W.norm(), peak, increment);
  EXPECT_NEAR(peak, K, std::abs(increment) + 0.02 * K);
  // A sharp drop: the next step carries less than half of it.
  EXPECT_LT(r.samples[kf + 1].tool.y(), 0.5 * K);
  // The friction plateau: while cutting, the friction part is F along the motion.
  int plateau = 0;
  double worst = 0.0;
  for (std::size_t k = kf + 2; k < r.samples.size(); ++k) {
    const Sample& s = r.samples[k];
    if (s.cut.phase != tissue::CutPhase::kFriction || s.friction.norm() == 0.0) continue;
    if (s.time > moving_until + 1e-9) {
      EXPECT_LT(s.friction.norm(), 1e-9 * F) << "at rest, t = " << s.time;
      continue;
    }
    ++plateau;
    worst = std::max(worst, std::abs(s.friction.norm() - F) / F);
    EXPECT_GT(s.friction.y(), 0.0);  // on the blade, against its descent
  }
  std::printf("friction plateau: %d steps, worst |friction| error %.3g%%\n", plateau, 100 * worst);
  EXPECT_GT(plateau, 100);
  EXPECT_LT(worst, 0.01);
  // Complete cut and exit.
  EXPECT_EQ(r.samples.back().cut.components, 2);
  EXPECT_EQ(r.count(EventKind::kExit), 1);
  const auto exit = std::find_if(r.events.begin(), r.events.end(), [](const Event& e) { return e.kind == EventKind::kExit; });
  ASSERT_NE(exit, r.events.end());
  for (const Sample& s : r.samples) {
    if (s.time >= exit->time + 0.02) {
      EXPECT_LT(s.tool.norm(), 0.01 * K) << "t = " << s.time;
    }
  }
  // Mass over the whole run.
  EXPECT_NEAR(r.samples.back().mass, r.samples.front().mass, 1e-12 * r.samples.front().mass);
  EXPECT_GT(r.samples.back().vertices, r.samples.front().vertices);
}

TEST(CutScene, ForceCurveHasFig7Shape) {
  CutParams p;
  expectFig7Shape(runCut(p), p.K, p.F, p.t_end);
}

// The shipped cut scene (the hybrid body on the default 1142-vertex vessel,
// fixed 2 mm regions, ovalised centerline) cuts right across with the same curve.
TEST(CutScene, ShippedHybridSceneHasFig7Shape) {
  World world = World::fromSceneFile(std::string(SUTURA_SOURCE_DIR) + "/assets/scenes/cut.json");
  ASSERT_EQ(world.scene().tissue.model, ModelKind::kHybrid);
  ASSERT_TRUE(world.scene().cutting.has_value());
  ASSERT_EQ(world.scene().tools.size(), 1u);
  const double K = world.scene().cutting->fracture_threshold, F = world.scene().cutting->friction;
  const double moving_until = world.scene().tools[0].keyframes.back().time;
  expectFig7Shape(runCut(world, world.scene().duration), K, F, moving_until);
}

// No scripted curve can pass these: the peak follows K, the plateau follows F,
// and a stiffer wall reaches a given force sooner.
TEST(CutScene, PeakFollowsKPlateauFollowsFRiseFollowsStiffness) {
  CutParams base;
  base.duration = 0.16;
  CutParams twiceK = base;
  twiceK.K = 2 * base.K;
  CutParams twiceF = base;
  twiceF.F = 2 * base.F;
  CutParams stiffer = base;
  stiffer.youngs = 2 * base.youngs;
  const CutRun a = runCut(base), b = runCut(twiceK), c = runCut(twiceF), d = runCut(stiffer);
  ASSERT_GT(a.fractureStep(), 0);
  ASSERT_GT(b.fractureStep(), 0);
  ASSERT_GT(c.fractureStep(), 0);
  const double peak_a = maxToolY(a, 0, a.fractureStep() + 1), peak_b = maxToolY(b, 0, b.fractureStep() + 1);
  auto plateau = [](const CutRun& r) {
    double sum = 0.0;
    int n = 0;
    for (std::size_t k = r.fractureStep() + 2; k < r.samples.size(); ++k) {
      if (r.samples[k].friction.norm() == 0.0) continue;
      sum += r.samples[k].friction.norm();
      ++n;
    }
    return n ? sum / n : 0.0;
  };
  // Rise: the tool force 10 ms into the press.
  auto early = [](const CutRun& r) { return r.samples[14].tool.y(); };
  std::printf("peak %.5f -> %.5f N (x%.3f), friction plateau %.5f -> %.5f N (x%.3f), force at 15 ms %.5f -> %.5f N\n",
              peak_a, peak_b, peak_b / peak_a, plateau(a), plateau(c), plateau(c) / plateau(a), early(a), early(d));
  EXPECT_NEAR(peak_b / peak_a, 2.0, 0.2);
  EXPECT_NEAR(plateau(c) / plateau(a), 2.0, 0.2);
  EXPECT_GT(early(d), 1.3 * early(a));
}

// The blade stops halfway down inside its cut: friction F while it moves,
// none once it rests; no snap adds 1% of the energy.
TEST(CutScene, FrictionVanishesAtRest) {
  CutParams p;
  p.y_end = 5.6e-3 - 3.5e-3;  // edge 0.4 mm below the axis: inside the cut
  p.t_end = 0.12;
  p.duration = 0.2;
  const CutRun r = runCut(p);
  ASSERT_GT(r.fractureStep(), 0);
  int moving = 0, resting = 0;
  for (const Sample& s : r.samples) {
    if (s.cut.phase != tissue::CutPhase::kFriction) continue;
    if (s.time < p.t_end - 1e-9 && s.friction.norm() > 0) {
      ++moving;
      EXPECT_NEAR(s.friction.norm(), p.F, 1e-3 * p.F);
    }
    if (s.time > p.t_end + 1e-3) {
      ++resting;
      EXPECT_EQ(s.friction.norm(), 0.0);
    }
    // A snap may release energy (the fracture's does, 2.5% here) but adds under 1%.
    if (s.cut.edited_this_step) {
      EXPECT_LT(s.cut.snap_energy_delta, 0.01 * std::max(s.energy, 1e-12)) << "t = " << s.time;
    }
  }
  EXPECT_GT(moving, 10);
  EXPECT_GT(resting, 50);
}

// A scalpel following the given keyframes (tool origin, quaternion w x y z) on
// the short vessel; every run checks the per-step invariants of runCut.
std::string pathScene(const std::vector<std::pair<double, std::array<double, 7>>>& keys, double duration) {
  std::string k;
  for (const auto& [t, q] : keys) {
    char buf[256];
    std::snprintf(buf, sizeof buf, R"(%s{"time": %.17g, "position": [%.17g, %.17g, %.17g], "orientation": [%.17g, %.17g, %.17g, %.17g]})",
                  k.empty() ? "" : ", ", t, q[0], q[1], q[2], q[3], q[4], q[5], q[6]);
    k += buf;
  }
  char buf[1024];
  std::snprintf(buf, sizeof buf, R"({
    "tissue": {"mesh": {"vessel": {"radius": 3.0e-3, "length": 20.0e-3, "rings": 19, "around": 20}},
               "integrator": {"kind": "implicit_euler", "newton_tolerance": 1e-6},
               "pins": [{"kind": "ends"}]},
    "duration": %.17g,
    "tools": [{"kind": "scalpel", "mode": "kinematic", "keyframes": [)",
                duration);
  return std::string(buf) + k + R"(]}], "contact": {"mode": "implicit", "stiffness": 3000.0},
    "cutting": {"fracture_threshold": 0.03, "friction": 0.01}})";
}

struct PathRun {
  int fractures = 0, edits = 0, components = 1;
  bool finite = true;
};

PathRun runPath(const std::string& json, double duration) {
  World world = World::fromSceneJson(json);
  const double mass0 = world.totalMass();
  const std::size_t triangles0 = world.renderData().triangles->size();
  PathRun out;
  std::string why;
  for (int k = 0; k < static_cast<int>(std::lround(duration / 1e-3)); ++k) {
    const bool ok = world.step();
    for (const Event& e : world.takeEvents())
      if (e.kind == EventKind::kInstability) why += e.detail;
    if (!ok) break;
    const RenderData r = world.renderData();
    out.finite = out.finite && r.positions->allFinite();
    const CutReadout c = world.cutting();
    if (c.edited_this_step) {
      EXPECT_EQ(r.triangles->size(), triangles0);
      EXPECT_NEAR(world.totalMass(), mass0, 1e-12 * mass0);
      tissue::MeshCheckOptions open;
      open.require_closed = false;
      EXPECT_NO_THROW(tissue::validateMesh(tissue::TriangleMesh{*r.positions, *r.triangles}, "cut mesh", open));
    }
    out.fractures = c.fractures;
    out.edits = c.edits;
    out.components = c.components;
  }
  EXPECT_FALSE(world.halted()) << why;
  return out;
}

// Paths the cut must survive: in, out and in again (two incision starts); back
// up along its own cut (no new fracture); a blade resting inside the tissue
// (zero-length sweeps); a cut through a cap.
TEST(CutScene, AwkwardPathsKeepEveryInvariant) {
  const std::array<double, 4> q = {1, 0, 0, 0};
  auto key = [&](double t, double x, double y, double z) {
    return std::pair<double, std::array<double, 7>>{t, {x, y, z, q[0], q[1], q[2], q[3]}};
  };
  // In to the axis, out, moved along the vessel, in again.
  {
    const PathRun r = runPath(pathScene({key(0, -12e-3, 5.6e-3, 7.25e-3), key(0.12, -12e-3, 2.0e-3, 7.25e-3),
                                         key(0.24, -12e-3, 5.6e-3, 7.25e-3), key(0.3, -12e-3, 5.6e-3, 13.25e-3),
                                         key(0.42, -12e-3, 2.0e-3, 13.25e-3)},
                                        0.45),
                              0.45);
    EXPECT_EQ(r.fractures, 2);
    EXPECT_TRUE(r.finite);
  }
  // Down, then back up along the same cut, then down again: one incision.
  {
    const PathRun r = runPath(pathScene({key(0, -12e-3, 5.6e-3, 10.25e-3), key(0.12, -12e-3, 2.5e-3, 10.25e-3),
                                         key(0.2, -12e-3, 4.5e-3, 10.25e-3), key(0.3, -12e-3, 2.5e-3, 10.25e-3)},
                                        0.32),
                              0.32);
    EXPECT_GE(r.fractures, 1);
    EXPECT_TRUE(r.finite);
  }
  // Resting with the edge inside the wall: the sweeps have zero length.
  {
    const PathRun r = runPath(pathScene({key(0, -12e-3, 5.6e-3, 10.25e-3), key(0.1, -12e-3, 3.5e-3, 10.25e-3)}, 0.2), 0.2);
    EXPECT_TRUE(r.finite);
  }
  // Across the cap at z = 0 (pinned ring, cap triangles), blade normal along x.
  {
    const double s = std::sqrt(0.5);
    const PathRun r = runPath(pathScene({{0.0, {0.0, 5.6e-3, -10e-3, s, 0, -s, 0}}, {0.25, {0.0, -4.0e-3, -10e-3, s, 0, -s, 0}}}, 0.3), 0.3);
    EXPECT_TRUE(r.finite);
  }
}

// Random blade paths (fixed seeds): random height, tilt about the vessel axis
// and drift along it. Every invariant after every edit, never NaN. A longer
// sweep of seeds is the `long` variant below.
void randomPaths(int first_seed, int count) {
  for (int seed = first_seed; seed < first_seed + count; ++seed) {
    std::mt19937_64 rng(static_cast<std::uint64_t>(seed));
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const double tilt = (u(rng) - 0.5) * 0.6;  // rad, about z
    const double z0 = 6e-3 + 8e-3 * u(rng), dz = (u(rng) - 0.5) * 2e-3;
    const double depth = 1e-3 + 6e-3 * u(rng);
    const std::array<double, 7> a = {-12e-3, 5.6e-3, z0, std::cos(tilt / 2), 0, 0, std::sin(tilt / 2)};
    const std::array<double, 7> b = {-12e-3, 5.6e-3 - depth, z0 + dz, std::cos(tilt / 2), 0, 0, std::sin(tilt / 2)};
    SCOPED_TRACE("seed " + std::to_string(seed));
    const PathRun r = runPath(pathScene({{0.0, a}, {0.25, b}}, 0.28), 0.28);
    EXPECT_TRUE(r.finite);
  }
}

TEST(CutScene, RandomBladePathsKeepEveryInvariant) { randomPaths(1, 3); }
// Seeds 125 and 126 cut a sliver loose (docs/cutting.md, Limits).
TEST(CutSceneSoak, ManyRandomBladePathsKeepEveryInvariant) { randomPaths(100, 60); }

// The shipped cut scenes load, and the short one runs to two pieces.
TEST(CutScene, ShippedScenesLoadAndTransect) {
  const std::string dir = std::string(SUTURA_SOURCE_DIR) + "/assets/scenes/";
  for (const char* name : {"cut.json", "cut_surface.json", "transect.json"}) {
    World world = World::fromSceneFile(dir + name);
    EXPECT_TRUE(world.cutting().active) << name;
    for (int k = 0; k < 5; ++k) ASSERT_TRUE(world.step()) << name;
  }
  World world = World::fromSceneFile(dir + "cut_short.json");
  while (world.time() < world.scene().duration - 1e-9 && world.step()) {
  }
  EXPECT_EQ(world.cutting().components, 2);
  EXPECT_EQ(world.cutting().fractures, 1);
}

TEST(CutScene, SceneErrorsNameTheField) {
  auto whereOf = [](const std::string& json) {
    try {
      World::fromSceneJson(json);
    } catch (const InputError& e) {
      return e.where();
    }
    return std::string("(accepted)");
  };
  std::string s = cutScene(CutParams{});
  auto with = [&](const std::string& from, const std::string& to) {
    std::string t = s;
    t.replace(t.find(from), from.size(), to);
    return t;
  };
  EXPECT_EQ(whereOf(with("\"fracture_threshold\": 0.05", "\"fracture_threshold\": -1")), "/cutting/fracture_threshold");
  EXPECT_EQ(whereOf(with("\"friction\": 0.01", "\"friction\": -0.01")), "/cutting/friction");
  EXPECT_EQ(whereOf(with("\"fracture_threshold\"", "\"threshold\"")), "/cutting/threshold");
  EXPECT_EQ(whereOf(with("\"mode\": \"implicit\"", "\"mode\": \"lagged\"")), "/contact/mode");
  EXPECT_EQ(whereOf(with("\"kind\": \"scalpel\"", "\"kind\": \"needle\"")), "/cutting");
  EXPECT_EQ(whereOf(with("\"cutting\": {", "\"piercing\": {}, \"cutting\": {")), "/cutting");
}

}  // namespace
}  // namespace sutura
