// Table 1, Bullet baseline: btSoftBody (double precision) on the default vessel,
// fitted to our surface model, under the engine's LF and GF loads.
// Prints markdown: self-checks, the fit, a per-case table, the beam case.
// Run: bench_softbody [frames=2000]
//
// Every timing is also given as a ratio to an in-run unit, the median time of one
// explicit force evaluation of our surface model (tissue::computeForces on the
// default vessel), because this machine's speed drifts up to 1.8x between runs.
#include "softbody_baseline.hpp"

#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/vessel.hpp>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <set>
#include <string>
#include <vector>

namespace {

using namespace sutura;
using namespace sutura::bench;

constexpr int kLoadedVertex = 570;  // mid-span vertex of the default vessel (ring 28)
constexpr int kGroupCount = 10;
constexpr std::uint64_t kGroupSeed = 1;
constexpr double kFitForce = 50e-3;  // N
constexpr int kFitIterations = 10;
constexpr double kBeamForce = 1e-3;  // N, the small-load beam case

double medianForceEvaluationUs(const tissue::MassSpringModel& model, int repeats) {
  const tissue::MassSpringState state = tissue::makeState(model);
  Points3 f(3, model.nodeCount());
  std::vector<double> us;
  us.reserve(repeats);
  using Clock = std::chrono::steady_clock;
  for (int k = 0; k < repeats / 10; ++k) tissue::computeForces(model, state.x, state.v, state.f_ext, f);  // warm up
  for (int k = 0; k < repeats; ++k) {
    const auto t0 = Clock::now();
    tissue::computeForces(model, state.x, state.v, state.f_ext, f);
    us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
  }
  return summarise(us).median_us;
}

int failures = 0;
void check(bool ok, const std::string& what) {
  std::printf("- self-check %s: %s\n", ok ? "ok" : "FAILED", what.c_str());
  failures += !ok;
}

std::string mm(double m) {
  char b[32];
  std::snprintf(b, sizeof b, "%.4f", m * 1e3);
  return b;
}
std::string pct(double rel) {
  char b[32];
  std::snprintf(b, sizeof b, "%+.1f%%", 100 * rel);
  return b;
}

// The error of a case against a reference, as text: never NaN.
std::string errorText(const CaseResult& r, double reference, bool reference_ok) {
  if (r.settling == Settling::kNonFinite) return "non-finite at frame " + std::to_string(r.nonfinite_frame);
  if (!reference_ok) return "n/a (reference not converged)";
  return pct((r.deflection - reference) / reference);
}

}  // namespace

int main(int argc, char** argv) {
  const int frames = argc > 1 ? std::atoi(argv[1]) : 2000;
  if (frames < 10) {
    std::fprintf(stderr, "frames must be >= 10\n");
    return 2;
  }
  const tissue::VesselDef vessel;
  const tissue::TriangleMesh mesh = tissue::makeVessel(vessel);
  const std::vector<std::uint8_t> pinned = clampedEnds(mesh);
  const tissue::MaterialDef material;
  tissue::MaterialMapping mapping;
  const tissue::MassSpringModel model = tissue::buildSurfaceModel(mesh, material, pinned, Vec3::Zero(), &mapping);
  const double dt = 1e-3;

  std::printf("# bench_softbody: btSoftBody (Bullet %d, double) baseline on the default vessel\n\n", btGetVersion());
  const double unit_us = medianForceEvaluationUs(model, 5000);
  std::printf("in-run unit: one tissue::computeForces on the vessel (%d nodes, %d springs, %d hinges): median %.2f us\n\n",
              model.nodeCount(), model.springs.size(), model.bending.size(), unit_us);

  // Damping: kDP removes a fraction kDP of the velocity per frame, a nodal drag of
  // rate kDP/dt. Matching the surface model's damping ratio on its reference mode
  // (2 zeta omega = kDP / dt) gives kDP = 2 zeta omega dt.
  SoftBodyBaselineDef def;
  def.total_mass = mapping.total_mass;
  def.damping = 2 * material.damping_ratio * mapping.reference_frequency * dt;
  def.iterations = kFitIterations;
  def.bending_constraints = true;
  def.time_step = dt;

  // --- self-checks -------------------------------------------------------------
  std::printf("## Self-checks\n\n");
  const NodeLoads lf_fit = pointLoad(mesh, kLoadedVertex, kFitForce);
  const NodeLoads gf_probe = groupLoad(pinned, kGroupCount, kGroupSeed, kFitForce, Vec3(0, -1, 0));
  {
    SoftBodyBaseline body(mesh, pinned, def);
    double max_rest_gap = 0.0;
    for (int i = 0; i < mesh.vertexCount(); ++i) max_rest_gap = std::max(max_rest_gap, (body.position(i) - mesh.vertices.col(i)).norm());
    check(body.nodeCount() == mesh.vertexCount() && max_rest_gap == 0.0, "node i is vertex i at rest (" +
          std::to_string(body.nodeCount()) + " nodes)");
    check(body.edgeLinkCount() == static_cast<int>(tissue::buildEdges(mesh).size()),
          "CreateFromTriMesh links = mesh edges (" + std::to_string(body.edgeLinkCount()) + "), with bending constraints " +
              std::to_string(body.linkCount()));
    double free_mass = 0.0;
    for (int i = 0; i < model.nodeCount(); ++i) free_mass += pinned[i] ? 0.0 : model.mass[i];
    check(std::abs(body.totalMass() - free_mass) < 1e-12 * free_mass,
          "free-node mass equals the surface model's (" + std::to_string(body.totalMass() * 1e3) + " g of wall mass " +
              std::to_string(mapping.total_mass * 1e3) + " g)");
    for (int f = 0; f < 200; ++f) body.step();
    double drift = 0.0;
    for (int i = 0; i < mesh.vertexCount(); ++i) drift = std::max(drift, (body.position(i) - mesh.vertices.col(i)).norm());
    check(drift < 1e-12, "unloaded: 200 frames leave every node within 1e-12 m of rest (max " + std::to_string(drift) + " m)");
  }
  {
    std::set<int> distinct(gf_probe.vertices.begin(), gf_probe.vertices.end());
    bool all_free = true;
    for (int v : gf_probe.vertices) all_free = all_free && !pinned[v];
    std::string list;
    for (int v : gf_probe.vertices) {
      list += ' ';  // two appends: GCC 12 warns falsely (-Wrestrict) on " " + std::string
      list += std::to_string(v);
    }
    check(distinct.size() == kGroupCount && all_free, "GF draw (seed 1): 10 distinct free vertices:" + list);
    // The draw is the engine's: re-derive the first pick by hand.
    std::vector<int> free;
    for (int i = 0; i < mesh.vertexCount(); ++i) if (!pinned[i]) free.push_back(i);
    std::mt19937_64 rng(kGroupSeed);
    check(gf_probe.vertices[0] == free[rng() % free.size()], "GF first vertex = free[mt19937_64(1)() % free.size()]");
  }
  check(!pinned[kLoadedVertex] && std::abs(mesh.vertices(2, kLoadedVertex) - vessel.length / 2) < 1e-12,
        "vertex 570 is free and at mid-span z = L/2");
  {
    SoftBodyBaseline body(mesh, pinned, def);
    body.setLoads(lf_fit);
    for (int f = 0; f < 200; ++f) body.step();
    double pin_motion = 0.0;
    for (int i = 0; i < mesh.vertexCount(); ++i) {
      if (pinned[i]) pin_motion = std::max(pin_motion, (body.position(i) - mesh.vertices.col(i)).norm());
    }
    check(pin_motion == 0.0, "pinned nodes (mass 0) do not move under LF 50 mN");
  }
  {
    // btSoftBody sees only F dt^2 / m: (F, s m) and (F / s, m) must give the same motion.
    SoftBodyBaselineDef heavy = def;
    heavy.total_mass = 7.0 * def.total_mass;
    const NodeLoads weak = pointLoad(mesh, kLoadedVertex, kFitForce / 7.0);
    SoftBodyBaseline a(mesh, pinned, heavy), b(mesh, pinned, def);
    a.setLoads(lf_fit);
    b.setLoads(weak);
    for (int f = 0; f < 100; ++f) {
      a.step();
      b.step();
    }
    const double da = a.deflection(lf_fit), db = b.deflection(weak);
    check(std::abs(da - db) <= 1e-9 * std::abs(db), "mass x7 under F equals wall mass under F/7 after 100 frames (" +
                                                         mm(da) + " vs " + mm(db) + " mm)");
  }
  const double timoshenko = timoshenkoMidSpan(kBeamForce, material.youngs_modulus, material.thickness, vessel.radius, vessel.length);
  const NodeLoads beam = ringLoad(vessel.rings / 2, vessel.around, kBeamForce, Vec3(0, -1, 0));
  const ReferenceSolution beam_ref = referenceStatic(model, beam);
  check(beam_ref.converged && std::abs(beam_ref.deflection / timoshenko - 1) < 0.15,
        "surface model beam case " + mm(beam_ref.deflection) + " mm vs Timoshenko " + mm(timoshenko) +
            " mm (docs/material.md: ratio 0.894)");
  std::printf("\n");

  // --- fit ---------------------------------------------------------------------
  const ReferenceSolution fit_ref = referenceStatic(model, lf_fit);
  std::printf("## Fit (LF %.0f mN on vertex %d, %d iterations, kDP %.3f, dt %.0f ms, wall mass %.4f g)\n\n",
              kFitForce * 1e3, kLoadedVertex, kFitIterations, def.damping, dt * 1e3, mapping.total_mass * 1e3);
  const auto fit_t0 = std::chrono::steady_clock::now();
  const FitResult fit = fitToReference(mesh, pinned, def, lf_fit, fit_ref.deflection);
  const double fit_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - fit_t0).count();
  def.link_stiffness = fit.link_stiffness;
  def.total_mass = fit.total_mass;
  // The check: the dynamic run (kDP as above) must settle on the fixed point the fit used.
  const CaseResult fit_check = runCase(mesh, pinned, def, lf_fit, frames);
  std::printf("| quantity | value |\n|---|---|\n");
  std::printf("| reference (solveStatic, residual %.1e) | %s mm |\n", fit_ref.residual, mm(fit_ref.deflection).c_str());
  std::printf("| stage 1: fixed point at kLST = 1, wall mass | %s mm |\n", mm(fit.soft_at_given_mass).c_str());
  std::printf("| fitted kLST | %.6g |\n", fit.link_stiffness);
  std::printf("| fitted total mass | %.6g g = %.4g x wall mass (%s) |\n", fit.total_mass * 1e3, fit.mass_ratio,
              fit.mass_fitted ? "stage 2: kLST = 1 too soft at the wall mass" : "wall mass kept");
  std::printf("| btSoftBody fixed point at that kLST | %s mm (%s) |\n", mm(fit.static_deflection).c_str(),
              fit.static_converged ? "converged" : "not converged");
  {
    SoftBodyBaselineDef links_only = def;
    links_only.bending_constraints = false;
    links_only.link_stiffness = 1.0;
    links_only.total_mass = mapping.total_mass;
    const StaticResult s = staticDeflection(mesh, pinned, links_only, lf_fit);
    std::printf("| for comparison: edge links only (no bending constraints), kLST = 1, wall mass | %s mm (%s) |\n",
                std::isfinite(s.deflection) ? mm(s.deflection).c_str() : "non-finite", s.converged ? "converged" : "not converged");
  }
  std::printf("| fit residual (fixed point - reference) / reference | %.2e |\n", fit.residual_relative);
  std::printf("| evaluations, time | %d, %.1f s |\n", fit.evaluations, fit_s);
  std::printf("| dynamic check, %d frames | %s, %s mm, vs reference %s |\n\n", frames, toString(fit_check.settling),
              fit_check.settling == Settling::kNonFinite ? "-" : mm(fit_check.deflection).c_str(),
              errorText(fit_check, fit_ref.deflection, fit_ref.converged).c_str());

  // --- cases -------------------------------------------------------------------
  const double forces[] = {20e-3, 50e-3, 100e-3, 500e-3};
  const int iteration_counts[] = {1, 10};
  struct Ref { std::string name; double force; NodeLoads loads; ReferenceSolution ref; };
  std::vector<Ref> refs;
  for (const char* name : {"LF", "GF"}) {
    for (double F : forces) {
      NodeLoads loads = std::string(name) == "LF" ? pointLoad(mesh, kLoadedVertex, F)
                                                  : groupLoad(pinned, kGroupCount, kGroupSeed, F, Vec3(0, -1, 0));
      const ReferenceSolution ref = referenceStatic(model, loads);
      refs.push_back({name, F, std::move(loads), ref});
    }
  }

  std::vector<CaseResult> beam_runs;
  for (int it : iteration_counts) {
    SoftBodyBaselineDef d = def;
    d.iterations = it;
    beam_runs.push_back(runCase(mesh, pinned, d, beam, frames));
  }

  std::printf("## Cases (%d frames of %.0f ms from rest, step load; unit = %.2f us)\n\n", frames, dt * 1e3, unit_us);
  std::printf("| load | F (mN) | iters | median us | p99 us | max us | median/unit | p99/unit | max/unit | preempted | settling | "
              "deflection (mm) | reference (mm) | error vs reference | beam-case error |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (std::size_t ii = 0; ii < 2; ++ii) {
    const int it = iteration_counts[ii];
    SoftBodyBaselineDef d = def;
    d.iterations = it;
    const std::string beam_err = errorText(beam_runs[ii], timoshenko, true);
    for (const Ref& r : refs) {
      const CaseResult c = runCase(mesh, pinned, d, r.loads, frames);
      std::printf("| %s | %.0f | %d | %.1f | %.1f | %.1f | %.2f | %.2f | %.2f | %d | %s | %s | %s | %s | %s |\n",
                  r.name.c_str(), r.force * 1e3, it, c.times.median_us, c.times.p99_us, c.times.max_us,
                  c.times.median_us / unit_us, c.times.p99_us / unit_us, c.times.max_us / unit_us, c.preempted_frames,
                  toString(c.settling),
                  c.settling == Settling::kNonFinite ? "-" : mm(c.deflection).c_str(),
                  r.ref.converged ? mm(r.ref.deflection).c_str() : "n/a", errorText(c, r.ref.deflection, r.ref.converged).c_str(),
                  beam_err.c_str());
      std::fflush(stdout);
    }
  }

  std::printf("\n## Beam case (1 mN on ring %d, 20 x P/20 along -y; mid-ring centroid deflection)\n\n", vessel.rings / 2);
  std::printf("Timoshenko %s mm; surface model solveStatic %s mm (%s).\n\n", mm(timoshenko).c_str(),
              mm(beam_ref.deflection).c_str(), pct(beam_ref.deflection / timoshenko - 1).c_str());
  std::printf("| iters | settling | deflection (mm) | vs Timoshenko | vs surface model | median us |\n|---|---|---|---|---|---|\n");
  for (std::size_t ii = 0; ii < 2; ++ii) {
    const CaseResult& c = beam_runs[ii];
    std::printf("| %d | %s | %s | %s | %s | %.1f |\n", iteration_counts[ii], toString(c.settling),
                c.settling == Settling::kNonFinite ? "-" : mm(c.deflection).c_str(), errorText(c, timoshenko, true).c_str(),
                errorText(c, beam_ref.deflection, beam_ref.converged).c_str(), c.times.median_us);
  }
  std::printf("\nself-check failures: %d\n", failures);
  return failures == 0 ? 0 : 1;
}
