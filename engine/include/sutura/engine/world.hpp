// The public entry point: a World built from a scene, stepped by dt.
// Everything outside the library (CLI, tests, benchmarks, embedders) goes
// through this API. Units SI; frames: world W.
#pragma once

#include <sutura/core/types.hpp>
#include <sutura/engine/scene.hpp>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace sutura {

// Wall time of each named stage of the last step, in microseconds.
struct Profile {
  struct Stage {
    const char* name;
    double microseconds;
  };
  std::vector<Stage> stages;
  double total_us = 0.0;
};

// What a renderer needs. `topology_version` changes whenever triangles or
// vertex count change (cuts), so a renderer re-uploads indices only then.
struct RenderData {
  const Points3* positions = nullptr;  // m, one column per vertex; valid until the next step
  Points3 normals;                     // unit, outward, area-weighted per vertex
  const std::vector<Triangle>* triangles = nullptr;  // counter-clockwise from outside
  std::uint64_t topology_version = 0;
};

// Forces acting on the tissue this step, world frame, newtons.
struct ForceReadout {
  Vec3 external_load_W = Vec3::Zero();  // scripted + user loads
  Vec3 clamp_reaction_W = Vec3::Zero();  // total force the pins (rigid and soft) exert on the tissue
  // Scenes with tools (zero otherwise). Contact forces are not in external_load_W.
  Vec3 contact_force_W = Vec3::Zero();  // total penalty force of the tool contacts on the tissue this step
  // Total force the tissue exerts on the tools this step (the resultant of the
  // contact reactions, -contact_force_W), and its moment about each tool's
  // origin p_WT at the end of the step, summed over tools (N m).
  Vec3 tool_force_W = Vec3::Zero();
  Vec3 tool_torque_W = Vec3::Zero();
  // What the ToolWorld applied to the tools this step (ToolWrenches::device_W,
  // summed): the previous step's tissue reaction, as the tools consume it lagged.
  Vec3 tool_device_force_W = Vec3::Zero();
  int contacts = 0;  // contacts that pushed this step
  // Cutting scenes (zero otherwise): the friction part of tool_force_W (the rest
  // is the contacts' elastic push), the surface tension T of the blade's
  // interaction (N, while it presses), and the interaction's phase.
  Vec3 tool_friction_force_W = Vec3::Zero();
  double surface_tension = 0.0;
  tissue::CutPhase cut_phase = tissue::CutPhase::kNone;
};

// Suture scenes (scene blocks "piercing" / "suture"; empty otherwise): the needle's
// force feedback and the thread after the last step. World frame, SI units.
// Cutting scenes: the blade's interaction and the state of the cut.
struct CutReadout {
  bool active = false;  // the scene has a cutting stage
  tissue::CutPhase phase = tissue::CutPhase::kNone;
  double surface_tension = 0.0;  // N, T of this step (surface-tension phase), else 0
  int fractures = 0;             // incision starts so far
  int components = 1;            // connected pieces of the tissue surface
  int edits = 0;                 // topology edits so far
  bool edited_this_step = false;
  // The last edit: its own time (snap, split, springs), and what the world spent
  // following it (CollisionWorld::applyRemap, the integrator's new pattern).
  double edit_us = 0.0, collision_remap_us = 0.0, solver_rebuild_us = 0.0;
  double min_angle_deg = 0.0;      // of the triangles the last edit touched (cap apexes excluded)
  double min_area_fraction = 0.0;  // idem, of the mean area
  double snap_energy_delta = 0.0;  // J, elastic energy the last edit's snaps added
};

struct SutureReadout {
  bool active = false;  // the scene has a suture stage
  // What a haptic device renders: the needle's contacts (tool_force_W), the holes'
  // friction on the shaft and the thread's pull on the tail (first span's tension).
  Vec3 feedback_W = Vec3::Zero();
  Vec3 friction_on_needle_W = Vec3::Zero();
  Vec3 thread_on_needle_W = Vec3::Zero();
  // Sum of the loads the thread put on the tissue at its punctures this step.
  Vec3 thread_on_tissue_W = Vec3::Zero();
  double tip_tension = 0.0;       // N, T of the pressing tip (0 when not pressing)
  int tissue_punctures = 0;       // pierced so far
  int needle_punctures = 0;       // held by the needle's shaft now
  // The needle let go of by the hand and carried this step: by its punctures when
  // its shaft is in the tissue (tissue::carriedMotion; carried_residual is the holes'
  // RMS distance from their stuck shaft points after the move, m), or, out of the
  // tissue, brought back within reach by the taut thread (docs/tools.md).
  bool needle_carried = false;
  double carried_residual = 0.0;
  std::vector<double> thread_arcs;  // m, per thread puncture: arc length from the needle end, ascending
  std::vector<double> tensions;     // N, per span of the thread
  double knot_seat_arc = 0.0;       // m, no hole's arc may exceed it
  bool knot_seated = false;
  double tension_residual = 0.0;    // N, Algorithm 1's force imbalance
  Points3 thread_W;                 // the thread's polyline (nodes and holes), m
  // Thread-tissue contact this step (docs/suture.md, "Thread-tissue contact"):
  // penetrating contacts the first detection found, those left on taut spans (a
  // taut span is straight; wrapping it over tissue needs a wrap point, which is
  // not supported, so it is counted and left), and the deepest penetration left
  // on free nodes. Cumulative: steps with a taut crossing, steps left unresolved.
  int thread_contacts = 0;
  int thread_taut_contacts = 0;
  double thread_max_penetration = 0.0;  // m
  int thread_taut_contact_steps = 0;
  int thread_unresolved_contact_steps = 0;
};

// Tissue-tissue contact (scenes with a "tissue_contact" block): this step's
// contacts and the forces their springs put on the tissue at the end of the solve.
struct TissueContactReadout {
  bool active = false;
  int contacts = 0;          // vertex-triangle pairs within the margin at the start of the step
  int pushing = 0;           // of those, penetrating: each a spring in the solve
  // Feature-edge pairs where parts meet rim to rim (collision::TissueEdgeContact),
  // within the margin, and of those the penetrating ones (a spring each).
  int edge_contacts = 0;
  int edge_pushing = 0;
  // Rim vertices against another part's open-rim cut face (collision::TissueRimContact),
  // within the margin, and of those the penetrating ones (a spring each).
  int rim_contacts = 0;
  int rim_pushing = 0;
  double max_depth = 0.0;    // m, deepest penetration at the end of the step, over the pushing pairs
  // N: sums of the forces on the contact vertices (and on the edge pairs' b edges,
  // the rim pairs' vertices), and on the contact triangles' nodes (and the a edges,
  // the rim faces' edges): equal and opposite.
  Vec3 on_vertices_W = Vec3::Zero();
  Vec3 on_triangles_W = Vec3::Zero();
  double normal_force = 0.0;           // N, sum of |force| on the vertices and b edges
  double edge_normal_force = 0.0;      // N, the edge pairs' share of it
  double rim_normal_force = 0.0;       // N, the rim pairs' share of it
  double us = 0.0;                     // microseconds of the detection this step
};

// A sliding clamp (a pin entry with "slide"; tissue/clamp.hpp): where it is and
// what the tissue pulls on it with, after the last step.
struct ClampReadout {
  int pin = 0;                 // index into /tissue/pins
  Vec3 axis_W = Vec3::UnitZ();
  double travel = 0.0;         // m, along the axis from where it started
  double speed = 0.0;          // m/s
  double tissue_force = 0.0;   // N, axial pull of the tissue on the clamp
};

class World {
 public:
  // @throws InputError naming the field (JSON pointer) or element at fault.
  explicit World(const SceneDef& scene);
  static World fromSceneFile(const std::string& path);
  static World fromSceneJson(const std::string& json_text, const std::string& base_dir = ".");
  ~World();
  World(World&&) noexcept;
  World& operator=(World&&) noexcept;

  const SceneDef& scene() const;

  // Advances by dt seconds (the scene's time_step if omitted). A scene with
  // tools steps only by its time_step (the tools' frame); another dt throws InputError. Returns false,
  // without advancing, once the world has halted on an instability (reported
  // as an EventKind::kInstability event; the state is the last finite one).
  // @throws InputError if dt is not positive and finite.
  bool step();
  bool step(double dt);
  bool halted() const;
  double time() const;          // s
  std::int64_t stepCount() const;

  // A user load on one vertex, on top of the scene's scripted loads, held
  // until changed or cleared. @throws InputError on a bad vertex or force.
  void setUserLoad(int vertex, const Vec3& force_W);
  void clearUserLoads();

  // The hand letting go of tool `tool` (index into SceneDef::tools) and taking it
  // again where it lies (tools::ToolWorld::release / grasp): a released tool is a
  // free rigid body held only by what touches it (a needle by its punctures); the
  // change applies from the next step and is reported as an event then. Scenes can
  // script the same with a tool's "grip" list. @throws InputError on a bad index.
  void releaseTool(int tool);
  void graspTool(int tool);
  bool toolGrasped(int tool) const;

  ForceReadout forces() const;
  double kineticEnergy() const;    // J
  double elasticEnergy() const;    // J
  double maxDisplacement() const;  // m, from the rest shape
  int vertexCount() const;

  // Events since the last call (and clears them).
  std::vector<Event> takeEvents();
  const Profile& lastProfile() const;
  SutureReadout suture() const;
  TissueContactReadout tissueContact() const;
  std::vector<ClampReadout> clamps() const;  // one per sliding clamp, in pin order
  CutReadout cutting() const;
  double totalMass() const;  // kg, of the tissue (cuts conserve it)
  // Hybrid scenes that left a centerline stiffness at 0: the fit the world
  // made when it was built (tissue::calibrateCenterline; a mesh of several
  // pieces on its largest piece, docs/hybrid.md). Empty otherwise.
  // The stiffnesses the scene gave stay as given; `fitted` holds the fit's.
  std::optional<tissue::CenterlineCalibration> centerlineCalibration() const;
  RenderData renderData() const;
  // LR and hybrid: the surface vertices simulated now (sorted), and those a cut
  // keeps simulated until they settle; both empty for the surface model.
  std::vector<int> regionVertices() const;
  std::vector<int> reshapingVertices() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace sutura
