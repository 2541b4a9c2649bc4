// Cutting the hybrid (and LR) body through the public World API, on the short
// vessel of test_cut_scene.cpp: the force phases as on the surface model, the
// lips kept open once their region is released, and a complete cut that cuts
// the centerline so each piece is its own hybrid body.
#include <sutura/engine/world.hpp>
#include <sutura/tissue/mesh.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

namespace sutura {
namespace {

struct Key {
  double t, y, z;
};

// A kinematic scalpel, edge across the top of the vessel (blade normal along
// z), moved through the keyframes (tool origin y, z; the edge is 2.5 mm below
// the origin). 20 mm vessel, 19 rings, both ends clamped.
std::string hybridCutScene(const std::string& model, const std::vector<Key>& keys, double duration, double K = 0.05,
                           double F = 0.01, double prestretch = 1.0) {
  std::string k;
  for (const Key& key : keys) {
    char buf[256];
    std::snprintf(buf, sizeof buf, R"(%s{"time": %.17g, "position": [-12.0e-3, %.17g, %.17g], "orientation": [1, 0, 0, 0]})",
                  k.empty() ? "" : ", ", key.t, key.y, key.z);
    k += buf;
  }
  char buf[1024];
  std::snprintf(buf, sizeof buf, R"({
    "tissue": {"mesh": {"vessel": {"radius": 3.0e-3, "length": 20.0e-3, "rings": 19, "around": 20}},
               "model": "%s", "prestretch": %.17g,
               "integrator": {"kind": "implicit_euler", "newton_tolerance": 1e-6},
               "pins": [{"kind": "ends"}]},
    "duration": %.17g,
    "tools": [{"kind": "scalpel", "mode": "kinematic", "keyframes": [)",
                model.c_str(), prestretch, duration);
  char tail[256];
  std::snprintf(tail, sizeof tail, R"(]}], "contact": {"mode": "implicit", "stiffness": 3000.0},
    "cutting": {"fracture_threshold": %.17g, "friction": %.17g}})",
                K, F);
  return std::string(buf) + k + tail;
}

struct CutTrace {
  std::vector<double> time, tool_y, friction, tension;
  std::vector<int> phase, components, fractures;
  std::vector<Event> events;
  double exit_time = -1.0;
};

// Steps `steps` frames, checking every frame the invariants every cut keeps.
void stepAndCheck(World& world, int steps, CutTrace& run, double mass0, std::size_t triangles0) {
  for (int k = 0; k < steps; ++k) {
    ASSERT_TRUE(world.step()) << "halted at t = " << world.time();
    const ForceReadout f = world.forces();
    const CutReadout c = world.cutting();
    EXPECT_LE((f.tool_force_W + f.contact_force_W - f.tool_friction_force_W).norm(),
              1e-13 * std::max(1e-9, f.tool_force_W.norm()));
    const RenderData r = world.renderData();
    ASSERT_TRUE(r.positions->allFinite()) << "t = " << world.time();
    if (c.edited_this_step) {
      EXPECT_EQ(r.triangles->size(), triangles0);
      EXPECT_NEAR(world.totalMass(), mass0, 1e-12 * mass0);
      EXPECT_GE(c.min_angle_deg, 5.0);
      tissue::MeshCheckOptions open;
      open.require_closed = false;
      EXPECT_NO_THROW(tissue::validateMesh(tissue::TriangleMesh{*r.positions, *r.triangles}, "cut mesh", open));
    }
    run.time.push_back(world.time());
    run.tool_y.push_back(f.tool_force_W.y());
    run.friction.push_back(f.tool_friction_force_W.norm());
    run.tension.push_back(f.surface_tension);
    run.phase.push_back(static_cast<int>(c.phase));
    run.components.push_back(c.components);
    run.fractures.push_back(c.fractures);
    for (Event& e : world.takeEvents()) {
      if (e.kind == EventKind::kExit && run.exit_time < 0) run.exit_time = e.time;
      run.events.push_back(std::move(e));
    }
  }
}

int firstFracture(const CutTrace& r) {
  for (std::size_t k = 0; k < r.fractures.size(); ++k)
    if (r.fractures[k] > 0) return static_cast<int>(k);
  return -1;
}

// Fig 7 on the hybrid: the tension rises to K and fractures within one step,
// the friction plateau is F, the blade exits, the vessel ends in two pieces.
// Then the centerline is cut: a load on one piece moves that piece only.
TEST(HybridCut, CompleteCutHasFig7ShapeAndLeavesTwoHybridPieces) {
  const double K = 0.05, F = 0.01;
  World world = World::fromSceneJson(hybridCutScene("hybrid", {{0.0, 5.6e-3, 10.25e-3}, {0.4, -6.4e-3, 10.25e-3}}, 0.5, K, F));
  const double mass0 = world.totalMass();
  const std::size_t triangles0 = world.renderData().triangles->size();
  CutTrace run;
  stepAndCheck(world, 500, run, mass0, triangles0);
  const int kf = firstFracture(run);
  ASSERT_GT(kf, 1);
  double peak = 0.0;
  for (int k = 0; k <= kf; ++k) peak = std::max(peak, run.tool_y[k]);
  const double increment = run.tool_y[kf - 1] - run.tool_y[kf - 2];
  int plateau = 0;
  double worst = 0.0;
  for (std::size_t k = kf + 2; k < run.time.size(); ++k) {
    if (run.phase[k] != static_cast<int>(tissue::CutPhase::kFriction) || run.friction[k] == 0.0) continue;
    ++plateau;
    worst = std::max(worst, std::abs(run.friction[k] - F) / F);
  }
  std::printf("hybrid cut: fracture at t = %.3f s, T before %.6f N, peak tool force %.6f N (increment %.3g N), "
              "next step %.4g N; friction plateau %d steps, worst error %.3g%%; exit at %.3f s; %d pieces\n",
              run.time[kf], run.tension[kf - 1], peak, increment, run.tool_y[kf + 1], plateau, 100 * worst,
              run.exit_time, run.components.back());
  EXPECT_LT(run.tension[kf - 1], K);
  EXPECT_NEAR(peak, K, std::abs(increment) + 0.02 * K);
  EXPECT_LT(run.tool_y[kf + 1], 0.5 * K);
  EXPECT_GT(plateau, 100);
  EXPECT_LT(worst, 0.01);
  EXPECT_EQ(run.components.back(), 2);
  ASSERT_GT(run.exit_time, 0.0);
  for (std::size_t k = 0; k < run.time.size(); ++k) {
    if (run.time[k] >= run.exit_time + 0.02) {
      EXPECT_LT(std::abs(run.tool_y[k]), 0.01 * K) << "t = " << run.time[k];
    }
  }

  // Let it settle, then pull one piece's free end (next to the cut) down:
  // that piece bends as a cantilever on its own part of the centerline, the
  // other does not follow.
  for (int k = 0; k < 300; ++k) ASSERT_TRUE(world.step());
  const Points3 before = *world.renderData().positions;
  int loaded = -1;
  double best = 1e9;
  for (int v = 0; v < before.cols(); ++v) {
    // The bottom of the wall at z = 9 mm: in the lower piece, 1.25 mm from the cut.
    const double d = (before.col(v) - Vec3(0.0, -3.0e-3, 9.0e-3)).norm();
    if (d < best) {
      best = d;
      loaded = v;
    }
  }
  ASSERT_GE(loaded, 0);
  EXPECT_TRUE(world.reshapingVertices().empty());  // settled: the cut's shape is the new rest shape
  const std::size_t settled_region = world.regionVertices().size();
  world.setUserLoad(loaded, Vec3(0.0, -5e-3, 0.0));
  for (int k = 0; k < 400; ++k) ASSERT_TRUE(world.step());
  const Points3 after = *world.renderData().positions;
  double lower = 0.0, upper = 0.0;
  for (int v = 0; v < after.cols(); ++v) {
    const double moved = (after.col(v) - before.col(v)).norm();
    if (before(2, v) < 8.0e-3) lower = std::max(lower, moved);
    if (before(2, v) > 12.5e-3) upper = std::max(upper, moved);
  }
  // The same load on the uncut hybrid vessel (clamped at both ends).
  World uncut = World::fromSceneJson(R"({"tissue": {"mesh": {"vessel": {"radius": 3.0e-3, "length": 20.0e-3,
      "rings": 19, "around": 20}}, "model": "hybrid", "integrator": {"kind": "implicit_euler", "newton_tolerance": 1e-6},
      "pins": [{"kind": "ends"}]}})");
  const Points3 rest = *uncut.renderData().positions;
  int uncut_loaded = -1;
  best = 1e9;
  for (int v = 0; v < rest.cols(); ++v) {
    const double d = (rest.col(v) - before.col(loaded)).norm();
    if (d < best) {
      best = d;
      uncut_loaded = v;
    }
  }
  uncut.setUserLoad(uncut_loaded, Vec3(0.0, -5e-3, 0.0));
  for (int k = 0; k < 400; ++k) ASSERT_TRUE(uncut.step());
  double uncut_lower = 0.0;
  for (int v = 0; v < rest.cols(); ++v) {
    if (rest(2, v) < 8.0e-3) uncut_lower = std::max(uncut_lower, (uncut.renderData().positions->col(v) - rest.col(v)).norm());
  }
  std::printf("after settling: %zu vertices simulated; 5 mN on the lower piece's free end: lower piece (z < 8 mm) "
              "moved up to %.4g m (uncut vessel: %.4g m), upper piece (z > 12.5 mm) up to %.4g m\n",
              settled_region, lower, uncut_lower, upper);
  EXPECT_GT(lower, 1.5 * uncut_lower);  // a cantilever now, not a clamped-clamped tube
  EXPECT_LT(upper, 1e-3 * lower);
}

// Pairs (copy, original) of the vertices a cut duplicated: a copy appears with
// its original's position in the step of its edit.
void pairNewVertices(const Points3& x, int old_count, std::vector<std::pair<int, int>>& pairs) {
  for (int c = old_count; c < x.cols(); ++c) {
    for (int o = 0; o < old_count; ++o) {
      if ((x.col(c) - x.col(o)).norm() <= 1e-15) {
        pairs.emplace_back(c, o);
        break;
      }
    }
  }
}

double meanGap(const Points3& x, const std::vector<std::pair<int, int>>& pairs) {
  double sum = 0.0;
  for (const auto& [c, o] : pairs) sum += (x.col(c) - x.col(o)).norm();
  return pairs.empty() ? 0.0 : sum / static_cast<double>(pairs.size());
}

// A slit across the top of the vessel, the blade lifted out: the lips recoil
// open. The body keeps them simulated until they settle, then makes that
// open shape their unsimulated one, so once the region is released (the lips
// rebuilt from the centerline, LR: held where they settled) the gap stays.
TEST(HybridCut, LipsStayOpenOnceTheirRegionIsReleased) {
  double surface_gap = 0.0;  // the reference: the same slit in the fully simulated surface model
  for (const std::string model : {"surface", "hybrid", "lr"}) {
    SCOPED_TRACE(model);
    World world = World::fromSceneJson(
        hybridCutScene(model, {{0.0, 5.6e-3, 10.25e-3}, {0.15, 4.0e-3, 10.25e-3}, {0.3, 6.5e-3, 10.25e-3}}, 2.0, 0.05,
                       0.01, 1.05));
    const double mass0 = world.totalMass();
    const std::size_t triangles0 = world.renderData().triangles->size();
    std::vector<std::pair<int, int>> pairs;
    CutTrace run;
    double open_gap = 0.0, held_speed_check = 0.0;
    bool released = false;
    int steps = 0;
    while (steps < 2000 && (run.exit_time < 0 || world.time() < run.exit_time + 1.0)) {
      const int before = world.vertexCount();
      const bool reshaping = !world.reshapingVertices().empty();
      stepAndCheck(world, 1, run, mass0, triangles0);
      ++steps;
      if (world.vertexCount() > before) pairNewVertices(*world.renderData().positions, before, pairs);
      // The open value: the gap in the last step before the body let go of the lips' shape.
      if (reshaping && world.reshapingVertices().empty()) {
        open_gap = meanGap(*world.renderData().positions, pairs);
        held_speed_check = world.time();
      }
      if (!pairs.empty() && world.reshapingVertices().empty()) {
        const std::vector<int> region = world.regionVertices();
        bool any_lip = false;
        for (const auto& [c, o] : pairs)
          any_lip |= std::binary_search(region.begin(), region.end(), c) || std::binary_search(region.begin(), region.end(), o);
        released |= !any_lip;
      }
    }
    ASSERT_GT(firstFracture(run), 0);
    ASSERT_GT(run.exit_time, 0.0);
    ASSERT_FALSE(pairs.empty());
    const double gap = meanGap(*world.renderData().positions, pairs);
    const std::vector<int> region = world.regionVertices();
    if (model == "surface") {
      std::printf("surface slit: %zu lip pairs, exit at %.3f s; gap at %.3f s %.4g m\n", pairs.size(), run.exit_time,
                  world.time(), gap);
    } else {
      std::printf("%s slit: %zu lip pairs, exit at %.3f s, lips' shape kept at %.3f s with the gap %.4g m; "
                "at %.3f s (%zu vertices simulated, lips released: %s): gap %.4g m = %.1f%% of open\n",
                model.c_str(), pairs.size(), run.exit_time, held_speed_check, open_gap, world.time(), region.size(),
                  released ? "yes" : "no", gap, 100 * gap / std::max(open_gap, 1e-30));
    }
    EXPECT_EQ(run.components.back(), 1);  // a slit, not a transection
    if (model == "surface") {
      surface_gap = gap;
      EXPECT_GT(gap, 1e-4);  // the prestretch opens it
      continue;
    }
    std::printf("  %s gap / surface model's: %.4f\n", model.c_str(), gap / surface_gap);
    EXPECT_NEAR(gap, surface_gap, 0.1 * surface_gap);
    EXPECT_GT(open_gap, 1e-4);
    EXPECT_TRUE(released);
    EXPECT_GE(gap, 0.8 * open_gap);
  }
}

// Random blade paths (fixed seeds: depth, position and drift along the vessel)
// through the hybrid and LR bodies: every invariant after every edit, never NaN,
// never a halt (stepAndCheck).
TEST(HybridCut, RandomBladePathsKeepEveryInvariant) {
  for (int seed = 1; seed <= 3; ++seed) {
    std::mt19937_64 rng(static_cast<std::uint64_t>(seed));
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const double z0 = 6e-3 + 8e-3 * u(rng), dz = (u(rng) - 0.5) * 2e-3;
    const double depth = 1e-3 + 6e-3 * u(rng);
    for (const std::string model : {"hybrid", "lr"}) {
      SCOPED_TRACE("seed " + std::to_string(seed) + ", " + model);
      World world = World::fromSceneJson(
          hybridCutScene(model, {{0.0, 5.6e-3, z0}, {0.25, 5.6e-3 - depth, z0 + dz}}, 0.28, 0.03, 0.01, 1.02));
      CutTrace run;
      stepAndCheck(world, 280, run, world.totalMass(), world.renderData().triangles->size());
      EXPECT_FALSE(world.halted());
    }
  }
}

}  // namespace
}  // namespace sutura
