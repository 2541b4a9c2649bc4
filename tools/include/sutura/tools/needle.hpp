// Curved surgical needle: a circular arc of round wire, modelled as a chain of
// capsules. Geometry in the tool frame T, metres.
//
// Frame T: origin at the centre of the arc, the arc in the T xy plane. The
// tail (swage, where the thread is attached) is at angle 0, p_TTail =
// (R, 0, 0); the arc runs counter-clockwise about +z through `arc_fraction` of a
// full turn to the tip at angle phi = 2 pi arc_fraction. Driving the needle is
// then a rotation about +z through T's origin, as a surgeon rotates the wrist.
#pragma once

#include <sutura/core/types.hpp>
#include <sutura/tools/coupling.hpp>

namespace sutura::tools {

struct NeedleDef {
  double arc_radius = 5.0e-3;   // m, radius of the wire's centre line (4-6 mm is typical)
  double wire_radius = 0.2e-3;  // m, 0.4 mm wire (a 3-0 / 4-0 cardiovascular needle)
  double arc_fraction = 0.375;  // of a full circle: 3/8 circle is the common shape
  // Capsules along the arc; chord sag R (1 - cos(pi f / n)) is 24 um for the
  // defaults, 12% of the wire radius.
  int segments = 12;
  // kg. Uniform along the arc. A 0.4 mm steel wire of this length is ~12 mg;
  // the swaged barrel and thread end bring a real needle to ~17 mg.
  double mass = 17.0e-6;
  // Dynamic mode. k_w = k_v R^2 with R = 5 mm.
  CouplingDef coupling = {1000.0, 0.025, 1.0};
};

// @throws InputError("NeedleDef::<field>", "... got <value>") for non-finite
// values, non-positive radii or mass, wire_radius >= arc_radius, arc_fraction
// outside (0, 1), or segments outside [1, 1000].
void validate(const NeedleDef& def);

}  // namespace sutura::tools
