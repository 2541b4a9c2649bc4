// Physical material parameters of the vessel wall and their mapping to the
// mass-spring model (see docs/material.md for the derivation and sources).
#pragma once

#include <sutura/core/types.hpp>

namespace sutura::tissue {

// Defaults: an artificial (silicone / polyurethane graft-like) vessel. Arterial
// wall and compliant grafts have small-strain Young's moduli of roughly 0.3-3 MPa
// and densities near water; 1 MPa and 1060 kg/m^3 are mid-range. Poisson's ratio
// of soft tissue is near-incompressible (0.45), but note that an edge-spring
// network cannot represent it: the springs alone give an effective nu of 1/3.
struct MaterialDef {
  double youngs_modulus = 1.0e6;  // Pa, wall (membrane) modulus
  double poisson_ratio = 0.45;    // used by the bending rigidity D = E t^3 / (12 (1 - nu^2))
  double thickness = 0.5e-3;      // m, wall thickness
  double density = 1060.0;        // kg/m^3
  // Damping ratio of the lowest bending mode of the clamped vessel, realised as
  // stiffness-proportional (Rayleigh beta) damping on every spring: it damps
  // relative motion only, so free pieces still move rigidly.
  double damping_ratio = 0.2;
  double nodal_drag = 0.0;  // N s/m per node: d_i of the paper's eq. (1)
};

void validate(const MaterialDef& def, const std::string& where = "material");

}  // namespace sutura::tissue
