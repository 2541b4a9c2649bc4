// Comparison model only: the explicit and implicit mass-spring threads that the paper
// rejects (section II: "unstable especially when the lengths of suture segments become
// non-uniform"). Same total length and mass as the rigid-link thread; used by tests and
// docs/suture.md to measure where they fail. Not used by the simulation.
#pragma once

#include <sutura/core/types.hpp>

#include <string>
#include <vector>

namespace sutura::suture {

struct MassSpringDef {
  int segment_count = 100;
  double total_length = 0.1;      // m
  double linear_density = 2.6e-5; // kg/m: nylon (1140 kg/m^3) x pi (0.085 mm)^2
  double axial_stiffness = 30.0;  // EA, N: a 4-0 monofilament is tens of N
  // Non-uniform segments: lengths drawn uniformly in [min_ratio, max_ratio] x the mean
  // with a fixed seed, then rescaled to keep the total length.
  bool non_uniform = false;
  double min_ratio = 0.2, max_ratio = 2.0;
  unsigned seed = 12345;
  Vec3 gravity = Vec3::Zero();  // m/s^2
};

// Model: node 0 is pinned (held by the needle); segment masses are lumped half to each end.
struct MassSpringThread {
  std::vector<double> rest_length;  // m, per segment
  std::vector<double> mass;         // kg, per node
  double axial_stiffness = 0.0;     // N
  Vec3 gravity = Vec3::Zero();
};

struct MassSpringState {
  Points3 x_W, v_W;  // m, m/s
};

MassSpringThread makeMassSpring(const MassSpringDef& def);
// Straight and at rest along direction_W, starting at p0_W.
MassSpringState restState(const MassSpringThread& model, const Vec3& p0_W, const Vec3& direction_W);

// lambda_max of M^-1 K at `state` by power iteration (K: the spring Jacobian, pinned
// node removed). The explicit (symplectic Euler) critical step is 2 / sqrt(lambda_max).
double maxEigenMinvK(const MassSpringThread& model, const MassSpringState& state, int max_iterations = 200000,
                     double tolerance = 1e-11);

enum class MassSpringIntegrator { kExplicit, kImplicit };

struct MassSpringReport {
  bool stable = true;       // false: blew up (detected, state rolled back; never NaN)
  int steps_taken = 0;
  double max_strain = 0.0;  // largest |L / L0 - 1| seen
  std::string detail;
};

// Runs `steps` steps with `end_force_W` on the last node. Failure detection: any
// non-finite value or a strain above `strain_limit` stops the run, restores the last
// good state and reports it.
MassSpringReport simulate(const MassSpringThread& model, MassSpringState& state, MassSpringIntegrator integrator,
                          double dt, int steps, const Vec3& end_force_W = Vec3::Zero(), double strain_limit = 1.0);

// Largest explicit step that stays stable over `horizon` steps from a small random
// perturbation of `state`, by bisection between dt_lo (stable) and dt_hi (unstable).
double measureCriticalStep(const MassSpringThread& model, const MassSpringState& state, double dt_lo, double dt_hi,
                           int horizon = 4000, int bisections = 40);

// Total length of the chain (m).
double chainLength(const MassSpringState& state);

}  // namespace sutura::suture
