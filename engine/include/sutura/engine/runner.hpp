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
};

// Trace columns: step, time_s, force_ext_N, max_displacement_m,
// kinetic_energy_J, elastic_energy_J, then, only when the scene has tools,
// tool_force_{x,y,z}_N and tool_torque_{x,y,z}_Nm (ForceReadout::tool_force_W,
// tool_torque_W), then the timing columns, all named
// wall_*: wall_step_us. Everything but wall_* is deterministic.
RunSummary runScene(const SceneDef& scene, const RunOptions& options);

}  // namespace sutura
