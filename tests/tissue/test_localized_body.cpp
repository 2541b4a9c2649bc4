#include <sutura/tissue/localized_body.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

namespace sutura::tissue {
namespace {

struct Vessel {
  VesselDef def;
  TriangleMesh mesh = makeVessel(def);
  MassSpringModel surface;
  Vessel() {
    std::vector<std::uint8_t> pinned(mesh.vertexCount(), 0);
    for (int i = 0; i < mesh.vertexCount(); ++i) pinned[i] = mesh.vertices(2, i) < 1e-9 || mesh.vertices(2, i) > def.length - 1e-9;
    surface = buildSurfaceModel(mesh, MaterialDef{}, pinned, Vec3::Zero());
  }
};

const Vessel& vessel() {
  static const Vessel v;
  return v;
}

// Calibrated once for the whole file (a few seconds).
const CenterlineCalibration& calibration() {
  static const CenterlineCalibration c = calibrateCenterline(vessel().mesh, vessel().surface, LocalizationDef{});
  return c;
}

// The 10 GF vertices, drawn as the engine draws them (seed 1, free vertices).
std::vector<int> gfVertices() { return drawFreeVertices(10, 1, vessel().surface.pinned); }

// GF: `total` N along -y shared equally by the 10 GF vertices.
void applyGlobalLoad(Points3& f, double total) {
  const std::vector<int> loaded = gfVertices();
  for (int i : loaded) f.col(i) = Vec3(0, -total / loaded.size(), 0);
}

// Mid-span deflection: the mean -y motion of the mid ring (ring 28), m.
double midSpan(const Points3& x) {
  const Vessel& v = vessel();
  double d = 0;
  for (int k = 0; k < v.def.around; ++k) {
    const int i = 28 * v.def.around + k;
    d -= (x(1, i) - v.surface.rest_positions(1, i)) / v.def.around;
  }
  return d;
}

// Static equilibrium under GF: the full surface model, and a localized body with a policy.
Points3 surfaceUnderGlobalLoad(double total) {
  MassSpringState full = makeState(vessel().surface);
  applyGlobalLoad(full.f_ext, total);
  EXPECT_LT(solveStatic(vessel().surface, full, 1e-11), 1e-9);
  return full.x;
}
// Fixed regions (growth_step 0) of `radius`, their changes spread at `budget_us` (0: at once).
LocalizationDef fixedRegions(double radius, double budget_us = 0.0) {
  LocalizationDef d;
  d.initial_radius = radius;
  d.growth_step = 0.0;
  d.change_budget_us = budget_us;
  return d;
}
IntegratorDef fastImplicit() {
  IntegratorDef d;
  d.kind = IntegratorKind::kFastImplicit;
  return d;
}
Points3 localizedUnderGlobalLoad(LocalizedKind kind, const LocalizationDef& ldef, double total,
                                 std::vector<int>* region = nullptr) {
  const Vessel& v = vessel();
  LocalizedBody body(v.mesh, v.surface, kind, kind == LocalizedKind::kHybrid ? calibration().fitted : CenterlineDef{}, ldef,
                     IntegratorDef{});
  applyGlobalLoad(body.externalForces(), total);
  body.solveStatic(1e-11);
  if (region) *region = body.regionVertices();
  return body.positions();
}

TEST(LocalizedBody, CalibrationFitsTheThreeTargets) {
  const CenterlineCalibration& c = calibration();
  std::printf("calibration: k_s %.4g N/m, k_b %.4g N/m, k_r %.4g N/m; residuals stretch %.2e, bending %.3f, indentation %.3f\n",
              c.fitted.stretch_stiffness, c.fitted.bending_stiffness, c.fitted.radial_stiffness, c.stretch_residual,
              c.bending_residual, c.indentation_residual);
  EXPECT_EQ(c.fitted.node_count, 57);
  // Stretch is a one-parameter fit of a chain: exact.
  EXPECT_LT(std::abs(c.stretch_residual), 1e-3);
  // Bending (whole hybrid, regions around the ring load) and indentation are
  // not yet within the 10% goal: the bound here guards the measured ~22% from
  // regressing (docs/results/table1.md has the figures).
  EXPECT_LT(std::abs(c.bending_residual), 0.30);
  EXPECT_LT(std::abs(c.indentation_residual), 0.30);
  // The fitted stretch stiffness is the tube's EA over one spacing, within the
  // mesh's anisotropy: E 2 pi r t / spacing = 8.8e3 N/m.
  EXPECT_NEAR(c.fitted.stretch_stiffness / 8.8e3, 1.0, 0.5);
}

// A vessel end clamped at one end only (a piece of a transection, the suture
// scene's ends) is fitted as a cantilever: stretch and bending loads on its free
// end. On this short end (10 mm, r 1.5 mm) the clamped-clamped fit, whose span
// bends mostly in shear and ovalisation, leaves the hybrid cantilever several
// times too soft; the cantilever fit holds its free end within 20%.
TEST(LocalizedBody, OneClampedEndIsCalibratedAsACantilever) {
  VesselDef def;
  def.radius = 1.5e-3;
  def.length = 10e-3;
  def.rings = 11;
  def.around = 12;
  const TriangleMesh mesh = makeVessel(def);
  MaterialDef material;
  material.youngs_modulus = 1e7;
  auto clamped = [&](bool both) {
    std::vector<std::uint8_t> pinned(mesh.vertexCount(), 0);
    for (int i = 0; i < mesh.vertexCount(); ++i)
      pinned[i] = mesh.vertices(2, i) < 1e-9 || (both && mesh.vertices(2, i) > def.length - 1e-9);
    return buildSurfaceModel(mesh, material, pinned, Vec3::Zero());
  };
  const MassSpringModel cantilever = clamped(false);
  const LocalizationDef regions = fixedRegions(3e-3);
  const CenterlineCalibration fit = calibrateCenterline(mesh, cantilever, regions);
  const CenterlineCalibration span_fit = calibrateCenterline(mesh, clamped(true), regions);
  EXPECT_TRUE(fit.cantilever);
  EXPECT_FALSE(span_fit.cantilever);
  EXPECT_LT(std::abs(fit.stretch_residual), 1e-3);
  EXPECT_LT(std::abs(fit.bending_residual), 0.2);
  // Both fits' hybrids under the same free-end load: the free ring's mean lateral motion.
  std::vector<int> ring;
  for (int i = 0; i < mesh.vertexCount(); ++i)
    if (mesh.vertices(2, i) > def.length - 1e-9) ring.push_back(i);
  auto tip = [&](const CenterlineDef& centerline) {
    LocalizedBody body(mesh, cantilever, LocalizedKind::kHybrid, centerline, regions, IntegratorDef{});
    for (int i : ring) body.externalForces().col(i) = Vec3(0, 1e-3 / ring.size(), 0);
    body.solveStatic(1e-11);
    double y = 0.0;
    for (int i : ring) y += body.positions()(1, i) / ring.size();
    return y;
  };
  MassSpringState full = makeState(cantilever);
  for (int i : ring) full.f_ext.col(i) = Vec3(0, 1e-3 / ring.size(), 0);
  ASSERT_LT(solveStatic(cantilever, full, 1e-11), 1e-9);
  double y_full = 0.0;
  for (int i : ring) y_full += full.x(1, i) / ring.size();
  const double with_fit = tip(fit.fitted) / y_full, with_span_fit = tip(span_fit.fitted) / y_full;
  std::printf("cantilever: k_b %.4g N/m (clamped-clamped fit %.4g); free end / surface's: %.3f (with the clamped-clamped fit %.3f)\n",
              fit.fitted.bending_stiffness, span_fit.fitted.bending_stiffness, with_fit, with_span_fit);
  EXPECT_NEAR(with_fit, 1.0, 0.2);
  EXPECT_GT(with_span_fit, 2.0);
  // The wall's weight is a load, not a stiffness: the fit ignores gravity.
  MassSpringModel heavy = cantilever;
  heavy.gravity = Vec3(0, -9.81, 0);
  const CenterlineCalibration heavy_fit = calibrateCenterline(mesh, heavy, regions);
  EXPECT_EQ(heavy_fit.fitted.stretch_stiffness, fit.fitted.stretch_stiffness);
  EXPECT_EQ(heavy_fit.fitted.bending_stiffness, fit.fitted.bending_stiffness);
  EXPECT_EQ(heavy_fit.fitted.radial_stiffness, fit.fitted.radial_stiffness);
  // Nothing clamped: nothing to fit against.
  EXPECT_THROW(calibrateCenterline(mesh, buildSurfaceModel(mesh, material, {}, Vec3::Zero()), regions), InputError);
}

TEST(LocalizedBody, LRMovesNothingOutsideItsRegion) {
  const Vessel& v = vessel();
  LocalizedBody lr(v.mesh, v.surface, LocalizedKind::kLR, {}, LocalizationDef{}, IntegratorDef{});
  const int load = 570;
  lr.externalForces().col(load) = Vec3(-0.02, 0, 0);
  for (int k = 0; k < 20; ++k) ASSERT_TRUE(lr.step(1e-3).stable);
  std::vector<std::uint8_t> in(v.mesh.vertexCount(), 0);
  for (int i : lr.regionVertices()) in[i] = 1;
  ASSERT_TRUE(in[load]);
  int moved_outside = 0;
  for (int i = 0; i < v.mesh.vertexCount(); ++i) {
    if (!in[i] && (lr.positions().col(i) - v.surface.rest_positions.col(i)).norm() > 0) ++moved_outside;
  }
  EXPECT_EQ(moved_outside, 0);
  EXPECT_GT((lr.positions().col(load) - v.surface.rest_positions.col(load)).norm(), 1e-5);
}

// Under GF (10 vertices, seed 1, 50 mN) the hybrid's mid-span deflection is
// within 10% of the full surface model's.
TEST(LocalizedBody, HybridUnderGlobalLoadMatchesTheFullModel) {
  LocalizationDef all;
  all.simulate_all = true;
  std::vector<int> region;
  const double d_full = midSpan(surfaceUnderGlobalLoad(0.05));
  const double d_hybrid = midSpan(localizedUnderGlobalLoad(LocalizedKind::kHybrid, LocalizationDef{}, 0.05, &region));
  const double d_all = midSpan(localizedUnderGlobalLoad(LocalizedKind::kHybrid, all, 0.05));
  const double d_lr = midSpan(localizedUnderGlobalLoad(LocalizedKind::kLR, LocalizationDef{}, 0.05));
  std::printf("GF 50 mN mid-span: full %.4e m, hybrid %.4e m (%+.1f%%), LR %.4e m (%+.1f%%), hybrid regions %zu vertices\n",
              d_full, d_hybrid, 100 * (d_hybrid / d_full - 1), d_lr, 100 * (d_lr / d_full - 1), region.size());
  EXPECT_NEAR(d_hybrid / d_full, 1.0, 0.10);
  // The localized hybrid agrees with the fully simulated hybrid.
  EXPECT_NEAR(d_hybrid / d_all, 1.0, 0.10);
}

// The same GF case (20 mN) with small fixed regions (5 mm, one per loaded
// vertex, 518 vertices): the global response goes through the centerline, so
// the mid-span still follows the full model and the wall outside every region
// moves about as far as in the fully simulated hybrid (the Fig 1B
// point). With world-frame boundary tethers (held unrotated, no moment passed
// on) these were 0.47 and 0.49.
TEST(LocalizedBody, HybridWithSmallRegionsCarriesTheGlobalLoadThroughTheCenterline) {
  const Vessel& v = vessel();
  const LocalizationDef small = fixedRegions(5e-3);
  LocalizationDef all;
  all.simulate_all = true;
  std::vector<int> region;
  const Points3 x = localizedUnderGlobalLoad(LocalizedKind::kHybrid, small, 0.02, &region);
  const Points3 x_all = localizedUnderGlobalLoad(LocalizedKind::kHybrid, all, 0.02);
  std::vector<std::uint8_t> in(v.mesh.vertexCount(), 0);
  for (int i : region) in[i] = 1;
  double moved = 0, reference = 0;
  for (int i = 0; i < v.mesh.vertexCount(); ++i) {
    if (in[i] || v.surface.pinned[i]) continue;
    moved += (x.col(i) - v.surface.rest_positions.col(i)).norm();
    reference += (x_all.col(i) - v.surface.rest_positions.col(i)).norm();
  }
  const double mid = midSpan(x) / midSpan(surfaceUnderGlobalLoad(0.02));
  std::printf("GF 20 mN, fixed 5 mm regions (%zu vertices): mid-span %.3f of the full model, outside motion %.3f of the "
              "fully simulated hybrid\n", region.size(), mid, moved / reference);
  EXPECT_NEAR(mid, 1.0, 0.10);
  EXPECT_GT(moved / reference, 0.85);
}

// 20 mN sliding 20 mm along the axis at 10 mm/s on the line of vertex k = 0
// of every ring, shared linearly between the two nearest rings so it moves
// smoothly: the region follows it, with no energy jump at a region change.
void slideLoadAndCheckEnergy(const LocalizationDef& ldef, int min_rebuilds, int* spread_changes,
                             const CenterlineDef* centerline = nullptr) {
  const Vessel& v = vessel();
  LocalizedBody hybrid(v.mesh, v.surface, LocalizedKind::kHybrid, centerline ? *centerline : calibration().fitted, ldef,
                       IntegratorDef{});
  const double speed = 10e-3, dt = 1e-3, spacing = v.def.length / (v.def.rings - 1);
  const double z0 = 20e-3;
  std::vector<double> energy;
  std::vector<bool> rebuilt;
  int rebuilds = 0;
  *spread_changes = 0;
  for (int f = 0; f < 2000; ++f) {
    const double z = z0 + speed * (f + 1) * dt;
    const int ring = static_cast<int>(std::floor(z / spacing));
    hybrid.externalForces().setZero();
    // Even rings only, so the load line stays on one side of the staggered mesh.
    const int a = ring - ring % 2, b = a + 2;
    const double wa = 1.0 - (z / spacing - a) / 2.0;
    hybrid.externalForces().col(a * v.def.around) = Vec3(-0.02 * wa, 0, 0);
    hybrid.externalForces().col(b * v.def.around) = Vec3(-0.02 * (1 - wa), 0, 0);
    const StepReport r = hybrid.step(dt);
    ASSERT_TRUE(r.stable) << "frame " << f << ": " << r.failure;
    energy.push_back(hybrid.elasticEnergy() + hybrid.kineticEnergy());
    rebuilt.push_back(hybrid.regionReport().rebuilt_this_step);
    rebuilds += hybrid.regionReport().rebuilt_this_step;
    *spread_changes += hybrid.regionReport().rebuilt_this_step && hybrid.regionReport().rebuild_frames > 1;
  }
  // The region moved with the load: its vertex set changed several times, and
  // the loaded vertices at the end are inside it.
  EXPECT_GE(rebuilds, min_rebuilds);
  std::vector<std::uint8_t> in(v.mesh.vertexCount(), 0);
  for (int i : hybrid.regionVertices()) in[i] = 1;
  EXPECT_TRUE(in[40 * v.def.around] || in[38 * v.def.around]);
  // No energy jump at a region change. A change may not add energy beyond the
  // largest rise across ordinary frames (the sliding load does work on the
  // wall), and what it loses (the local deformation of the vertices it
  // releases onto the rebuilt shape) stays under 15% of the energy. (With
  // world-frame boundary tethers a change once raised the energy 2.8-fold,
  // hidden by a criterion on |dE| alone: the next ordinary frame fell as far.)
  double rise = 0, ordinary = 0, gain = -1e300, loss = 0, peak = 0;
  for (std::size_t f = 200; f < energy.size(); ++f) {
    const double d = energy[f] - energy[f - 1];
    peak = std::max(peak, energy[f]);
    if (rebuilt[f]) {
      gain = std::max(gain, d);
      loss = std::max(loss, -d / energy[f - 1]);
    } else {
      rise = std::max(rise, d);
      ordinary = std::max(ordinary, std::abs(d));
    }
  }
  std::printf("sliding load: %d rebuilds (%d spread over frames); energy up to %.3e J; largest |dE| of an ordinary "
              "frame %.3e J (rise %.3e J); at a change: largest rise %.3e J, largest loss %.1f%%\n",
              rebuilds, *spread_changes, peak, ordinary, rise, gain, 100 * loss);
  EXPECT_LE(gain, rise + 1e-12);
  EXPECT_LT(loss, 0.15);
}

TEST(LocalizedBody, HybridRegionFollowsASlidingLoadWithoutEnergyJumps) {
  int spread = 0;
  slideLoadAndCheckEnergy(LocalizationDef{}, 6, &spread);
  EXPECT_EQ(spread, 0);  // the default makes every change at once
}

// The same with fixed 5 mm regions whose changes are spread over frames: the
// load meanwhile acts through the centerline, and the swap adds no jump.
TEST(LocalizedBody, HybridRegionFollowsASlidingLoadWithSpreadChanges) {
  const LocalizationDef spread_def = fixedRegions(5e-3, 300.0);
  int spread = 0;
  slideLoadAndCheckEnergy(spread_def, 3, &spread);
  EXPECT_GE(spread, 3);  // each change took more than one frame
}

// Held vertices (incision lips, punctures) are simulated whatever the loads do,
// and stay so through the release that follows a load's removal.
TEST(LocalizedBody, HeldVerticesAreAlwaysSimulatedAndNeverReleased) {
  const Vessel& v = vessel();
  LocalizedBody lr(v.mesh, v.surface, LocalizedKind::kLR, {}, LocalizationDef{}, IntegratorDef{});
  const int held_a = 5 * v.def.around, held_b = 5 * v.def.around + 1;  // ring 5, far from the load on ring 28
  const int clamped = 0;                                              // ring 0: pinned, ignored
  lr.holdVertices({held_b, held_a, clamped, held_a});
  EXPECT_EQ(lr.heldVertices(), (std::vector<int>{held_a, held_b}));
  EXPECT_THROW(lr.holdVertices({-1}), InputError);
  EXPECT_THROW(lr.holdVertices({v.mesh.vertexCount()}), InputError);
  EXPECT_EQ(lr.heldVertices(), (std::vector<int>{held_a, held_b}));  // a rejected call changes nothing

  auto simulated = [&](int vertex) {
    const std::vector<int>& r = lr.regionVertices();
    return std::find(r.begin(), r.end(), vertex) != r.end();
  };
  // Unloaded: the held vertices alone make a region.
  ASSERT_TRUE(lr.step(1e-3).stable);
  EXPECT_TRUE(simulated(held_a) && simulated(held_b));
  EXPECT_FALSE(simulated(clamped));
  EXPECT_EQ(lr.regionVertices().size(), 2u);

  // Loaded far away: two disjoint regions, the held pair in one of them.
  lr.externalForces().col(570) = Vec3(-0.02, 0, 0);
  std::size_t loaded_size = 0;
  for (int f = 0; f < 30; ++f) {
    ASSERT_TRUE(lr.step(1e-3).stable);
    ASSERT_TRUE(simulated(held_a) && simulated(held_b)) << "frame " << f;
    loaded_size = std::max(loaded_size, lr.regionVertices().size());
  }
  EXPECT_TRUE(simulated(570));
  EXPECT_EQ(lr.regionReport().components, 2);

  // Unloaded again: everything else settles and is released; the held pair stays.
  lr.externalForces().setZero();
  for (int f = 0; f < 600 && lr.regionVertices().size() > 2; ++f) {
    ASSERT_TRUE(lr.step(1e-3).stable);
    ASSERT_TRUE(simulated(held_a) && simulated(held_b)) << "frame " << f << " after unloading";
  }
  std::printf("held: region %zu vertices loaded, %zu after release\n", loaded_size, lr.regionVertices().size());
  EXPECT_GT(loaded_size, 2u);
  EXPECT_EQ(lr.regionVertices().size(), 2u);

  // Once the hold ends, the settled pair goes too.
  lr.clearHeld();
  EXPECT_TRUE(lr.heldVertices().empty());
  for (int f = 0; f < 10; ++f) ASSERT_TRUE(lr.step(1e-3).stable);
  EXPECT_TRUE(lr.regionVertices().empty());
}

// The hybrid keeps a held vertex in its coupled system too, and a setRegion
// (which otherwise forces the region exactly) cannot drop it.
TEST(LocalizedBody, HybridKeepsHeldVerticesThroughSetRegion) {
  const Vessel& v = vessel();
  LocalizedBody hybrid(v.mesh, v.surface, LocalizedKind::kHybrid, calibration().fitted, LocalizationDef{}, IntegratorDef{});
  const int held = 10 * v.def.around + 3;
  hybrid.holdVertices({held});
  hybrid.setRegion({570, 571});
  const std::vector<int>& r = hybrid.regionVertices();
  EXPECT_EQ(r, (std::vector<int>{held, 570, 571}));
  hybrid.externalForces().col(570) = Vec3(-0.02, 0, 0);
  for (int f = 0; f < 10; ++f) ASSERT_TRUE(hybrid.step(1e-3).stable);
  EXPECT_NE(std::find(hybrid.regionVertices().begin(), hybrid.regionVertices().end(), held), hybrid.regionVertices().end());
  // Simulated, the held vertex follows the wall (it is not rebuilt from the
  // centerline): it has moved, yet stays within the load's deflection.
  const double moved = (hybrid.positions().col(held) - v.surface.rest_positions.col(held)).norm();
  const double peak = (hybrid.positions().col(570) - v.surface.rest_positions.col(570)).norm();
  EXPECT_GT(moved, 0.0);
  EXPECT_LT(moved, peak);
}

// Mounted stretched (tissue.prestretch): the surface, its unsimulated shape and
// the centerline start stretched, and with no load nothing moves (the
// centerline's uniform tension is in equilibrium between its pinned ends).
TEST(LocalizedBody, PrestretchMountsTheBodyStretched) {
  const Vessel& v = vessel();
  const AxialStretch stretch = axialStretch(v.mesh, 1.03);
  EXPECT_EQ(stretch.axis, Vec3::UnitZ());
  EXPECT_NEAR(stretch.centre, 0.5 * v.def.length, 1e-15);
  EXPECT_THROW(axialStretch(v.mesh, 2.0), InputError);
  EXPECT_THROW(axialStretch(v.mesh, std::nan("")), InputError);
  for (const LocalizedKind kind : {LocalizedKind::kLR, LocalizedKind::kHybrid}) {
    LocalizedBody body(v.mesh, v.surface, kind, calibration().fitted, LocalizationDef{}, IntegratorDef{});
    body.prestretch(stretch);
    const Points3 mounted = stretch.apply(v.surface.rest_positions);
    EXPECT_LT((body.positions() - mounted).cwiseAbs().maxCoeff(), 1e-15);
    for (int i = 0; i < v.mesh.vertexCount(); i += 11)
      EXPECT_LT((body.unsimulatedPosition(i) - mounted.col(i)).norm(), 1e-15) << i;
    for (int f = 0; f < 10; ++f) ASSERT_TRUE(body.step(1e-3).stable);
    EXPECT_LT((body.positions() - mounted).cwiseAbs().maxCoeff(), 1e-12);
  }
}

// An incision's sizes must describe an append-only edit of this body.
TEST(LocalizedBody, IncisionInputIsChecked) {
  const Vessel& v = vessel();
  LocalizedBody body(v.mesh, v.surface, LocalizedKind::kHybrid, calibration().fitted, LocalizationDef{}, IntegratorDef{});
  const Points3 x = v.surface.rest_positions, zero = Points3::Zero(3, x.cols());
  IncisionResult edit;
  EXPECT_THROW(body.applyIncision(v.mesh, v.surface, x.leftCols(10), zero, edit), InputError);
  edit.duplicates = {{5, 3}};  // a "copy" that is an old vertex
  EXPECT_THROW(body.applyIncision(v.mesh, v.surface, x, zero, edit), InputError);
  edit.duplicates.clear();
  edit.component_count = 2;  // pieces without labels
  EXPECT_THROW(body.applyIncision(v.mesh, v.surface, x, zero, edit), InputError);
  edit.component_count = 1;
  EXPECT_NO_THROW(body.applyIncision(v.mesh, v.surface, x, zero, edit));  // an edit that changed nothing
  ASSERT_TRUE(body.step(1e-3).stable);
}

// growth_step = 0 holds the region at initial_radius: one rebuild when the load
// arrives, none after, however much the boundary still moves.
TEST(LocalizedBody, ZeroGrowthStepKeepsTheRegionFixed) {
  const Vessel& v = vessel();
  const LocalizationDef fixed = fixedRegions(5e-3);
  LocalizedBody hybrid(v.mesh, v.surface, LocalizedKind::kHybrid, calibration().fitted, fixed, IntegratorDef{});
  const int loaded = 28 * v.def.around + 5;
  hybrid.externalForces().col(loaded) = Vec3(0, -0.02, 0);
  ASSERT_TRUE(hybrid.step(1e-3).stable);
  const int rebuilds = hybrid.regionReport().rebuilds;
  const int vertices = hybrid.regionReport().vertices;
  for (int f = 0; f < 100; ++f) ASSERT_TRUE(hybrid.step(1e-3).stable);
  EXPECT_EQ(hybrid.regionReport().rebuilds, rebuilds);
  EXPECT_EQ(hybrid.regionReport().vertices, vertices);
  EXPECT_GT(vertices, 20);
  EXPECT_LT(vertices, 120);
}

// growth_tolerance: the boundary fraction alone is scale-free (2 mm regions
// growing to 4 mm while the boundary moves more than 5% of the peak grow the
// same under GF 20 mN and 500 mN); with an absolute floor of 50 um only the
// load that bends the boundary by more than it grows its regions. Measured on
// the default vessel (docs/hybrid.md, "Growth with an absolute floor"): 20 mN
// keeps 87 region vertices, 500 mN grows to 366, and both then meet the GF
// goals (mid-span within 10% of the full model, outside motion >= 90% of the
// fully simulated hybrid's), which neither fixed size does at both loads.
TEST(LocalizedBody, GrowthToleranceGrowsOnlyUnderTheLargerLoad) {
  LocalizationDef relative;
  relative.initial_radius = 2e-3;
  relative.growth_step = 2e-3;
  relative.max_radius = 4e-3;
  LocalizationDef absolute = relative;
  absolute.growth_tolerance = 50e-6;
  std::vector<int> small_rel, large_rel, small_abs, large_abs;
  localizedUnderGlobalLoad(LocalizedKind::kHybrid, relative, 0.02, &small_rel);
  localizedUnderGlobalLoad(LocalizedKind::kHybrid, relative, 0.5, &large_rel);
  localizedUnderGlobalLoad(LocalizedKind::kHybrid, absolute, 0.02, &small_abs);
  localizedUnderGlobalLoad(LocalizedKind::kHybrid, absolute, 0.5, &large_abs);
  std::vector<int> fixed2;
  localizedUnderGlobalLoad(LocalizedKind::kHybrid, fixedRegions(2e-3), 0.02, &fixed2);
  std::printf("region vertices, 2 mm growing to 4 mm: relative only %zu (20 mN) / %zu (500 mN); with 50 um %zu / %zu; "
              "fixed 2 mm %zu\n", small_rel.size(), large_rel.size(), small_abs.size(), large_abs.size(), fixed2.size());
  EXPECT_EQ(small_rel.size(), large_rel.size());  // scale-free: the same growth at both loads
  EXPECT_GT(small_rel.size(), fixed2.size());     // and it did grow
  EXPECT_EQ(small_abs.size(), fixed2.size());     // the floor keeps 20 mN at 2 mm
  EXPECT_EQ(large_abs.size(), large_rel.size());  // and lets 500 mN grow to 4 mm

  const Vessel& v = vessel();
  LocalizationDef bad = absolute;
  bad.growth_tolerance = -1e-6;
  try {
    LocalizedBody body(v.mesh, v.surface, LocalizedKind::kHybrid, calibration().fitted, bad, IntegratorDef{});
    ADD_FAILURE() << "a negative growth_tolerance was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("growth_tolerance"), std::string::npos) << e.what();
  }
}

// A region change too large for one frame's budget is spread over frames: the
// old system (here the centerline alone, carrying the loads) keeps stepping
// while the new one is built and factored in slices. Its swap carries the state
// over exactly: nothing moves at the swap, and the step after it is the step
// of a body that made the same region at once from the same state (fast
// implicit: the prepared rest factor is the one the step would have made).
TEST(LocalizedBody, RegionChangeSpreadOverFramesCarriesTheStateExactly) {
  const Vessel& v = vessel();
  const LocalizationDef fixed = fixedRegions(5e-3, 100.0);
  const IntegratorDef fast = fastImplicit();
  auto make = [&] {
    LocalizedBody body(v.mesh, v.surface, LocalizedKind::kHybrid, calibration().fitted, fixed, fast);
    applyGlobalLoad(body.externalForces(), 0.05);
    return body;
  };
  LocalizedBody spread = make(), twin = make();
  const double dt = 1e-3;
  // The first frame starts the change and steps the centerline alone: the
  // loads reach the wall through it.
  ASSERT_TRUE(spread.step(dt).stable);
  ASSERT_TRUE(twin.step(dt).stable);
  EXPECT_TRUE(spread.regionChangePending());
  EXPECT_FALSE(spread.regionReport().rebuilt_this_step);
  EXPECT_TRUE(spread.regionVertices().empty());
  EXPECT_GT((spread.positions() - v.surface.rest_positions).cwiseAbs().maxCoeff(), 0.0);
  // Two more frames of slices, then the rest at once.
  for (int f = 0; f < 2; ++f) {
    ASSERT_TRUE(spread.step(dt).stable);
    ASSERT_TRUE(twin.step(dt).stable);
    ASSERT_TRUE(spread.regionChangePending()) << "frame " << f + 1;
  }
  EXPECT_EQ((spread.positions() - twin.positions()).cwiseAbs().maxCoeff(), 0.0);  // deterministic
  const Points3 x = spread.positions(), u = spread.velocities(), p = spread.centerlinePositions();
  spread.completeRegionChange(dt);
  EXPECT_FALSE(spread.regionChangePending());
  EXPECT_TRUE(spread.regionReport().rebuilt_this_step);
  EXPECT_EQ(spread.regionReport().rebuild_frames, 4);
  EXPECT_GT(spread.regionReport().vertices, 100);
  EXPECT_EQ((spread.positions() - x).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((spread.velocities() - u).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ((spread.centerlinePositions() - p).cwiseAbs().maxCoeff(), 0.0);
  // The same region made at once from the same state.
  twin.setRegion(spread.regionVertices());
  EXPECT_EQ(twin.regionVertices(), spread.regionVertices());
  for (int f = 0; f < 3; ++f) {
    ASSERT_TRUE(spread.step(dt).stable);
    ASSERT_TRUE(twin.step(dt).stable);
    EXPECT_EQ((spread.positions() - twin.positions()).cwiseAbs().maxCoeff(), 0.0) << "frame " << f;
    EXPECT_EQ((spread.velocities() - twin.velocities()).cwiseAbs().maxCoeff(), 0.0) << "frame " << f;
  }
  EXPECT_GT((spread.positions() - x).cwiseAbs().maxCoeff(), 0.0);
}

// prepare(dt) makes the system of no region (the centerline) ready, so a spread
// change's first frame factors nothing; with fast implicit the trajectory is the
// unprepared body's bit for bit.
TEST(LocalizedBody, PreparedBodyFactorsNothingInItsFirstFrame) {
  const Vessel& v = vessel();
  const LocalizationDef fixed = fixedRegions(2e-3, 40.0);
  const IntegratorDef fast = fastImplicit();
  LocalizedBody prepared(v.mesh, v.surface, LocalizedKind::kHybrid, calibration().fitted, fixed, fast);
  LocalizedBody plain(v.mesh, v.surface, LocalizedKind::kHybrid, calibration().fitted, fixed, fast);
  EXPECT_THROW(prepared.prepare(0.0), InputError);
  EXPECT_THROW(prepared.prepare(std::nan("")), InputError);
  prepared.prepare(1e-3);
  prepared.externalForces().col(570) = plain.externalForces().col(570) = Vec3(-0.02, 0, 0);
  for (int f = 0; f < 12; ++f) {
    const StepReport a = prepared.step(1e-3), b = plain.step(1e-3);
    ASSERT_TRUE(a.stable && b.stable);
    if (f == 0) {
      EXPECT_TRUE(prepared.regionChangePending());  // the centerline alone carries the load
      EXPECT_EQ(a.analyses, 0);
      EXPECT_EQ(a.factorisations, 0);
      EXPECT_EQ(b.analyses, 1);
    }
    EXPECT_EQ((prepared.positions() - plain.positions()).cwiseAbs().maxCoeff(), 0.0) << "frame " << f;
  }
  EXPECT_FALSE(prepared.regionChangePending());
  EXPECT_GT(prepared.regionReport().vertices, 0);
}

// A change within the budget is made in the frame that asks for it, as with an
// unbounded budget (0): the same trajectory, bit for bit.
TEST(LocalizedBody, RegionChangeWithinTheBudgetIsMadeInItsFrame) {
  const Vessel& v = vessel();
  const LocalizationDef fixed = fixedRegions(3e-3, 800.0), unbounded = fixedRegions(3e-3);
  const IntegratorDef fast = fastImplicit();
  LocalizedBody a(v.mesh, v.surface, LocalizedKind::kHybrid, calibration().fitted, fixed, fast);
  LocalizedBody b(v.mesh, v.surface, LocalizedKind::kHybrid, calibration().fitted, unbounded, fast);
  a.externalForces().col(570) = b.externalForces().col(570) = Vec3(-0.02, 0, 0);
  for (int f = 0; f < 20; ++f) {
    ASSERT_TRUE(a.step(1e-3).stable);
    ASSERT_TRUE(b.step(1e-3).stable);
    if (f == 0) {
      EXPECT_TRUE(a.regionReport().rebuilt_this_step);
      EXPECT_EQ(a.regionReport().rebuild_frames, 1);
    }
    EXPECT_FALSE(a.regionChangePending());
  }
  EXPECT_EQ((a.positions() - b.positions()).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(a.regionReport().rebuilds, b.regionReport().rebuilds);
  LocalizationDef bad = fixed;
  bad.change_budget_us = -1.0;
  EXPECT_THROW(LocalizedBody(v.mesh, v.surface, LocalizedKind::kHybrid, calibration().fitted, bad, fast), InputError);
}

// Two separate vessel ends in one mesh (the suture scene's): the hybrid's
// centerline is cut between them at construction, so a load on one end does not
// move the other through a centerline spanning the gap.
TEST(LocalizedBody, HybridOfTwoPiecesHasACenterlineCutBetweenThem) {
  VesselDef def;
  def.length = 10e-3;
  def.rings = 11;
  TriangleMesh a = makeVessel(def), mesh = a;
  const int n = a.vertexCount();
  mesh.vertices.conservativeResize(3, 2 * n);
  mesh.vertices.rightCols(n) = a.vertices;
  mesh.vertices.rightCols(n).row(2).array() += 15e-3;  // 5 mm gap
  for (const Triangle& t : a.triangles) mesh.triangles.push_back({t[0] + n, t[1] + n, t[2] + n});
  std::vector<std::uint8_t> pinned(2 * n, 0);
  for (int i = 0; i < 2 * n; ++i) pinned[i] = mesh.vertices(2, i) < 1e-9 || mesh.vertices(2, i) > 25e-3 - 1e-9;
  const MassSpringModel surface = buildSurfaceModel(mesh, MaterialDef{}, pinned, Vec3::Zero());
  CenterlineDef line = calibration().fitted;
  line.node_count = 0;
  LocalizedBody body(mesh, surface, LocalizedKind::kHybrid, line, LocalizationDef{}, IntegratorDef{});
  // Cut from the first piece's last loaded node to the second's first: the
  // unloaded nodes in the gap carry no spring.
  int cut = 0;
  for (int c = 0; c + 1 < body.centerline().real_count; ++c) cut += body.centerline().segmentCut(c);
  EXPECT_GE(cut, 1);
  EXPECT_LE(cut, 5);
  const int loaded = 8 * def.around + 3;  // near the first end's free (inner) end
  body.externalForces().col(loaded) = Vec3(0, -0.01, 0);
  for (int f = 0; f < 200; ++f) {
    const StepReport r = body.step(1e-3);
    ASSERT_TRUE(r.stable) << "frame " << f << ": " << r.failure;
  }
  double first = 0.0, second = 0.0;
  for (int i = 0; i < 2 * n; ++i) {
    const double moved = (body.positions().col(i) - surface.rest_positions.col(i)).norm();
    (i < n ? first : second) = std::max(i < n ? first : second, moved);
  }
  EXPECT_GT(first, 1e-5);
  EXPECT_LT(second, 1e-12);
}

// Ovalisation (docs/hybrid.md): fitted once for the file.
const OvalisationFit& ovalisationFit() {
  static const OvalisationFit f = fitOvalisation(vessel().mesh, vessel().surface);
  return f;
}
CenterlineDef ovalised() {
  CenterlineDef d = calibration().fitted;
  d.ovalisation_stiffness = ovalisationFit().stiffness;
  d.ovalisation_coupling = ovalisationFit().coupling;
  return d;
}

// The chain reproduces the surface's n = 2 amplitudes away from the load, and
// both fall off along the axis on either side.
TEST(LocalizedBody, OvalisationFitFollowsTheSurfacesProfile) {
  const OvalisationFit& f = ovalisationFit();
  std::printf("ovalisation fit: stiffness %.4g N/m, coupling %.4g N/m, rms log error %.3f (load at vertex %d, node %d)\n",
              f.stiffness, f.coupling, f.residual, f.load_vertex, f.load_node);
  EXPECT_GT(f.stiffness, 0.0);
  EXPECT_GT(f.coupling, 0.0);
  EXPECT_LT(f.residual, 0.2);
  for (int side : {-1, 1}) {
    for (int d = 1; d <= 10; ++d) {
      const int c = f.load_node + side * d;
      EXPECT_LT(f.surface_amplitude[c], f.surface_amplitude[c - side]) << "node " << c;
      EXPECT_LT(f.chain_amplitude[c], f.chain_amplitude[c - side]) << "node " << c;
      if (d >= 2) {
        EXPECT_NEAR(f.chain_amplitude[c] / f.surface_amplitude[c], 1.0, 0.35) << "node " << c;
      }
    }
  }
}

// A point load on small fixed regions: the rigid sections make the wall 23%
// too stiff against the same model fully simulated (Table 1); the ovalising
// sections take back most of it. The rebuilt wall beside the region moves with
// the region (no crease: the largest edge strain stays near the fully
// simulated one), and under GF the mid-span still follows the full model.
TEST(LocalizedBody, OvalisationSoftensSmallRegionsUnderAPointLoad) {
  const Vessel& v = vessel();
  const int vertex = ovalisationFit().load_vertex;
  const Points3 normals = vertexNormals(v.mesh.vertices, v.mesh.triangles);
  const Vec3 force = -0.02 * normals.col(vertex);
  auto indent = [&](const CenterlineDef& c, const LocalizationDef& l, Points3* x = nullptr, Points3* q = nullptr) {
    LocalizedBody body(v.mesh, v.surface, LocalizedKind::kHybrid, c, l, IntegratorDef{});
    body.externalForces().col(vertex) = force;
    body.solveStatic(1e-11);
    if (x) *x = body.positions();
    if (q) *q = body.ovalisation();
    return (body.positions().col(vertex) - v.surface.rest_positions.col(vertex)).dot(force.normalized());
  };
  LocalizationDef all;
  all.simulate_all = true;
  Points3 x_all, x_rigid, x_oval, q;
  const double full = indent(calibration().fitted, all, &x_all);
  const double rigid = indent(calibration().fitted, fixedRegions(2e-3), &x_rigid);
  const double oval = indent(ovalised(), fixedRegions(2e-3), &x_oval, &q);
  auto maxStrain = [&](const Points3& x) {
    double w = 0.0;
    const SpringSet& s = v.surface.springs;
    for (int e = 0; e < s.size(); ++e)
      w = std::max(w, std::abs((x.col(s.i[e]) - x.col(s.j[e])).norm() / s.rest_length[e] - 1.0));
    return w;
  };
  std::printf("LF 20 mN, 2 mm regions: rigid sections %+.1f%%, ovalising %+.1f%% against fully simulated; max edge strain %.2f%% / %.2f%% / %.2f%%\n",
              100 * (rigid / full - 1), 100 * (oval / full - 1), 100 * maxStrain(x_rigid), 100 * maxStrain(x_oval),
              100 * maxStrain(x_all));
  EXPECT_LT(rigid / full - 1, -0.18);
  EXPECT_GT(oval / full - 1, -0.12);
  EXPECT_LT(oval / full - 1, 0.05);
  EXPECT_LT(maxStrain(x_oval), 2.0 * maxStrain(x_all));
  const int node = ovalisationFit().load_node;
  EXPECT_GT(q.col(node).norm(), 0.0);
  EXPECT_LT(q.col(node + 8).norm(), 0.5 * q.col(node).norm());
  // GF 20 mN, the same regions: mid-span within the Hybrid issue's 10%.
  LocalizedBody body(v.mesh, v.surface, LocalizedKind::kHybrid, ovalised(), fixedRegions(2e-3), IntegratorDef{});
  applyGlobalLoad(body.externalForces(), 0.02);
  body.solveStatic(1e-11);
  EXPECT_NEAR(midSpan(body.positions()) / midSpan(surfaceUnderGlobalLoad(0.02)), 1.0, 0.10);
}

// Fast implicit steps the ovalised body to its own static solution (LF 50 mN,
// 2 mm regions), and a body without ovalisation keeps zero amplitudes.
TEST(LocalizedBody, OvalisedBodySettlesUnderFastImplicit) {
  const Vessel& v = vessel();
  const int vertex = ovalisationFit().load_vertex;
  const Points3 normals = vertexNormals(v.mesh.vertices, v.mesh.triangles);
  const Vec3 force = -0.05 * normals.col(vertex);
  LocalizedBody stat(v.mesh, v.surface, LocalizedKind::kHybrid, ovalised(), fixedRegions(2e-3), IntegratorDef{});
  stat.externalForces().col(vertex) = force;
  stat.solveStatic(1e-11);
  const double target = (stat.positions().col(vertex) - v.surface.rest_positions.col(vertex)).dot(force.normalized());
  LocalizedBody body(v.mesh, v.surface, LocalizedKind::kHybrid, ovalised(), fixedRegions(2e-3), fastImplicit());
  body.externalForces().col(vertex) = force;
  double d = 0.0;
  for (int f = 0; f < 60; ++f) {
    ASSERT_TRUE(body.step(1e-3).stable) << "frame " << f;
    d = (body.positions().col(vertex) - v.surface.rest_positions.col(vertex)).dot(force.normalized());
  }
  EXPECT_NEAR(d / target, 1.0, 0.01);
  EXPECT_GT(body.ovalisation().norm(), 0.0);
  LocalizedBody rigid(v.mesh, v.surface, LocalizedKind::kHybrid, calibration().fitted, fixedRegions(2e-3), fastImplicit());
  rigid.externalForces().col(vertex) = force;
  for (int f = 0; f < 5; ++f) rigid.step(1e-3);
  EXPECT_EQ(rigid.ovalisation().norm(), 0.0);
}

// The sliding load on ovalised 2 mm regions whose changes are spread (Table
// 1's 40 µs budget): the amplitudes carry over a change like the centerline.
TEST(LocalizedBody, OvalisedRegionsFollowASlidingLoadWithoutEnergyJumps) {
  const CenterlineDef c = ovalised();
  int spread = 0;
  slideLoadAndCheckEnergy(fixedRegions(2e-3, 40.0), 5, &spread, &c);
}

TEST(LocalizedBody, OvalisationInputIsChecked) {
  const Vessel& v = vessel();
  auto where = [&](double stiffness, double coupling) {
    CenterlineDef d = calibration().fitted;
    d.ovalisation_stiffness = stiffness;
    d.ovalisation_coupling = coupling;
    try {
      LocalizedBody body(v.mesh, v.surface, LocalizedKind::kHybrid, d, LocalizationDef{}, IntegratorDef{});
    } catch (const InputError& e) {
      return e.where();
    }
    return std::string("accepted");
  };
  EXPECT_EQ(where(-1.0, 0.0), "centerline.ovalisation_stiffness");
  EXPECT_EQ(where(std::nan(""), 0.0), "centerline.ovalisation_stiffness");
  EXPECT_EQ(where(1.0, -2.0), "centerline.ovalisation_stiffness");
  EXPECT_EQ(where(0.0, 5.0), "centerline.ovalisation_coupling");
  EXPECT_EQ(where(10.0, 100.0), "accepted");
  EXPECT_THROW(fitOvalisation(v.mesh, v.surface, 0, 0.0), InputError);
}

}  // namespace
}  // namespace sutura::tissue
