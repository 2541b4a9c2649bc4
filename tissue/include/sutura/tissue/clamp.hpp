// A sliding clamp: a rigid fixture that holds a set of pinned nodes and can
// translate along one axis only, like the clamps of a vessel approximator riding
// on their bar. The suture scene needs it: with the vessel ends rigidly pinned,
// closing a 5 mm gap would take the wall's axial stiffness times millimetres
// (tens of newtons), while a surgeon's clamps let the ends slide together under
// the thread's pull of a fraction of a newton.
//
// The clamp is one rigid degree of freedom u (travel along the axis, m) with
// mass m, viscous damping c, a spring k back to where it started and Coulomb
// friction of magnitude F_f on its bar:
//     m u'' = F - c u' - k u - F_f sign(u')   (|F - k u| <= F_f holds it at rest),
// where F is the axial part of the tissue's pull on the clamp (the reaction of
// its pinned nodes, read after the tissue's solve). The friction is what lets a
// scene keep the ends where they are while the needle pierces and the thread
// slides, and draw them together only once the pull exceeds it. Its nodes stay
// pinned in the tissue's solve: they move at the clamp's speed, not under the
// tissue's forces.
//
// Integration: backward Euler in the clamp's own spring and damping, the tissue
// force lagged by one step: the clamp's speed for a step comes from the pull at
// the end of the previous one, and the tissue's solve then sees its nodes move at
// that speed (the engine sets their velocity; a pinned node's velocity is not
// changed by the solve). The lag is an explicit coupling: with k_t the stiffness
// the tissue opposes to the clamp's motion within a step, it is stable for
//     h^2 k_t < 4 m + 2 h c
// (tests/tissue/test_clamp.cpp). k_t is at most the axial stiffness E A / L of the
// wall between the clamp and what holds the tissue; the suture scene's ends (E =
// 10 MPa, A = 4.7 mm^2, L = 10 mm) give 4.7e3 N/m, and its clamps (m = 5 g,
// c = 20 N s/m) allow 6e4 N/m at h = 1 ms.
// On the hybrid body the clamp carries the centerline's clamped end too
// (LocalizedBody::moveClamped). docs/scene-format.md, "Sliding clamps".
#pragma once

#include <sutura/core/types.hpp>

#include <string>
#include <vector>

namespace sutura::tissue {

struct SlidingClampDef {
  Vec3 axis = Vec3::UnitZ();  // direction the clamp may move, normalised on use
  double mass = 0.005;        // kg, > 0
  double damping = 0.0;       // N s/m, >= 0
  double stiffness = 0.0;     // N/m, >= 0: the spring back to the start position
  double friction = 0.0;      // N, >= 0: Coulomb friction on the bar (static = kinetic)
};

// @throws InputError naming `where`/<field> for a zero or non-finite axis, a
// non-positive or non-finite mass, negative or non-finite damping or stiffness.
void validate(const SlidingClampDef& def, const std::string& where);

struct SlidingClamp {
  SlidingClampDef def;        // axis normalised
  std::vector<int> nodes;     // the pinned nodes it carries
  double travel = 0.0;        // m, along the axis from the start
  double speed = 0.0;         // m/s
  Vec3 tissue_pull_W = Vec3::Zero();  // N, the tissue's pull on the clamp at the end of the last step
  double tissue_force = 0.0;          // N, its axial part
};

// @pre `def` passed validate.
SlidingClamp makeSlidingClamp(const SlidingClampDef& def, std::vector<int> nodes);

// Advances the clamp by `dt` under the tissue's pull `tissue_force_W` (N, on the
// clamp; the engine passes tissue_pull_W) and returns the displacement of its
// nodes over the step (m, world frame).
// @throws InputError on a non-positive dt or a non-finite force.
Vec3 stepSlidingClamp(SlidingClamp& clamp, const Vec3& tissue_force_W, double dt);

}  // namespace sutura::tissue
