// Speed against accuracy of the localization region (the Hybrid issue's
// "at the region size that meets the accuracy goals"): the hybrid, and the LR
// model beside it, under a point load (LF) at 20 and 50 mN on the default
// 1142/2280 vessel with the default material, for a sweep of region policies:
//
//   grow:  the default policy (start at 4 mm, grow by 2 mm while the boundary
//          moves more than 5% of the peak) capped at max_radius = 6 ... 16 mm
//          (16 mm is the default);
//   fixed: initial_radius = max_radius = r, so the region never grows
//          (growth_step keeps its default: radius + growth_step > max_radius).
//
// Each setting is timed as Table 1 times a model (bench_table1.cpp): wall µs
// per 1 ms frame through the World API, the first of fast_implicit and
// implicit_euler whose run settles within 1% of the model's own static
// solution, and each median also as a ratio to the same in-run unit (a frozen
// copy of the first force pass). Localization error as Table 1 defines it: the
// static deflection at the load with the setting's regions against the same
// model with every vertex simulated (and the same at t = 50 ms). Timing columns
// are medians over `runs` runs in one process (the machine drifts up to 1.8x
// between runs); the other columns are deterministic and come from the first.
//
//   bench_region_sweep [runs=3] [frames=200] [out=docs/results/region_sweep.md]
#include "bench_common.hpp"

#include <sutura/engine/world.hpp>
#include <sutura/tissue/localized_body.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/vessel.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstddef>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <time.h>

using namespace sutura;
using Clock = std::chrono::steady_clock;

namespace {

using bench::kLoadVertex;  // Table 1's LF vertex
constexpr double kForces[] = {0.020, 0.050};
// Table 1 is generated with `bench_table1 60`: its integrator must settle within
// 1% inside 60 frames. Here it must have settled by frame 60 and stay settled to
// the end of the longer run (a run that is back inside 1% at frame 60 but leaves
// the band later has not settled), so the default policy's rows use Table 1's
// integrators; the same window gives a median comparable with Table 1's.
constexpr int kSelectionFrames = 60;

double medianOf(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

struct Setting {
  std::string label;
  tissue::LocalizationDef def;
  bool ovalised = false;  // the hybrid with the fitted ovalisation (docs/hybrid.md, "Ovalisation")
};

std::vector<Setting> settings() {
  std::vector<Setting> out;
  char label[64];
  for (double r_mm : {2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 16.0}) {
    Setting s;
    s.def.initial_radius = s.def.max_radius = r_mm * 1e-3;
    std::snprintf(label, sizeof label, "fixed %g mm", r_mm);
    s.label = label;
    out.push_back(s);
  }
  for (double r_mm : {2.0, 3.0, 4.0, 5.0}) {
    Setting s;
    s.def.initial_radius = s.def.max_radius = r_mm * 1e-3;
    std::snprintf(label, sizeof label, "fixed %g mm, ovalised", r_mm);
    s.label = label;
    s.ovalised = true;
    out.push_back(s);
  }
  for (double r_mm : {6.0, 8.0, 10.0, 12.0, 16.0}) {
    Setting s;
    s.def.max_radius = r_mm * 1e-3;
    std::snprintf(label, sizeof label, "grow 4 to %g mm%s", r_mm, r_mm == 16.0 ? " (default)" : "");
    s.label = label;
    out.push_back(s);
  }
  return out;
}

struct Run {
  bool halted = false;
  tissue::IntegratorKind integrator = tissue::IntegratorKind::kFastImplicit;
  int substeps = 1;
  bench::FrameStats frames;
  double median_window = 0.0;  // µs, median of the first kSelectionFrames frames (Table 1's run)
  bench::FrameStats cpu;  // thread CPU µs per frame: what is left once preemption is taken out of the wall time
  double quiet_max = 0.0;  // µs, largest frame that neither rebuilds nor follows a rebuild
  double region_mean = 0.0;
  int region_max = 0;
  int rebuild_frames = 0;
  double rebuild_max_us = 0.0;  // the rebuild's own wall time, from its event
  std::vector<double> deflection;  // m, per frame
};

// "N vertices in C region(s), rebuilt in X us": the rebuild's own time.
double rebuildMicroseconds(const std::string& detail) {
  const std::string key = "rebuilt in ";
  const std::size_t at = detail.find(key);
  return at == std::string::npos ? 0.0 : std::strtod(detail.c_str() + at + key.size(), nullptr);
}

double threadCpuMicroseconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e6 * static_cast<double>(t.tv_sec) + 1e-3 * static_cast<double>(t.tv_nsec);
}

Run runWorld(const SceneDef& scene, const bench::NodeLoads& loads, int frames) {
  World world(scene);
  world.takeEvents();
  Run r;
  r.integrator = scene.tissue.integrator.kind;
  r.substeps = scene.tissue.integrator.substeps;
  std::vector<double> us, quiet, cpu;
  const Points3 rest_x = *world.renderData().positions;
  int region = 0;
  double region_sum = 0.0;
  bool previous_rebuilt = false;
  for (int f = 0; f < frames; ++f) {
    const double cpu0 = threadCpuMicroseconds();
    if (!world.step()) {
      r.halted = true;
      break;
    }
    cpu.push_back(threadCpuMicroseconds() - cpu0);
    us.push_back(world.lastProfile().total_us);
    bool rebuilt = false;
    for (const Event& e : world.takeEvents()) {
      if (e.kind != EventKind::kRegionRebuilt) continue;
      rebuilt = true;
      region = e.where;
      r.rebuild_max_us = std::max(r.rebuild_max_us, rebuildMicroseconds(e.detail));
    }
    if (rebuilt) ++r.rebuild_frames;
    // The frame after a rebuild carries the new system's first factorisation.
    if (!rebuilt && !previous_rebuilt) quiet.push_back(us.back());
    previous_rebuilt = rebuilt;
    region_sum += region;
    r.region_max = std::max(r.region_max, region);
    r.deflection.push_back(bench::loadedDeflection(*world.renderData().positions, rest_x, loads));
  }
  r.frames = bench::summariseFrames(us);
  r.median_window = bench::summariseFrames(std::vector<double>(us.begin(), us.begin() + std::min<std::ptrdiff_t>(kSelectionFrames, us.size()))).median;
  r.cpu = bench::summariseFrames(cpu);
  r.quiet_max = quiet.empty() ? 0.0 : *std::max_element(quiet.begin(), quiet.end());
  r.region_mean = us.empty() ? 0.0 : region_sum / static_cast<double>(us.size());
  return r;
}

const char* name(ModelKind m) { return m == ModelKind::kLocalized ? "LR" : "hybrid"; }
tissue::LocalizedKind kindOf(ModelKind m) {
  return m == ModelKind::kHybrid ? tissue::LocalizedKind::kHybrid : tissue::LocalizedKind::kLR;
}

struct Case {
  ModelKind model = ModelKind::kHybrid;
  double force = 0.0;
  int setting = 0;
  // Deterministic, from the static solves and the first run.
  double own_static = 0.0, all_static = 0.0, all_50ms = 0.0, outside = -1.0;
  int static_region = 0;
  int settle = -1;
  double error_50ms = 0.0;
  bool have_50ms = false;
  Run first;
  // Per run.
  std::vector<double> median, median_window, p99, max, quiet_max, ratio, cpu_median, cpu_p99, cpu_max;
};

std::string fixed(double v, int digits) {
  char b[64];
  std::snprintf(b, sizeof b, "%.*f", digits, v);
  return b;
}

// The Hybrid issue's sliding load: 20 mN along the inward (-x) direction on the
// line of vertex k = 0 of the even rings, moving 20 mm along the axis at
// 10 mm/s from z = 20 mm, shared linearly between the two nearest even rings
// (tests/tissue/test_localized_body.cpp steps the same load for its energy
// check). LocalizedBody is stepped directly, fast implicit, 1 ms frames.
constexpr double kSpreadBudget = 800.0;  // µs of estimated work a frame (LocalizationDef::change_budget_us)

struct Sliding {
  bench::FrameStats frames;
  double change_max = 0.0;  // µs, largest frame that finished a region change (its swap)
  int over_1ms = 0;         // frames over 1 ms
  double cpu_max = 0.0;     // µs, the stepping thread's CPU time, largest frame
  int cpu_over_1ms = 0;     // frames over 1 ms of CPU time
  int rebuilds = 0;
  double ordinary_de = 0.0, rebuild_de = 0.0;  // J, largest |ΔE| per frame from frame 200, by kind of frame
};

Sliding slidingLoad(const tissue::TriangleMesh& mesh, const tissue::MassSpringModel& surface,
                    const tissue::CenterlineDef& centerline, const tissue::LocalizationDef& ldef) {
  const tissue::VesselDef vessel;
  tissue::IntegratorDef idef;
  idef.kind = tissue::IntegratorKind::kFastImplicit;
  tissue::LocalizedBody body(mesh, surface, tissue::LocalizedKind::kHybrid, centerline, ldef, idef);
  const double speed = 10e-3, dt = 1e-3, spacing = vessel.length / (vessel.rings - 1), z0 = 20e-3;
  body.prepare(dt);  // as the World does when it builds the body
  Sliding out;
  std::vector<double> us;
  double last_energy = 0.0;
  for (int f = 0; f < 2000; ++f) {
    const double z = z0 + speed * (f + 1) * dt;
    const int ring = static_cast<int>(std::floor(z / spacing));
    const int a = ring - ring % 2, b = a + 2;
    const double wa = 1.0 - (z / spacing - a) / 2.0;
    body.externalForces().setZero();
    body.externalForces().col(a * vessel.around) = Vec3(-0.02 * wa, 0, 0);
    body.externalForces().col(b * vessel.around) = Vec3(-0.02 * (1 - wa), 0, 0);
    const double cpu0 = threadCpuMicroseconds();
    const auto t0 = Clock::now();
    if (!body.step(dt).stable) break;
    us.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
    const double cpu = threadCpuMicroseconds() - cpu0;
    out.cpu_max = std::max(out.cpu_max, cpu);
    out.cpu_over_1ms += cpu > 1000.0;
    const bool rebuilt = body.regionReport().rebuilt_this_step;
    out.rebuilds += rebuilt;
    out.over_1ms += us.back() > 1000.0;
    if (rebuilt) out.change_max = std::max(out.change_max, us.back());
    const double energy = body.elasticEnergy() + body.kineticEnergy();
    if (f >= 200) (rebuilt ? out.rebuild_de : out.ordinary_de) = std::max(rebuilt ? out.rebuild_de : out.ordinary_de, std::abs(energy - last_energy));
    last_energy = energy;
  }
  out.frames = bench::summariseFrames(us);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  const int runs = argc > 1 ? std::max(1, std::atoi(argv[1])) : 3;
  const int frames = argc > 2 ? std::max(60, std::atoi(argv[2])) : 200;
  const std::string out_path = argc > 3 ? argv[3] : std::string(SUTURA_SOURCE_DIR) + "/docs/results/region_sweep.md";
  const auto t_start = Clock::now();

  const tissue::TriangleMesh mesh = tissue::makeVessel();
  const std::vector<std::uint8_t> pinned = bench::clampedEnds(mesh);
  const tissue::MaterialDef material;
  const tissue::MassSpringModel surface = tissue::buildSurfaceModel(mesh, material, pinned, Vec3::Zero());
  // One calibration with the default policy, as Table 1: every setting is the
  // same hybrid model, only its regions differ.
  const tissue::CenterlineCalibration cal = tissue::calibrateCenterline(mesh, surface, tissue::LocalizationDef{});
  const std::vector<Setting> sweep = settings();
  const tissue::OvalisationFit oval = tissue::fitOvalisation(mesh, surface);
  tissue::CenterlineDef ovalised = cal.fitted;
  ovalised.ovalisation_stiffness = oval.stiffness;
  ovalised.ovalisation_coupling = oval.coupling;
  auto centerlineOf = [&](const Setting& s) -> const tissue::CenterlineDef& { return s.ovalised ? ovalised : cal.fitted; };

  // Static solutions, the fully simulated references and their t = 50 ms runs.
  std::vector<Case> cases;
  for (ModelKind model : {ModelKind::kHybrid, ModelKind::kLocalized}) {
    for (double F : kForces) {
      const bench::NodeLoads loads = bench::pointLoad(mesh, kLoadVertex, F);
      tissue::LocalizationDef every;
      every.simulate_all = true;
      const bench::LocalizedStatic all = bench::localizedStatic(kindOf(model), mesh, surface, cal.fitted, loads, every);
      const Run all_run = runWorld(bench::sceneFor("region_sweep", model, true, F, tissue::IntegratorKind::kImplicitEuler, cal.fitted, every), loads, 50);
      for (int s = 0; s < static_cast<int>(sweep.size()); ++s) {
        if (sweep[s].ovalised && model != ModelKind::kHybrid) continue;  // LR has no centerline
        Case c;
        c.model = model;
        c.force = F;
        c.setting = s;
        const bench::LocalizedStatic own =
            bench::localizedStatic(kindOf(model), mesh, surface, centerlineOf(sweep[s]), loads, sweep[s].def);
        c.own_static = own.deflection;
        c.all_static = all.deflection;
        c.static_region = static_cast<int>(own.region.size());
        c.outside = bench::outsideMotion(own, all, surface);
        c.have_50ms = !all_run.halted && all_run.deflection.size() >= 50;
        c.all_50ms = c.have_50ms ? all_run.deflection[49] : 0.0;
        cases.push_back(std::move(c));
      }
    }
  }
  // GF (Table 1's: 10 vertices drawn with seed 1 along -y): the fixed sizes
  // against the Hybrid issue's two accuracy goals, static. No timing here:
  // Table 1 times the size this picks.
  constexpr double kGroupForces[] = {0.020, 0.050, 0.100, 0.500};
  constexpr double kGroupRadii[] = {2e-3, 3e-3, 4e-3, 5e-3, 6e-3, 8e-3, 16e-3};
  std::ostringstream group;
  group << "| F (mN) | fixed region | region vertices | mid-span vs full model | outside-region motion | both goals |\n"
        << "|---|---|---|---|---|---|\n";
  std::vector<int> failing(std::size(kGroupRadii), 0);  // per radius: loads of 20-100 mN missing a goal
  for (double F : kGroupForces) {
    const bench::NodeLoads loads = bench::groupLoad(pinned, 10, 1, F, Vec3(0, -1, 0));
    tissue::MassSpringState full = tissue::makeState(surface);
    for (std::size_t k = 0; k < loads.vertices.size(); ++k) full.f_ext.col(loads.vertices[k]) = loads.forces[k];
    tissue::solveStatic(surface, full, 1e-11);
    const double full_mid = bench::midSpanDeflection(full.x, surface.rest_positions, loads);
    tissue::LocalizationDef every;
    every.simulate_all = true;
    const bench::LocalizedStatic all = bench::localizedStatic(tissue::LocalizedKind::kHybrid, mesh, surface, cal.fitted, loads, every);
    // The sizes of the grid, then 2-5 mm again with the ovalisation.
    std::vector<std::pair<double, bool>> rows;
    for (double radius : kGroupRadii) rows.emplace_back(radius, false);
    for (double radius : {2e-3, 3e-3, 4e-3, 5e-3}) rows.emplace_back(radius, true);
    for (std::size_t r = 0; r < rows.size(); ++r) {
      const auto [radius, oval_row] = rows[r];
      tissue::LocalizationDef d;
      d.initial_radius = radius;
      d.max_radius = std::max(d.max_radius, radius);
      d.growth_step = 0.0;
      const bench::LocalizedStatic own =
          bench::localizedStatic(tissue::LocalizedKind::kHybrid, mesh, surface, oval_row ? ovalised : cal.fitted, loads, d);
      const double mid = bench::midSpanDeflection(own.x, surface.rest_positions, loads) / full_mid - 1.0;
      const double outside = bench::outsideMotion(own, all, surface);
      const bool met = std::abs(mid) <= 0.10 && outside >= 0.90;
      if (!met && F <= 0.100 + 1e-12 && !oval_row) ++failing[r];
      group << "| " << fixed(F * 1e3, 0) << " | " << fixed(radius * 1e3, 0) << " mm" << (oval_row ? ", ovalised" : "") << " | "
            << own.region.size() << " | "
            << fixed(100 * mid, 1) << "% | " << (outside < 0 ? std::string("- (none outside)") : fixed(100 * outside, 1) + "%")
            << " | " << (met ? "yes" : "no") << " |\n";
    }
  }
  std::string group_pick = "none of them";
  for (std::size_t r = 0; r < std::size(kGroupRadii); ++r) {
    if (failing[r] == 0) {
      group_pick = fixed(kGroupRadii[r] * 1e3, 0) + " mm";
      break;
    }
  }
  std::fprintf(stderr, "static solves done in %.1f s\n", std::chrono::duration<double>(Clock::now() - t_start).count());

  std::vector<double> units;
  for (int run = 0; run < runs; ++run) {
    const double unit_us = bench::measureUnit(surface);
    units.push_back(unit_us);
    for (Case& c : cases) {
      const bench::NodeLoads loads = bench::pointLoad(mesh, kLoadVertex, c.force);
      const tissue::LocalizationDef& ldef = sweep[c.setting].def;
      Run r;
      if (run == 0) {
        // Table 1's rule (bench::kIntegratorChoices), settled within Table 1's run length.
        for (const bench::IntegratorChoice& choice : bench::kIntegratorChoices) {
          SceneDef scene = bench::sceneFor("region_sweep", c.model, true, c.force, choice.kind, centerlineOf(sweep[c.setting]), ldef);
          scene.tissue.integrator.substeps = choice.substeps;
          r = runWorld(scene, loads, frames);
          c.settle = r.halted ? -1 : bench::framesToSettle(r.deflection, c.own_static);
          if (c.settle > 0 && c.settle <= kSelectionFrames) break;
        }
        c.first = r;
        if (c.have_50ms && r.deflection.size() >= 50) c.error_50ms = r.deflection[49] / c.all_50ms - 1.0;
      } else {
        SceneDef scene = bench::sceneFor("region_sweep", c.model, true, c.force, c.first.integrator, centerlineOf(sweep[c.setting]), ldef);
        scene.tissue.integrator.substeps = c.first.substeps;
        r = runWorld(scene, loads, frames);
        if (r.rebuild_frames != c.first.rebuild_frames || r.halted != c.first.halted) {
          std::fprintf(stderr, "warning: %s %s run %d: %d rebuild frames against %d in the first run\n", name(c.model),
                       sweep[c.setting].label.c_str(), run, r.rebuild_frames, c.first.rebuild_frames);
        }
      }
      c.median.push_back(r.frames.median);
      c.median_window.push_back(r.median_window);
      c.p99.push_back(r.frames.p99);
      c.max.push_back(r.frames.max);
      c.quiet_max.push_back(r.quiet_max);
      c.ratio.push_back(r.frames.median / unit_us);
      c.cpu_median.push_back(r.cpu.median);
      c.cpu_p99.push_back(r.cpu.p99);
      c.cpu_max.push_back(r.cpu.max);
    }
    std::fprintf(stderr, "run %d of %d done at %.1f s (unit %.1f µs)\n", run + 1, runs,
                 std::chrono::duration<double>(Clock::now() - t_start).count(), unit_us);
  }

  std::ostringstream table;
  table << "| model | F (mN) | region policy | integrator | median µs | median µs, frames 1-60 | p99 µs | max µs | max µs, quiet frames | CPU µs median / p99 / max | median/unit | LF target (≤ 50 / ≤ 100 µs): wall, CPU | region vertices, mean / max (static) | rebuild frames | largest rebuild µs | settle frames (1%) | own static (mm) | all simulated (mm) | localization error, static | localization error, 50 ms | outside-region motion / fully simulated |\n";
  table << "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const Case& c : cases) {
    const Run& r = c.first;
    const double median = medianOf(c.median), p99 = medianOf(c.p99);
    const bool meets = !r.halted && median <= 50.0 && p99 <= 100.0;
    const bool meets_cpu = !r.halted && medianOf(c.cpu_median) <= 50.0 && medianOf(c.cpu_p99) <= 100.0;
    table << "| " << name(c.model) << " | " << fixed(c.force * 1e3, 0) << " | " << sweep[c.setting].label << " | "
          << bench::integratorLabel(r.integrator, r.substeps) << " | " << fixed(median, 0) << " | " << fixed(medianOf(c.median_window), 0)
          << " | " << fixed(p99, 0) << " | "
          << fixed(medianOf(c.max), 0) << " | " << fixed(medianOf(c.quiet_max), 0) << " | "
          << fixed(medianOf(c.cpu_median), 0) << " / " << fixed(medianOf(c.cpu_p99), 0) << " / "
          << fixed(medianOf(c.cpu_max), 0) << " | "
          << fixed(medianOf(c.ratio), 2) << " | "
          << (c.model != ModelKind::kHybrid ? std::string("-")
                                            : std::string(meets ? "yes" : "no") + ", " + (meets_cpu ? "yes" : "no"))
          << " | " << fixed(r.region_mean, 0) << " / "
          << r.region_max << " (" << c.static_region << ") | " << r.rebuild_frames << " | " << fixed(r.rebuild_max_us, 0)
          << " | "
          << (c.settle > 0 ? std::to_string(c.settle) : (r.halted ? "halted" : "no")) << " | "
          << fixed(c.own_static * 1e3, 4) << " | " << fixed(c.all_static * 1e3, 4) << " | "
          << (c.own_static / c.all_static - 1.0 >= 0 ? "+" : "") << fixed(100 * (c.own_static / c.all_static - 1.0), 1)
          << "% | "
          << (c.have_50ms ? (c.error_50ms >= 0 ? "+" : "") + fixed(100 * c.error_50ms, 1) + "%" : std::string("-"))
          << " | " << (c.outside < 0 ? std::string("- (none outside)") : fixed(100 * c.outside, 1) + "%") << " |\n";
  }

  // The sliding load, under the default policy and fixed 5 and 2 mm regions.
  std::ostringstream sliding;
  sliding << "| region policy | median µs | p99 µs | max µs | max µs, frames finishing a region change | frames over 1 ms | CPU µs, largest frame | frames over 1 ms of CPU | region changes | largest ΔE per frame at a change / ordinary |\n"
          << "|---|---|---|---|---|---|---|---|---|---|\n";
  {
    tissue::LocalizationDef five;
    five.initial_radius = 5e-3;
    five.growth_step = 0.0;
    tissue::LocalizationDef grow_spread, five_spread = five;
    grow_spread.change_budget_us = five_spread.change_budget_us = kSpreadBudget;
    // Table 1's 2 mm rows: the GF accuracy goals' size, its changes spread at 40 µs.
    tissue::LocalizationDef two_spread = five;
    two_spread.initial_radius = 2e-3;
    two_spread.change_budget_us = 40.0;
    struct Policy {
      const char* label;
      tissue::LocalizationDef def;
      bool ovalised;
    };
    const Policy policies[] = {{"grow 4 to 16 mm (default), changes at once", tissue::LocalizationDef{}, false},
                               {"grow 4 to 16 mm (default), changes spread", grow_spread, false},
                               {"fixed 5 mm, changes at once", five, false},
                               {"fixed 5 mm, changes spread", five_spread, false},
                               {"fixed 2 mm, changes spread (40 µs)", two_spread, false},
                               {"fixed 2 mm, ovalised, changes spread (40 µs)", two_spread, true}};
    for (const auto& [label, ldef, with_modes] : policies) {
      std::vector<double> median, p99, max, change_max, over, cpu_max, cpu_over;
      Sliding first;
      for (int run = 0; run < runs; ++run) {
        const Sliding r = slidingLoad(mesh, surface, with_modes ? ovalised : cal.fitted, ldef);
        if (run == 0) first = r;
        median.push_back(r.frames.median);
        p99.push_back(r.frames.p99);
        max.push_back(r.frames.max);
        change_max.push_back(r.change_max);
        over.push_back(r.over_1ms);
        cpu_max.push_back(r.cpu_max);
        cpu_over.push_back(r.cpu_over_1ms);
      }
      char ratio[64];
      std::snprintf(ratio, sizeof ratio, "%.2e / %.2e J (%.2f)", first.rebuild_de, first.ordinary_de,
                    first.ordinary_de > 0 ? first.rebuild_de / first.ordinary_de : 0.0);
      sliding << "| " << label << " | " << fixed(medianOf(median), 0) << " | " << fixed(medianOf(p99), 0) << " | "
              << fixed(medianOf(max), 0) << " | " << fixed(medianOf(change_max), 0) << " | " << fixed(medianOf(over), 0)
              << " | " << fixed(medianOf(cpu_max), 0) << " | " << fixed(medianOf(cpu_over), 0) << " | " << first.rebuilds
              << " | " << ratio << " |\n";
    }
  }

  const double total_s = std::chrono::duration<double>(Clock::now() - t_start).count();
  std::ostringstream doc;
  doc << "# Region size: speed against accuracy, measured\n\n"
      << "Generated by `bench_region_sweep " << runs << " " << frames << "` (bench/bench_region_sweep.cpp) in "
      << fixed(total_s, 0) << " s; do not edit by hand. Default vessel (1142 vertices, 2280 triangles), default "
         "material, both ends clamped, 1 ms frames, "
      << frames << " frames per run, a step load from t = 0 on vertex " << kLoadVertex
      << " along its inward normal (Table 1's LF).\n\n"
      << "- region policy: **fixed r**: initial_radius = max_radius = r, the region never grows; **grow 4 to r**: the "
         "default policy (initial_radius 4 mm, growth_step 2 mm every 5 frames while the boundary layer moves more "
         "than 5% of the peak) capped at max_radius = r; 16 mm is the default. Radii are geodesic (edge paths).\n"
      << "- timing columns (median, p99, max, ratios): medians over " << runs
      << " runs in one process, each setting run once per run, in turn. Unit (in-run baseline, Table 1's frozen "
         "force pass) per run: ";
  for (std::size_t k = 0; k < units.size(); ++k) doc << (k ? ", " : "") << fixed(units[k], 1);
  doc << " µs. The other columns are deterministic (from the first run; later runs are checked for the same "
         "rebuild count).\n"
      << "- integrator: Table 1's rule, the first of fast_implicit, fast_implicit at 2 substeps (\"x2\"), linearly_implicit, implicit_euler whose run settles within 1% of "
         "the model's own static solution with that policy by frame "
      << kSelectionFrames << " (Table 1's run length) and stays within it to the end of the run; if neither does, "
         "implicit_euler, as in Table 1. Median µs, frames 1-" << kSelectionFrames << ": the median over Table 1's "
         "run length, the figure to set beside Table 1's (the longer run's median includes more settled frames).\n"
      << "- max µs, quiet frames: the largest frame that neither rebuilds a region nor follows a rebuild (the frame "
         "after a rebuild carries the new system's first factorisation). CPU µs: the stepping thread's CPU time per "
         "frame (CLOCK_THREAD_CPUTIME_ID), median, p99 and max: a wall-time spike without a CPU-time one is the thread "
         "waiting for a core, not work.\n"
      << "- LF target: the Hybrid issue's hybrid LF ≤ 50 µs median and ≤ 100 µs p99 (medians over the runs), on "
         "wall time (the target) and on the thread's CPU time (the work alone).\n"
      << "- region vertices: simulated surface vertices per frame, mean and max over the run; in brackets the "
         "region of the static solve. Rebuild frames: frames with a region_rebuilt event; largest rebuild µs: the "
         "rebuild's own wall time from that event (before any factorisation).\n"
      << "- localization error: the model with the policy's regions against the same model with every vertex "
         "simulated, static (converged, 1e-11) and at t = 50 ms (implicit Euler reference), as in Table 1; for LR "
         "the fully simulated model is the surface model.\n"
      << "- outside-region motion: summed displacement of the free vertices outside the static region, against "
         "the same vertices in the fully simulated model (the issue asks ≥ 90% of the fully simulated hybrid's).\n"
      << "- hybrid centerline calibrated once with the default policy (as Table 1): " << cal.fitted.node_count
      << " nodes, stretch " << cal.fitted.stretch_stiffness << " N/m, bending " << cal.fitted.bending_stiffness
      << " N/m, radial " << cal.fitted.radial_stiffness << " N/m.\n"
      << "- **ovalised** (hybrid only): the same calibration with the centerline's ovalisation (docs/hybrid.md, "
         "\"Ovalisation\"), fitOvalisation: stiffness " << oval.stiffness << " N/m, coupling " << oval.coupling
      << " N/m, rms log error " << oval.residual << ".\n\n"
      << table.str()
      << "\n## Under a global load: accuracy by region size\n\n"
      << "Table 1's GF (10 vertices drawn with seed 1, along -y, the force split equally), static (converged), with "
         "fixed regions of each size: the mid-span ring's mean displacement along the load against the full surface "
         "model's, and the summed displacement of the free vertices outside every region against the same vertices "
         "in the fully simulated hybrid. The Hybrid issue's goals: within 10% and at least 90%. Smallest size meeting "
         "both at 20, 50 and 100 mN: **"
      << group_pick
      << "** (Table 1 times it beside the 5 mm regions picked above for their LF accuracy). The small regions come "
         "closest here: the global response is the calibrated centerline's, and a mid-sized patch carries less of "
         "the wall's stretch and bending than its area share (docs/hybrid.md). The last rows repeat 2-5 mm with the "
         "ovalisation (not part of the pick).\n\n"
      << group.str()
      << "\n## Sliding load\n\n"
      << "The Hybrid issue's sliding load: 20 mN along -x on the line of vertex 0 of the even rings, moving 20 mm "
         "along the axis at 10 mm/s (2000 frames), shared linearly between the two nearest even rings; the hybrid "
         "with fast implicit, LocalizedBody stepped directly (no World). Changes at once: change_budget_us 0 (the "
         "default); spread: change_budget_us "
      << fixed(kSpreadBudget, 0)
      << " (40 for the 2 mm regions; a new or released region built and factored in slices of that much estimated work a frame; growth is "
         "made at once either way). Timing columns: medians over " << runs
      << " runs; region changes and energy from the first run. ΔE: the largest change of elastic plus kinetic energy "
         "across one frame from frame 200 on, over the frames that finished a region change and over the others "
         "(the load does work every frame), and their ratio. CPU µs: the stepping thread's CPU time "
         "(CLOCK_THREAD_CPUTIME_ID); wall-time spikes without CPU time are the thread waiting for a core.\n\n"
      << sliding.str();
  std::ofstream(out_path) << doc.str();
  std::printf("%s", doc.str().c_str());
  return 0;
}
