#include <sutura/suture/mass_spring.hpp>

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include <algorithm>
#include <cmath>
#include <random>

namespace sutura::suture {
namespace {

// Spring Jacobian block: d f_i / d x_j for the spring i-j (tension-only geometric part,
// so the implicit matrix stays positive definite).
Mat3 springBlock(double k, double rest, const Vec3& d) {
  const double len = d.norm();
  const Vec3 u = d / len;
  const Mat3 uu = u * u.transpose();
  return k * (uu + std::max(0.0, 1.0 - rest / len) * (Mat3::Identity() - uu));
}

void forces(const MassSpringThread& model, const Points3& x, Points3& f) {
  const int n = static_cast<int>(model.mass.size());
  f.resize(3, n);
  for (int i = 0; i < n; ++i) f.col(i) = model.mass[i] * model.gravity;
  for (int e = 0; e + 1 < n; ++e) {
    const Vec3 d = x.col(e + 1) - x.col(e);
    const double len = d.norm();
    const double k = model.axial_stiffness / model.rest_length[e];
    const Vec3 fe = k * (len - model.rest_length[e]) * (d / len);
    f.col(e) += fe;
    f.col(e + 1) -= fe;
  }
}

double maxStrain(const MassSpringThread& model, const Points3& x) {
  double s = 0.0;
  for (size_t e = 0; e < model.rest_length.size(); ++e)
    s = std::max(s, std::abs((x.col(e + 1) - x.col(e)).norm() / model.rest_length[e] - 1.0));
  return s;
}

}  // namespace

MassSpringThread makeMassSpring(const MassSpringDef& def) {
  if (def.segment_count <= 0)
    throw InputError("MassSpringDef::segment_count", "must be positive, got " + std::to_string(def.segment_count));
  if (!(def.total_length > 0.0)) throw InputError("MassSpringDef::total_length", "must be positive");
  if (!(def.linear_density > 0.0)) throw InputError("MassSpringDef::linear_density", "must be positive");
  if (!(def.axial_stiffness > 0.0)) throw InputError("MassSpringDef::axial_stiffness", "must be positive");
  if (def.non_uniform && !(def.min_ratio > 0.0 && def.max_ratio > def.min_ratio))
    throw InputError("MassSpringDef::min_ratio", "need 0 < min_ratio < max_ratio");
  MassSpringThread m;
  m.axial_stiffness = def.axial_stiffness;
  m.gravity = def.gravity;
  const int n = def.segment_count;
  m.rest_length.assign(n, def.total_length / n);
  if (def.non_uniform) {
    std::mt19937 rng(def.seed);
    std::uniform_real_distribution<double> u(def.min_ratio, def.max_ratio);
    double sum = 0.0;
    for (double& L : m.rest_length) sum += (L = u(rng));
    for (double& L : m.rest_length) L *= def.total_length / sum;
  }
  m.mass.assign(n + 1, 0.0);
  for (int e = 0; e < n; ++e) {
    const double me = def.linear_density * m.rest_length[e];
    m.mass[e] += 0.5 * me;
    m.mass[e + 1] += 0.5 * me;
  }
  return m;
}

MassSpringState restState(const MassSpringThread& model, const Vec3& p0_W, const Vec3& direction_W) {
  MassSpringState s;
  const int n = static_cast<int>(model.mass.size());
  s.x_W.resize(3, n);
  s.v_W.setZero(3, n);
  const Vec3 d = direction_W.normalized();
  s.x_W.col(0) = p0_W;
  for (int i = 1; i < n; ++i) s.x_W.col(i) = s.x_W.col(i - 1) + model.rest_length[i - 1] * d;
  return s;
}

double chainLength(const MassSpringState& state) {
  double L = 0.0;
  for (int i = 1; i < state.x_W.cols(); ++i) L += (state.x_W.col(i) - state.x_W.col(i - 1)).norm();
  return L;
}

double maxEigenMinvK(const MassSpringThread& model, const MassSpringState& state, int max_iterations,
                     double tolerance) {
  // Power iteration on the symmetric M^-1/2 K M^-1/2, which has the eigenvalues of M^-1 K.
  const int n = static_cast<int>(model.mass.size());
  std::vector<Mat3> blocks(n - 1);
  for (int e = 0; e + 1 < n; ++e)
    blocks[e] = springBlock(model.axial_stiffness / model.rest_length[e], model.rest_length[e],
                            state.x_W.col(e + 1) - state.x_W.col(e));
  Points3 u(3, n), w(3, n);
  std::mt19937 rng(7);
  std::normal_distribution<double> g;
  for (int i = 0; i < n; ++i) u.col(i) = Vec3(g(rng), g(rng), g(rng));
  u.col(0).setZero();  // pinned
  u /= u.norm();
  double lambda = 0.0;
  for (int it = 0; it < max_iterations; ++it) {
    w.setZero();
    for (int e = 0; e + 1 < n; ++e) {
      const Vec3 ua = u.col(e) / std::sqrt(model.mass[e]);
      const Vec3 ub = u.col(e + 1) / std::sqrt(model.mass[e + 1]);
      const Vec3 fe = blocks[e] * (ua - ub);
      w.col(e) += fe / std::sqrt(model.mass[e]);
      w.col(e + 1) -= fe / std::sqrt(model.mass[e + 1]);
    }
    w.col(0).setZero();
    const double next = u.cwiseProduct(w).sum();  // Rayleigh quotient, |u| = 1
    u = w / w.norm();
    if (it > 10 && std::abs(next - lambda) <= tolerance * std::abs(next)) return next;
    lambda = next;
  }
  return lambda;
}

MassSpringReport simulate(const MassSpringThread& model, MassSpringState& state, MassSpringIntegrator integrator,
                          double dt, int steps, const Vec3& end_force_W, double strain_limit) {
  MassSpringReport rep;
  const int n = static_cast<int>(model.mass.size());
  Points3 f;
  MassSpringState good = state;
  Eigen::SparseMatrix<double> A;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver;
  std::vector<Eigen::Triplet<double>> trip;
  Eigen::VectorXd rhs, vnew;
  for (int s = 0; s < steps; ++s) {
    forces(model, state.x_W, f);
    f.col(n - 1) += end_force_W;
    if (integrator == MassSpringIntegrator::kExplicit) {
      // Symplectic Euler: the usual explicit mass-spring integrator (stable iff w dt < 2).
      for (int i = 1; i < n; ++i) state.v_W.col(i) += dt * f.col(i) / model.mass[i];
    } else {
      // Linearly implicit (backward) Euler: (M + dt^2 K) v+ = M v + dt f, node 0 pinned.
      const int dof = 3 * (n - 1);
      trip.clear();
      for (int i = 1; i < n; ++i)
        for (int a = 0; a < 3; ++a) trip.emplace_back(3 * (i - 1) + a, 3 * (i - 1) + a, model.mass[i]);
      for (int e = 0; e + 1 < n; ++e) {
        const Mat3 K = dt * dt *
                       springBlock(model.axial_stiffness / model.rest_length[e], model.rest_length[e],
                                   state.x_W.col(e + 1) - state.x_W.col(e));
        const int ia = e, ib = e + 1;  // node indices; dof index = 3 * (node - 1)
        for (int r = 0; r < 3; ++r)
          for (int c = 0; c < 3; ++c) {
            if (ia > 0) trip.emplace_back(3 * (ia - 1) + r, 3 * (ia - 1) + c, K(r, c));
            trip.emplace_back(3 * (ib - 1) + r, 3 * (ib - 1) + c, K(r, c));
            if (ia > 0) {
              trip.emplace_back(3 * (ia - 1) + r, 3 * (ib - 1) + c, -K(r, c));
              trip.emplace_back(3 * (ib - 1) + r, 3 * (ia - 1) + c, -K(r, c));
            }
          }
      }
      A.resize(dof, dof);
      A.setFromTriplets(trip.begin(), trip.end());
      rhs.resize(dof);
      for (int i = 1; i < n; ++i)
        rhs.segment<3>(3 * (i - 1)) = model.mass[i] * state.v_W.col(i) + dt * f.col(i);
      solver.compute(A);
      vnew = solver.solve(rhs);
      for (int i = 1; i < n; ++i) state.v_W.col(i) = vnew.segment<3>(3 * (i - 1));
    }
    state.v_W.col(0).setZero();
    state.x_W += dt * state.v_W;
    const double strain = maxStrain(model, state.x_W);
    if (!state.x_W.allFinite() || !state.v_W.allFinite() || !(strain <= strain_limit)) {
      state = good;
      rep.stable = false;
      rep.steps_taken = s;
      rep.detail = "step " + std::to_string(s) + ": " +
                   (std::isfinite(strain) ? "strain " + std::to_string(strain) + " above limit" : "non-finite state");
      return rep;
    }
    rep.max_strain = std::max(rep.max_strain, strain);
    good = state;
    rep.steps_taken = s + 1;
  }
  return rep;
}

double measureCriticalStep(const MassSpringThread& model, const MassSpringState& state, double dt_lo, double dt_hi,
                           int horizon, int bisections) {
  // A perturbation far below the segment length keeps the springs in their linear range,
  // so the test measures the linear stability limit that 2 / sqrt(lambda_max) predicts.
  const double amp = 1e-6 * *std::min_element(model.rest_length.begin(), model.rest_length.end());
  MassSpringState start = state;
  std::mt19937 rng(99);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 1; i < start.x_W.cols(); ++i) start.x_W.col(i) += amp * Vec3(u(rng), u(rng), u(rng));
  auto stable = [&](double dt) {
    MassSpringState s = start;
    // Growth by 10^4 of a 1e-6 perturbation is still a 1% strain: far from the limit.
    const MassSpringReport r =
        simulate(model, s, MassSpringIntegrator::kExplicit, dt, horizon, Vec3::Zero(), 1e4 * 1e-6 * 2.0);
    return r.stable;
  };
  for (int b = 0; b < bisections; ++b) {
    const double mid = 0.5 * (dt_lo + dt_hi);
    (stable(mid) ? dt_lo : dt_hi) = mid;
  }
  return dt_lo;
}

}  // namespace sutura::suture
