// Cutting benchmark: the cut scene's frames split by what they did, and the
// topology edit's own cost, beside an in-run unit (one explicit force pass over
// the same vessel's surface model). Prints a markdown table and writes it to
// docs/results/cut.md. Usage: bench_cut [--runs N] [scene.json ...] (default: 3 runs of
// assets/scenes/cut.json, the hybrid cut scene, and cut_surface.json, its surface-model baseline). Only the default scene list writes
// docs/results/cut.md; a run on other scenes prints its tables and leaves the file alone.
#include <sutura/engine/scene.hpp>
#include <sutura/engine/world.hpp>
#include <sutura/tissue/mass_spring.hpp>
#include <sutura/tissue/mesh.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/vessel.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace {

using namespace sutura;
using Clock = std::chrono::steady_clock;

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t i = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5);
  return v[std::min(i, v.size() - 1)];
}

// One force pass over the scene's own surface model, median of 51.
double unitMicroseconds(const SceneDef& scene) {
  const tissue::TriangleMesh mesh =
      scene.tissue.mesh_asset.empty() ? tissue::makeVessel(scene.tissue.vessel) : tissue::loadObj(scene.tissue.mesh_asset);
  const tissue::MassSpringModel model = tissue::buildSurfaceModel(mesh, scene.tissue.material, {}, Vec3::Zero());
  const tissue::MassSpringState state = tissue::makeState(model);
  Points3 f;
  std::vector<double> t;
  for (int k = 0; k < 51; ++k) {
    const auto t0 = Clock::now();
    tissue::computeForces(model, state.x, state.v, state.f_ext, f);
    t.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
  }
  return percentile(t, 0.5);
}

struct Row {
  std::string name;
  std::vector<double> v;
};

struct Stats {
  std::size_t count = 0;
  double median = 0.0, p99 = 0.0, max = 0.0;
};

Stats stats(const Row& r) {
  if (r.v.empty()) return {};
  return {r.v.size(), percentile(r.v, 0.5), percentile(r.v, 0.99), *std::max_element(r.v.begin(), r.v.end())};
}

// One run of the scene: every frame classified by what it did.
// SceneRun::rows, in this order (the targets below name their rows by it).
enum RowId : std::size_t {
  kIdleRow, kPressingRow, kCuttingRow, kEditFrameRow, kAfterEditRow, kEditRow, kRemapRow, kRebuildRow,
  kEditWithRemapRow, kInteractingRow,
};

struct SceneRun {
  std::vector<Row> rows;
  double unit = 0.0;
  int vertices = 0, edits = 0, components = 1;
};

SceneRun runScene(const SceneDef& scene) {
  World world(scene);
  SceneRun out;
  out.unit = unitMicroseconds(scene);
  Row idle{"frame, blade not touching (before contact, after exit)", {}};
  Row pressing{"frame, surface tension phase", {}};
  Row cutting{"frame, friction phase, no edit", {}};
  Row edit_frames{"frame containing an edit (solver update included)", {}};
  Row after_edit{"frame after an edit (LR/hybrid: region rebuild and first factorisation)", {}};
  Row edit{"the edit itself (snap, split, springs)", {}};
  Row remap{"collision remap after an edit", {}};
  Row rebuild{"solver update after an edit (surface: new integrator; LR/hybrid: applyIncision)", {}};
  Row edit_with_remap{"the edit with its collision updates (edit + remap, per edit)", {}};
  // The targets' two classes: every frame of the blade's interaction (from the
  // first press to the exit: surface tension, fracture, friction, edits and
  // the frames after them), and every other frame.
  Row interacting{"frame while cutting (surface tension to exit, edits included)", {}};
  const auto steps = static_cast<long>(std::lround(scene.duration / scene.time_step));
  bool edited_last = false;
  for (long k = 0; k < steps && world.step(); ++k) {
    const double us = world.lastProfile().total_us;
    const CutReadout c = world.cutting();
    const bool in_interaction = c.edited_this_step || edited_last || c.phase == tissue::CutPhase::kFriction ||
                                c.phase == tissue::CutPhase::kSurfaceTension;
    if (in_interaction) interacting.v.push_back(us);
    if (c.edited_this_step) {
      edit_frames.v.push_back(us);
      edit.v.push_back(c.edit_us);
      remap.v.push_back(c.collision_remap_us);
      rebuild.v.push_back(c.solver_rebuild_us);
      edit_with_remap.v.push_back(c.edit_us + c.collision_remap_us);
    } else if (edited_last) {
      after_edit.v.push_back(us);
    } else if (c.phase == tissue::CutPhase::kFriction) {
      cutting.v.push_back(us);
    } else if (c.phase == tissue::CutPhase::kSurfaceTension) {
      pressing.v.push_back(us);
    } else {
      idle.v.push_back(us);
    }
    edited_last = c.edited_this_step;
    world.takeEvents();
  }
  out.rows = {idle, pressing, cutting, edit_frames, after_edit, edit, remap, rebuild, edit_with_remap, interacting};  // RowId order
  out.vertices = world.vertexCount();
  out.edits = world.cutting().edits;
  out.components = world.cutting().components;
  return out;
}

double medianOf(std::vector<double> v) { return percentile(std::move(v), 0.5); }

// The scene's table: each figure the median over the runs of that run's figure.
std::string table(const std::string& path, const SceneDef& scene, const std::vector<SceneRun>& runs) {
  std::ostringstream out;
  const SceneRun& last = runs.back();
  out << "### " << scene.name << " (" << path.substr(path.find_last_of('/') + 1) << ", model "
      << toString(scene.tissue.model) << "): " << last.vertices << " vertices at the end, " << last.edits << " edits, "
      << last.components << " piece(s); " << runs.size() << " runs\n\n";
  std::vector<double> units;
  for (const SceneRun& r : runs) units.push_back(r.unit);
  const double unit = medianOf(units);
  char head[256];
  std::snprintf(head, sizeof head, "unit (in-run) = one explicit force pass over the uncut surface model: %.1f µs (median of the runs)\n\n", unit);
  out << head;
  out << "| what | count | median µs | p99 µs | max µs | median/unit |\n|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < last.rows.size(); ++i) {
    std::vector<double> med, p99, mx, ratio;
    std::size_t count = 0;
    for (const SceneRun& r : runs) {
      const Stats s = stats(r.rows[i]);
      count = s.count;
      if (s.count == 0) continue;
      med.push_back(s.median);
      p99.push_back(s.p99);
      mx.push_back(s.max);
      ratio.push_back(s.median / r.unit);
    }
    char buf[320];
    if (med.empty()) {
      std::snprintf(buf, sizeof buf, "| %s | 0 | - | - | - | - |\n", last.rows[i].name.c_str());
    } else {
      std::snprintf(buf, sizeof buf, "| %s | %zu | %.1f | %.1f | %.1f | %.2f |\n", last.rows[i].name.c_str(), count,
                    medianOf(med), medianOf(p99), medianOf(mx), medianOf(ratio));
    }
    out << buf;
  }
  out << "\n";
  // The Cutting issue's targets, each against the median over the runs of that
  // run's figure (max: the largest over the runs).
  enum class Figure { kMedian, kP99, kMax };
  auto figure = [&](std::size_t row, Figure which) {
    std::vector<double> v;
    for (const SceneRun& r : runs) {
      const Stats s = stats(r.rows[row]);
      if (s.count == 0) continue;
      v.push_back(which == Figure::kMedian ? s.median : which == Figure::kP99 ? s.p99 : s.max);
    }
    if (v.empty()) return -1.0;
    return which == Figure::kMax ? *std::max_element(v.begin(), v.end()) : medianOf(v);
  };
  struct Target {
    const char* what;
    RowId row;
    Figure which;
    double limit;
  };
  const Target targets[] = {
      {"the edit with its collision updates: p99 <= 50 us", kEditWithRemapRow, Figure::kP99, 50.0},
      {"any frame containing an edit (solver update included): max <= 1000 us", kEditFrameRow, Figure::kMax, 1000.0},
      {"the frame after an edit (LR/hybrid: the solver update's rebuild): max <= 1000 us", kAfterEditRow, Figure::kMax,
       1000.0},
      {"full step while cutting: median <= 300 us", kInteractingRow, Figure::kMedian, 300.0},
      {"full step otherwise (blade not touching): median <= 100 us", kIdleRow, Figure::kMedian, 100.0},
  };
  out << "| target | measured µs | verdict |\n|---|---|---|\n";
  for (const Target& t : targets) {
    const double v = figure(t.row, t.which);
    char line[256];
    if (v < 0) {
      std::snprintf(line, sizeof line, "| %s | - | no such frames |\n", t.what);
    } else {
      std::snprintf(line, sizeof line, "| %s | %.1f | %s |\n", t.what, v, v <= t.limit ? "met" : "**missed**");
    }
    out << line;
  }
  out << "\n";
  return out.str();
}

}  // namespace

int main(int argc, char** argv) {
  // bench_cut [--runs N] [scene.json ...]
  int runs = 3;
  std::vector<std::string> scenes;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--runs" && i + 1 < argc) {
      runs = std::max(1, std::atoi(argv[++i]));
    } else if (a == "-h" || a == "--help" || a.rfind("--", 0) == 0) {
      std::fprintf(a == "-h" || a == "--help" ? stdout : stderr,
                   "usage: bench_cut [--runs N] [scene.json ...]\n"
                   "  default: 3 runs of assets/scenes/cut.json and cut_surface.json, written to docs/results/cut.md\n");
      return a == "-h" || a == "--help" ? 0 : 2;
    } else {
      scenes.push_back(a);
    }
  }
  const bool default_scenes = scenes.empty();
  if (default_scenes) {
    scenes.push_back(std::string(SUTURA_SOURCE_DIR) + "/assets/scenes/cut.json");
    scenes.push_back(std::string(SUTURA_SOURCE_DIR) + "/assets/scenes/cut_surface.json");
  }
  std::vector<SceneDef> defs;
  for (const std::string& s : scenes) {
    try {
      defs.push_back(loadSceneFile(s));
    } catch (const std::exception& e) {
      std::fprintf(stderr, "bench_cut: %s\n", e.what());
      return 2;
    }
  }
  // Runs interleaved over the scenes, so a slow spell of the machine hits all of them.
  std::vector<std::vector<SceneRun>> results(scenes.size());
  for (int r = 0; r < runs; ++r)
    for (std::size_t i = 0; i < scenes.size(); ++i) results[i].push_back(runScene(defs[i]));
  std::string report =
      "# Cutting, measured\n\nGenerated by `build/bench/bench_cut` (each figure the median over the runs of that "
      "run's figure, runs interleaved over the scenes); do not edit by hand. Frames are 1 ms; every frame of the scene "
      "is classified by what it did.\n\n";
  for (std::size_t i = 0; i < scenes.size(); ++i) {
    const std::string t = table(scenes[i], defs[i], results[i]);
    std::fputs(t.c_str(), stdout);
    report += t;
  }
  if (default_scenes) std::ofstream(std::string(SUTURA_SOURCE_DIR) + "/docs/results/cut.md") << report;
  return 0;
}
