// Piercing (paper section V.B, Fig 5 a.1-a.2): a needle tip pressing the surface
// meets surface-tension resistance until T exceeds the piercing threshold; then a
// puncture is made, bound to the tissue, and the needle's shaft slides through it
// with friction until the needle's tail passes it. Tissue knows no tool type: a
// needle is a ShaftView (its centre line as a polyline, tail first, and its rigid
// velocity field) plus the Contact::tool_feature its contacts carry. The suture, if
// the scene has one, takes punctures over when they are released (released_this_step).
//
// Phases per needle: kFree (no tip contact that pushes) -> kPressing (T compared
// with the threshold each step) -> a puncture is made and the phase returns to kFree;
// the needle holds that puncture until its tail passes it.
// Units SI; frame W.
#pragma once

#include <sutura/collision/contact.hpp>
#include <sutura/core/types.hpp>
#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/mass_spring.hpp>

#include <array>
#include <span>
#include <string>
#include <vector>

namespace sutura::tissue {

struct PiercingDef {
  // N, on the surface tension T of the tip's contact nodes. A 4-0 taper needle
  // through a vessel wall takes a few tenths of a newton.
  double threshold = 0.5;
  // N, kinetic friction of the shaft in a puncture, and the speed (m/s) below which
  // it is regularised to zero: F = friction u / sqrt(u^2 + friction_speed^2), so
  // it vanishes at rest and stays continuous through a reversal.
  double friction = 0.05;
  double friction_speed = 1.0e-3;
  // m: contacts of a needle within this distance of a puncture it holds do not
  // push (the shaft is in the hole). It must cover the wire's footprint on the
  // triangles around the hole at an oblique crossing.
  double hole_radius = 1.0e-3;
  // m: a puncture closer than this to a vertex is bound to that vertex alone (the
  // Cutting issue's snapping rule: the node moves at most this far, here not at all).
  double snap_distance = 0.1e-3;
  // N/m: bilateral spring holding a puncture on the shaft sideways (transverse to
  // the shaft), so the hole moves with the needle through it. 0 disables it.
  double hold_stiffness = 2000.0;
};

// @throws InputError("<where>.<field>", ...) for a negative or non-finite value or
// a non-positive friction_speed or hole_radius.
void validate(const PiercingDef& def, const std::string& where = "PiercingDef");

enum class TipPhase : std::uint8_t { kFree, kPressing };
const char* toString(TipPhase phase);

// A hole in the tissue, bound to barycentric coordinates on a triangle (or to one
// vertex when snapped). Its point follows the tissue: p = sum_k weights[k] x(nodes[k]).
struct TissuePuncture {
  int id = -1;
  int triangle = -1;
  std::array<int, 3> nodes{-1, -1, -1};
  std::array<double, 3> weights{0.0, 0.0, 0.0};
  bool snapped = false;
  int needle = -1;  // index of the needle holding it, -1 once its tail has passed
  double time = 0.0;  // s, when it was made
  Vec3 normal_W = Vec3::Zero();  // unit, the contact normal it was made along
};

// The needle as tissue sees it. points_W: its centre line, tail first and tip last
// (at least two points). Velocity of a material point q: v_W + omega_W x (q - p_WO).
struct ShaftView {
  int tool_feature = -1;
  std::span<const Vec3> points_W;
  Vec3 p_WO = Vec3::Zero();
  Vec3 v_W = Vec3::Zero();      // m/s
  Vec3 omega_W = Vec3::Zero();  // rad/s
  // Carried by its punctures, stuck in them (carriedMotion): its holes hold it
  // across the shaft as ever, but no friction acts along it (a massless needle
  // with no load along its shaft transmits none).
  bool stuck = false;
};

struct PiercingState {
  std::vector<TissuePuncture> punctures;  // in order of creation (id = index)
  std::vector<TipPhase> phase;            // per needle
  std::vector<double> tip_tension;        // per needle, N: T of the last check (0 when free)
  std::vector<Vec3> friction_on_needle_W; // per needle, N: this step's hole friction on it
  // The same per held puncture, where it acts on the shaft, with its damping on the
  // needle's velocity there (-dF/dv, N s/m: the regularised friction's slope along the
  // shaft), so that a free or dynamic needle can take it implicitly.
  struct ShaftFriction {
    int needle = -1;
    Vec3 point_W = Vec3::Zero();
    Vec3 on_needle_W = Vec3::Zero();
    Mat3 damping_W = Mat3::Zero();
  };
  std::vector<ShaftFriction> friction_loads;
  std::vector<int> released_this_step;    // puncture ids whose needle's tail passed this step
};

PiercingState makePiercingState(int needle_count);

Vec3 puncturePoint(const TissuePuncture& p, const Points3& x);
Vec3 punctureVelocity(const TissuePuncture& p, const Points3& v);

// Closest point of a shaft polyline to p: the point, the unit tangent there (tail
// to tip), and its arc length from the tail.
struct ShaftPoint {
  Vec3 point_W = Vec3::Zero();
  Vec3 tangent_W = Vec3::UnitX();
  double arc = 0.0;  // m
};
ShaftPoint closestShaftPoint(std::span<const Vec3> points_W, const Vec3& p_W);

// Stage 1, after collision and before the contact response: removes from `contacts`
// every contact of a needle within hole_radius of a puncture that needle holds.
// Returns how many were removed. Contact ids are left as collision gave them.
int dropContactsAtPunctures(const PiercingDef& def, const PiercingState& state, const Points3& x,
                            std::span<const ShaftView> needles, std::vector<collision::Contact>& contacts);

// Stage 2, before the solve: per held puncture a bilateral transverse hold
// (one ContactSpring per transverse axis, two-sided within its step, with feature
// `hold_feature[k]` = the needle's tool_feature) appended to `holds` when
// hold_stiffness > 0, and the shaft's friction along it. With `friction`, the
// friction is one saturating spring per puncture appended there (implicit, at the
// step's end, dt its step: ContactSpring::max_force), each with an entry of
// friction_loads at the same index that readShaftFriction fills after the solve.
// Without, it is explicit: from the velocities at the step's start, added to f
// (3 x n) at the puncture's weights, its reaction stored in friction_on_needle_W
// and friction_loads at once. Explicit, its slope F / u0 (20 N s/m on a 0.4 mg
// node) drives the hole into a period-2 cycle about the shaft's speed; the
// implicit form does not (docs/suture.md).
// @throws InputError on a bad dt with `friction`.
void applyShaftForces(const PiercingDef& def, PiercingState& state, const Points3& x, const Points3& v,
                      std::span<const ShaftView> needles, double dt, Points3& f, std::vector<ContactSpring>& holds,
                      std::vector<int>& hold_feature, std::vector<ContactSpring>* friction = nullptr);

// After the solve (x at the end of the step): the friction the springs of
// applyShaftForces applied, as friction_on_needle_W and friction_loads (the force
// on the needle where it acts, and its damping on the needle's velocity).
// @throws InputError if `friction` is not the list applyShaftForces made.
void readShaftFriction(PiercingState& state, std::span<const ContactSpring> friction, const Points3& x, double dt);

// Stage 3, after the solve (x, v at the end of the step): per needle, the tip's
// pushing contacts (those whose shape point is nearest the polyline's last segment)
// give the contact nodes; T = surfaceTension of them; above the threshold one puncture
// is made at the deepest tip contact and a kPiercing event appended. Then each held
// puncture whose needle's tail has passed it is released (kExit event).
// `contacts` are this step's contacts after dropContactsAtPunctures.
// @throws InputError if a contact's triangle is out of range.
void updatePiercing(const PiercingDef& def, const MassSpringModel& model, const std::vector<Triangle>& triangles,
                    PiercingState& state, const Points3& x, const Points3& v,
                    std::span<const collision::Contact> contacts, std::span<const ShaftView> needles, double time,
                    std::vector<Event>& events);

// A needle nobody holds, left in the tissue (released by the hand with its shaft
// in punctures). It is light against its holds (17 mg on 2000 N/m springs: a
// period of 0.6 ms, under the 1 ms frame), and stepped as a free body against
// the tissue's forces of the step before it is thrown about (docs/tools.md). So
// it is taken as massless, stuck in its holes (no load along the shaft but its
// 0.17 mN weight, far under the holes' friction) and in equilibrium on them:
// for equal linear holds that is the rigid pose carrying its stuck points onto
// the holes in least squares. This returns that pose's change: the rigid motion
// (translation, and rotation about `centre_W`, the points' centroid) minimising
// sum |p_i' - h_i|^2 over the pairs (shaft point p_i, hole h_i), by
// Gauss-Newton (`iterations` passes; the motion per frame is small). What the
// holes do not fix (turning about a single hole or the line through two) is
// left out by a 1e-9 relative Tikhonov term, so a needle in one hole keeps its
// orientation.
struct CarriedMotion {
  Vec3 translation_W = Vec3::Zero();    // m
  Vec3 rotation_W = Vec3::Zero();       // rad, rotation vector about centre_W
  Vec3 centre_W = Vec3::Zero();
  double residual = 0.0;                // m, RMS distance of the moved points from their holes
};
// @pre points_W and holes_W the same size, at least one pair.
CarriedMotion carriedMotion(std::span<const Vec3> points_W, std::span<const Vec3> holes_W, int iterations = 2);

}  // namespace sutura::tissue
