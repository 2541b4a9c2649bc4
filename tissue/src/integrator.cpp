#include <sutura/tissue/integrator.hpp>

#include <sutura/tissue/detail/system_matrix.hpp>

#include <Eigen/SparseCholesky>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>
#include <optional>
#include <utility>
#include <vector>

namespace sutura::tissue {

namespace {

using SparseMatrix = Eigen::SparseMatrix<double>;

Eigen::Map<Eigen::VectorXd> flat(Points3& p) { return Eigen::Map<Eigen::VectorXd>(p.data(), p.size()); }

// Force scale against which residuals are measured: the loads the body carries.
double loadScale(const MassSpringModel& model, const Points3& f_ext) {
  double scale = f_ext.norm();
  double weight = 0.0;
  for (int i = 0; i < model.nodeCount(); ++i) weight += model.mass[i] * model.mass[i];
  scale += std::sqrt(weight) * model.gravity.norm();
  return std::max(scale, 1e-12);  // unloaded free vibration: an absolute floor of 1e-12 N
}

void zeroPinned(const MassSpringModel& model, Eigen::Ref<Eigen::VectorXd> r) {
  for (int i = 0; i < model.nodeCount(); ++i) {
    if (model.pinned[i]) r.segment<3>(3 * i).setZero();
  }
}

bool finiteAndSlow(const MassSpringState& s, double max_speed, std::string& failure) {
  if (!s.x.allFinite() || !s.v.allFinite()) {
    failure = "non-finite position or velocity";
    return false;
  }
  const double speed = s.v.colwise().norm().maxCoeff();
  if (speed > max_speed) {
    failure = "node speed " + std::to_string(speed) + " m/s exceeds max_speed " + std::to_string(max_speed) + " m/s";
    return false;
  }
  return true;
}

void validateContacts(const MassSpringModel& model, std::span<const ContactSpring> contacts) {
  for (std::size_t k = 0; k < contacts.size(); ++k) {
    const ContactSpring& c = contacts[k];
    const std::string where = "contacts[" + std::to_string(k) + "]";
    for (int j = 0; j < ContactSpring::kMaxNodes; ++j) {
      if (!std::isfinite(c.weights[j])) throw InputError(where + ".weights", "non-finite");
      // An unused slot (weight 0) may hold -1; any other index must be a node,
      // so a stale index left after a cut is caught even where it weighs nothing.
      const bool unused = c.weights[j] == 0.0 && c.nodes[j] == -1;
      if (!unused && (c.nodes[j] < 0 || c.nodes[j] >= model.nodeCount()))
        throw InputError(where + ".nodes", "node " + std::to_string(c.nodes[j]) + " out of range");
    }
    if (!std::isfinite(c.stiffness) || c.stiffness < 0) throw InputError(where + ".stiffness", "must be finite and >= 0");
    if (!c.normal_W.allFinite() || !std::isfinite(c.offset)) throw InputError(where + ".normal_W", "non-finite normal or offset");
    if (!(c.max_force > 0.0)) throw InputError(where + ".max_force", "must be > 0 (infinite for a linear spring)");
  }
}

// Contact springs' forces on the tissue, added to f.
void addContactForces(std::span<const ContactSpring> contacts, const Points3& x, Points3& f) {
  for (const ContactSpring& c : contacts) {
    const double magnitude = c.force(x);
    for (int j = 0; j < ContactSpring::kMaxNodes; ++j) {
      if (c.weights[j] != 0.0) f.col(c.nodes[j]) -= (magnitude * c.weights[j]) * c.normal_W;
    }
  }
}

// The node pairs the contacts couple whose block the model's own elements do
// not put in the pattern (sorted, unique, first < second): a tissue-tissue
// spring's vertex against the other part's triangle nodes. A tool contact's
// triangle nodes are joined by edge springs and add none. Pinned nodes are
// left out: their rows and columns are identity.
void contactCouplings(const MassSpringModel& model, std::span<const ContactSpring> contacts,
                      const detail::SystemMatrix& system, std::vector<std::pair<int, int>>& out) {
  out.clear();
  for (const ContactSpring& c : contacts) {
    if (c.stiffness == 0.0) continue;
    for (int a = 0; a < ContactSpring::kMaxNodes; ++a) {
      const int i = c.nodes[a];
      if (c.weights[a] == 0.0 || model.pinned[i]) continue;
      for (int b = a + 1; b < ContactSpring::kMaxNodes; ++b) {
        const int j = c.nodes[b];
        if (c.weights[b] == 0.0 || j == i || model.pinned[j]) continue;
        if (!system.inModelPattern(i, j)) out.emplace_back(std::min(i, j), std::max(i, j));
      }
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
}

// scale * k' w_i w_j n n^T into block (i, j) of every contact (the step's frozen
// active set), k' the spring's slope at x: exact since g is linear in x.
// Every block is in the pattern (Impl::fitPattern puts in the ones the model
// lacks); pinned rows and columns stay identity.
void addContactStiffness(const MassSpringModel& model, std::span<const ContactSpring> contacts, const Points3& x,
                         double scale, detail::SystemMatrix& A) {
  for (const ContactSpring& c : contacts) {
    if (c.stiffness == 0.0) continue;
    const Mat3 nn = (scale * c.tangentStiffness(x)) * (c.normal_W * c.normal_W.transpose());
    for (int a = 0; a < ContactSpring::kMaxNodes; ++a) {
      const int i = c.nodes[a];
      if (c.weights[a] == 0.0 || model.pinned[i]) continue;
      for (int b = 0; b < ContactSpring::kMaxNodes; ++b) {
        const int j = c.nodes[b];
        if (c.weights[b] == 0.0 || model.pinned[j]) continue;
        const double w = c.weights[a] * c.weights[b];
        if (w == 0.0) continue;
        A.addBlock(i, j, w * nn);
      }
    }
  }
}

}  // namespace

// The force residual a converged step cannot go below: the round-off of the
// spring forces. Each spring's force carries an error of about k |x| eps (its
// length is a difference of coordinates of size |x|), and they add in
// quadrature over the springs. A stiff centerline (1e4 N/m stretch, 3e4 N/m
// curvature springs with coefficients 1, -2, 1) sits near 1e-11 N on the
// vessel: a fixed 1e-13 N floor made such steps spend the whole Newton budget
// refactorising on noise.
double roundOffForce(const MassSpringModel& model) {
  constexpr double kFloor = 1e-13;  // N, the floor of a soft surface alone
  const double extent = model.rest_positions.size() > 0 ? model.rest_positions.cwiseAbs().maxCoeff() : 0.0;
  double sum = 0.0;
  for (double k : model.springs.stiffness) sum += k * k;
  for (int e = 0; e < model.linear.size(); ++e) {
    double a = 0.0;
    for (double c : model.linear.coefficients[e]) a += std::abs(c);
    sum += (a * model.linear.stiffness[e]) * (a * model.linear.stiffness[e]);
  }
  return std::max(kFloor, std::numeric_limits<double>::epsilon() * extent * std::sqrt(sum));
}

// Iterations a linear convergence at `rate` per iteration takes from `res` to
// `target` (infinite when it does not converge).
double iterationsToTarget(double res, double target, double rate) {
  if (!(rate < 1.0)) return std::numeric_limits<double>::infinity();
  if (res <= target) return 0.0;
  if (!(rate > 0.0)) return 1.0;
  return std::log(target / res) / std::log(rate);
}

struct Integrator::Impl {
  explicit Impl(const MassSpringModel& model) : system(model), round_off_force(roundOffForce(model)) {}
  detail::SystemMatrix system;
  Points3 force;
  Points3 x_trial, v_trial;
  // Sparse LDL^T in 3x3 node blocks (detail/system_matrix.hpp): measured on the
  // vessel's region systems against Eigen's scalar SimplicialLDLT, see
  // docs/hybrid.md ("Where the time goes").
  detail::BlockLdlt ldlt;
  bool ldlt_analyzed = false;
  bool factorised = false;
  MassSpringState saved;
  Eigen::VectorXd dv, r, delta, trial_dv;
  double last_rate = 0.0;
  double round_off_force;  // N, see roundOffForce
  // Fast implicit: the matrix M + h C0 + h^2 K0 at the rest configuration, factored once per h.
  std::optional<double> prefactored_h;
  bool prefactored_analyzed = false;
  detail::BlockLdlt prefactored;
  // The step's contact couplings outside the model's pattern (contactCouplings),
  // and the set the pattern is widened by (a superset of recent ones).
  std::vector<std::pair<int, int>> couplings, widened;
  // Integrator::prepare: where the preparation stands, and which factor it
  // makes (the rest matrix for fast implicit without contacts, else the tangent).
  enum class Preparation { kNone, kOrdered, kAnalysed, kFactoring, kReady };
  Preparation preparation = Preparation::kNone;
  bool preparing_rest = false;
  double preparing_h = 0.0;

  // Makes the pattern hold the model's blocks and every coupling of the
  // step's contacts. A new pattern costs a reset and a symbolic analysis
  // (counted in report.analyses; on the two-box scene ~270 + ~95 us against a
  // ~530 us solve), so the pattern keeps the couplings of earlier steps as
  // explicit zero blocks: a pushing pair that toggles in and out from step to
  // step (measured on the two-box scene: 19 and 20 pairs in turn) then costs
  // nothing. Stale blocks still make fill in the factor, so they are dropped
  // once they outnumber the live ones by more than kStale pairs (about three
  // vertex-triangle pairs): when the contact ends, for example.
  void fitPattern(const MassSpringModel& model, std::span<const ContactSpring> contacts) {
    constexpr std::size_t kStale = 8;
    contactCouplings(model, contacts, system, couplings);
    const std::vector<std::pair<int, int>>& held = system.extraBlocks();
    const std::size_t bound = 2 * couplings.size() + kStale;
    const bool covered = std::includes(held.begin(), held.end(), couplings.begin(), couplings.end());
    if (covered && held.size() <= bound) return;
    widened.clear();
    if (!covered) std::set_union(held.begin(), held.end(), couplings.begin(), couplings.end(), std::back_inserter(widened));
    if (covered || widened.size() > bound) widened = couplings;
    system.reset(model, widened);
    ldlt_analyzed = false;
    factorised = false;  // the kept factor belongs to the old pattern
    // The fast implicit rest factor stays valid (a solve reads only its own
    // arrays); its analysis is redone before it is next refactored.
    prefactored_analyzed = false;
  }

  // What one factorisation of the tangent costs in iterations of modified
  // Newton (a back-substitution and a force pass each): its 3x3 block
  // operations (~27 FMA each) against the substitution's two passes over the
  // factor's blocks (~9 FMA each), a force pass taken as about one
  // substitution (measured on the 1142-vertex vessel: factor 6.6 ms,
  // substitution 0.22 ms, force pass 0.12-0.15 ms, so ~19 iterations).
  double iterationsPerFactorisation() const {
    const double updates = static_cast<double>(ldlt.factorUpdates());
    const double substitution = 2.0 * static_cast<double>(ldlt.factorBlocks()) + ldlt.nodes();
    if (!(substitution > 0.0)) return 0.0;
    return std::max(1.0, 27.0 * updates / (2.0 * 9.0 * substitution));
  }

  // A new model (a rebuilt region): the pattern, factors and vectors keep their
  // storage, so the first frame after a rebuild does not fault in fresh pages.
  void reset(const MassSpringModel& model) {
    system.reset(model);
    factorised = false;
    ldlt_analyzed = false;
    last_rate = 0.0;
    prefactored_h.reset();
    prefactored_analyzed = false;
    round_off_force = roundOffForce(model);
    preparation = Preparation::kNone;
  }
};

Integrator::Integrator(const MassSpringModel& model, const IntegratorDef& def) : def_(def), impl_(std::make_unique<Impl>(model)) {
  validate(def, "integrator");
  validate(model);
  if (def.kind == IntegratorKind::kSymplecticEuler) {
    for (int i = 0; i < model.nodeCount(); ++i) {
      if (!model.pinned[i] && !(model.mass[i] > 0)) {
        throw InputError("integrator.kind", "symplectic_euler needs a positive mass on every free node (node " + std::to_string(i) + ")");
      }
    }
  }
}
Integrator::~Integrator() = default;

void Integrator::reset(const MassSpringModel& model) {
  validate(model);
  if (def_.kind == IntegratorKind::kSymplecticEuler) {
    for (int i = 0; i < model.nodeCount(); ++i) {
      if (!model.pinned[i] && !(model.mass[i] > 0)) {
        throw InputError("integrator.kind", "symplectic_euler needs a positive mass on every free node (node " + std::to_string(i) + ")");
      }
    }
  }
  impl_->reset(model);
}
Integrator::Integrator(Integrator&&) noexcept = default;
Integrator& Integrator::operator=(Integrator&&) noexcept = default;

bool Integrator::prepare(const MassSpringModel& model, const MassSpringState& state, double dt,
                         std::span<const ContactSpring> contacts, std::int64_t work) {
  using Preparation = Impl::Preparation;
  if (def_.kind == IntegratorKind::kSymplecticEuler) return true;
  if (!(dt > 0.0) || !std::isfinite(dt)) throw InputError("dt", "time step must be positive and finite");
  Impl& s = *impl_;
  switch (s.preparation) {
    case Preparation::kReady:
      return true;
    case Preparation::kNone: {
      // The pattern (the step would start with the same fitPattern, so it then
      // finds the pattern in place) and its ordering.
      validateContacts(model, contacts);
      s.fitPattern(model, contacts);
      s.preparing_h = dt / def_.substeps;
      s.preparing_rest = def_.kind == IntegratorKind::kFastImplicit && contacts.empty();
      const bool analysed = s.preparing_rest ? s.prefactored_analyzed : s.ldlt_analyzed;
      if (analysed) {
        s.preparation = Preparation::kAnalysed;
        return false;
      }
      (s.preparing_rest ? s.prefactored : s.ldlt).analyzeOrdering(s.system);
      s.preparation = Preparation::kOrdered;
      return false;
    }
    case Preparation::kOrdered: {
      (s.preparing_rest ? s.prefactored : s.ldlt).analyzeSymbolic(s.system);
      (s.preparing_rest ? s.prefactored_analyzed : s.ldlt_analyzed) = true;
      s.preparation = Preparation::kAnalysed;
      return false;
    }
    case Preparation::kAnalysed: {
      const double h = s.preparing_h;
      if (s.preparing_rest) {
        s.system.assemble(model, model.rest_positions, 1.0, h, h * h);
        s.prefactored.beginFactorize();
      } else {
        // The point the step's first Newton iteration linearises at (dv = 0).
        s.x_trial = state.x + h * state.v;
        s.system.assemble(model, s.x_trial, 1.0, h, h * h);
        addContactStiffness(model, contacts, s.x_trial, h * h, s.system);
        s.ldlt.beginFactorize();
      }
      s.preparation = Preparation::kFactoring;
      return false;
    }
    case Preparation::kFactoring: {
      detail::BlockLdlt& target = s.preparing_rest ? s.prefactored : s.ldlt;
      const detail::BlockLdlt::Progress p = target.continueFactorize(s.system, std::max<std::int64_t>(1, work));
      if (p == detail::BlockLdlt::Progress::kMore) return false;
      // A failed factorisation is left to the step, which reports it as it
      // would have (it refactors, since nothing is marked ready).
      if (p == detail::BlockLdlt::Progress::kDone) {
        if (s.preparing_rest) {
          s.prefactored_h = s.preparing_h;
        } else {
          s.factorised = true;
          s.last_rate = 0.0;
        }
      }
      s.preparation = Preparation::kReady;
      return true;
    }
  }
  return true;
}

StepReport Integrator::step(const MassSpringModel& model, MassSpringState& state, double dt,
                            std::span<const ContactSpring> contacts) {
  StepReport report;
  if (!(dt > 0.0) || !std::isfinite(dt)) throw InputError("dt", "time step must be positive and finite");
  validateContacts(model, contacts);
  if (def_.kind != IntegratorKind::kSymplecticEuler) impl_->fitPattern(model, contacts);
  // The rollback copy and the solve vectors live in the scratch: after the
  // first step, assignment reuses their storage, so a step does not allocate.
  Impl& s = *impl_;
  s.saved = state;
  const MassSpringState& saved = s.saved;
  const int n = model.nodeCount();
  const double h = dt / def_.substeps;
  double contact_load = 0.0;
  for (const ContactSpring& c : contacts) contact_load += std::abs(c.force(state.x));
  const double load_scale = std::max(loadScale(model, state.f_ext), contact_load);
  // Nothing from outside this step (IntegratorDef::linearize_free_motion; the
  // load's pass over f_ext is made only when the option asks for it).
  const bool free_motion = def_.linearize_free_motion && contacts.empty() && state.f_ext.squaredNorm() == 0.0;

  for (int sub = 0; sub < def_.substeps; ++sub) {
    if (def_.kind == IntegratorKind::kSymplecticEuler) {
      computeForces(model, state.x, state.v, state.f_ext, s.force);
      addContactForces(contacts, state.x, s.force);
      for (int i = 0; i < n; ++i) {
        if (model.pinned[i]) continue;
        state.v.col(i) += (h / model.mass[i]) * s.force.col(i);
        state.x.col(i) += h * state.v.col(i);
      }
      report.iterations += 1;
    } else {
      // Backward Euler in the velocity increment dv:
      //   r(dv) = M dv - h f(x + h (v + dv), v + dv) = 0,
      // Jacobian M + h C + h^2 K. Implicit Euler iterates to the tolerance on
      // the tangent (modified Newton, below); the fast variant keeps the
      // rest-state matrix and runs a fixed number of chord iterations.
      const bool linear = def_.kind == IntegratorKind::kLinearlyImplicit || free_motion;
      const bool newton = def_.kind == IntegratorKind::kImplicitEuler || linear || !contacts.empty();
      if (!newton && s.prefactored_h != h) {
        s.system.assemble(model, model.rest_positions, 1.0, h, h * h);
        if (!s.prefactored_analyzed) {
          s.prefactored.analyze(s.system);
          ++report.analyses;
        }
        s.prefactored_analyzed = true;
        if (!s.prefactored.factorize(s.system)) throw InputError("integrator", "rest matrix factorisation failed");
        s.prefactored_h = h;
      }
      Eigen::VectorXd& dv = s.dv;
      Eigen::VectorXd& r = s.r;
      dv.setZero(3 * n);
      r.resize(3 * n);
      auto residual = [&](const Eigen::VectorXd& dv_try) {
        s.v_trial = state.v + Eigen::Map<const Points3>(dv_try.data(), 3, n);
        s.x_trial = state.x + h * s.v_trial;
        computeForces(model, s.x_trial, s.v_trial, state.f_ext, s.force);
        addContactForces(contacts, s.x_trial, s.force);
        for (int i = 0; i < n; ++i) r.segment<3>(3 * i) = model.mass[i] * dv_try.segment<3>(3 * i) - h * s.force.col(i);
        zeroPinned(model, r);
        return r.norm() / h;  // in newtons
      };
      double res = residual(dv);
      // The first residual is the net force on the free nodes: in free motion
      // after the loads are gone (a cut piece recoiling) it is all internal and
      // the load scale alone would ask for 1e-9 of nothing; a thousandth of it
      // keeps loaded steps as strict as before. Under the round-off of the
      // spring forces (roundOffForce) the residual is noise and counts as
      // converged: a body come to rest otherwise spent the whole iteration
      // budget refactorising on it.
      const double scale = std::max(load_scale, 1e-3 * res);
      const double target = std::max(def_.newton_tolerance * scale, s.round_off_force);
      const int max_iterations = linear ? 1 : newton ? def_.max_newton_iterations : def_.chord_iterations;
      int it = 0;
      int factored_at = -2;  // the iteration whose tangent the factor is, this substep
      double rate = s.last_rate;  // residual ratio of the last iteration
      for (; it < max_iterations && (!newton || res > target); ++it) {
        Eigen::VectorXd& delta = s.delta;
        // Modified Newton: the tangent is re-linearised at the current iterate
        // whenever the last factorisation stops cutting the residual fourfold
        // per iteration (and on the first step). Otherwise it is reused, across
        // iterations and steps: the converged backward-Euler answer is the same
        // (the residual decides), and a factorisation costs ~20-30 iterations.
        // A second factorisation in one substep is made only when finishing at
        // the current rate would cost more than it, and never right after one
        // unless diverging: once a tangent of this step has been factored, a
        // slow rate is mostly the tangent's own accuracy (Gauss-Newton bending,
        // compressed springs without their geometric term), not its age. On
        // the cut vessel's fracture step refactoring at every iteration spent
        // 11 factorisations (~70 ms) at a twofold rate that a fresh tangent did
        // not improve; the first step after an edit made a second one to win
        // one or two iterations. Only while the iteration still converges at
        // least twofold: slower than that (the blade's friction phase, stiff
        // contact springs changing between iterations) the projection fails,
        // and keeping the factor left steps 2-24% unconverged until a random
        // blade path (soak seed 126) blew up; those refactor as before.
        bool refactor = !s.factorised || rate > 0.25;
        if (refactor && s.factorised && factored_at >= 0 && rate <= 0.5) {
          const bool fresh = factored_at == it - 1;
          refactor = (!fresh || rate >= 1.0) &&
                     iterationsToTarget(res, target, rate) >
                         std::min<double>(s.iterationsPerFactorisation(), max_iterations - it - 1);
        }
        if (newton && refactor) {
          s.system.assemble(model, s.x_trial, 1.0, h, h * h);
          addContactStiffness(model, contacts, s.x_trial, h * h, s.system);
          if (!s.ldlt_analyzed) {  // first step on this pattern
            s.ldlt.analyze(s.system);
            ++report.analyses;
          }
          s.ldlt_analyzed = true;
          const bool ok = s.ldlt.factorize(s.system);
          s.factorised = true;
          factored_at = it;
          ++report.factorisations;
          if (!ok) {
            report.converged = false;
            report.failure = "tangent matrix factorisation failed";
            break;
          }
        }
        delta = -r;
        (newton ? s.ldlt : s.prefactored).solveInPlace(delta);
        if (!newton && it + 1 == max_iterations) {
          // The last chord iteration: its residual would only be reported (a
          // chord step takes no line search), so the force pass that measures
          // it is skipped; the report carries the residual it started from.
          dv += delta;
          ++it;
          break;
        }
        // Backtracking keeps Newton from overshooting on strongly nonlinear steps.
        double alpha = 1.0;
        s.trial_dv = dv + delta;
        double trial = residual(s.trial_dv);
        while (newton && trial > res && alpha > 1.0 / 64) {
          alpha *= 0.5;
          s.trial_dv = dv + alpha * delta;
          trial = residual(s.trial_dv);
        }
        dv += alpha * delta;
        rate = trial / std::max(res, 1e-300);
        res = trial;
      }
      s.last_rate = rate;
      if (newton && !linear && res > target) {
        report.converged = false;
        if (report.failure.empty()) report.failure = "Newton stopped at its iteration limit";
      }
      report.iterations += it;
      report.residual = res;
      report.residual_relative = res / scale;
      state.v += Eigen::Map<const Points3>(dv.data(), 3, n);
      for (int i = 0; i < n; ++i) {
        if (model.pinned[i]) state.v.col(i).setZero();
      }
      state.x += h * state.v;
    }
    if (!finiteAndSlow(state, def_.max_speed, report.failure)) {
      // Roll back so callers never see NaN; the caller turns this into an event.
      state = saved;
      report.stable = false;
      return report;
    }
  }
  state.time = saved.time + dt;
  return report;
}

double solveStatic(const MassSpringModel& model, MassSpringState& state, double tolerance, int max_iterations) {
  const int n = model.nodeCount();
  const Points3 zero_v = Points3::Zero(3, n);
  Points3 f(3, n);
  detail::SystemMatrix system(model);
  Eigen::SimplicialLDLT<SparseMatrix> ldlt;
  const double scale = loadScale(model, state.f_ext);
  auto residual = [&](const Points3& x, Eigen::VectorXd& r) {
    computeForces(model, x, zero_v, state.f_ext, f);
    r = flat(f);
    zeroPinned(model, r);
    return r.norm();
  };
  Eigen::VectorXd r;
  double res = residual(state.x, r);
  bool analyzed = false;
  int stalled = 0;
  for (int it = 0; it < max_iterations && res > tolerance * scale; ++it) {
    // A relative shift of 1e-12 makes directions with zero stiffness (a straight
    // chain's lateral motion at rest length) solvable; the exact residual still
    // decides convergence, so the solution is unchanged.
    system.assemble(model, state.x, 0.0, 0.0, 1.0);
    system.addToDiagonal(1e-12 * system.maxDiagonal());
    const SparseMatrix& K = system.matrix();
    if (!analyzed) {
      ldlt.analyzePattern(K);
      analyzed = true;
    }
    ldlt.factorize(K);
    if (ldlt.info() != Eigen::Success) break;
    const Eigen::VectorXd dx = ldlt.solve(r);  // K dx = f  (K = -df/dx)
    const double res_before = res;
    double alpha = 1.0;
    Points3 x_try = state.x + alpha * Eigen::Map<const Points3>(dx.data(), 3, n);
    Eigen::VectorXd r_try;
    double res_try = residual(x_try, r_try);
    while (res_try > res && alpha > 1.0 / 1024) {
      alpha *= 0.5;
      x_try = state.x + alpha * Eigen::Map<const Points3>(dx.data(), 3, n);
      res_try = residual(x_try, r_try);
    }
    state.x = x_try;
    r = r_try;
    res = res_try;
    // Stop at the round-off floor (about n ulp(x) k, 1e-15 N per node on this
    // mesh) instead of spending the iteration budget on line-search noise.
    stalled = res_try > 0.9 * res_before ? stalled + 1 : 0;
    if (stalled >= 2) break;
  }
  state.v.setZero();
  return res / scale;
}

}  // namespace sutura::tissue
