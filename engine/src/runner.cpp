#include <sutura/engine/runner.hpp>
#include <sutura/engine/world.hpp>

#include <sutura/tissue/mesh.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>

namespace sutura {

namespace {

double percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const std::size_t index = static_cast<std::size_t>(std::ceil(q * static_cast<double>(values.size()))) - 1;
  return values[std::min(index, values.size() - 1)];
}

nlohmann::json eventJson(const Event& e) {
  return {{"time_s", e.time},
          {"kind", toString(e.kind)},
          {"where", e.where},
          {"point_m", {e.point_W.x(), e.point_W.y(), e.point_W.z()}},
          {"force_N", {e.force_W.x(), e.force_W.y(), e.force_W.z()}},
          {"detail", e.detail}};
}

}  // namespace

RunSummary runScene(const SceneDef& scene, const RunOptions& options) {
  World world(scene);
  namespace fs = std::filesystem;
  fs::create_directories(options.out_dir);
  RunSummary summary;
  summary.trace_path = (fs::path(options.out_dir) / "trace.csv").string();
  summary.summary_path = (fs::path(options.out_dir) / "summary.json").string();
  summary.mesh_path = (fs::path(options.out_dir) / "final.obj").string();

  std::FILE* trace = nullptr;
  const bool tools = !scene.tools.empty();
  const bool suture = scene.piercing || scene.suture;
  const bool cutting = scene.cutting.has_value();
  if (scene.outputs.trace) {
    trace = std::fopen(summary.trace_path.c_str(), "w");
    if (!trace) throw InputError(summary.trace_path, "cannot open for writing");
    std::string clamp_columns;
    for (std::size_t c = 0; c < world.clamps().size(); ++c)
      clamp_columns += ",clamp" + std::to_string(c) + "_travel_m,clamp" + std::to_string(c) + "_force_N";
    std::fprintf(trace, "step,time_s,force_ext_N,max_displacement_m,kinetic_energy_J,elastic_energy_J%s%s%s%s,wall_step_us\n",
                 tools ? ",tool_force_x_N,tool_force_y_N,tool_force_z_N,tool_torque_x_Nm,tool_torque_y_Nm,tool_torque_z_Nm"
                       : "",
                 suture ? ",feedback_x_N,feedback_y_N,feedback_z_N,tip_tension_N,thread_tension_N,punctures,thread_contacts,"
                          "thread_taut_contacts"
                        : "",
                 cutting ? ",tool_elastic_x_N,tool_elastic_y_N,tool_elastic_z_N,tool_friction_x_N,tool_friction_y_N,"
                           "tool_friction_z_N,surface_tension_N,cut_phase,components"
                         : "",
                 clamp_columns.c_str());
  }

  // Round, not truncate: duration / time_step is rarely an exact binary fraction.
  const auto total_steps = static_cast<std::int64_t>(std::llround(scene.duration / scene.time_step));
  std::vector<double> step_us;
  step_us.reserve(static_cast<std::size_t>(total_steps));
  std::map<std::string, std::vector<double>> stage_us;
  const auto wall_start = std::chrono::steady_clock::now();
  auto last_report = wall_start;
  // Cut scenes: OBJ snapshots at the cut's events (docs/cutting.md).
  const bool snapshots = cutting && scene.outputs.snapshots;
  Points3 previous_positions;
  std::vector<Triangle> previous_triangles;
  double fracture_time = -1.0;
  bool mid_written = false, complete_written = false;
  auto snapshot = [&](const std::string& name, const Points3& x, const std::vector<Triangle>& t) {
    const std::string path = (fs::path(options.out_dir) / name).string();
    tissue::saveObj(path, x, t);
    summary.snapshot_paths.push_back(path);
  };
  for (std::int64_t k = 0; k < total_steps; ++k) {
    if (snapshots && fracture_time < 0) {
      const RenderData r = world.renderData();
      previous_positions = *r.positions;
      previous_triangles = *r.triangles;
    }
    if (!world.step()) {
      summary.halted = true;
      break;
    }
    if (snapshots) {
      const CutReadout c = world.cutting();
      const RenderData r = world.renderData();
      if (fracture_time < 0 && c.fractures > 0) {
        fracture_time = world.time();
        snapshot("before_fracture.obj", previous_positions, previous_triangles);
        snapshot("after_fracture.obj", *r.positions, *r.triangles);
      }
      if (fracture_time >= 0 && !mid_written && world.time() >= fracture_time + 0.05 - 1e-12) {
        mid_written = true;
        snapshot("mid_cut.obj", *r.positions, *r.triangles);
      }
      if (!complete_written && c.components >= 2) {
        complete_written = true;
        snapshot("complete.obj", *r.positions, *r.triangles);
      }
    }
    const Profile& profile = world.lastProfile();
    step_us.push_back(profile.total_us);
    for (const Profile::Stage& s : profile.stages) stage_us[s.name].push_back(s.microseconds);
    for (Event& e : world.takeEvents()) summary.events.push_back(std::move(e));
    if (trace) {
      const ForceReadout forces = world.forces();
      std::fprintf(trace, "%lld,%.9g,%.17g,%.17g,%.17g,%.17g", static_cast<long long>(world.stepCount()), world.time(),
                   forces.external_load_W.norm(), world.maxDisplacement(), world.kineticEnergy(), world.elasticEnergy());
      if (tools) {
        const Vec3& f = forces.tool_force_W;
        const Vec3& m = forces.tool_torque_W;
        std::fprintf(trace, ",%.17g,%.17g,%.17g,%.17g,%.17g,%.17g", f.x(), f.y(), f.z(), m.x(), m.y(), m.z());
      }
      if (suture) {
        const SutureReadout r = world.suture();
        std::fprintf(trace, ",%.17g,%.17g,%.17g,%.17g,%.17g,%d,%d,%d", r.feedback_W.x(), r.feedback_W.y(),
                     r.feedback_W.z(), r.tip_tension, r.thread_on_needle_W.norm(), r.tissue_punctures, r.thread_contacts,
                     r.thread_taut_contacts);
      }
      if (cutting) {
        const CutReadout c = world.cutting();
        const Vec3& fr = forces.tool_friction_force_W;
        const Vec3 el = forces.tool_force_W - fr;
        std::fprintf(trace, ",%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%s,%d", el.x(), el.y(), el.z(), fr.x(), fr.y(),
                     fr.z(), c.surface_tension, tissue::toString(c.phase), c.components);
      }
      for (const ClampReadout& c : world.clamps()) std::fprintf(trace, ",%.17g,%.17g", c.travel, c.tissue_force);
      std::fprintf(trace, ",%.3f\n", profile.total_us);
    }
    const auto now = std::chrono::steady_clock::now();
    if (options.progress && (now - last_report > std::chrono::milliseconds(500) || k + 1 == total_steps)) {
      const double elapsed = std::chrono::duration<double>(now - wall_start).count();
      *options.progress << (options.progress_in_place ? "\r" : "") << "step " << (k + 1) << "/" << total_steps << "  t = " << world.time() << " s  "
                        << static_cast<long long>((k + 1) / std::max(elapsed, 1e-9)) << " steps/s"
                        << (options.progress_in_place ? "" : "\n") << std::flush;
      last_report = now;
    }
  }
  for (Event& e : world.takeEvents()) summary.events.push_back(std::move(e));  // the halting step's events
  if (options.progress && options.progress_in_place) *options.progress << "\n";
  if (trace) std::fclose(trace);

  summary.steps = world.stepCount();
  summary.simulated_time = world.time();
  summary.median_us = percentile(step_us, 0.5);
  summary.p99_us = percentile(step_us, 0.99);
  summary.max_us = step_us.empty() ? 0.0 : *std::max_element(step_us.begin(), step_us.end());

  if (scene.outputs.final_mesh) {
    const RenderData render = world.renderData();
    tissue::saveObj(summary.mesh_path, *render.positions, *render.triangles);
  }
  if (scene.outputs.summary) {
    nlohmann::json out;
    out["scene"] = scene.name;
    out["model"] = toString(scene.tissue.model);
    out["integrator"] = tissue::toString(scene.tissue.integrator.kind);
    out["substeps"] = scene.tissue.integrator.substeps;
    out["time_step_s"] = scene.time_step;
    out["steps"] = summary.steps;
    out["simulated_time_s"] = summary.simulated_time;
    out["halted"] = summary.halted;
    out["wall_step_us"] = {{"median", summary.median_us}, {"p99", summary.p99_us}, {"max", summary.max_us}};
    nlohmann::json stages = nlohmann::json::object();
    for (const auto& [name, values] : stage_us) {
      stages[name] = {{"median", percentile(values, 0.5)}, {"p99", percentile(values, 0.99)},
                      {"max", *std::max_element(values.begin(), values.end())}};
    }
    out["wall_stage_us"] = stages;
    if (const std::optional<tissue::CenterlineCalibration> c = world.centerlineCalibration()) {
      out["centerline_calibration"] = {{"node_count", c->fitted.node_count},
                                       {"stretch_stiffness_N_per_m", c->fitted.stretch_stiffness},
                                       {"bending_stiffness_N_per_m", c->fitted.bending_stiffness},
                                       {"radial_stiffness_N_per_m", c->fitted.radial_stiffness},
                                       {"cantilever", c->cantilever},
                                       {"residual", {{"stretch", c->stretch_residual},
                                                     {"bending", c->bending_residual},
                                                     {"indentation", c->indentation_residual}}}};
    }
    if (scene.suture) {
      const SutureReadout r = world.suture();
      out["thread_contact"] = {{"taut_contact_steps", r.thread_taut_contact_steps},
                               {"unresolved_contact_steps", r.thread_unresolved_contact_steps}};
    }
    out["final"] = {{"max_displacement_m", world.maxDisplacement()},
                    {"kinetic_energy_J", world.kineticEnergy()},
                    {"elastic_energy_J", world.elasticEnergy()}};
    nlohmann::json events = nlohmann::json::array();
    for (const Event& e : summary.events) events.push_back(eventJson(e));
    out["events"] = events;
    std::ofstream file(summary.summary_path);
    if (!file) throw InputError(summary.summary_path, "cannot open for writing");
    file << out.dump(2) << "\n";
  }
  return summary;
}

}  // namespace sutura
