// The localization-restricted (LR) surface model and the hybrid elastic model
// of the paper's section III, behind one body type.
//
// LR: only vertices inside localization regions are simulated; the rest stay
// put. Hybrid: the same regions plus a mass-spring centerline; every surface
// point is bound to its nearest centerline point, region points through
// zero-length radial springs (which carry their load to the centerline), and
// the surface outside the regions is rebuilt from the deformed centerline.
// Regions and centerline are one coupled implicit system.
#pragma once

#include <sutura/tissue/centerline.hpp>
#include <sutura/tissue/incision.hpp>
#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/mass_spring.hpp>
#include <sutura/tissue/mesh.hpp>

#include <memory>
#include <span>
#include <vector>

namespace sutura::tissue {

enum class LocalizedKind { kLR, kHybrid };

// The region criterion: a region is the set of vertices within a geodesic
// (edge-path) radius of a loaded vertex. It starts at `initial_radius` and
// grows by `growth_step` while its boundary layer (the region vertices next
// to the non-simulated ones) still moves more than `boundary_fraction` of the
// region's peak displacement, both measured from where the vertices would be
// if not simulated (rest for LR, rebuilt for hybrid), and more than
// `growth_tolerance` and `release_tolerance` (m) in absolute terms, up to
// `max_radius`. The fraction alone is scale-free: a point or group load grows
// its region the same at 20 mN and at 500 mN. The absolute floor is the error
// a vertex left to the centerline may carry, so small loads keep small regions
// and only loads that bend the boundary by more than it grow them.
// Vertices farther than `initial_radius` from every load that have settled
// (within `release_tolerance` of that position, and slower than
// release_tolerance per ms) are released.
struct LocalizationDef {
  double initial_radius = 4.0e-3;   // m
  double growth_step = 2.0e-3;      // m; 0: the region keeps initial_radius (no growth)
  double max_radius = 16.0e-3;      // m
  double boundary_fraction = 0.05;
  double release_tolerance = 1.0e-6;  // m
  double growth_tolerance = 0.0;      // m; the growth floor (see above), at least release_tolerance
  int check_interval = 5;           // frames between growth / release checks
  bool simulate_all = false;        // every vertex in one region: the localization-free reference
  // A region change (a new region for a load, a release) is built and
  // factored in slices of about this much work per frame, estimated from its
  // size (µs on the machine of docs/hybrid.md; never timed, so runs stay
  // deterministic), while the old system keeps stepping; the new one is
  // swapped in before the solve of the frame that finishes it, with the state
  // carried over. A change within the budget is made in its own frame, as
  // with 0 (every change at once). Changes that cannot wait are made at once
  // whatever the budget: growth (it answers the boundary's motion now), after
  // a cut, a new hold or a prestretch, in static solves and setRegion, and for
  // LR a load outside the region (it has no centerline to carry the load
  // meanwhile; the hybrid's does). Off by default: spread, a new region lands
  // a few frames late (its loads on the centerline meanwhile), which moved the
  // default policy's GF localization error at 50 ms by 0.4 points and its
  // settling from 40 to 45 frames (docs/hybrid.md); 800 bounds every spread
  // change of Table 1's 5 mm regions.
  double change_budget_us = 0.0;
};

struct RegionReport {
  int vertices = 0;       // simulated surface vertices
  int components = 0;     // disjoint regions
  int rebuilds = 0;       // since construction
  bool rebuilt_this_step = false;
  // Wall time of the last rebuild: building the sub-system and its pattern; for
  // a change spread over frames, its slices summed (analysis and factorisation
  // included), made in frames that also stepped the old system.
  double rebuild_us = 0.0;
  int rebuild_frames = 0;   // frames the last change was spread over (1: made at once)
};

class LocalizedBody {
 public:
  // `surface` is the full surface model built from `mesh` (same vertex order).
  LocalizedBody(const TriangleMesh& mesh, const MassSpringModel& surface, LocalizedKind kind,
                const CenterlineDef& centerline, const LocalizationDef& localization, const IntegratorDef& integrator);
  ~LocalizedBody();
  LocalizedBody(LocalizedBody&&) noexcept;
  LocalizedBody& operator=(LocalizedBody&&) noexcept;

  LocalizedKind kind() const;
  const MassSpringModel& surface() const;
  const Centerline& centerline() const;
  const CenterlineDef& centerlineStiffness() const;

  // Full-size surface arrays (3 x n): positions, velocities, external loads.
  const Points3& positions() const;
  const Points3& velocities() const;
  Points3& externalForces();
  const Points3& centerlinePositions() const;
  // Hybrid: each centerline node's n = 2 ovalisation amplitudes (a, b, 0) in m,
  // zero without ovalisation (CenterlineDef::ovalisation_stiffness = 0); LR: empty.
  const Points3& ovalisation() const;

  // Mounts the body stretched (tissue/mesh.hpp): surface points, their
  // unsimulated shape and the centerline start at the stretched positions, pins
  // hold there, and the springs keep their stress-free rest lengths. Call before
  // the first step.
  void prestretch(const AxialStretch& stretch);

  // Makes the system now stepping (before any load: the hybrid's centerline, or
  // the held vertices) ready for steps of `dt`: its ordering, analysis and
  // factorisation, which its first step would otherwise make. The World calls it
  // once with the scene's time step, so that the first frame under a load pays
  // only for the load's region. A no-op for symplectic Euler or an empty system.
  // @throws InputError for a non-positive or non-finite dt.
  void prepare(double dt);

  // One step: regions follow the loads, then the coupled solve, then rebuild.
  StepReport step(double dt);
  // The same with implicit contact: springs on surface vertices (full-mesh ids).
  // Their nodes count as loads for the regions, so they are simulated when the
  // solve runs; a node that is not (pinned, or an LR boundary vertex) enters
  // with its fixed position. The springs join the coupled system.
  StepReport step(double dt, std::span<const ContactSpring> springs);

  // A region change under way (LocalizationDef::change_budget_us), and its
  // remaining slices done now, then the swap, without stepping (tests; a caller
  // about to snapshot). `dt` and `springs` are those of the next step, for
  // which the factorisation is made.
  bool regionChangePending() const;
  void completeRegionChange(double dt, std::span<const ContactSpring> springs = {});

  // Static equilibrium of the current region set under the current loads
  // (regions are first made to cover every load). Returns the relative residual.
  double solveStatic(double tolerance = 1e-10);

  // Forces the region to exactly these vertices plus the held ones (tests, calibration).
  void setRegion(const std::vector<int>& vertices);

  // Held vertices are always simulated and never released, whatever the loads:
  // the cutting code holds incision lips open, the suture code its punctures.
  // Replaces the held set; pinned vertices are ignored (they stay clamped).
  // Takes effect at the next step (one region rebuild if any is not yet simulated).
  // @throws InputError on a vertex index out of range.
  void holdVertices(std::vector<int> vertices);
  // Sliding clamps on the hybrid (tissue/clamp.hpp; the engine drives them):
  // the pinned surface vertices `vertices` and the pinned centerline nodes bound
  // mostly to them (with their ghosts) move by `delta` (m) and take `velocity`
  // (m/s), which the next step's solve sees them move at. The wall outside the
  // regions follows at the next step's rebuild.
  // @throws InputError on an LR body, a vertex out of range or a vertex not pinned.
  void moveClamped(const std::vector<int>& vertices, const Vec3& delta, const Vec3& velocity);
  // The force the hybrid's coupled system exerts on those nodes after the last
  // step (N): the pull their clamp holds against. The same errors.
  Vec3 clampedPull(const std::vector<int>& vertices) const;
  // Ends every hold; the vertices are then released by the usual policy once settled.
  void clearHeld();

  // After an incision (tissue/incision.hpp) edited the surface: `mesh`,
  // `surface`, `x` and `v` are the edited ones (vertices only appended, never
  // renumbered), `edit` the incision's result. Duplicates take their
  // original's binding, region membership and hold; snapped vertices are
  // re-bound at their new rest position; when the cut separates the wall
  // (hybrid) the centerline is cut between the pieces and each piece re-bound
  // to its own part (cutCenterline). The vertices within initial_radius of the
  // cut are kept simulated until they settle (slower than release_tolerance
  // per ms) with no load within max_radius of them; then their unsimulated
  // shape (hybrid: rest offsets in the centerline frames; LR: anchor) is reset
  // to where they settled, so lips that recoiled open stay open once released.
  // Takes effect at the next step (one region rebuild).
  // @throws InputError when the sizes do not match an append-only edit.
  void applyIncision(const TriangleMesh& mesh, const MassSpringModel& surface, const Points3& x, const Points3& v,
                     const IncisionResult& edit);
  // Vertices kept simulated by an incision until they settle (see applyIncision).
  const std::vector<int>& reshapingVertices() const;
  // Segment rebinds after settling, since construction (tests, docs).
  int reshapes() const;
  const std::vector<int>& heldVertices() const;
  const std::vector<int>& regionVertices() const;
  const RegionReport& regionReport() const;

  double kineticEnergy() const;  // J, surface points, centerline and (ovalised) the rings' change of shape
  double elasticEnergy() const;  // J, full surface springs at the current positions, plus centerline springs

  // The surface point's position if it were not simulated: rest (LR) or rebuilt (hybrid).
  Vec3 unsimulatedPosition(int vertex) const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

// Calibration of the centerline against the full surface model (hybrid):
//   stretch: one end clamped, axial pull on the other end ring -> stretch_stiffness;
//   bending: both ends clamped, a load on the mid-span ring -> bending_stiffness;
//   indentation: a point load at mid-span along the inward normal -> radial_stiffness
//     (bisection on the hybrid's indentation with its default region).
// A surface clamped at one end only (a vessel end) is fitted as a cantilever:
// the stretch and bending loads go on its free end ring.
// Residuals are the hybrid's relative errors on the three targets afterwards.
struct CenterlineCalibration {
  CenterlineDef fitted;
  bool cantilever = false;  // one end clamped: the stretch and bending targets at the free end
  double stretch_residual = 0.0, bending_residual = 0.0, indentation_residual = 0.0;
  double full_stretch = 0.0, full_bending = 0.0, full_indentation = 0.0;  // m, targets
};
CenterlineCalibration calibrateCenterline(const TriangleMesh& mesh, const MassSpringModel& clamped_surface,
                                          const LocalizationDef& localization, int node_count = 0,
                                          double load = 1e-3);

// The ovalisation's two stiffnesses (CenterlineDef::ovalisation_*), fitted to the
// full surface model (docs/hybrid.md, "Ovalisation"): the model is loaded at the
// calibration's indentation vertex (mid-span) along its inward normal; at every
// centerline node the n = 2 amplitudes that best fit (least squares) the
// displacement of the vertices bound mostly to it, less their mean, are its
// amplitude. A chain of amplitude nodes (a stiffness per node, a coupling per
// segment, the clamped ends held) loaded by the same load's share P^T F is
// fitted to those amplitudes away from the loaded node (|c - c_load| >= 1,
// wherever the surface's amplitude is at least 3% of the loaded node's), on
// the logarithm, over a grid refined twice. The loaded node itself is left
// out: there the surface's amplitude holds the local dent, which the regions
// simulate. `residual` is the fit's root-mean-square log error.
struct OvalisationFit {
  double stiffness = 0.0, coupling = 0.0;  // N/m
  double residual = 0.0;
  int load_vertex = -1, load_node = -1;
  std::vector<double> surface_amplitude, chain_amplitude;  // m, per real centerline node
};
OvalisationFit fitOvalisation(const TriangleMesh& mesh, const MassSpringModel& clamped_surface, int node_count = 0,
                              double load = 1e-3);

}  // namespace sutura::tissue
