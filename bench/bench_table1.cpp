// Table 1 of the paper, measured: per-frame cost of the surface, LR and hybrid
// models under a local (LF) and a global (GF) load at 20, 50, 100 and 500 mN on
// the default 1142/2280 vessel with the default material, beside their
// localization and model errors, and btSoftBody on the same mesh, pins and
// loads. The hybrid appears twice: with the default localization policy
// (regions grown from 4 mm while their boundary moves) and with fixed 5 mm
// regions (initial_radius 5 mm, growth_step 0): of the fixed sizes that met
// the LF time target in bench_region_sweep, the one with the smallest
// localization error; and with fixed 2 mm regions, the smallest size of the
// sweep's grid whose static GF rows meet the Hybrid issue's two accuracy goals
// (mid-span within 10% of the full model, outside motion >= 90%) at 20, 50 and
// 100 mN (docs/hybrid.md, "Region size under a global load"). Each fixed size
// also with its region changes spread over frames. Writes
// docs/results/table1.md (pass an output path to override).
//
//   bench_table1 [frames=100] [out=docs/results/table1.md]
//
// Every frame is 1 ms. Times are wall µs per frame through the public World
// API; each is also given as a ratio to an in-run baseline, because this
// machine drifts up to 1.8x between runs. The baseline is a frozen copy of the
// first force pass (springs and hinges with std::atan2), not the library's
// computeForces: that one got faster, and a unit that moves with the code
// would hide exactly the gains the ratios are meant to show.
#include "bench_common.hpp"
#include "softbody_baseline.hpp"

#include <sutura/engine/world.hpp>
#include <sutura/tissue/localized_body.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/vessel.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>
#include <vector>

using namespace sutura;
using Clock = std::chrono::steady_clock;

namespace {

using bench::kLoadVertex;  // mid-span, ring 28
constexpr double kForces[] = {0.020, 0.050, 0.100, 0.500};
using bench::kMidRing;  // the mid-span ring of the default vessel

// A row group of the table: a model and, for LR and hybrid, its region policy.
struct Variant {
  ModelKind model = ModelKind::kSurface;
  const char* label = "";
  tissue::LocalizationDef localization;
  bool ovalised = false;  // hybrid: with the fitted ovalisation (CenterlineDef::ovalisation_*)
};

// The hybrid with fixed regions: every region keeps initial_radius (growth_step
// 0 disables growth), so it is built once per load and never rebuilt.
tissue::LocalizationDef fixedRegions(double radius) {
  tissue::LocalizationDef d;
  d.initial_radius = radius;
  d.growth_step = 0.0;
  return d;
}

// The same, with region changes spread over frames (LocalizationDef::change_budget_us).
tissue::LocalizationDef spreadRegions(double radius, double budget_us) {
  tissue::LocalizationDef d = fixedRegions(radius);
  d.change_budget_us = budget_us;
  return d;
}

tissue::LocalizationDef everyVertex() {
  tissue::LocalizationDef d;
  d.simulate_all = true;
  return d;
}

bench::NodeLoads nodeLoads(const tissue::TriangleMesh& mesh, const std::vector<std::uint8_t>& pinned, bool local,
                           double force) {
  return local ? bench::pointLoad(mesh, kLoadVertex, force) : bench::groupLoad(pinned, 10, 1, force, Vec3(0, -1, 0));
}

tissue::LocalizedKind kindOf(ModelKind m) {
  return m == ModelKind::kHybrid ? tissue::LocalizedKind::kHybrid : tissue::LocalizedKind::kLR;
}

// Static solution of a model under a load: the full surface by Newton, LR and
// hybrid through their own body (its localization policy, or every vertex).
double staticDeflection(ModelKind model, const tissue::TriangleMesh& mesh, const tissue::MassSpringModel& surface,
                        const tissue::CenterlineDef& centerline, const bench::NodeLoads& loads,
                        const tissue::LocalizationDef& ldef) {
  if (model == ModelKind::kSurface) return bench::referenceStatic(surface, loads).deflection;
  return bench::localizedStatic(kindOf(model), mesh, surface, centerline, loads, ldef).deflection;
}

// The full surface model's static positions under the loads (Newton, 1e-11,
// as bench::referenceStatic).
Points3 surfaceStaticPositions(const tissue::MassSpringModel& surface, const bench::NodeLoads& loads) {
  tissue::MassSpringState state = tissue::makeState(surface);
  state.f_ext.setZero();
  for (std::size_t k = 0; k < loads.vertices.size(); ++k) state.f_ext.col(loads.vertices[k]) += loads.forces[k];
  tissue::solveStatic(surface, state, 1e-11);
  return state.x;
}

// Mid-span deflection: the mean displacement of the mid ring's vertices along
// the loads' summed direction (-y under GF, as the Hybrid issue's unit test
// measures it; the inward normal of the loaded vertex under LF), m.

struct Run {
  bool halted = false;
  bench::FrameStats frames;
  std::vector<double> deflection;  // per frame
  std::string stages;  // median µs per stage
};

Run runWorld(const SceneDef& scene, const bench::NodeLoads& loads, int frames) {
  World world(scene);
  Run r;
  std::vector<double> us;
  std::vector<std::pair<std::string, std::vector<double>>> stage_us;
  const Points3 rest_x = *world.renderData().positions;
  for (int f = 0; f < frames; ++f) {
    if (!world.step()) {
      r.halted = true;
      break;
    }
    const Profile& p = world.lastProfile();
    us.push_back(p.total_us);
    for (const Profile::Stage& s : p.stages) {
      auto it = std::find_if(stage_us.begin(), stage_us.end(), [&](auto& e) { return e.first == s.name; });
      if (it == stage_us.end()) {
        stage_us.emplace_back(s.name, std::vector<double>{});
        it = stage_us.end() - 1;
      }
      it->second.push_back(s.microseconds);
    }
    r.deflection.push_back(bench::loadedDeflection(*world.renderData().positions, rest_x, loads));
  }
  r.frames = bench::summariseFrames(us);
  std::ostringstream ss;
  for (auto& [name, v] : stage_us) ss << name << " " << static_cast<int>(bench::summariseFrames(v).median) << " ";
  r.stages = ss.str();
  return r;
}

std::string percent(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%+.1f%%", 100 * v);
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  const int frames = argc > 1 ? std::max(30, std::atoi(argv[1])) : 100;
  const std::string out_path = argc > 2 ? argv[2] : std::string(SUTURA_SOURCE_DIR) + "/docs/results/table1.md";

  const tissue::TriangleMesh mesh = tissue::makeVessel();
  const std::vector<std::uint8_t> pinned = bench::clampedEnds(mesh);
  const tissue::MaterialDef material;
  const tissue::MassSpringModel surface = tissue::buildSurfaceModel(mesh, material, pinned, Vec3::Zero());

  // In-run baseline: the frozen force pass (the unit), and beside it the library's computeForces.
  double unit_us = 0, forces_us = 0;
  {
    Points3 f, x = surface.rest_positions, v = Points3::Zero(3, surface.nodeCount()), fe = v;
    std::vector<double> unit, library;
    for (int k = 0; k < 300; ++k) {
      auto t0 = Clock::now();
      bench::referenceForcePass(surface, x, v, f);
      unit.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
      t0 = Clock::now();
      tissue::computeForces(surface, x, v, fe, f);
      library.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
    }
    unit_us = bench::summariseFrames(unit).median;
    forces_us = bench::summariseFrames(library).median;
  }

  const auto t_cal = Clock::now();
  const tissue::CenterlineCalibration cal = tissue::calibrateCenterline(mesh, surface, tissue::LocalizationDef{});
  const double cal_ms = std::chrono::duration<double, std::milli>(Clock::now() - t_cal).count();
  const auto t_oval = Clock::now();
  const tissue::OvalisationFit oval = tissue::fitOvalisation(mesh, surface);
  const double oval_ms = std::chrono::duration<double, std::milli>(Clock::now() - t_oval).count();
  tissue::CenterlineDef ovalised = cal.fitted;
  ovalised.ovalisation_stiffness = oval.stiffness;
  ovalised.ovalisation_coupling = oval.coupling;

  // Model error: the small-load beam case (1 mN across the mid ring) against Timoshenko.
  const bench::NodeLoads beam = bench::ringLoad(28, 20, 1e-3, Vec3(0, -1, 0));
  const double timoshenko = bench::timoshenkoMidSpan(1e-3, material.youngs_modulus, material.thickness, 3e-3, 0.06);
  auto modelError = [&](ModelKind m, const tissue::CenterlineDef& centerline, const tissue::LocalizationDef& ldef) {
    return staticDeflection(m, mesh, surface, centerline, beam, ldef) / timoshenko - 1.0;
  };

  const std::vector<Variant> variants = {{ModelKind::kSurface, "surface", {}},
                                         {ModelKind::kLocalized, "LR", {}},
                                         {ModelKind::kHybrid, "hybrid", {}},
                                         {ModelKind::kHybrid, "hybrid, 5 mm regions", fixedRegions(5e-3)},
                                         {ModelKind::kHybrid, "hybrid, 5 mm regions, changes spread", spreadRegions(5e-3, 800.0)},
                                         {ModelKind::kHybrid, "hybrid, 2 mm regions", fixedRegions(2e-3)},
                                         {ModelKind::kHybrid, "hybrid, 2 mm regions, changes spread", spreadRegions(2e-3, 40.0)},
                                         {ModelKind::kHybrid, "hybrid, 5 mm regions, ovalised, changes spread", spreadRegions(5e-3, 800.0), true},
                                         {ModelKind::kHybrid, "hybrid, 2 mm regions, ovalised, changes spread", spreadRegions(2e-3, 40.0), true}};

  // Per load case (LF then GF, each force): the full surface model's static
  // positions, and per localized model its fully simulated static solution and
  // t = 50 ms run. Both hybrid variants share them: with every vertex simulated
  // the region policy plays no part.
  struct Reference {
    bool ready = false;
    bench::LocalizedStatic all;
    Run all_run;
  };
  constexpr int kCases = 2 * static_cast<int>(std::size(kForces));
  std::vector<Points3> surface_x(kCases);
  std::vector<Reference> lr_reference(kCases), hybrid_reference(kCases);

  std::ostringstream table;
  table << "| model | load | F (mN) | integrator | median µs | p99 µs | max µs | median/unit | p99/unit | settle frames (1%) | period-2 | deflection (mm) | own static (mm) | localization error, static | localization error, 50 ms | model error (beam) | mid-span vs full model | outside-region motion / fully simulated | stages (median µs) |\n";
  table << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const Variant& variant : variants) {
    const ModelKind model = variant.model;
    const tissue::CenterlineDef& centerline = variant.ovalised ? ovalised : cal.fitted;
    const double model_error = modelError(model, centerline, variant.localization);
    int case_index = 0;
    for (bool local : {true, false}) {
      for (double F : kForces) {
        const int c = case_index++;
        const bench::NodeLoads loads = nodeLoads(mesh, pinned, local, F);
        double own_static = 0.0, all_static = 0.0;
        std::string mid_span = "-", outside = "-";
        Reference* reference = nullptr;
        if (model == ModelKind::kSurface) {
          own_static = all_static = staticDeflection(model, mesh, surface, centerline, loads, variant.localization);
        } else {
          reference = &(model == ModelKind::kHybrid ? hybrid_reference : lr_reference)[c];
          if (!reference->ready) {
            reference->all = bench::localizedStatic(kindOf(model), mesh, surface, cal.fitted, loads, everyVertex());
            if (frames >= 50) {
              reference->all_run = runWorld(
                  bench::sceneFor("table1", model, local, F, tissue::IntegratorKind::kImplicitEuler, cal.fitted, everyVertex()), loads, 50);
            }
            reference->ready = true;
          }
          if (surface_x[c].size() == 0) surface_x[c] = surfaceStaticPositions(surface, loads);
          const bench::LocalizedStatic own =
              bench::localizedStatic(kindOf(model), mesh, surface, centerline, loads, variant.localization);
          own_static = own.deflection;
          all_static = reference->all.deflection;
          mid_span = percent(bench::midSpanDeflection(own.x, surface.rest_positions, loads) /
                                 bench::midSpanDeflection(surface_x[c], surface.rest_positions, loads) -
                             1.0);
          const double moved = bench::outsideMotion(own, reference->all, surface);
          char b[64];
          if (moved < 0) {
            std::snprintf(b, sizeof b, "- (none outside)");
          } else {
            std::snprintf(b, sizeof b, "%.1f%% (%zu in regions)", 100 * moved, own.region.size());
          }
          outside = b;
        }
        // The fastest integrator that settles within 1% of the model's own static solution.
        Run run;
        bench::IntegratorChoice used = bench::kIntegratorChoices[0];
        int settle = -1;
        for (const bench::IntegratorChoice& c : bench::kIntegratorChoices) {
          used = c;
          SceneDef scene = bench::sceneFor("table1", model, local, F, c.kind, centerline, variant.localization);
          scene.tissue.integrator.substeps = c.substeps;
          run = runWorld(scene, loads, frames);
          settle = run.halted ? -1 : bench::framesToSettle(run.deflection, own_static);
          if (settle > 0) break;
        }
        const std::string integrator = bench::integratorLabel(used.kind, used.substeps);
        double error_50ms = 0.0;
        if (reference != nullptr && frames >= 50) {
          const Run& all = reference->all_run;
          if (!all.halted && run.deflection.size() >= 50) error_50ms = run.deflection[49] / all.deflection[49] - 1.0;
        }
        char row[1024];
        std::snprintf(row, sizeof row,
                      "| %s | %s | %.0f | %s | %.0f | %.0f | %.0f | %.2f | %.2f | %s | %s | %.4f | %.4f | %+.1f%% | %+.1f%% | %+.1f%% | %s | %s | %s|\n",
                      variant.label, local ? "LF" : "GF", F * 1e3, integrator.c_str(), run.frames.median,
                      run.frames.p99, run.frames.max, run.frames.median / unit_us, run.frames.p99 / unit_us,
                      settle > 0 ? std::to_string(settle).c_str() : (run.halted ? "halted" : "no"),
                      bench::periodTwo(run.deflection) ? "yes" : "no", run.deflection.empty() ? 0.0 : run.deflection.back() * 1e3,
                      own_static * 1e3, 100 * (own_static / all_static - 1.0), 100 * error_50ms, 100 * model_error,
                      mid_span.c_str(), outside.c_str(), run.stages.c_str());
        table << row;
        std::fprintf(stderr, "%s", row);
      }
    }
  }

  // btSoftBody on the same mesh, pins and loads, fitted at LF 50 mN, 10 iterations.
  bench::SoftBodyBaselineDef sdef;
  sdef.total_mass = surface.totalMass();
  sdef.damping = std::min(1.0, 2.0 * material.damping_ratio * 405.0 * 1e-3);
  sdef.iterations = 10;
  const bench::NodeLoads fit_loads = nodeLoads(mesh, pinned, true, 0.050);
  const bench::FitResult fit = bench::fitToReference(mesh, pinned, sdef, fit_loads, bench::referenceStatic(surface, fit_loads).deflection);
  sdef.link_stiffness = fit.link_stiffness;
  sdef.total_mass = fit.total_mass;
  for (int iterations : {1, 10}) {
    sdef.iterations = iterations;
    bench::SoftBodyBaselineDef beam_def = sdef;
    const bench::CaseResult beam_run = bench::runCase(mesh, pinned, beam_def, beam, std::max(frames, 300));
    const double sb_model_error = beam_run.deflection / timoshenko - 1.0;
    for (bool local : {true, false}) {
      for (double F : kForces) {
        const bench::NodeLoads loads = nodeLoads(mesh, pinned, local, F);
        const double reference = bench::referenceStatic(surface, loads).deflection;
        const bench::CaseResult c = bench::runCase(mesh, pinned, sdef, loads, std::max(frames, 300));
        char row[1024];
        std::snprintf(row, sizeof row,
                      "| btSoftBody (%d it) | %s | %.0f | PBD | %.0f | %.0f | %.0f | %.2f | %.2f | %s | - | %.4f | %.4f (surface) | - | - | %+.1f%% | - | - | - |\n",
                      iterations, local ? "LF" : "GF", F * 1e3, c.times.median_us, c.times.p99_us, c.times.max_us,
                      c.times.median_us / unit_us, c.times.p99_us / unit_us, bench::toString(c.settling),
                      c.deflection * 1e3, reference * 1e3, 100 * sb_model_error);
        table << row;
        std::fprintf(stderr, "%s", row);
      }
    }
  }

  std::ostringstream doc;
  doc << "# Table 1, measured\n\n"
      << "Generated by `bench_table1 " << frames << "` (with `scripts/table1-medians`: the last of its runs, then the medians); do not edit by hand. Default vessel (1142 vertices, "
         "2280 triangles), default material, both ends clamped, 1 ms frames, step loads from t = 0. LF: one vertex ("
      << kLoadVertex << ") along its inward normal; GF: 10 vertices drawn with seed 1 along -y, the force split equally.\n\n"
      << "- unit (in-run baseline) = one explicit spring + hinge force pass over the whole surface model, as first written "
         "(a frozen copy in the bench): " << unit_us << " µs; the library's computeForces on the same model: " << forces_us
      << " µs (" << unit_us / forces_us << "x faster).\n"
      << "- hybrid centerline calibrated in " << cal_ms << " ms: " << cal.fitted.node_count << " nodes, stretch "
      << cal.fitted.stretch_stiffness << " N/m, bending " << cal.fitted.bending_stiffness << " N/m, radial "
      << cal.fitted.radial_stiffness << " N/m; fit residuals: stretch " << cal.stretch_residual << ", bending (whole hybrid) "
      << cal.bending_residual << ", indentation " << cal.indentation_residual << ".\n"
      << "- integrator: the first of fast_implicit, fast_implicit at 2 substeps (\"x2\"), linearly_implicit, implicit_euler whose run settles within 1% of the model's own static solution.\n"
      << "- localization error: the model with its regions against the same model with every vertex simulated (static, converged; and at t = 50 ms).\n"
      << "- model error: 1 mN across the mid-span ring against the thin-walled tube (Timoshenko " << timoshenko * 1e3 << " mm).\n"
      << "- hybrid, 5 mm regions: the same hybrid model and calibration with fixed regions (initial_radius 5 mm, "
         "growth_step 0): one region per loaded vertex, built on the first frame and never grown (docs/results/region_sweep.md "
         "chose the size). Its fully simulated reference is the hybrid's. **Changes spread**: the same regions with "
         "change_budget_us 800: a region change is built and factored in slices of about 800 µs of estimated work a "
         "frame while the old system steps (before the first region, the centerline alone, carrying the loads), "
         "then swapped in (docs/hybrid.md, \"Region changes spread over frames\").\n"
      << "- hybrid, 2 mm regions: the same with initial_radius 2 mm: the smallest fixed size of the region sweep's grid "
         "(2, 3, 4, 5, 6, 8, 16 mm) whose static GF rows meet both accuracy goals below at 20, 50 and 100 mN (docs/hybrid.md, "
         "\"Region size under a global load\"); its changes spread with change_budget_us 40.\n"
      << "- ovalised: the same regions and spread changes, the centerline with ovalisation (docs/hybrid.md, "
         "\"Ovalisation\"): fitOvalisation in " << oval_ms << " ms, stiffness " << oval.stiffness << " N/m, coupling "
      << oval.coupling << " N/m, rms log error " << oval.residual << " (load at vertex " << oval.load_vertex
      << "). Their fully simulated reference is the hybrid's (with every vertex simulated the amplitudes carry nothing).\n"
      << "- mid-span vs full model (LR and hybrid): static; the mean displacement of the mid-span ring's vertices (ring "
      << kMidRing << ") along the load against the full surface model's. The Hybrid issue's target is under GF, within 10%.\n"
      << "- outside-region motion (LR and hybrid): static; the summed displacement of the free vertices outside every "
         "region against the same vertices' in the same model fully simulated (for LR that is the surface model), with "
         "the number of region vertices. The Hybrid issue's target is at least 90%.\n"
      << "- btSoftBody: fitted at LF 50 mN, 10 iterations: kLST " << fit.link_stiffness << ", mass " << fit.total_mass * 1e3
      << " g (" << fit.mass_ratio << "x the wall mass), fit residual " << fit.residual_relative << "; compared with the surface model's static deflection.\n\n"
      << table.str();
  std::ofstream(out_path) << doc.str();
  std::printf("%s", doc.str().c_str());
  return 0;
}
