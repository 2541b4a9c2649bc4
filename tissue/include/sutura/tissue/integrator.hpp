// Time integrators for the mass-spring tissue.
#pragma once

#include <string>

namespace sutura::tissue {

enum class IntegratorKind {
  kSymplecticEuler,  // explicit; stable below 2 / sqrt(lambda_max(M^-1 K))
  kImplicitEuler,    // backward Euler, Newton on the tangent stiffness, converged to newton_tolerance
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

#include <sutura/tissue/mass_spring.hpp>

#include <memory>

namespace sutura::tissue {

struct StepReport {
  bool stable = true;        // false: non-finite state or speed over max_speed; state rolled back
  bool converged = true;     // implicit: residual under tolerance within the iteration limit
  int iterations = 0;        // Newton / chord iterations, summed over substeps
  int factorisations = 0;    // tangent matrix factorisations (implicit Euler)
  double residual = 0.0;     // N, force residual norm of the last substep
  double residual_relative = 0.0;  // residual / load scale
  std::string failure;       // why `stable` or `converged` is false
};

// Advances a mass-spring state by dt in `substeps` equal substeps. Holds the
// scratch and factorisations that persist between steps (the fast implicit
// prefactored matrix), never the state itself.
class Integrator {
 public:
  Integrator(const MassSpringModel& model, const IntegratorDef& def);
  ~Integrator();
  Integrator(Integrator&&) noexcept;
  Integrator& operator=(Integrator&&) noexcept;

  StepReport step(const MassSpringModel& model, MassSpringState& state, double dt);
  const IntegratorDef& def() const { return def_; }

 private:
  struct Impl;
  IntegratorDef def_;
  std::unique_ptr<Impl> impl_;
};

// Static equilibrium f_int(x) + f_ext + m g = 0 by damped Newton on the
// tangent stiffness, from the state's positions. Returns the relative residual.
double solveStatic(const MassSpringModel& model, MassSpringState& state, double tolerance = 1e-10,
                   int max_iterations = 100);

}  // namespace sutura::tissue
