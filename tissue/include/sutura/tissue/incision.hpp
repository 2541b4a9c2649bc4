// Incision by node snapping on a triangle surface: the topology edit a blade
// makes when it cuts (paper section IV-B, Fig. 3: snapping, then incision
// modelling). The force phases (surface tension, fracture, friction) decide
// *when* to call this; this unit only edits the mesh, the surface model and
// the state. Algorithm, what was adapted from Nienhuys & van der Stappen's
// node snapping (the paper's ref. [4]) and the remap contract: docs/cutting.md,
// "Topology: node snapping on a triangle surface".
//
// Conventions: SI units; the sheet and the current positions x are in the
// world frame W; rest positions are material coordinates (the mesh's frame).
// Triangles stay counter-clockwise seen from outside; the triangle count never
// changes; vertices are only appended (duplicates), never removed or reordered.
#pragma once

#include <sutura/collision/collision_world.hpp>
#include <sutura/collision/shapes.hpp>
#include <sutura/core/types.hpp>
#include <sutura/tissue/mass_spring.hpp>
#include <sutura/tissue/material.hpp>
#include <sutura/tissue/mesh.hpp>
#include <sutura/tissue/surface_model.hpp>

#include <array>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

namespace sutura::tissue {

// The surface the cutting edge swept during one step: the ruled quad
// start.A, start.B, end.B, end.A in W (split along start.A-end.B into two
// triangles for the intersection). A zero-area sheet cuts nothing.
struct CutSheet {
  collision::EdgeSegment start;
  collision::EdgeSegment end;
};
CutSheet cutSheetOf(const collision::BladeView& blade);

// The constants buildSurfaceModel used, so re-made springs follow the same
// formulas: k_e = E t (A0 + A1) / |e|^2, k_b = 3 D |e|^2 / (2 (A0 + A1)),
// damping beta k on both.
struct SpringConstants {
  double membrane_stiffness = 0.0;  // E t, N/m
  double bending_rigidity = 0.0;    // D, N m
  double stiffness_damping = 0.0;   // beta, s
};
SpringConstants springConstants(const MaterialDef& material, const MaterialMapping& mapping);
// @throws InputError("SpringConstants::<field>", ...) on a negative or non-finite value.
void validate(const SpringConstants& constants);

struct IncisionDef {
  // Quality floor every edit keeps on the rest mesh: no triangle with an angle
  // under min_angle_deg or an area under min_area_fraction of the mean area.
  double min_angle_deg = 5.0;
  double min_area_fraction = 0.01;
  // A vertex with at least this many triangles when the incision state is made
  // is a cap apex (the vessel's have 20, its wall vertices 6). Triangles at an
  // apex are exempt from the floor (a snap next to a 20-triangle fan cannot keep
  // 5 deg everywhere): they are only kept non-degenerate (1e-6 of the mean area)
  // and not inverted.
  int apex_valence = 10;
  // Edge flips tried per snap to restore the floor before the snap is refused.
  int max_flips_per_snap = 4;
  // Total elastic energy before and after the snap (two O(springs) passes):
  // for tests and reports. The local change (snap_energy_delta) is always exact.
  bool report_total_energy = true;
};
// @throws InputError("IncisionDef::<field>", ...).
void validate(const IncisionDef& def);

// Edge key (lower vertex id in the high 32 bits) -> slot in a spring or
// hinge set. Open addressing with linear probing in one array: a lookup reads
// one 16-byte entry where std::unordered_map read a bucket and then a node
// allocated on its own, and an edit's lookups run cold after the frames that
// cut nothing. Deletion shifts the probe run back, so there are no tombstones.
class EdgeIndex {
 public:
  // Room for n entries (the table stays at most half full; it also grows itself).
  void reserve(std::size_t n);
  // The slot stored for key, or -1.
  int find(std::uint64_t key) const;
  bool contains(std::uint64_t key) const { return find(key) >= 0; }
  // @throws std::out_of_range when key is absent.
  int at(std::uint64_t key) const;
  void set(std::uint64_t key, int slot);  // inserts or overwrites
  bool erase(std::uint64_t key);           // false when absent
  std::size_t size() const { return size_; }

 private:
  struct Entry {
    std::uint64_t key;
    int slot;
  };
  static constexpr std::uint64_t kEmpty = ~std::uint64_t{0};  // no edge has this key
  std::size_t home(std::uint64_t key) const;
  void rehash(std::size_t capacity);
  std::vector<Entry> table_;
  std::size_t size_ = 0;
  int shift_ = 64;
};

// The incision's own state, owned by the caller, one per tissue; it must see
// every topology edit of that tissue (it holds indices into its arrays).
struct IncisionState {
  std::uint64_t topology_version = 0;  // bumped by each edit that changes anything
  std::vector<int> tips;               // crack tips: open slit ends, not duplicated
  std::vector<std::uint8_t> on_cut;    // per vertex: on a cut path (never moved again)
  std::vector<std::uint8_t> apex;      // per vertex: cap apex (see IncisionDef::apex_valence)
  std::vector<int> component;          // per vertex: connected-component label, 0..count-1
  int component_count = 1;
  double rest_area = 0.0;              // m^2, total rest area, kept up to date by snaps and flips

  // Derived indices, kept in sync with the mesh and the model by applyIncision.
  std::vector<std::vector<int>> vertex_triangles;
  EdgeIndex spring_of_edge;   // edge key -> springs slot
  EdgeIndex bending_of_edge;  // edge key -> bending slot
  // Cut edges not yet opened: a one-edge slit has both ends as tips, so neither
  // is duplicated and the edge stays interior until the cut grows.
  std::vector<std::uint64_t> pending_cut_edges;

  // Per-call scratch (sized with the arrays; kept to avoid allocation per step).
  std::vector<std::uint32_t> vertex_stamp, triangle_stamp, spring_stamp, bending_stamp;
  std::uint32_t stamp = 0;
};

// @pre mesh is the rest mesh of `model` (same vertices as model.rest_positions),
// model was built by buildSurfaceModel (a spring on every edge, a hinge on
// every interior edge; linear springs are left alone by edits).
// @throws InputError naming the field on mismatched sizes or a missing spring.
IncisionState makeIncisionState(const TriangleMesh& mesh, const MassSpringModel& model, const IncisionDef& def = {});

// An edge flip: `removed` became `added`; both triangles keep their ids.
struct EdgeFlip {
  std::array<int, 2> removed{};
  std::array<int, 2> added{};
  std::array<int, 2> triangles{};
};

// What one edit did, as plain data.
struct IncisionResult {
  bool changed = false;               // anything moved, flipped or split
  std::uint64_t topology_version = 0; // after the edit
  // Old vertex -> new id: every old vertex keeps its id (a duplicated vertex
  // keeps it for its first wedge); copies are appended after the old vertices.
  // Triangle ids are kept; changed_triangles lists (ascending) every triangle
  // whose vertex list changed (split or flipped). Empty when nothing changed.
  collision::TopologyRemap remap;
  std::vector<int> snapped;                       // vertices moved onto the sheet
  std::vector<std::pair<int, int>> duplicates;    // (copy, original)
  std::vector<std::array<int, 2>> cut_edges;      // edges cut by this edit (before the split)
  std::vector<std::array<int, 2>> lip_edges;      // new boundary edges, both lips, (lo, hi)
  std::vector<EdgeFlip> flips;
  int split_edges = 0;       // cut edges opened (each added one spring)
  int bending_removed = 0;   // dihedral springs across opened edges
  int skipped_crossings = 0; // crossings no endpoint could be snapped to (pinned, quality)
  // Quality of the triangles this edit touched (rest mesh), apex triangles excluded;
  // +inf / +inf when none was touched.
  double min_angle_deg = 0.0;
  double min_area_fraction = 0.0;
  double snap_energy_delta = 0.0;           // J, exact change of elastic energy by the snap and flips
  double elastic_energy_before_snap = 0.0;  // J, when IncisionDef::report_total_energy
  double elastic_energy_after_snap = 0.0;   // J, idem
  int component_count = 1;
  std::vector<int> component;  // per vertex, after the edit; empty when nothing changed
};

// Cuts the deformed surface (positions state.x) along the sheet: snaps a
// vertex of every crossed edge onto its crossing (rest and current positions
// move to the same material point), flips edges where the floor needs it,
// joins the new path to the incision's crack tips and opens the cut edges by
// duplicating vertices. mesh, model, state and incision are updated in place;
// their vertex arrays grow by the duplicates. A sheet that misses the mesh,
// has zero area or runs along an existing cut is a no-op (changed = false).
// @throws InputError("CutSheet::<field>" / "MassSpringState::x" /
// "MassSpringState::v" / "IncisionState" / ...) on non-finite input or
// arrays that do not belong together; nothing is modified then.
IncisionResult applyIncision(const CutSheet& sheet, const SpringConstants& constants, const IncisionDef& def,
                             TriangleMesh& mesh, MassSpringModel& model, MassSpringState& state,
                             IncisionState& incision);
// One edit along several sheets (the cutter's friction phase: the band the edge
// swept this step plus a window of the blade face at each crack tip). Crossings of
// all of them are linked and snapped together, as for one sheet; a mesh edge that
// crosses several (overlapping) sheets is counted once. Chains are ordered in the
// first sheet's frame (along its end edge, along its sweep). No sheets, or only
// zero-area ones, is a no-op.
// @throws InputError("CutSheet[i]::<field>", ...) when there are several sheets,
// otherwise as above.
IncisionResult applyIncision(std::span<const CutSheet> sheets, const SpringConstants& constants,
                             const IncisionDef& def, TriangleMesh& mesh, MassSpringModel& model,
                             MassSpringState& state, IncisionState& incision);

// Connected components of a triangle mesh (union-find over triangle edges):
// a label per vertex, 0..count-1 in order of the lowest vertex id.
int connectedComponents(int vertex_count, const std::vector<Triangle>& triangles, std::vector<int>& label);

}  // namespace sutura::tissue
