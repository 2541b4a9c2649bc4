// Private to the engine: the World's state and its stages, shared by world.cpp
// and the stage files (cutting_stage.cpp, suture_stage.cpp). Not installed.
#pragma once

#include <sutura/engine/world.hpp>

#include <sutura/collision/collision_world.hpp>
#include <sutura/tissue/clamp.hpp>
#include <sutura/tissue/contact_response.hpp>
#include <sutura/tissue/integrator.hpp>
#include <sutura/tools/tool_world.hpp>
#include <sutura/tissue/localized_body.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/surface_tension.hpp>

#include "cutting_stage.hpp"
#include "suture_stage.hpp"
#include "tissue_contact_stage.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <optional>
#include <random>
#include <span>
#include <string>

namespace sutura {

namespace world_detail {

using Clock = std::chrono::steady_clock;

inline double microsecondsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::micro>(Clock::now() - start).count();
}

inline std::string pointer(const std::string& base, std::size_t index) { return base + "/" + std::to_string(index); }

// The vertices a pin entry selects.
inline std::vector<int> pinVertices(const PinDef& pin, const std::string& where, const tissue::TriangleMesh& mesh) {
  const int n = mesh.vertexCount();
  std::vector<int> out;
  const double z_lo = mesh.vertices.row(2).minCoeff(), z_hi = mesh.vertices.row(2).maxCoeff();
  // Vertices generated on an end plane can sit a few ulps off it.
  const double slack = 1e-9 * std::max(1.0, z_hi - z_lo);
  switch (pin.kind) {
    case PinDef::Kind::kEnds:
      for (int i = 0; i < n; ++i) {
        const double z = mesh.vertices(2, i);
        if (z <= z_lo + pin.end_extent + slack || z >= z_hi - pin.end_extent - slack) out.push_back(i);
      }
      break;
    case PinDef::Kind::kVertices:
      for (std::size_t j = 0; j < pin.vertices.size(); ++j) {
        const int v = pin.vertices[j];
        if (v < 0 || v >= n) {
          throw InputError(pointer(where + "/vertices", j),
                           "vertex " + std::to_string(v) + " out of range: the mesh has " + std::to_string(n) + " vertices");
        }
        out.push_back(v);
      }
      break;
    case PinDef::Kind::kBox:
      for (int i = 0; i < n; ++i) {
        const Vec3 p = mesh.vertices.col(i);
        if ((p.array() >= pin.box_min.array()).all() && (p.array() <= pin.box_max.array()).all()) out.push_back(i);
      }
      break;
  }
  return out;
}

// Rigid pins (entries without a stiffness) as one flag per vertex.
inline std::vector<std::uint8_t> resolvePins(const TissueDef& tissue, const tissue::TriangleMesh& mesh) {
  std::vector<std::uint8_t> pinned(mesh.vertexCount(), 0);
  for (std::size_t k = 0; k < tissue.pins.size(); ++k) {
    const PinDef& pin = tissue.pins[k];
    const std::vector<int> vertices = pinVertices(pin, pointer("/tissue/pins", k), mesh);
    if (!pin.stiffness) {
      for (int v : vertices) pinned[v] = 1;
    }
  }
  return pinned;
}

// Soft pins (entries with a stiffness) as supports of the model, one per
// vertex: a vertex also rigidly pinned stays pinned; a vertex in several soft
// entries gets the sum of their stiffnesses (springs in parallel).
inline void addSupports(const TissueDef& tissue, const tissue::TriangleMesh& mesh, tissue::MassSpringModel& model) {
  std::vector<double> k(mesh.vertexCount(), 0.0);
  for (std::size_t e = 0; e < tissue.pins.size(); ++e) {
    const PinDef& pin = tissue.pins[e];
    if (!pin.stiffness) continue;
    for (int v : pinVertices(pin, pointer("/tissue/pins", e), mesh)) k[v] += *pin.stiffness;
  }
  for (int v = 0; v < mesh.vertexCount(); ++v) {
    if (k[v] > 0.0 && !model.pinned[v]) model.supports.add(v, k[v]);
  }
}

// A scripted load resolved against the mesh: the vertices it acts on and the
// force on each at full magnitude.
struct ResolvedLoad {
  LoadDef def;
  std::vector<int> vertices;
  std::vector<Vec3> force_at_full;  // N per vertex
};

inline std::vector<ResolvedLoad> resolveLoads(const SceneDef& scene, const tissue::TriangleMesh& mesh,
                                       const std::vector<std::uint8_t>& pinned) {
  const int n = mesh.vertexCount();
  const Points3 normals = tissue::vertexNormals(mesh.vertices, mesh.triangles);
  int free_count = 0;
  for (std::uint8_t p : pinned) free_count += !p;
  std::vector<ResolvedLoad> loads;
  for (std::size_t k = 0; k < scene.loads.size(); ++k) {
    const LoadDef& def = scene.loads[k];
    const std::string where = pointer("/loads", k);
    ResolvedLoad load{def, {}, {}};
    if (def.target == LoadDef::Target::kVertexNormal) {
      if (def.vertex < 0 || def.vertex >= n) {
        throw InputError(where + "/vertex",
                         "vertex " + std::to_string(def.vertex) + " out of range: the mesh has " + std::to_string(n) + " vertices");
      }
      if (pinned[def.vertex]) throw InputError(where + "/vertex", "vertex " + std::to_string(def.vertex) + " is pinned");
      load.vertices = {def.vertex};
      // The inward normal at rest, held fixed: a dead load, so its work has a potential.
      load.force_at_full = {-def.force * normals.col(def.vertex)};
    } else {
      if (def.count > free_count) {
        throw InputError(where + "/count", "asks for " + std::to_string(def.count) + " vertices but only " +
                                               std::to_string(free_count) + " are free");
      }
      load.vertices = tissue::drawFreeVertices(def.count, def.seed, pinned);
      const Vec3 per_vertex = (def.force / def.count) * def.direction.normalized();
      load.force_at_full.assign(load.vertices.size(), per_vertex);
    }
    loads.push_back(std::move(load));
  }
  return loads;
}

inline double loadFactor(const LoadDef& def, double t) {
  if (t < def.start || t >= def.end) return 0.0;
  if (def.profile == LoadDef::Profile::kRamp && def.ramp_time > 0) return std::min(1.0, (t - def.start) / def.ramp_time);
  return 1.0;
}

}  // namespace world_detail

using namespace world_detail;

// Watches for a period-2 cycle: the simulated vertices' positions projected on
// fixed pseudo-random signs per coordinate give one number a step; in a
// period-2 cycle its step-to-step change flips sign every step while its
// two-step change stays small. Over the last kWindow steps: at least
// kWindow - 4 flips, every change over kFloor, and the mean two-step change
// under a quarter of the mean one-step change. Reported once, re-armed after
// kRearm quiet steps. Costs one pass over the simulated vertices (the region
// on LR and hybrid bodies), no per-vertex history.
class PeriodTwoWatch {
 public:
  static constexpr int kWindow = 20;
  static constexpr double kFloor = 1e-8;  // m, of the projection's step change
  static constexpr int kRearm = 200;

  // Returns true when a cycle is first seen; `amplitude` the mean step change (m).
  bool observe(const Points3& x, std::span<const int> vertices, bool all, double& amplitude) {
    double s = 0.0;
    auto add = [&](int i) {
      const std::uint32_t h = static_cast<std::uint32_t>(i) * 2654435761u;
      s += ((h >> 29) & 1 ? x(0, i) : -x(0, i)) + ((h >> 30) & 1 ? x(1, i) : -x(1, i)) + ((h >> 31) & 1 ? x(2, i) : -x(2, i));
    };
    if (all) {
      for (int i = 0; i < x.cols(); ++i) add(i);
    } else {
      for (int i : vertices) add(i);
    }
    if (static_cast<int>(history_.size()) == kWindow) history_.erase(history_.begin());
    history_.push_back(s);
    const bool cycling = cyclingNow(amplitude);
    quiet_ = cycling ? 0 : quiet_ + 1;
    if (cycling && armed_) {
      armed_ = false;
      return true;
    }
    if (quiet_ >= kRearm) armed_ = true;
    return false;
  }
  // A new set of simulated vertices (a region change, a cut): the projection jumps.
  void restart() { history_.clear(); }

 private:
  bool cyclingNow(double& amplitude) const {
    if (static_cast<int>(history_.size()) < kWindow) return false;
    int flips = 0;
    double one = 0.0, two = 0.0;
    for (int k = 1; k < kWindow; ++k) {
      const double d = history_[k] - history_[k - 1];
      if (!(std::abs(d) > kFloor)) return false;
      one += std::abs(d);
      if (k >= 2) {
        flips += d * (history_[k - 1] - history_[k - 2]) < 0.0;
        two += std::abs(history_[k] - history_[k - 2]);
      }
    }
    one /= kWindow - 1;
    two /= kWindow - 2;
    amplitude = one;
    return flips >= kWindow - 4 && two < 0.25 * one;
  }
  std::vector<double> history_;
  bool armed_ = true;
  int quiet_ = 0;
};

struct World::Impl {
  SceneDef scene;
  tissue::TriangleMesh mesh;
  // Of `model` (declared first: buildModel fills it): the constants a cut re-makes springs with.
  tissue::MaterialMapping mapping;
  tissue::MassSpringModel model;
  tissue::MassSpringState state;
  tissue::Integrator integrator;
  std::vector<ResolvedLoad> loads;
  std::vector<std::pair<int, Vec3>> user_loads;
  std::vector<Event> events;
  Profile profile;
  bool halted = false;
  std::int64_t steps = 0;
  std::uint64_t topology_version = 1;

  static tissue::TriangleMesh loadMesh(const SceneDef& scene) {
    if (scene.tissue.mesh_asset.empty()) return tissue::makeVessel(scene.tissue.vessel);
    tissue::TriangleMesh mesh = tissue::loadObj(scene.tissue.mesh_asset);
    tissue::MeshCheckOptions check;
    check.require_closed = !scene.tissue.mesh_open;
    tissue::validateMesh(mesh, scene.tissue.mesh_asset, check);
    return mesh;
  }

  static tissue::MassSpringModel buildModel(const SceneDef& scene, const tissue::TriangleMesh& mesh,
                                            tissue::MaterialMapping* mapping) {
    tissue::MassSpringModel model =
        tissue::buildSurfaceModel(mesh, scene.tissue.material, resolvePins(scene.tissue, mesh), scene.gravity, mapping);
    addSupports(scene.tissue, mesh, model);
    return model;
  }

  // LR and hybrid scenes simulate through a LocalizedBody; the surface model
  // above stays the constant description of the wall.
  std::optional<tissue::LocalizedBody> localized;
  std::optional<tissue::CenterlineCalibration> calibration;  // made at build (hybrid, a stiffness left 0)
  PeriodTwoWatch period_two;
  // The mesh and region the watch's history belongs to (a cut or a region change restarts it).
  std::uint64_t watched_topology = 0;
  int watched_rebuilds = -1;

  // The centerline's fit against the full surface model. A mesh of several
  // pieces (two vessel ends, each clamped at its far end) is fitted on its
  // largest piece alone, as a cantilever, at the node spacing of the whole
  // mesh's centerline: the stiffnesses are per segment, so they carry over to
  // every piece of the same wall and spacing (a piece of another length or
  // radius gets the largest one's).
  tissue::CenterlineCalibration calibrateCenterline(int node_count) const {
    std::vector<int> piece;
    const int pieces = tissue::connectedComponents(mesh.vertexCount(), mesh.triangles, piece);
    if (pieces <= 1) return tissue::calibrateCenterline(mesh, model, scene.tissue.localization, node_count);
    std::vector<int> size(pieces, 0);
    for (int k : piece) ++size[k];
    const int largest = static_cast<int>(std::max_element(size.begin(), size.end()) - size.begin());
    std::vector<int> index(mesh.vertexCount(), -1);
    tissue::TriangleMesh part;
    part.vertices.resize(3, size[largest]);
    std::vector<std::uint8_t> pinned;
    for (int v = 0, n = 0; v < mesh.vertexCount(); ++v) {
      if (piece[v] != largest) continue;
      index[v] = n;
      part.vertices.col(n++) = mesh.vertices.col(v);
      pinned.push_back(model.pinned[v]);
    }
    for (const Triangle& t : mesh.triangles)
      if (index[t[0]] >= 0) part.triangles.push_back({index[t[0]], index[t[1]], index[t[2]]});
    tissue::MassSpringModel part_model = tissue::buildSurfaceModel(part, scene.tissue.material, pinned, scene.gravity);
    for (int k = 0; k < model.supports.size(); ++k)
      if (index[model.supports.node[k]] >= 0) part_model.supports.add(index[model.supports.node[k]], model.supports.stiffness[k]);
    const tissue::Centerline whole = tissue::buildCenterline(mesh, model.pinned, node_count);
    const double extent = (part.vertices.transpose() * whole.axis).maxCoeff() - (part.vertices.transpose() * whole.axis).minCoeff();
    const int part_nodes = std::max(2, static_cast<int>(std::lround(extent / whole.spacing)) + 1);
    tissue::CenterlineCalibration fit = tissue::calibrateCenterline(part, part_model, scene.tissue.localization, part_nodes);
    fit.fitted.node_count = whole.real_count;
    return fit;
  }

  void buildLocalized() {
    if (scene.tissue.model == ModelKind::kSurface) return;
    const bool hybrid = scene.tissue.model == ModelKind::kHybrid;
    tissue::CenterlineDef centerline = scene.tissue.centerline;
    if (hybrid && (centerline.stretch_stiffness == 0 || centerline.bending_stiffness == 0 || centerline.radial_stiffness == 0)) {
      try {
        calibration = calibrateCenterline(centerline.node_count);
      } catch (const InputError& e) {
        throw InputError("/tissue/centerline", std::string("cannot calibrate (") + e.what() +
                                                   "); clamp an end or give stretch_, bending_ and radial_stiffness");
      }
      if (centerline.stretch_stiffness == 0) centerline.stretch_stiffness = calibration->fitted.stretch_stiffness;
      if (centerline.bending_stiffness == 0) centerline.bending_stiffness = calibration->fitted.bending_stiffness;
      if (centerline.radial_stiffness == 0) centerline.radial_stiffness = calibration->fitted.radial_stiffness;
      centerline.node_count = calibration->fitted.node_count;
    }
    localized.emplace(mesh, model, hybrid ? tissue::LocalizedKind::kHybrid : tissue::LocalizedKind::kLR, centerline,
                      scene.tissue.localization, scene.tissue.integrator);
    localized->prepare(scene.time_step);
  }

  // Tools and contact: built only when the scene declares tools.
  struct ToolSlot {
    tools::ToolId id;
    std::vector<collision::Shape> shapes_W;  // posed at the end of the last tools step
    std::vector<tissue::ContactForce> loads;  // this step's contacts on it (forces on the tissue)
  };
  std::optional<tools::ToolWorld> tool_world;
  std::optional<collision::CollisionWorld> collision_world;
  std::vector<ToolSlot> tool_slots;
  std::vector<int> feature_tool;  // Contact::tool_feature -> index into tool_slots
  collision::CollisionOutput collision_out;
  std::vector<collision::ToolShape> sweeps;
  Points3 f_contact;  // N, this step's contact forces on the tissue
  ForceReadout tool_readout;

  static std::vector<collision::Shape> shapesOf(const tools::ToolWorld& world, tools::ToolId id) {
    const tools::ToolShapes s = world.shapes(id);
    std::vector<collision::Shape> out;
    for (const collision::Box& b : s.boxes) out.emplace_back(b);
    for (const collision::Capsule& c : s.capsules) out.emplace_back(c);
    return out;
  }

  void buildTools() {
    if (scene.tools.empty()) return;
    tools::ToolWorldDef def;
    def.time_step = scene.time_step;
    def.gravity = scene.gravity;
    tool_world.emplace(def);
    for (std::size_t i = 0; i < scene.tools.size(); ++i) {
      const ToolDef& t = scene.tools[i];
      const std::string where = pointer("/tools", i);
      tools::Trajectory trajectory = [&] {
        try {
          return tools::Trajectory(t.keyframes);
        } catch (const InputError& e) {
          throw InputError(where + "/keyframes", e.what());
        }
      }();
      const tools::ToolMotionDef motion{t.mode, trajectory.keys().front().X_WT};
      const tools::ToolId id = t.kind == tools::ToolKind::kScalpel ? tool_world->addScalpel(t.scalpel, motion)
                                                                   : tool_world->addNeedle(t.needle, motion);
      tool_world->setTrajectory(id, std::move(trajectory));
      tool_slots.push_back({id, shapesOf(*tool_world, id), {}});
      feature_tool.push_back(static_cast<int>(i));  // one contact feature per tool: its shapes share the penalty
    }
    collision_world.emplace(model.rest_positions, mesh.triangles, collision::CollisionWorldDef{});
    f_contact = Points3::Zero(3, model.nodeCount());
  }

  // Stage "tools": the tools step with the last step's tissue reaction as loads.
  std::vector<std::size_t> next_grip;  // per tool: its next scripted grip change
  void stepTools() {
    if (next_grip.size() != tool_slots.size()) next_grip.assign(tool_slots.size(), 0);
    for (std::size_t i = 0; i < tool_slots.size(); ++i) {
      const std::vector<ToolDef::GripChange>& grip = scene.tools[i].grip;
      // A change at time t applies to the first step starting at t or later; the
      // slack absorbs the round-off of summed time steps.
      while (next_grip[i] < grip.size() && grip[next_grip[i]].time <= state.time + 1e-9 * scene.time_step) {
        if (grip[next_grip[i]].grasp) tool_world->grasp(tool_slots[i].id);
        else tool_world->release(tool_slots[i].id);
        ++next_grip[i];
      }
    }
    for (ToolSlot& slot : tool_slots) {
      for (const tissue::ContactForce& c : slot.loads)
        tool_world->addLoad(slot.id, {-c.force_W, c.point_W, Vec3::Zero(), c.stiffness_W, c.damping_W});
    }
    if (suture_stage) suture_stage->carryReleasedNeedles(*this);
    tool_world->step();
    // The tools' own events (a grasp or release, a coupling that failed and rolled back).
    events.insert(events.end(), tool_world->events().begin(), tool_world->events().end());
  }

  // Stage "collision": tool shapes swept over the step against the tissue now.
  void collide() {
    sweeps.clear();
    for (std::size_t i = 0; i < tool_slots.size(); ++i) {
      ToolSlot& slot = tool_slots[i];
      std::vector<collision::Shape> end = shapesOf(*tool_world, slot.id);
      for (std::size_t k = 0; k < end.size(); ++k)
        sweeps.push_back(collision::linearSweep(static_cast<int>(i), slot.shapes_W[k], end[k]));
      slot.shapes_W = std::move(end);
    }
    if (cutting) cutting->skipOwned(*this, sweeps);
    collision_world->step(state.x, sweeps, collision_out);
  }

  // Stage "contact": penalty forces on the tissue. Lagged: added to f_ext from
  // the positions at the start of the step. Implicit: contact springs the solve
  // includes, whose forces are read back after it (readContactForces). Either
  // way their reactions are the tools' loads for the next step.
  std::vector<tissue::ContactSpring> contact_springs;
  std::vector<int> spring_feature;  // Contact::tool_feature per contact spring
  bool implicitContact() const { return scene.contact.mode == tissue::ContactMode::kImplicit; }

  void respond() {
    f_contact.setZero();
    ForceReadout& out = tool_readout;
    out.external_load_W.setZero();  // scripted + user loads alone, before the contacts join them
    for (Eigen::Index i = 0; i < state.f_ext.cols(); ++i) out.external_load_W += state.f_ext.col(i);
    if (implicitContact()) {
      tissue::contactSprings(scene.contact, collision_out.contacts, mesh.triangles, state.x, contact_springs);
      spring_feature.clear();
      for (const collision::Contact& c : collision_out.contacts)
        if (c.depth > 0.0) spring_feature.push_back(c.tool_feature);
      return;
    }
    const tissue::ContactResponse r =
        tissue::applyContacts(scene.contact, collision_out.contacts, mesh.triangles, state.v, f_contact);
    recordToolLoads(r);
    state.f_ext += f_contact;
    if (localized) localized->externalForces() = state.f_ext;
  }

  // After an implicit solve: the springs' forces at the end of the step.
  void readContactForces() {
    if (!tool_world || !implicitContact()) return;
    const tissue::ContactResponse r = tissue::springForces(contact_springs, spring_feature, state.x);
    f_contact.setZero();
    for (std::size_t k = 0; k < r.forces.size(); ++k) {
      const tissue::ContactSpring& sp = contact_springs[r.forces[k].contact];
      for (int j = 0; j < 3; ++j) f_contact.col(sp.nodes[j]) += sp.weights[j] * r.forces[k].force_W;
    }
    recordToolLoads(r);
  }

  void recordToolLoads(const tissue::ContactResponse& r) {
    for (ToolSlot& slot : tool_slots) slot.loads.clear();
    ForceReadout& out = tool_readout;
    out.contact_force_W = r.reaction_W;
    out.tool_force_W.setZero();
    out.tool_torque_W.setZero();
    out.tool_device_force_W.setZero();
    out.contacts = static_cast<int>(r.forces.size());
    for (const tissue::ContactForce& c : r.forces) {
      ToolSlot& slot = tool_slots[feature_tool[c.tool_feature]];
      slot.loads.push_back(c);
      out.tool_force_W -= c.force_W;
      out.tool_torque_W += (c.point_W - tool_world->pose(slot.id).p_WT).cross(-c.force_W);
    }
    for (const ToolSlot& slot : tool_slots) out.tool_device_force_W += tool_world->wrenches(slot.id).device_W.force_W;
  }

  explicit Impl(const SceneDef& def)
      : scene((validate(def), def)),
        mesh(loadMesh(scene)),
        model(buildModel(scene, mesh, &mapping)),
        state(tissue::makeState(model)),
        integrator(model, scene.tissue.integrator),
        loads(resolveLoads(scene, mesh, model.pinned)) {
    if (scene.tissue.prestretch != 1.0) {
      // Mounted stretched: the state (and so the pins) starts at the stretched
      // points, the springs keep the mesh's stress-free lengths.
      const tissue::AxialStretch stretch = tissue::axialStretch(mesh, scene.tissue.prestretch);
      state.x = stretch.apply(state.x);
      buildLocalized();
      if (localized) localized->prestretch(stretch);
    } else {
      buildLocalized();
    }
    buildTools();
    buildClamps();
    if (scene.cutting) cutting.emplace(CuttingStage::make(*this));
    if (SutureStage::wanted(scene)) suture_stage.emplace(*this);
    if (scene.tissue_contact) tissue_contact.emplace(*this);
  }
  std::optional<CuttingStage> cutting;
  std::optional<SutureStage> suture_stage;  // scenes with a piercing or suture block
  std::optional<TissueContactStage> tissue_contact;  // scenes with a tissue_contact block

  void applyLoads(double t) {
    state.f_ext.setZero();
    for (const ResolvedLoad& load : loads) {
      const double factor = loadFactor(load.def, t);
      if (factor == 0.0) continue;
      for (std::size_t k = 0; k < load.vertices.size(); ++k) state.f_ext.col(load.vertices[k]) += factor * load.force_at_full[k];
    }
    for (const auto& [vertex, force] : user_loads) state.f_ext.col(vertex) += force;
    if (localized) localized->externalForces() = state.f_ext;
  }

  // Sliding clamps: each "slide" pin entry's vertices (rigidly pinned) ride one clamp.
  std::vector<tissue::SlidingClamp> clamps;
  std::vector<int> clamp_pin;  // index into scene.tissue.pins per clamp

  void buildClamps() {
    for (std::size_t e = 0; e < scene.tissue.pins.size(); ++e) {
      const PinDef& pin = scene.tissue.pins[e];
      if (!pin.slide) continue;
      std::vector<int> nodes = pinVertices(pin, pointer("/tissue/pins", e), mesh);
      if (nodes.empty()) throw InputError(pointer("/tissue/pins", e), "a sliding clamp selects no vertex");
      for (int i : nodes) {
        for (std::size_t c = 0; c < clamps.size(); ++c)
          if (std::find(clamps[c].nodes.begin(), clamps[c].nodes.end(), i) != clamps[c].nodes.end())
            throw InputError(pointer("/tissue/pins", e), "vertex " + std::to_string(i) + " is already held by the sliding clamp of " +
                                                            pointer("/tissue/pins", clamp_pin[c]));
      }
      clamps.push_back(tissue::makeSlidingClamp(*pin.slide, std::move(nodes)));
      clamp_pin.push_back(static_cast<int>(e));
    }
    readClampPulls();
  }

  // The force the tissue exerts on a set of pinned nodes (what holds them feels
  // it; their reaction on the tissue is its negative): the springs that leave the
  // set (those inside it cancel: surfaceTension's sum), the loads and weight on
  // its nodes, and their tool contact forces when those are springs of the solve.
  Vec3 pullOnPinned(std::span<const int> nodes) const {
    Vec3 f = Vec3::Zero();
    const bool implicit_loads = tool_world && implicitContact();  // contact springs' forces are not in f_ext
    for (int i : nodes) {
      f += state.f_ext.col(i) + model.mass[i] * model.gravity;
      if (implicit_loads) f += f_contact.col(i);
    }
    if (!nodes.empty()) f += tissue::surfaceTension(model, state.x, state.v, nodes).force_W;
    return f;
  }

  // Before the solve: each clamp takes its speed for the step from the tissue's
  // pull at the end of the last one, and its nodes get that velocity. Backward
  // Euler leaves a pinned node's velocity alone inside the solve (its increment is
  // zero), so the free nodes are solved against the clamp's nodes where they will
  // be at the end of the step, and their damping against the clamp's speed.
  struct ClampStart {
    double travel = 0.0, speed = 0.0;
  };
  std::vector<ClampStart> clamps_before;  // the step's start, for a roll-back
  std::vector<Vec3> clamp_delta;
  void beginClamps(double dt) {
    clamps_before.resize(clamps.size());
    clamp_delta.resize(clamps.size());
    for (std::size_t c = 0; c < clamps.size(); ++c) {
      clamps_before[c] = {clamps[c].travel, clamps[c].speed};
      clamp_delta[c] = tissue::stepSlidingClamp(clamps[c], clamps[c].tissue_pull_W, dt);
      if (localized) {
        localized->moveClamped(clamps[c].nodes, Vec3::Zero(), clamps[c].speed * clamps[c].def.axis);
        continue;
      }
      for (int i : clamps[c].nodes) state.v.col(i) = clamps[c].speed * clamps[c].def.axis;
    }
  }
  // After the solve (which zeroes pinned velocities and leaves pinned positions):
  // the nodes are moved to where the solve had them, and the pull is read for the
  // next step. A rolled-back step rolls the clamps back too.
  void endClamps(bool stable) {
    if (!stable) {
      for (std::size_t c = 0; c < clamps.size(); ++c) {
        clamps[c].travel = clamps_before[c].travel;
        clamps[c].speed = clamps_before[c].speed;
      }
      return;
    }
    for (std::size_t c = 0; c < clamps.size(); ++c) {
      tissue::SlidingClamp& k = clamps[c];
      if (localized) {
        localized->moveClamped(k.nodes, clamp_delta[c], k.speed * k.def.axis);
        continue;
      }
      for (int i : k.nodes) {
        state.x.col(i) += clamp_delta[c];
        state.v.col(i) = k.speed * k.def.axis;
      }
    }
    if (localized) {
      state.x = localized->positions();
      state.v = localized->velocities();
    }
    readClampPulls();
  }
  void readClampPulls() {
    for (tissue::SlidingClamp& k : clamps) {
      // The hybrid: what its coupled system (the centerline's clamped end among
      // it) exerts on the clamped nodes, a force pass over its regions and
      // centerline; the surface springs at the pins would read the rebuilt
      // wall's shape, not the forces of the solve.
      k.tissue_pull_W = localized ? localized->clampedPull(k.nodes) : pullOnPinned(k.nodes);
      k.tissue_force = k.def.axis.dot(k.tissue_pull_W);
    }
  }

  tissue::StepReport solve(double dt) {
    if (!localized) return integrator.step(model, state, dt, contact_springs);
    localized->externalForces() = state.f_ext;  // the stages before the solve may have added to it
    const tissue::StepReport r = localized->step(dt, contact_springs);
    if (r.stable) {
      state.x = localized->positions();
      state.v = localized->velocities();
      state.time += dt;
      const tissue::RegionReport& region = localized->regionReport();
      if (region.rebuilt_this_step) {
        Event e;
        e.time = state.time;
        e.kind = EventKind::kRegionRebuilt;
        e.where = region.vertices;
        e.detail = std::to_string(region.vertices) + " vertices in " + std::to_string(region.components) +
                   " region(s), rebuilt in " + std::to_string(region.rebuild_us) + " us";
        events.push_back(std::move(e));
      }
    }
    return r;
  }
};

}  // namespace sutura
