#include "world_impl.hpp"

#include <sutura/tissue/surface_tension.hpp>

#include <algorithm>
#include <string_view>

namespace sutura {

World::World(const SceneDef& scene) : impl_(std::make_unique<Impl>(scene)) {}
World World::fromSceneFile(const std::string& path) { return World(loadSceneFile(path)); }
World World::fromSceneJson(const std::string& json_text, const std::string& base_dir) {
  return World(parseScene(json_text, base_dir));
}
World::~World() = default;
World::World(World&&) noexcept = default;
World& World::operator=(World&&) noexcept = default;

const SceneDef& World::scene() const { return impl_->scene; }
bool World::step() { return step(impl_->scene.time_step); }

bool World::step(double dt) {
  if (!(dt > 0.0) || !std::isfinite(dt)) throw InputError("dt", "time step must be positive and finite, got " + std::to_string(dt));
  Impl& w = *impl_;
  if (w.halted) return false;
  const auto t0 = Clock::now();
  w.profile.stages.clear();

  auto stage_start = Clock::now();
  // Loads are evaluated at the end of the step, where backward Euler balances forces.
  w.applyLoads(w.state.time + dt);
  w.profile.stages.push_back({"loads", microsecondsSince(stage_start)});

  if (w.tool_world) {
    if (dt != w.scene.time_step)
      throw InputError("dt", "a scene with tools steps by its time_step " + std::to_string(w.scene.time_step) +
                                 " s (the tools' frame), got " + std::to_string(dt));
    stage_start = Clock::now();
    w.stepTools();
    w.profile.stages.push_back({"tools", microsecondsSince(stage_start)});
    stage_start = Clock::now();
    w.collide();
    w.profile.stages.push_back({"collision", microsecondsSince(stage_start)});
    stage_start = Clock::now();
    if (w.cutting) w.cutting->prepare(w);
    if (w.suture_stage) w.suture_stage->prepare(w);  // suture stage: needle contacts at its holes
    w.respond();
    if (w.cutting) w.cutting->friction(w);
    w.profile.stages.push_back({"contact", microsecondsSince(stage_start)});
  }

  if (w.suture_stage) {  // suture stage: friction, holds, thread step and its loads, before the solve
    stage_start = Clock::now();
    w.suture_stage->load(w, dt);
    // The thread-tissue detection runs inside the thread's step (its response
    // re-detects) but is collision: it is booked there, the rest stays "suture".
    const double detect_us = 1e6 * w.suture_stage->threadDetectionSeconds();
    for (Profile::Stage& s : w.profile.stages)
      if (std::string_view(s.name) == "collision") s.microseconds += detect_us;
    w.profile.stages.push_back({"suture", microsecondsSince(stage_start) - detect_us});
  }
  if (w.tissue_contact) {  // tissue-tissue contact: its springs join the solve
    stage_start = Clock::now();
    w.tissue_contact->add(w, dt);
    w.profile.stages.push_back({"tissue_contact", microsecondsSince(stage_start)});
  }
  stage_start = Clock::now();
  if (!w.clamps.empty()) w.beginClamps(dt);
  const tissue::StepReport report = w.solve(dt);
  if (!w.clamps.empty()) w.endClamps(report.stable);
  if (w.tissue_contact) w.tissue_contact->finish(w, report.stable);  // takes its springs back out
  if (w.suture_stage) w.suture_stage->takeFriction(w, report.stable);  // reads and takes out its friction springs
  if (report.stable) w.readContactForces();
  w.profile.stages.push_back({"solve", microsecondsSince(stage_start)});
  if (report.stable && w.suture_stage) {  // suture stage: piercing, handover, readouts
    stage_start = Clock::now();
    w.suture_stage->finish(w);
    w.profile.stages.push_back({"piercing", microsecondsSince(stage_start)});
  }
  if (report.stable && w.cutting) {
    stage_start = Clock::now();
    w.cutting->finish(w);
    w.profile.stages.push_back({"cut", microsecondsSince(stage_start)});
  }


  const double t_end = w.state.time + (report.stable ? 0.0 : dt);
  if (!report.stable) {
    w.halted = true;
    Event e;
    e.time = t_end;
    e.kind = EventKind::kInstability;
    e.detail = report.failure + " (" + tissue::toString(w.integrator.def().kind) + ", dt " + std::to_string(dt) +
               " s, " + std::to_string(w.integrator.def().substeps) + " substeps); state rolled back to t = " +
               std::to_string(w.state.time) + " s";
    w.events.push_back(std::move(e));
  } else if (!report.converged) {
    Event e;
    e.time = t_end;
    e.kind = EventKind::kSolverNotConverged;
    e.detail = report.failure + ", relative residual " + std::to_string(report.residual_relative);
    w.events.push_back(std::move(e));
  }
  if (report.stable) {
    // Period-2 cycles are reported, not left silent: the watch looks at the
    // simulated vertices (the region on LR and hybrid bodies).
    const int rebuilds = w.localized ? w.localized->regionReport().rebuilds : 0;
    if (w.topology_version != w.watched_topology || rebuilds != w.watched_rebuilds) {
      w.period_two.restart();
      w.watched_topology = w.topology_version;
      w.watched_rebuilds = rebuilds;
    }
    double amplitude = 0.0;
    const std::vector<int> none;
    const std::vector<int>& watched = w.localized ? w.localized->regionVertices() : none;
    if (w.period_two.observe(w.state.x, watched, !w.localized, amplitude)) {
      Event e;
      e.time = t_end;
      e.kind = EventKind::kPeriodTwo;
      e.detail = "the simulated tissue has alternated step to step for " + std::to_string(PeriodTwoWatch::kWindow) +
                 " steps (projected change " + std::to_string(amplitude) + " m a step) instead of moving: a period-2 cycle (" +
                 tissue::toString(w.scene.tissue.integrator.kind) +
                 "; a lagged tangent or a stiff contact; implicit_euler or more substeps usually end it)";
      w.events.push_back(std::move(e));
    }
    ++w.steps;
  }
  w.profile.total_us = microsecondsSince(t0);
  return report.stable;
}

bool World::halted() const { return impl_->halted; }
std::optional<tissue::CenterlineCalibration> World::centerlineCalibration() const { return impl_->calibration; }
double World::time() const { return impl_->state.time; }
std::int64_t World::stepCount() const { return impl_->steps; }

void World::setUserLoad(int vertex, const Vec3& force_W) {
  Impl& w = *impl_;
  if (vertex < 0 || vertex >= w.model.nodeCount()) throw InputError("setUserLoad.vertex", "out of range: " + std::to_string(vertex));
  if (!force_W.allFinite()) throw InputError("setUserLoad.force_W", "non-finite force");
  for (auto& [v, f] : w.user_loads) {
    if (v == vertex) {
      f = force_W;
      return;
    }
  }
  w.user_loads.emplace_back(vertex, force_W);
}

void World::clearUserLoads() { impl_->user_loads.clear(); }

namespace {
const World::Impl::ToolSlot& toolSlot(const World::Impl& w, int tool, const char* where) {
  if (tool < 0 || tool >= static_cast<int>(w.tool_slots.size()))
    throw InputError(where, "tool " + std::to_string(tool) + " out of range: the scene has " +
                                std::to_string(w.tool_slots.size()) + " tools");
  return w.tool_slots[tool];
}
}  // namespace

void World::releaseTool(int tool) { impl_->tool_world->release(toolSlot(*impl_, tool, "releaseTool.tool").id); }
void World::graspTool(int tool) { impl_->tool_world->grasp(toolSlot(*impl_, tool, "graspTool.tool").id); }
bool World::toolGrasped(int tool) const { return impl_->tool_world->grasped(toolSlot(*impl_, tool, "toolGrasped.tool").id); }

ForceReadout World::forces() const {
  const Impl& w = *impl_;
  ForceReadout out;
  if (w.tool_world) {
    out = w.tool_readout;
  } else {
    for (Eigen::Index i = 0; i < w.state.f_ext.cols(); ++i) out.external_load_W += w.state.f_ext.col(i);
  }
  // The clamps hold the pinned nodes against everything else acting on them:
  // the internal forces of the springs that leave the pinned set (those inside
  // it cancel: surfaceTension's sum) and the loads and weight on the pinned
  // nodes themselves (their drag vanishes: they do not move). This touches only
  // the springs at the pins, not a force pass over the whole wall, so a trainer
  // reading forces() every frame does not pay for the mesh.
  std::vector<int> pinned;
  for (int i = 0; i < w.model.nodeCount(); ++i)
    if (w.model.pinned[i]) pinned.push_back(i);
  out.clamp_reaction_W = -w.pullOnPinned(pinned);
  // Soft pins: their supports' pull on the tissue is part of the clamp's reaction.
  out.clamp_reaction_W += tissue::supportReaction(w.model, w.state.x);
  return out;
}

double World::kineticEnergy() const {
  return impl_->localized ? impl_->localized->kineticEnergy() : tissue::kineticEnergy(impl_->model, impl_->state.v);
}
double World::elasticEnergy() const {
  return impl_->localized ? impl_->localized->elasticEnergy() : tissue::elasticEnergy(impl_->model, impl_->state.x);
}
double World::maxDisplacement() const {
  return (impl_->state.x - impl_->model.rest_positions).colwise().norm().maxCoeff();
}
std::vector<ClampReadout> World::clamps() const {
  std::vector<ClampReadout> out;
  for (std::size_t c = 0; c < impl_->clamps.size(); ++c) {
    const tissue::SlidingClamp& k = impl_->clamps[c];
    out.push_back({impl_->clamp_pin[c], k.def.axis, k.travel, k.speed, k.tissue_force});
  }
  return out;
}
CutReadout World::cutting() const { return impl_->cutting ? impl_->cutting->readout : CutReadout{}; }
double World::totalMass() const { return impl_->model.totalMass(); }
std::vector<int> World::regionVertices() const {
  if (!impl_->localized) return {};
  std::vector<int> r = impl_->localized->regionVertices();
  std::sort(r.begin(), r.end());
  return r;
}
std::vector<int> World::reshapingVertices() const {
  return impl_->localized ? impl_->localized->reshapingVertices() : std::vector<int>{};
}

int World::vertexCount() const { return impl_->model.nodeCount(); }

std::vector<Event> World::takeEvents() {
  std::vector<Event> out;
  out.swap(impl_->events);
  return out;
}

const Profile& World::lastProfile() const { return impl_->profile; }

RenderData World::renderData() const {
  const Impl& w = *impl_;
  RenderData data;
  data.positions = &w.state.x;
  data.normals = tissue::vertexNormals(w.state.x, w.mesh.triangles);
  data.triangles = &w.mesh.triangles;
  data.topology_version = w.topology_version;
  return data;
}

}  // namespace sutura
