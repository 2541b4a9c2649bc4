// Virtual coupling of a dynamic tool: a linear and an angular spring-damper
// between the tool frame T and its target pose (the hand or device proxy).
// See docs/tools.md, "Coupling rule", for how the gains are chosen and why the
// step stays stable at a 1 ms frame.
#pragma once

#include <string>

namespace sutura::tools {

struct CouplingDef {
  // N/m, spring between the origin of T and the target origin. A tool held
  // against a tissue force F deviates from its target by F / linear_stiffness.
  double linear_stiffness = 1000.0;
  // N m/rad, spring on the rotation error log(R_target R_WT^T). Rule: k_v l^2
  // with l the distance from the grip to the working point, so that a force at
  // that point deflects it about equally through translation and rotation.
  double angular_stiffness = 0.025;
  // Dimensionless. Damping d = 2 zeta sqrt(k m) (linear) and, per principal
  // axis i, 2 zeta sqrt(k_w I_i) (angular): 1 is critical damping.
  double damping_ratio = 1.0;
};

// @throws InputError("<where>.linear_stiffness", ...) etc. for non-finite or
// non-positive stiffness and for a negative or non-finite damping ratio.
void validate(const CouplingDef& def, const std::string& where = "CouplingDef");

}  // namespace sutura::tools
