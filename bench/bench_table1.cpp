// Table 1 of the paper, measured: per-frame cost of the surface, LR and hybrid
// models under a local (LF) and a global (GF) load at 20, 50, 100 and 500 mN on
// the default 1142/2280 vessel with the default material, beside their
// localization and model errors, and btSoftBody on the same mesh, pins and
// loads. Writes docs/results/table1.md (pass an output path to override).
//
//   bench_table1 [frames=100] [out=docs/results/table1.md]
//
// Every frame is 1 ms. Times are wall µs per frame through the public World
// API; each is also given as a ratio to an in-run baseline, because this
// machine drifts up to 1.8x between runs. The baseline is a frozen copy of the
// first force pass (springs and hinges with std::atan2), not the library's
// computeForces: that one got faster, and a unit that moves with the code
// would hide exactly the gains the ratios are meant to show.
#include "softbody_baseline.hpp"

#include <sutura/engine/world.hpp>
#include <sutura/tissue/localized_body.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/vessel.hpp>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

using namespace sutura;
using Clock = std::chrono::steady_clock;

namespace {

constexpr int kLoadVertex = 570;  // mid-span, ring 28
constexpr double kForces[] = {0.020, 0.050, 0.100, 0.500};

struct Frames {
  double median = 0, p99 = 0, max = 0;
};
Frames summarise(std::vector<double> us) {
  Frames f;
  if (us.empty()) return f;
  std::sort(us.begin(), us.end());
  f.median = us[us.size() / 2];
  f.p99 = us[std::min(us.size() - 1, static_cast<std::size_t>(std::ceil(0.99 * us.size())) - 1)];
  f.max = us.back();
  return f;
}

SceneDef sceneFor(ModelKind model, bool local, double force, tissue::IntegratorKind kind,
                  const tissue::CenterlineDef& centerline, bool simulate_all = false) {
  SceneDef s;
  s.name = "table1";
  s.tissue.model = model;
  s.tissue.integrator.kind = kind;
  s.tissue.integrator.chord_iterations = 1;
  s.tissue.pins.push_back(PinDef{});
  s.tissue.centerline = centerline;
  s.tissue.localization.simulate_all = simulate_all;
  LoadDef load;
  if (local) {
    load.target = LoadDef::Target::kVertexNormal;
    load.vertex = kLoadVertex;
  } else {
    load.target = LoadDef::Target::kRandomVertices;
    load.count = 10;
    load.seed = 1;
    load.direction = Vec3(0, -1, 0);
  }
  load.force = force;
  s.loads.push_back(load);
  s.time_step = 1e-3;
  return s;
}

bench::NodeLoads nodeLoads(const tissue::TriangleMesh& mesh, const std::vector<std::uint8_t>& pinned, bool local,
                           double force) {
  return local ? bench::pointLoad(mesh, kLoadVertex, force) : bench::groupLoad(pinned, 10, 1, force, Vec3(0, -1, 0));
}

// Static solution of a model under a load: the full surface by Newton, LR and
// hybrid through their own body (its localization policy, or every vertex).
double staticDeflection(ModelKind model, const tissue::TriangleMesh& mesh, const tissue::MassSpringModel& surface,
                        const tissue::CenterlineDef& centerline, const bench::NodeLoads& loads, bool simulate_all) {
  if (model == ModelKind::kSurface) return bench::referenceStatic(surface, loads).deflection;
  tissue::LocalizationDef ldef;
  ldef.simulate_all = simulate_all;
  tissue::LocalizedBody body(mesh, surface,
                             model == ModelKind::kHybrid ? tissue::LocalizedKind::kHybrid : tissue::LocalizedKind::kLR,
                             centerline, ldef, tissue::IntegratorDef{});
  for (std::size_t k = 0; k < loads.vertices.size(); ++k) body.externalForces().col(loads.vertices[k]) = loads.forces[k];
  body.solveStatic(1e-11);
  return bench::loadedDeflection(body.positions(), surface.rest_positions, loads);
}

struct Run {
  bool halted = false;
  Frames frames;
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
  r.frames = summarise(us);
  std::ostringstream ss;
  for (auto& [name, v] : stage_us) ss << name << " " << static_cast<int>(summarise(v).median) << " ";
  r.stages = ss.str();
  return r;
}

// First frame from which the deflection stays within 1% of the target.
int framesToSettle(const std::vector<double>& d, double target) {
  int settled = -1;
  for (int k = static_cast<int>(d.size()) - 1; k >= 0; --k) {
    if (std::abs(d[k] - target) > 0.01 * std::abs(target)) break;
    settled = k + 1;
  }
  return settled;
}

// Period-2 oscillation: the last 20 frames alternate up/down at least 16 times
// with an amplitude above 1e-4 of the deflection.
bool periodTwo(const std::vector<double>& d) {
  if (d.size() < 22) return false;
  int flips = 0;
  double amplitude = 0;
  for (std::size_t k = d.size() - 20; k + 1 < d.size(); ++k) {
    const double a = d[k] - d[k - 1], b = d[k + 1] - d[k];
    if (a * b < 0) ++flips;
    amplitude = std::max(amplitude, std::abs(b));
  }
  return flips >= 16 && amplitude > 1e-4 * std::abs(d.back());
}

// The unit: one explicit spring + hinge force pass over the surface model as
// computeForces was first written (kept verbatim, glibc atan2 included).
void referenceForcePass(const tissue::MassSpringModel& model, const Points3& x, const Points3& v, Points3& f) {
  f.setZero(3, model.nodeCount());
  const tissue::SpringSet& s = model.springs;
  for (int e = 0; e < s.size(); ++e) {
    const int a = s.i[e], b = s.j[e];
    const Vec3 d = x.col(a) - x.col(b);
    const double len = d.norm();
    if (len <= 0.0) continue;
    const Vec3 u = d / len;
    const double magnitude = s.stiffness[e] * (len - s.rest_length[e]) + s.damping[e] * u.dot(v.col(a) - v.col(b));
    f.col(a) -= magnitude * u;
    f.col(b) += magnitude * u;
  }
  const tissue::BendingSet& bs = model.bending;
  std::array<Vec3, 4> g;
  for (int e = 0; e < bs.size(); ++e) {
    const auto& nd = bs.nodes[e];
    const Vec3 e0 = x.col(nd[0]), e1 = x.col(nd[1]), o0 = x.col(nd[2]), o1 = x.col(nd[3]);
    const Vec3 edge = e1 - e0;
    const double len = edge.norm();
    const Vec3 n0 = edge.cross(o0 - e0), n1 = (e0 - e1).cross(o1 - e1);
    const Vec3 a0 = n0 / n0.squaredNorm(), a1 = n1 / n1.squaredNorm();
    const Vec3 ehat = edge / len;
    g[2] = -len * a0;
    g[3] = -len * a1;
    g[0] = -((o0 - e1).dot(ehat) * a0 + (o1 - e1).dot(ehat) * a1);
    g[1] = (o0 - e0).dot(ehat) * a0 + (o1 - e0).dot(ehat) * a1;
    const double theta = std::atan2(n0.cross(n1).dot(ehat), n0.dot(n1));
    double rate = 0.0;
    for (int k = 0; k < 4; ++k) rate += g[k].dot(v.col(nd[k]));
    const double magnitude = bs.stiffness[e] * (theta - bs.rest_angle[e]) + bs.damping[e] * rate;
    for (int k = 0; k < 4; ++k) f.col(nd[k]) -= magnitude * g[k];
  }
}

const char* name(ModelKind m) { return m == ModelKind::kSurface ? "surface" : m == ModelKind::kLocalized ? "LR" : "hybrid"; }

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
      referenceForcePass(surface, x, v, f);
      unit.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
      t0 = Clock::now();
      tissue::computeForces(surface, x, v, fe, f);
      library.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
    }
    unit_us = summarise(unit).median;
    forces_us = summarise(library).median;
  }

  const auto t_cal = Clock::now();
  const tissue::CenterlineCalibration cal = tissue::calibrateCenterline(mesh, surface, tissue::LocalizationDef{});
  const double cal_ms = std::chrono::duration<double, std::milli>(Clock::now() - t_cal).count();

  // Model error: the small-load beam case (1 mN across the mid ring) against Timoshenko.
  const bench::NodeLoads beam = bench::ringLoad(28, 20, 1e-3, Vec3(0, -1, 0));
  const double timoshenko = bench::timoshenkoMidSpan(1e-3, material.youngs_modulus, material.thickness, 3e-3, 0.06);
  auto modelError = [&](ModelKind m) {
    return staticDeflection(m, mesh, surface, cal.fitted, beam, false) / timoshenko - 1.0;
  };

  std::ostringstream table;
  table << "| model | load | F (mN) | integrator | median µs | p99 µs | max µs | median/unit | p99/unit | settle frames (1%) | period-2 | deflection (mm) | own static (mm) | localization error, static | localization error, 50 ms | model error (beam) | stages (median µs) |\n";
  table << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (ModelKind model : {ModelKind::kSurface, ModelKind::kLocalized, ModelKind::kHybrid}) {
    const double model_error = modelError(model);
    for (bool local : {true, false}) {
      for (double F : kForces) {
        const bench::NodeLoads loads = nodeLoads(mesh, pinned, local, F);
        const double own_static = staticDeflection(model, mesh, surface, cal.fitted, loads, false);
        const double all_static =
            model == ModelKind::kSurface ? own_static : staticDeflection(model, mesh, surface, cal.fitted, loads, true);
        // The fastest integrator that settles within 1% of the model's own static solution.
        Run run;
        tissue::IntegratorKind used = tissue::IntegratorKind::kFastImplicit;
        int settle = -1;
        for (tissue::IntegratorKind kind : {tissue::IntegratorKind::kFastImplicit, tissue::IntegratorKind::kImplicitEuler}) {
          used = kind;
          run = runWorld(sceneFor(model, local, F, kind, cal.fitted), loads, frames);
          settle = run.halted ? -1 : framesToSettle(run.deflection, own_static);
          if (settle > 0) break;
        }
        double error_50ms = 0.0;
        if (model != ModelKind::kSurface && frames >= 50) {
          const Run all = runWorld(sceneFor(model, local, F, tissue::IntegratorKind::kImplicitEuler, cal.fitted, true), loads, 50);
          if (!all.halted && run.deflection.size() >= 50) error_50ms = run.deflection[49] / all.deflection[49] - 1.0;
        }
        char row[1024];
        std::snprintf(row, sizeof row,
                      "| %s | %s | %.0f | %s | %.0f | %.0f | %.0f | %.2f | %.2f | %s | %s | %.4f | %.4f | %+.1f%% | %+.1f%% | %+.1f%% | %s|\n",
                      name(model), local ? "LF" : "GF", F * 1e3, tissue::toString(used), run.frames.median,
                      run.frames.p99, run.frames.max, run.frames.median / unit_us, run.frames.p99 / unit_us,
                      settle > 0 ? std::to_string(settle).c_str() : (run.halted ? "halted" : "no"),
                      periodTwo(run.deflection) ? "yes" : "no", run.deflection.empty() ? 0.0 : run.deflection.back() * 1e3,
                      own_static * 1e3, 100 * (own_static / all_static - 1.0), 100 * error_50ms, 100 * model_error,
                      run.stages.c_str());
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
                      "| btSoftBody (%d it) | %s | %.0f | PBD | %.0f | %.0f | %.0f | %.2f | %.2f | %s | - | %.4f | %.4f (surface) | - | - | %+.1f%% | - |\n",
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
      << "- integrator: the first of fast_implicit, implicit_euler whose run settles within 1% of the model's own static solution.\n"
      << "- localization error: the model with its regions against the same model with every vertex simulated (static, converged; and at t = 50 ms).\n"
      << "- model error: 1 mN across the mid-span ring against the thin-walled tube (Timoshenko " << timoshenko * 1e3 << " mm).\n"
      << "- btSoftBody: fitted at LF 50 mN, 10 iterations: kLST " << fit.link_stiffness << ", mass " << fit.total_mass * 1e3
      << " g (" << fit.mass_ratio << "x the wall mass), fit residual " << fit.residual_relative << "; compared with the surface model's static deflection.\n\n"
      << table.str();
  std::ofstream(out_path) << doc.str();
  std::printf("%s", doc.str().c_str());
  return 0;
}
