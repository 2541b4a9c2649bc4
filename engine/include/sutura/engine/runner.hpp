// Runs a scene to its duration and writes its outputs: what `sutura run` does.
#pragma once

#include <sutura/engine/scene.hpp>

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

namespace sutura {

struct RunOptions {
  std::string out_dir = "out";     // created if missing
  std::ostream* progress = nullptr;  // progress lines (steps, simulated time, step rate); null: quiet
  bool progress_in_place = false;    // a terminal: rewrite one line with '\r' instead of a line per report
};

struct RunSummary {
  std::int64_t steps = 0;
  double simulated_time = 0.0;  // s
  double median_us = 0.0, p99_us = 0.0, max_us = 0.0;  // wall time per step
  bool halted = false;          // stopped early on an instability
  std::vector<Event> events;
  std::string trace_path, summary_path, mesh_path;
  // Cut scenes: before_fracture.obj (the step before the first fracture),
  // after_fracture.obj, mid_cut.obj (50 ms after it) and complete.obj (the
  // first step with two pieces), as far as the run gets.
  std::vector<std::string> snapshot_paths;
};

// Trace columns: step, time_s, force_ext_N, max_displacement_m,
// kinetic_energy_J, elastic_energy_J, then, only when the scene has tools,
// tool_force_{x,y,z}_N and tool_torque_{x,y,z}_Nm (ForceReadout::tool_force_W,
// tool_torque_W), then for suture scenes the feedback columns, for cutting
// scenes tool_elastic_{x,y,z}_N and tool_friction_{x,y,z}_N (the two parts of
// tool_force), surface_tension_N, cut_phase and components, then the timing columns, all named
// wall_*: wall_step_us. Everything but wall_* is deterministic.
RunSummary runScene(const SceneDef& scene, const RunOptions& options);

}  // namespace sutura
