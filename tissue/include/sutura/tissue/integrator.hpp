// Time integrators for the mass-spring tissue.
#pragma once

#include <string>

namespace sutura::tissue {

enum class IntegratorKind {
  kSymplecticEuler,  // explicit; stable below 2 / sqrt(lambda_max(M^-1 K))
  kImplicitEuler,    // backward Euler, Newton on the tangent stiffness at the current state
  kFastImplicit,     // backward Euler with a prefactored constant (rest) matrix: chord iterations
};

struct IntegratorDef {
  IntegratorKind kind = IntegratorKind::kImplicitEuler;
  int substeps = 1;                 // per time step
  double newton_tolerance = 1e-9;   // residual norm relative to the load scale
  int max_newton_iterations = 25;
  int chord_iterations = 1;         // fast implicit: back-substitutions per substep
  double max_speed = 10.0;          // m/s; faster motion is reported as instability
};

const char* toString(IntegratorKind kind);
IntegratorKind integratorKindFromString(const std::string& name, const std::string& where);
void validate(const IntegratorDef& def, const std::string& where = "integrator");

}  // namespace sutura::tissue
