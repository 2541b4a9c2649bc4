// sutura: command-line runner.
//   sutura run SCENE [--out DIR]     run a scene, write trace.csv, summary.json, final.obj
//   sutura vessel --out FILE [--radius R] [--length L] [--rings N] [--around M]
//                                    write the generated vessel as OBJ (metres)
//   sutura transect --out FILE [vessel options] [--at Z] [--gap G]
//                                    transect the generated vessel across z = Z with the
//                                    Cutting issue's incision and write the two pieces,
//                                    the upper one moved G along +z, as OBJ (rest shape)
#include <sutura/engine/runner.hpp>
#include <sutura/engine/scene.hpp>
#include <sutura/tissue/incision.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/vessel.hpp>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include <unistd.h>

namespace {

int usage(int code) {
  std::fprintf(code ? stderr : stdout,
               "usage:\n"
               "  sutura run SCENE.json [--out DIR]      run a scene (default DIR: out/<scene name>)\n"
               "  sutura vessel --out FILE.obj [--radius M] [--length M] [--rings N] [--around N]\n"
               "  sutura transect --out FILE.obj [--radius M] [--length M] [--rings N] [--around N] [--at M] [--gap M]\n"
               "  sutura --help\n");
  return code;
}

double parseNumber(const std::string& flag, const std::string& text) {
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  if (end == text.c_str() || *end != '\0') throw sutura::InputError(flag, "not a number: \"" + text + "\"");
  return value;
}

int runCommand(const std::vector<std::string>& args) {
  std::string scene_path, out_dir;
  for (std::size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--out" && i + 1 < args.size()) {
      out_dir = args[++i];
    } else if (scene_path.empty() && args[i].rfind("--", 0) != 0) {
      scene_path = args[i];
    } else {
      std::fprintf(stderr, "sutura run: unexpected argument \"%s\"\n", args[i].c_str());
      return usage(2);
    }
  }
  if (scene_path.empty()) return usage(2);
  const sutura::SceneDef scene = sutura::loadSceneFile(scene_path);
  sutura::RunOptions options;
  options.out_dir = out_dir.empty() ? "out/" + scene.name : out_dir;
  options.progress = &std::cerr;
  options.progress_in_place = isatty(STDERR_FILENO) != 0;
  const sutura::RunSummary s = sutura::runScene(scene, options);
  std::fprintf(stderr, "%lld steps, %.4f s simulated; wall per step: median %.1f us, p99 %.1f us, max %.1f us\n",
               static_cast<long long>(s.steps), s.simulated_time, s.median_us, s.p99_us, s.max_us);
  for (const sutura::Event& e : s.events) {
    std::fprintf(stderr, "event at t = %.6f s: %s %s\n", e.time, sutura::toString(e.kind), e.detail.c_str());
  }
  std::printf("outputs in %s: trace.csv summary.json final.obj\n", options.out_dir.c_str());
  return s.halted ? 3 : 0;
}

// The generated vessel's options, shared by `vessel` and `transect`: false if `flag`
// is none of them.
bool vesselOption(const std::string& flag, const std::string& value, sutura::tissue::VesselDef& def) {
  if (flag == "--radius") def.radius = parseNumber(flag, value);
  else if (flag == "--length") def.length = parseNumber(flag, value);
  else if (flag == "--rings") def.rings = static_cast<int>(parseNumber(flag, value));
  else if (flag == "--around") def.around = static_cast<int>(parseNumber(flag, value));
  else return false;
  return true;
}

int vesselCommand(const std::vector<std::string>& args) {
  sutura::tissue::VesselDef def;
  std::string out;
  for (std::size_t i = 0; i + 1 < args.size(); i += 2) {
    const std::string& flag = args[i];
    const std::string& value = args[i + 1];
    if (flag == "--out") out = value;
    else if (vesselOption(flag, value, def)) continue;
    else {
      std::fprintf(stderr, "sutura vessel: unknown option \"%s\"\n", flag.c_str());
      return usage(2);
    }
  }
  if (out.empty() || args.size() % 2 != 0) return usage(2);
  const sutura::tissue::TriangleMesh mesh = sutura::tissue::makeVessel(def);
  sutura::tissue::saveObj(out, mesh.vertices, mesh.triangles);
  std::printf("%s: %d vertices, %d triangles\n", out.c_str(), mesh.vertexCount(), mesh.triangleCount());
  return 0;
}

// One edit of tissue::applyIncision across the vessel, in material coordinates: the
// sheet is the plane z = at across the whole section, so every crossed edge is
// snapped onto it and opened and the vessel falls into two pieces, each with an
// open rim at z = at. The upper piece is then moved `gap` along +z. What the cutter
// does to a scalpel's swept edge in assets/scenes/transect.json, at rest and in one
// step, for a mesh the suture scene can start from.
int transectCommand(const std::vector<std::string>& args) {
  sutura::tissue::VesselDef def;
  std::string out;
  double at = -1.0, gap = 5e-3;
  for (std::size_t i = 0; i + 1 < args.size(); i += 2) {
    const std::string& flag = args[i];
    const std::string& value = args[i + 1];
    if (flag == "--out") out = value;
    else if (vesselOption(flag, value, def)) continue;
    else if (flag == "--at") at = parseNumber(flag, value);
    else if (flag == "--gap") gap = parseNumber(flag, value);
    else {
      std::fprintf(stderr, "sutura transect: unknown option \"%s\"\n", flag.c_str());
      return usage(2);
    }
  }
  if (out.empty() || args.size() % 2 != 0) return usage(2);
  if (at < 0.0) at = 0.5 * def.length;
  if (!(at > 0.0 && at < def.length)) throw sutura::InputError("--at", "must lie inside the vessel's length");
  if (!(gap >= 0.0) || !std::isfinite(gap)) throw sutura::InputError("--gap", "must be finite and >= 0 m");
  using namespace sutura::tissue;
  TriangleMesh mesh = makeVessel(def);
  const MaterialDef material;
  MaterialMapping mapping;
  MassSpringModel model = buildSurfaceModel(mesh, material, {}, sutura::Vec3::Zero(), &mapping);
  MassSpringState state = makeState(model);
  IncisionState incision = makeIncisionState(mesh, model);
  const double w = 2.0 * def.radius;
  const CutSheet sheet{{sutura::Vec3(-w, w, at), sutura::Vec3(w, w, at)}, {sutura::Vec3(-w, -w, at), sutura::Vec3(w, -w, at)}};
  const IncisionResult r = applyIncision(sheet, springConstants(material, mapping), IncisionDef{}, mesh, model, state, incision);
  if (r.component_count != 2)
    throw sutura::InputError("transect", "the cut left " + std::to_string(r.component_count) + " pieces, not two");
  for (int v = 0; v < mesh.vertexCount(); ++v)
    if (r.component[v] != r.component[0]) mesh.vertices(2, v) += gap;
  saveObj(out, mesh.vertices, mesh.triangles);
  std::printf("%s: %d vertices, %d triangles, %zu edges cut, %zu vertices snapped, rims at z = %g and %g m\n",
              out.c_str(), mesh.vertexCount(), mesh.triangleCount(), r.cut_edges.size(), r.snapped.size(), at, at + gap);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) return usage(2);
  const std::string command = argv[1];
  const std::vector<std::string> args(argv + 2, argv + argc);
  try {
    if (command == "run") return runCommand(args);
    if (command == "vessel") return vesselCommand(args);
    if (command == "transect") return transectCommand(args);
    if (command == "--help" || command == "-h") return usage(0);
    std::fprintf(stderr, "sutura: unknown command \"%s\"\n", command.c_str());
    return usage(2);
  } catch (const sutura::InputError& e) {
    std::fprintf(stderr, "sutura: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "sutura: internal error: %s\n", e.what());
    return 4;
  }
}
