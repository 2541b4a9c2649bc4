// One incision edit (snap + flips + split + springs, tips, components) of a
// step-sized cut sheet on the default vessel. Target: <= 50 us p99.
// Each iteration edits a fresh copy of a prepared tissue (the copy is not
// timed: manual time around applyIncision only); p50 / p99 are kept as counters.
// Run: bench_incision --benchmark_repetitions=3 --benchmark_report_aggregates_only=true
#include <sutura/tissue/incision.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/vessel.hpp>

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <vector>

namespace {

using namespace sutura;
using namespace sutura::tissue;
using collision::EdgeSegment;

constexpr double kMm = 1e-3;

struct Tissue {
  TriangleMesh mesh;
  MassSpringModel model;
  MassSpringState state;
  IncisionState incision;
};

struct Setup {
  Tissue tissue;
  SpringConstants constants;
};

Setup defaultVessel(const IncisionDef& def) {
  Setup s;
  s.tissue.mesh = makeVessel();
  const MaterialDef material;
  MaterialMapping mapping;
  s.tissue.model = buildSurfaceModel(s.tissue.mesh, material, {}, Vec3::Zero(), &mapping);
  s.tissue.state = makeState(s.tissue.model);
  s.tissue.incision = makeIncisionState(s.tissue.mesh, s.tissue.model, def);
  s.constants = springConstants(material, mapping);
  return s;
}

// A vertical blade edge (4 mm down to 2 mm) sliding along the top of the vessel.
CutSheet slide(double z_from, double z_to) {
  const double x = 0.2 * kMm;
  return {EdgeSegment{Vec3(x, 4 * kMm, z_from), Vec3(x, 2 * kMm, z_from)},
          EdgeSegment{Vec3(x, 4 * kMm, z_to), Vec3(x, 2 * kMm, z_to)}};
}

// A blade edge across the vessel (x in [-w, w]) descending from y_from to y_to at z.
CutSheet descend(double z, double w, double y_from, double y_to) {
  return {EdgeSegment{Vec3(-w, y_from, z), Vec3(w, y_from, z)}, EdgeSegment{Vec3(-w, y_to, z), Vec3(w, y_to, z)}};
}

void timeEdit(benchmark::State& bs, const Setup& prepared, const CutSheet& sheet, const IncisionDef& def) {
  std::vector<double> us;
  double snapped = 0, split = 0;
  // Assigning into one tissue keeps its vectors' capacity from the last
  // iteration, as a tissue edited step after step does.
  Tissue t = prepared.tissue;
  for (auto _ : bs) {
    t = prepared.tissue;
    const auto start = std::chrono::steady_clock::now();
    IncisionResult r = applyIncision(sheet, prepared.constants, def, t.mesh, t.model, t.state, t.incision);
    const auto stop = std::chrono::steady_clock::now();
    benchmark::DoNotOptimize(r);
    const double s = std::chrono::duration<double>(stop - start).count();
    bs.SetIterationTime(s);
    us.push_back(1e6 * s);
    snapped += static_cast<double>(r.snapped.size());
    split += r.split_edges;
  }
  std::sort(us.begin(), us.end());
  auto pct = [&](double p) { return us[std::min(us.size() - 1, static_cast<std::size_t>(p * us.size()))]; };
  bs.counters["p50_us"] = pct(0.50);
  bs.counters["p99_us"] = pct(0.99);
  bs.counters["snapped"] = snapped / static_cast<double>(us.size());
  bs.counters["split_edges"] = split / static_cast<double>(us.size());
}

IncisionDef benchDef() {
  IncisionDef def;
  def.report_total_energy = false;  // a diagnostic, two O(springs) passes: timed separately below
  return def;
}

// A 0.5 mm step of a slit along the top that extends the cut from its crack
// tip: the first step after the 10th that snaps a vertex (about every other
// step does, at a 1.07 mm ring spacing).
void BM_Incision_SlideStep(benchmark::State& bs) {
  const IncisionDef def = benchDef();
  Setup s = defaultVessel(def);
  const double z0 = 20 * kMm, dz = 0.5 * kMm;
  int k = 0;
  for (;; ++k) {
    if (k >= 10) {
      Tissue probe = s.tissue;
      const IncisionResult r = applyIncision(slide(z0 + k * dz, z0 + (k + 1) * dz), s.constants, def, probe.mesh,
                                             probe.model, probe.state, probe.incision);
      if (!r.snapped.empty() && r.split_edges > 0) break;
    }
    applyIncision(slide(z0 + k * dz, z0 + (k + 1) * dz), s.constants, def, s.tissue.mesh, s.tissue.model,
                  s.tissue.state, s.tissue.incision);
  }
  timeEdit(bs, s, slide(z0 + k * dz, z0 + (k + 1) * dz), def);
}
BENCHMARK(BM_Incision_SlideStep)->UseManualTime()->Iterations(2000);

// First contact of a blade across the top, descending 0.5 mm through the wall:
// a 2.6 mm arc, 3 snaps and 2 split edges in one step.
void BM_Incision_DescendStep(benchmark::State& bs) {
  const IncisionDef def = benchDef();
  const Setup s = defaultVessel(def);
  timeEdit(bs, s, descend(30.4 * kMm, 2.5 * kMm, 3.1 * kMm, 2.6 * kMm), def);
}
BENCHMARK(BM_Incision_DescendStep)->UseManualTime()->Iterations(2000);

// A sheet that misses the vessel: the cost floor (validation, culling, remap).
void BM_Incision_Miss(benchmark::State& bs) {
  const IncisionDef def = benchDef();
  const Setup s = defaultVessel(def);
  timeEdit(bs, s, slide(80 * kMm, 80.5 * kMm), def);
}
BENCHMARK(BM_Incision_Miss)->UseManualTime()->Iterations(2000);

// The descend step with the total-energy diagnostic on (what the tests use).
void BM_Incision_DescendStepWithEnergyReport(benchmark::State& bs) {
  IncisionDef def = benchDef();
  def.report_total_energy = true;
  const Setup s = defaultVessel(def);
  timeEdit(bs, s, descend(30.4 * kMm, 2.5 * kMm, 3.1 * kMm, 2.6 * kMm), def);
}
BENCHMARK(BM_Incision_DescendStepWithEnergyReport)->UseManualTime()->Iterations(2000);

// A complete transection in one edit: the whole 40-crossing ring.
void BM_Incision_Transection(benchmark::State& bs) {
  const IncisionDef def = benchDef();
  const Setup s = defaultVessel(def);
  timeEdit(bs, s, descend(30.4 * kMm, 5 * kMm, 5 * kMm, -5 * kMm), def);
}
BENCHMARK(BM_Incision_Transection)->UseManualTime()->Iterations(1000);

}  // namespace

BENCHMARK_MAIN();
