// Time integrators for the mass-spring tissue.
#pragma once

#include <string>

namespace sutura::tissue {

enum class IntegratorKind {
  kSymplecticEuler,  // explicit; stable below 2 / sqrt(lambda_max(M^-1 K))
  kImplicitEuler,    // backward Euler, Newton on the tangent stiffness, converged to newton_tolerance
  kFastImplicit,     // backward Euler with a prefactored constant (rest) matrix: chord iterations
  // Backward Euler linearised once per substep: one Newton iteration on a
  // tangent kept across steps and refactored by implicit Euler's rule (when the
  // last iteration cut the residual less than fourfold). Never reported as
  // unconverged: it is not iterated. Where the rest matrix of fast implicit is
  // too far from the tangent (a deep dent, a stiffened wall) its chord
  // iterations diverge or settle on a period-2 cycle; this stays at one force
  // pass, one back-substitution and a trial force pass a substep.
  kLinearlyImplicit,
};

struct IntegratorDef {
  IntegratorKind kind = IntegratorKind::kImplicitEuler;
  int substeps = 1;                 // per time step
  double newton_tolerance = 1e-9;   // residual norm relative to the load scale
  int max_newton_iterations = 25;
  int chord_iterations = 1;         // fast implicit: back-substitutions per substep
  // Implicit Euler only: a step with nothing acting on the body from outside
  // (no contact spring and a zero external load; gravity may act) takes one
  // Newton iteration on the kept tangent, as linearly implicit does, instead
  // of iterating to newton_tolerance. Such a step is a body recoiling or
  // settling on its own (a cut's lips after the blade has left): smooth, with
  // no contact set to switch, where the linearised backward-Euler step is the
  // usual real-time choice and has the same rest state. Steps with contacts
  // or loads are iterated as before. Off by default.
  bool linearize_free_motion = false;
  double max_speed = 10.0;          // m/s; faster motion is reported as instability
};

const char* toString(IntegratorKind kind);
IntegratorKind integratorKindFromString(const std::string& name, const std::string& where);
void validate(const IntegratorDef& def, const std::string& where = "integrator");

}  // namespace sutura::tissue

#include <sutura/tissue/mass_spring.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <span>

namespace sutura::tissue {

struct StepReport {
  bool stable = true;        // false: non-finite state or speed over max_speed; state rolled back
  bool converged = true;     // implicit: residual under tolerance within the iteration limit
  int iterations = 0;        // Newton / chord iterations, summed over substeps
  int factorisations = 0;    // tangent matrix factorisations (implicit Euler)
  // Symbolic analyses (ordering and factor pattern) of the system matrix: on
  // the first step, after reset(), and when the pattern changes for the contact
  // springs (a coupled pair it does not hold, or stale pairs dropped).
  int analyses = 0;
  // N, force residual norm of the last substep: after its last iteration for
  // implicit Euler; for fast implicit, before its last chord iteration (the
  // residual after it is not evaluated, which saves one force pass a substep).
  double residual = 0.0;
  double residual_relative = 0.0;  // residual / load scale
  std::string failure;       // why `stable` or `converged` is false
};

// A penalty contact in implicit form: a spring along a fixed normal on up to
// four nodes, for one step. Gap g(x) = normal_W . (sum_j w_j x_j) + offset
// (m; > 0 penetrating); the tissue receives -stiffness g normal_W, spread over
// the nodes with the weights w. A slot with weight 0 is unused (its node may
// be -1). A tool contact is a triangle point (w = barycentric, three slots, the
// fourth unused); a tissue-tissue pair is the triangle's point against a vertex
// V of another part, w = (b0, b1, b2, -1): the weights sum to zero, so the
// forces on the two sides are equal and opposite, and its tangent
// k n n^T (x) w w^T couples the parts (Integrator::step adds those blocks to
// its pattern). The active set is frozen for the step (the
// caller passes the contacts that push at its start): a clamp at g = 0 inside
// the Newton solve toggled contacts between iterations and cost ~12
// factorisations a step, and a contact that separates within the step pulls
// at most one step before collision drops it. The solve sees its stiffness,
// so a stiff contact stays stable at the frame step (a lagged one chatters
// once stiffness exceeds the wall's local stiffness: docs/contact.md).
struct ContactSpring {
  static constexpr int kMaxNodes = 4;
  std::array<int, kMaxNodes> nodes{-1, -1, -1, -1};
  std::array<double, kMaxNodes> weights{0.0, 0.0, 0.0, 0.0};
  Vec3 normal_W = Vec3::UnitZ();  // unit; the direction the tissue is pushed is -normal_W
  double offset = 0.0;            // m
  double stiffness = 0.0;         // N/m
  // Saturation (N; infinite: a linear spring). The force is
  // k g / sqrt(1 + (k g / max_force)^2): k g while small, never past max_force.
  // A spring over one step anchored where a sliding surface carries the point,
  // g = -dt u for relative speed u, with k = F / (u0 dt), is then the
  // regularised friction F u / sqrt(u^2 + u0^2) taken at the step's end
  // (backward Euler), not at its start: its slope F / u0 at rest, far past
  // what an explicit step holds on a light node, sits in the solve.
  double max_force = std::numeric_limits<double>::infinity();
  // sum_j w_j x_j over the used slots (m): the contact point for a tool contact.
  Vec3 point(const Points3& x) const {
    Vec3 p = Vec3::Zero();
    for (int j = 0; j < kMaxNodes; ++j)
      if (weights[j] != 0.0) p += weights[j] * x.col(nodes[j]);
    return p;
  }
  double gap(const Points3& x) const { return normal_W.dot(point(x)) + offset; }
  // N, along -normal_W on the tissue.
  double force(const Points3& x) const {
    const double linear = stiffness * gap(x);
    if (!std::isfinite(max_force)) return linear;
    const double r = linear / max_force;
    return linear / std::sqrt(1.0 + r * r);
  }
  // d force / d gap (N/m): the stiffness the solve's tangent takes.
  double tangentStiffness(const Points3& x) const {
    if (!std::isfinite(max_force)) return stiffness;
    const double r = stiffness * gap(x) / max_force;
    const double s = 1.0 + r * r;
    return stiffness / (s * std::sqrt(s));
  }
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

  // `contacts` join the backward-Euler residual and its tangent (fast implicit
  // takes the Newton path on steps with contacts: its rest matrix has none).
  // Blocks a contact couples that the model's elements do not (a vertex with
  // another part's triangle) are added to the matrix pattern; the pattern and
  // its analysis are kept while later steps couple no pair it lacks.
  // @throws InputError on a contact node out of range or a bad stiffness/weight.
  StepReport step(const MassSpringModel& model, MassSpringState& state, double dt,
                  std::span<const ContactSpring> contacts = {});
  const IntegratorDef& def() const { return def_; }

  // Re-targets the integrator to another model (a rebuilt localization region)
  // as if newly constructed for it, but keeping the storage of its matrix,
  // factors and scratch: a region no larger than the last reuses warm pages.
  // @throws InputError as the constructor does.
  void reset(const MassSpringModel& model);

  // Does ahead, in slices, the work the first step on `model` (after a
  // reset or construction for it) would otherwise do at its start, so that a
  // rebuilt region can be made ready while another system keeps stepping:
  // the pattern for `contacts` and its ordering (the first call), the
  // symbolic factor (the second), the matrix of the factorisation that step's
  // first iteration uses (the third), then that factorisation (fast
  // implicit: the rest matrix for the substep dt / substeps; implicit Euler:
  // the tangent at state.x + h state.v with `contacts`, which modified Newton
  // keeps while it converges fourfold per iteration, as it keeps any
  // factorisation): each further call factors about `work` 3x3 block
  // operations (BlockLdlt::factorUpdates counts them), so the slices are set by
  // work, not time, and a run is deterministic. Returns true once nothing is
  // left: step() then starts from the prepared factor. Fast implicit's rest
  // matrix does not depend on the state, so its steps are bit-identical to
  // those of an unprepared integrator; implicit Euler's first iterations use a
  // tangent from the prepared state (the converged answer is the same to the
  // Newton tolerance). `state` is read only by the slice that assembles (the
  // third). Symplectic Euler has nothing to prepare.
  // @throws InputError as step() does on bad contacts.
  bool prepare(const MassSpringModel& model, const MassSpringState& state, double dt,
               std::span<const ContactSpring> contacts, std::int64_t work);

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
