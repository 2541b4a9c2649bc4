// Cutting with force phases (paper section IV.A, Fig. 2 and Fig. 4): one
// blade's interaction with the tissue as a small state machine.
//
//   none ──contact──▶ surface tension ──T ≥ K──▶ friction ──no contact──▶ exited
//                          ▲                                                 │
//                          └────────────────────contact──────────────────────┘
//
// - Surface tension: the blade's contacts push the wall as ordinary penalty
//   contacts; each step T (surface_tension.hpp) over the pushed nodes is
//   compared with the fracture threshold K. No topology change while T < K.
// - Fracture: the step T reaches K the incision is made at once where the edge
//   is in contact (incision.hpp, node snapping), so the edge is inside its cut
//   and the stretch it caused is released: the lips recoil from elastic energy
//   alone (no impulse is added).
// - Friction: while the blade moves in its cut, every step extends the
//   incision along the sheet its edge swept; contacts on lip triangles become
//   side contacts (normal from the blade face), and a friction force of
//   magnitude F acts on the lips and, opposite, on the blade.
// - Exit: a step after the friction phase with no contact, no cutting, and no
//   lip vertex beside the blade (inside its outline, within a blade thickness
//   of a face). A momentary gap between a lip and a face is not an exit: lips
//   dragged down by the friction spring back onto the faces, and as ordinary
//   contacts they would start a new interaction on the flat of the blade.
//
// The blade arrives as plain data (BladeInput), never a tool type. Units SI,
// frame W.
#pragma once

#include <sutura/collision/contact.hpp>
#include <sutura/collision/shapes.hpp>
#include <sutura/core/types.hpp>
#include <sutura/tissue/incision.hpp>
#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/mass_spring.hpp>
#include <sutura/tissue/mesh.hpp>

#include <optional>
#include <span>
#include <string>
#include <vector>

namespace sutura::tissue {

struct CuttingDef {
  double fracture_threshold = 0.05;  // K, N: the maximal surface tension
  double friction = 0.01;            // F, N: blade-tissue friction while cutting
  // v0 of the regularised friction F v / max(|v|, v0), m/s: below it the force
  // fades linearly to zero, so a resting blade feels none.
  double friction_speed = 1.0e-3;
  // How far behind the edge (toward the spine) the fracture sheet reaches, m:
  // it must hold the dented wall riding on the edge, a contact depth or so above
  // it, and no more (0.3 mm: 80x the 3.8 um depth of a 3000 N/m contact at 11 mN).
  double fracture_sheet_height = 0.3e-3;
  // The edit's total-energy report costs two whole-mesh passes per edit; the
  // cutter uses the exact local snap_energy_delta instead.
  IncisionDef incision = [] {
    IncisionDef d;
    d.report_total_energy = false;
    return d;
  }();
};
// @throws InputError("<where>.<field>", ...) on a non-finite or non-positive value.
void validate(const CuttingDef& def, const std::string& where = "CuttingDef");

enum class CutPhase : std::uint8_t { kNone, kSurfaceTension, kFriction, kExited };
const char* toString(CutPhase phase);

// The blade for one step, as the tissue sees it.
struct BladeInput {
  collision::BladeView edge;  // cutting edge at the start and end of the step, blade normal
  Vec3 spine_W = Vec3::UnitY();  // unit, in the blade plane, perpendicular to the edge, edge -> back
  double half_thickness = 0.2e-3;  // m
  collision::Box blade;            // the blade's box at the end of the step (its faces push the lips)
  double dt = 1.0e-3;             // s
};

// What the cutter did this step, for the engine's readout and trace.
struct CutStep {
  CutPhase phase = CutPhase::kNone;  // after the step
  double surface_tension = 0.0;      // N, T over the nodes the blade pushed (surface-tension phase)
  Vec3 friction_on_tissue_W = Vec3::Zero();  // N; the blade receives the opposite
  int side_contacts = 0;             // contacts turned into side contacts this step
  std::optional<IncisionResult> edit;  // the topology edit made after the solve, if any
  double edit_us = 0.0;              // wall time of the edit
};

class Cutter {
 public:
  // `mesh`/`model` as given to applyIncision (a surface model from buildSurfaceModel).
  Cutter(const TriangleMesh& mesh, const MassSpringModel& model, const SpringConstants& constants,
         const CuttingDef& def);

  CutPhase phase() const { return phase_; }
  const CuttingDef& def() const { return def_; }
  const IncisionState& incision() const { return incision_; }
  int fractures() const { return fractures_; }

  // After collision, before the contact response. In the friction phase the
  // blade's contacts on lip triangles (a vertex on a cut) are dropped: the edge
  // is inside its own cut, and the lips meet the blade's faces instead, as the
  // side contacts of sideContacts(). So are face contacts (normal within 60 deg
  // of the blade normal) elsewhere, and contacts within two triangle rings of
  // a crack tip, where the edge cuts instead of pressing.
  void prepareContacts(const BladeInput& blade, const std::vector<Triangle>& triangles,
                       std::vector<collision::Contact>& contacts);

  // Friction phase: the triangles whose blade contacts prepareContacts drops
  // whatever their normal (on a lip, or within two rings of a crack tip), one
  // entry per triangle (nonzero: dropped); empty in the other phases. The engine
  // hands it to the collision stage as the blade's skip mask, so their kernels
  // are not run: they were about 31 a step on cut_hybrid.json, all dropped.
  // Made once a step (prepareContacts asks for it too) and dropped by
  // afterSolve; valid until then.
  const std::vector<std::uint8_t>& ownedTriangles(const std::vector<Triangle>& triangles);

  // Friction phase: one side contact per lip vertex (a vertex on a cut, crack
  // tips excepted: they are not split and sit on the edge) inside
  // the blade's outline, a ContactSpring of the given stiffness pushing it
  // along the blade normal off the face on its own side (the side of its
  // triangles' centroid: a lip just snapped onto the blade plane has its
  // triangles on one side). Gap = half thickness - distance to the blade plane.
  // Pieces under 12 vertices (slivers cut loose between two incisions) get none.
  // Appended to `out`; returns how many have a positive gap at x. Also counts
  // the lip vertices beside the blade (inside the outline, within a blade
  // thickness of a face) for the exit test of afterSolve.
  int sideContacts(const BladeInput& blade, const std::vector<Triangle>& triangles, const Points3& x, double stiffness,
                   std::vector<ContactSpring>& out);

  // Before the solve: the friction loads (friction phase, lips touching the
  // blade), F split equally over the touching lip vertices, added to f_ext,
  // along the blade's in-plane velocity (regularised by friction_speed).
  Vec3 applyFriction(const BladeInput& blade, Points3& f_ext);

  // After the solve (state at the end of the step): the phase logic, and the
  // incision when it cuts. mesh, model and state are edited in place (see
  // applyIncision); the caller applies the returned remap to everything else
  // holding vertex ids. Appends kSurfaceTension / kFracture / kFriction / kExit /
  // kTopologyChanged events at `time`.
  CutStep afterSolve(const BladeInput& blade, std::span<const collision::Contact> contacts, double time,
                     TriangleMesh& mesh, MassSpringModel& model, MassSpringState& state, std::vector<Event>& events);

 private:
  // owner_vertex_ for this step: every vertex on a cut (a lip or a tip), and
  // each crack tip's fan; a triangle with one of them is the cutter's.
  void markOwnerVertices(const std::vector<Triangle>& triangles);
  std::vector<int> touching_lips_;      // this step's lip vertices with a positive side-contact gap
  int lips_beside_ = 0;                 // this step's lip vertices beside the blade (sideContacts)
  std::vector<std::uint8_t> owner_vertex_;  // scratch of ownedTriangles
  std::vector<std::uint8_t> owned_;     // ownedTriangles' answer for this step (empty: not made)
  std::vector<CutSheet> sheets_;        // scratch of afterSolve: this step's sheets
  std::vector<int> piece_size_;         // scratch of sideContacts: vertices per connected piece
  CuttingDef def_;
  SpringConstants constants_;
  IncisionState incision_;
  CutPhase phase_ = CutPhase::kNone;
  int fractures_ = 0;
  Vec3 last_friction_W_ = Vec3::Zero();
  int last_side_contacts_ = 0;
};

}  // namespace sutura::tissue
