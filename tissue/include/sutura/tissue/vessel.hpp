// The paper's artificial blood vessel as a closed, capped tube.
#pragma once

#include <sutura/tissue/mesh.hpp>

namespace sutura::tissue {

// Layout: `around` points per ring, `rings` rings along the axis (z), each ring
// rotated by half a step against the previous one (staggered), plus one apex at
// the centre of each end. Defaults give the paper's 1142 points and 2280
// triangles: 20 x 57 + 2 = 1142 vertices, 2 x 20 x 56 side + 2 x 20 cap = 2280
// triangles. At r = 3 mm and L = 60 mm the side triangles have a 0.94 mm base and
// 1.07 mm height (near-isosceles, angles 47-66 deg); the alternative 30 x 38
// layout would give 0.63 mm x 1.62 mm slivers.
struct VesselDef {
  double radius = 3.0e-3;   // m, to the wall mid-surface
  double length = 60.0e-3;  // m, along z, from z = 0 to z = length
  int rings = 57;
  int around = 20;
};

void validate(const VesselDef& def);  // throws InputError naming the field
TriangleMesh makeVessel(const VesselDef& def = {});

}  // namespace sutura::tissue
