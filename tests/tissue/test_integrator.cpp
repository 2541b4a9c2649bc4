#include <sutura/tissue/detail/system_matrix.hpp>
#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/vessel.hpp>

#include <Eigen/SparseCholesky>
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>

namespace sutura::tissue {
namespace {

struct ClampedVessel {
  VesselDef def;
  TriangleMesh mesh = makeVessel(def);
  MassSpringModel model;

  explicit ClampedVessel(const MaterialDef& material) {
    std::vector<std::uint8_t> pinned(mesh.vertexCount(), 0);
    for (int i = 0; i < mesh.vertexCount(); ++i) {
      const double z = mesh.vertices(2, i);
      pinned[i] = (z < 1e-9 || z > def.length - 1e-9) ? 1 : 0;
    }
    model = buildSurfaceModel(mesh, material, pinned, Vec3::Zero());
  }
  int midVertex() const { return (def.rings / 2) * def.around; }
};

MaterialDef undamped() {
  MaterialDef m;
  m.damping_ratio = 0.0;
  return m;
}

// Runs symplectic Euler from a small random perturbation; true if it stays stable.
bool explicitRunIsStable(const ClampedVessel& v, double dt, int steps) {
  IntegratorDef def;
  def.kind = IntegratorKind::kSymplecticEuler;
  def.max_speed = 1.0;  // the perturbation moves nodes at ~mm/s; 1 m/s means runaway
  Integrator integrator(v.model, def);
  MassSpringState state = makeState(v.model);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> d(-1e-7, 1e-7);
  for (int i = 0; i < v.model.nodeCount(); ++i) {
    if (!v.model.pinned[i]) state.x.col(i) += Vec3(d(rng), d(rng), d(rng));
  }
  for (int s = 0; s < steps; ++s) {
    const StepReport r = integrator.step(v.model, state, dt);
    if (!r.stable) {
      // Detection rolls back: the state the caller keeps is finite.
      EXPECT_TRUE(state.x.allFinite());
      EXPECT_FALSE(r.failure.empty());
      return false;
    }
  }
  return true;
}

TEST(Integrator, ExplicitStabilityLimitMatchesPowerIteration) {
  const ClampedVessel v(undamped());
  const double lambda = maxEigenvalueMinvK(v.model, v.model.rest_positions, 2000);
  const double predicted = 2.0 / std::sqrt(lambda);
  // Bisection on the step between a stable and an unstable run.
  double lo = 0.5 * predicted, hi = 2.0 * predicted;
  ASSERT_TRUE(explicitRunIsStable(v, lo, 3000));
  ASSERT_FALSE(explicitRunIsStable(v, hi, 3000));
  for (int k = 0; k < 8; ++k) {
    const double mid = std::sqrt(lo * hi);
    (explicitRunIsStable(v, mid, 3000) ? lo : hi) = mid;
  }
  const double found = std::sqrt(lo * hi);
  std::printf("explicit limit: predicted %.4e s (lambda_max %.4e), found %.4e s, ratio %.4f\n", predicted, lambda,
              found, found / predicted);
  EXPECT_NEAR(found / predicted, 1.0, 0.05);
}

TEST(Integrator, ImplicitEulerAtTenTimesTheExplicitLimitSettlesToTheStaticSolution) {
  MaterialDef material;
  material.damping_ratio = 1.0;  // critically damped lowest mode: settles in tens of ms
  const ClampedVessel v(material);
  const double lambda = maxEigenvalueMinvK(v.model, v.model.rest_positions, 2000);
  const double dt = 10.0 * 2.0 / std::sqrt(lambda);
  const int load_vertex = v.midVertex();
  const Points3 normals = vertexNormals(v.mesh.vertices, v.mesh.triangles);

  MassSpringState reference = makeState(v.model);
  reference.f_ext.col(load_vertex) = -0.02 * normals.col(load_vertex);  // 20 mN along the inward normal
  ASSERT_LT(solveStatic(v.model, reference, 1e-11), 1e-9);
  const double static_norm = (reference.x - v.model.rest_positions).norm();

  IntegratorDef def;
  def.kind = IntegratorKind::kImplicitEuler;
  Integrator integrator(v.model, def);
  MassSpringState state = makeState(v.model);
  state.f_ext = reference.f_ext;
  auto totalEnergy = [&](const MassSpringState& s) {
    // Kinetic + elastic + potential of the constant load.
    double load_potential = 0.0;
    for (int i = 0; i < v.model.nodeCount(); ++i) load_potential -= s.f_ext.col(i).dot(s.x.col(i) - v.model.rest_positions.col(i));
    return kineticEnergy(v.model, s.v) + elasticEnergy(v.model, s.x) + load_potential;
  };
  double energy = totalEnergy(state);
  double error = 1.0;
  int steps = 0;
  for (; steps < 4000 && error > 1e-6; ++steps) {
    const StepReport r = integrator.step(v.model, state, dt);
    ASSERT_TRUE(r.stable) << r.failure;
    ASSERT_TRUE(r.converged) << "step " << steps << ": " << r.failure;
    const double e = totalEnergy(state);
    // Backward Euler dissipates: energy never rises beyond the Newton tolerance's slack.
    ASSERT_LE(e, energy + 1e-12 * std::abs(energy)) << "step " << steps;
    energy = e;
    error = (state.x - reference.x).norm() / static_norm;
  }
  std::printf("implicit Euler at dt = %.3e s settled to %.2e in %d steps (%.1f ms)\n", dt, error, steps, steps * dt * 1e3);
  EXPECT_LE(error, 1e-6);
}

// The vessel with every vertex farther than `half_width` (m, along the axis)
// from the mid ring pinned: a strip, as a localization region leaves it.
MassSpringModel strip(const ClampedVessel& v, double half_width) {
  MassSpringModel m = v.model;
  const double z_mid = v.mesh.vertices(2, v.midVertex());
  for (int i = 0; i < v.mesh.vertexCount(); ++i) {
    if (std::abs(v.mesh.vertices(2, i) - z_mid) > half_width) m.pinned[i] = 1;
  }
  return m;
}

Eigen::VectorXd randomVector(Eigen::Index size, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> d;
  Eigen::VectorXd b(size);
  for (Eigen::Index i = 0; i < size; ++i) b[i] = d(rng);
  return b;
}

// The block LDL^T against Eigen's scalar SimplicialLDLT on the same matrices:
// the implicit matrix of the whole vessel, bent (so K has geometric terms),
// then the same factor object re-analysed for a strip and back (storage reuse
// must not leak the last pattern). Both solves agree to round-off, and the
// block solution's residual is at the level of a direct solve.
TEST(BlockLdlt, SolvesLikeEigensSimplicialLdltAcrossPatterns) {
  const ClampedVessel v((MaterialDef()));
  Points3 bent = v.model.rest_positions;
  for (int i = 0; i < bent.cols(); ++i) {
    if (!v.model.pinned[i]) bent(1, i) += 2e-3 * std::sin(3.14159 * bent(2, i) / v.def.length);
  }
  const MassSpringModel narrow = strip(v, 4e-3);
  detail::BlockLdlt block;
  detail::SystemMatrix system(v.model);
  const MassSpringModel* models[] = {&v.model, &narrow, &v.model};
  for (int pass = 0; pass < 3; ++pass) {
    const MassSpringModel& m = *models[pass];
    system.reset(m);
    system.assemble(m, bent, 1.0, 1e-3, 1e-6);
    block.analyze(system);
    ASSERT_TRUE(block.factorize(system));
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> eigen(system.matrix());
    ASSERT_EQ(eigen.info(), Eigen::Success);
    const Eigen::VectorXd b = randomVector(system.matrix().rows(), 7 + pass);
    Eigen::VectorXd x;
    block.solve(b, x);
    const Eigen::VectorXd x_eigen = eigen.solve(b);
    const double residual = (system.matrix() * x - b).norm() / b.norm();
    const double difference = (x - x_eigen).norm() / x_eigen.norm();
    std::printf("pass %d: %d nodes, %lld L blocks, residual %.2e, |x - x_eigen| / |x_eigen| %.2e\n", pass, block.nodes(),
                static_cast<long long>(block.factorBlocks()), residual, difference);
    EXPECT_LT(residual, 1e-12);
    EXPECT_LT(difference, 1e-11);
  }
}

// A matrix that is not positive definite is refused, not silently inverted.
TEST(BlockLdlt, RefusesAnIndefiniteMatrix) {
  const ClampedVessel v((MaterialDef()));
  detail::SystemMatrix system(v.model);
  system.assemble(v.model, v.model.rest_positions, 1.0, 1e-3, 1e-6);
  system.addToDiagonal(-2.0 * system.maxDiagonal());
  detail::BlockLdlt block;
  block.analyze(system);
  EXPECT_FALSE(block.factorize(system));
  EXPECT_FALSE(block.factorized());
}

// The factorisation in slices (as Integrator::prepare spreads it over frames)
// is the one-shot factorisation: the same solve, bit for bit, whatever the
// slice size, including the solve's pivot reciprocals.
TEST(BlockLdlt, SlicedFactorisationSolvesBitForBitLikeTheOneShot) {
  const ClampedVessel v((MaterialDef()));
  detail::SystemMatrix system(v.model);
  system.assemble(v.model, v.model.rest_positions, 1.0, 1e-3, 1e-6);
  detail::BlockLdlt whole;
  whole.analyze(system);
  ASSERT_TRUE(whole.factorize(system));
  const Eigen::VectorXd b = randomVector(system.matrix().rows(), 3);
  Eigen::VectorXd x_whole;
  whole.solve(b, x_whole);
  for (const std::int64_t slice : {std::int64_t{1}, whole.factorUpdates() / 7, whole.factorUpdates() / 2}) {
    detail::BlockLdlt sliced;
    sliced.analyzeOrdering(system);
    sliced.analyzeSymbolic(system);
    sliced.beginFactorize();
    int slices = 0;
    detail::BlockLdlt::Progress p = detail::BlockLdlt::Progress::kMore;
    while (p == detail::BlockLdlt::Progress::kMore) {
      EXPECT_FALSE(sliced.factorized());
      p = sliced.continueFactorize(system, slice);
      ++slices;
    }
    ASSERT_EQ(p, detail::BlockLdlt::Progress::kDone);
    ASSERT_TRUE(sliced.factorized());
    EXPECT_GE(slices, 2);
    Eigen::VectorXd x_sliced;
    sliced.solve(b, x_sliced);
    EXPECT_EQ((x_sliced - x_whole).cwiseAbs().maxCoeff(), 0.0) << "slice of " << slice << " updates";
  }
}

// A stiff contact-like coupling (a spring of stiffness k between two free
// neighbours, k h^2 up to 1e6 times the vessel's largest diagonal entry): the
// solve (pivot reciprocals in place of divisions) stays backward stable, its
// normwise backward error |A x - b|_inf / (|A|_1 |x|_inf) at the level of
// machine epsilon, and it agrees with Eigen's scalar SimplicialLDLT as far as
// the conditioning allows (the relative residual itself grows with k: 3e-8 at
// 1e6 for both solvers, before and after the reciprocals).
TEST(BlockLdlt, SolvesAStiffCouplingBackwardStably) {
  const ClampedVessel v((MaterialDef()));
  int e = 0;
  while (v.model.pinned[v.model.springs.i[e]] || v.model.pinned[v.model.springs.j[e]]) ++e;
  const int a = v.model.springs.i[e], c = v.model.springs.j[e];
  detail::SystemMatrix system(v.model);
  detail::BlockLdlt block;
  block.analyze(system);
  for (const double scale : {0.0, 1.0, 1e3, 1e6}) {
    system.assemble(v.model, v.model.rest_positions, 1.0, 1e-3, 1e-6);
    const Mat3 k = scale * system.maxDiagonal() * Mat3::Identity();
    system.addBlock(a, a, k);
    system.addBlock(c, c, k);
    system.addBlock(a, c, -k);
    system.addBlock(c, a, -k);
    ASSERT_TRUE(block.factorize(system));
    const Eigen::SparseMatrix<double>& A = system.matrix();
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> eigen(A);
    ASSERT_EQ(eigen.info(), Eigen::Success);
    const Eigen::VectorXd b = randomVector(A.rows(), 5);
    Eigen::VectorXd x;
    block.solve(b, x);
    const Eigen::VectorXd x_eigen = eigen.solve(b);
    double a_norm = 0.0;  // |A|_1, the largest column sum
    for (Eigen::Index j = 0; j < A.cols(); ++j) a_norm = std::max(a_norm, A.col(j).cwiseAbs().sum());
    const double backward = (A * x - b).cwiseAbs().maxCoeff() / (a_norm * x.cwiseAbs().maxCoeff());
    const double difference = (x - x_eigen).norm() / x_eigen.norm();
    std::printf("k h^2 = %.0e max diagonal: backward error %.2e, |x - x_eigen| / |x_eigen| %.2e\n", scale, backward,
                difference);
    EXPECT_LT(backward, 1e-15);
    EXPECT_LT(difference, 1e-11 * std::max(1.0, scale));
  }
}

// Runs `steps` 1 ms steps of a 20 mN point load and returns the final state.
MassSpringState loadedRun(const ClampedVessel& v, const MassSpringModel& model, Integrator& integrator, int steps) {
  MassSpringState state = makeState(model);
  const Points3 normals = vertexNormals(v.mesh.vertices, v.mesh.triangles);
  state.f_ext.col(v.midVertex()) = -0.02 * normals.col(v.midVertex());
  for (int k = 0; k < steps; ++k) {
    const StepReport r = integrator.step(model, state, 1e-3);
    EXPECT_TRUE(r.stable && r.converged) << r.failure;
  }
  return state;
}

// reset() re-targets an integrator as if it were new: after stepping another
// (larger) model, its reused storage gives the fresh integrator's result bit
// for bit, for either implicit kind.
TEST(Integrator, ResetGivesTheFreshIntegratorsResultBitForBit) {
  const ClampedVessel v((MaterialDef()));
  const MassSpringModel narrow = strip(v, 6e-3);
  for (IntegratorKind kind : {IntegratorKind::kFastImplicit, IntegratorKind::kImplicitEuler}) {
    IntegratorDef def;
    def.kind = kind;
    Integrator fresh(narrow, def);
    const MassSpringState expected = loadedRun(v, narrow, fresh, 8);
    EXPECT_GT((expected.x - narrow.rest_positions).norm(), 1e-6);  // it did move

    Integrator reused(v.model, def);
    loadedRun(v, v.model, reused, 2);  // factors of the whole vessel in its storage
    reused.reset(narrow);
    EXPECT_EQ(loadedRun(v, narrow, reused, 8).x, expected.x) << toString(kind);
  }
}

// Fast implicit with one chord iteration reports the residual it started from
// (the one after the chord step is not evaluated): from rest under a load f,
// r(0) = -h f, so the reported residual is |f| (pinned rows excluded).
TEST(Integrator, FastImplicitReportsTheResidualBeforeItsLastChordIteration) {
  const ClampedVessel v((MaterialDef()));
  IntegratorDef def;
  def.kind = IntegratorKind::kFastImplicit;
  Integrator integrator(v.model, def);
  MassSpringState state = makeState(v.model);
  const Points3 normals = vertexNormals(v.mesh.vertices, v.mesh.triangles);
  state.f_ext.col(v.midVertex()) = -0.05 * normals.col(v.midVertex());
  const StepReport r = integrator.step(v.model, state, 1e-3);
  EXPECT_EQ(r.iterations, 1);
  EXPECT_NEAR(r.residual, 0.05, 1e-12);
  EXPECT_GT((state.x - v.model.rest_positions).norm(), 0.0);
}

// A wall released from a 1 mm dent recoils through strongly nonlinear steps on
// which a fresh tangent converges only linearly (Gauss-Newton bending,
// compressed springs without their geometric term): modified Newton then keeps
// its factor while finishing costs less than a new one. Measured at the cut
// scene's tolerance (1e-6): 3 factorisations and 55 iterations over five steps,
// where refactoring whenever the rate fell under fourfold made 9 and 44 (at
// ~19 iterations a factorisation on this vessel, about twice the work). The
// state is the one a tolerance at the round-off floor gives, to the tolerance.
TEST(Integrator, SlowFreshTangentIsKeptWhileFinishingCostsLessThanANewOne) {
  const ClampedVessel v((MaterialDef()));
  MassSpringState start = makeState(v.model);
  const double press = 1e-3, half_width = 3e-3;
  for (int i = 0; i < v.model.nodeCount(); ++i) {
    const Vec3 p = v.model.rest_positions.col(i);
    const double dz = std::abs(p.z() - 0.5 * v.def.length);
    if (v.model.pinned[i] || p.y() <= 0.0 || dz >= half_width) continue;
    start.x(1, i) -= press * 0.5 * (1.0 + std::cos(M_PI * dz / half_width)) * p.y() / v.def.radius;
  }
  auto run = [&](double tolerance, int& factorisations, int& iterations) {
    IntegratorDef def;
    def.newton_tolerance = tolerance;
    Integrator integrator(v.model, def);
    MassSpringState state = start;
    factorisations = iterations = 0;
    for (int k = 0; k < 5; ++k) {
      const StepReport r = integrator.step(v.model, state, 1e-3);
      EXPECT_TRUE(r.stable && r.converged) << "step " << k << ": " << r.failure;
      factorisations += r.factorisations;
      iterations += r.iterations;
    }
    return state;
  };
  int factorisations = 0, iterations = 0, tight_factorisations = 0, tight_iterations = 0;
  const MassSpringState state = run(1e-6, factorisations, iterations);
  const MassSpringState reference = run(1e-12, tight_factorisations, tight_iterations);
  const double difference = (state.x - reference.x).cwiseAbs().maxCoeff();
  std::printf("recoil from a %.1f mm dent, 5 steps at tolerance 1e-6: %d factorisations, %d iterations; at 1e-12: %d, "
              "%d; largest position difference %.3g m\n",
              press * 1e3, factorisations, iterations, tight_factorisations, tight_iterations, difference);
  EXPECT_GT((state.x - start.x).cwiseAbs().maxCoeff(), 0.1 * press);  // it did recoil
  EXPECT_LE(factorisations, 4);
  EXPECT_LE(iterations, 5 * 25);
  EXPECT_GT(tight_iterations, iterations);  // the reference did iterate further
  EXPECT_LT(difference, 1e-6 * press);
}

// LF 50 mN on the whole vessel: the dent is deep enough that fast implicit's
// chord iterations on the rest matrix diverge (Table 1 needs implicit Euler
// there; printed as inf). Linearly implicit settles to the static solution within 1% in
// 60 steps at one Newton iteration a step, never reports a step unconverged,
// and refactors only while the tangent changes.
TEST(Integrator, LinearlyImplicitSettlesWhereTheRestMatrixDoesNot) {
  const ClampedVessel v((MaterialDef()));
  const Points3 normals = vertexNormals(v.mesh.vertices, v.mesh.triangles);
  MassSpringState reference = makeState(v.model);
  reference.f_ext.col(v.midVertex()) = -0.05 * normals.col(v.midVertex());
  ASSERT_LT(solveStatic(v.model, reference, 1e-11), 1e-9);
  const Vec3 n = -normals.col(v.midVertex());
  const double target = (reference.x.col(v.midVertex()) - v.model.rest_positions.col(v.midVertex())).dot(n);
  auto run = [&](IntegratorKind kind, int* factorisations, int* max_iterations) {
    IntegratorDef def;
    def.kind = kind;
    Integrator integrator(v.model, def);
    MassSpringState state = makeState(v.model);
    state.f_ext = reference.f_ext;
    for (int k = 0; k < 60; ++k) {
      const StepReport r = integrator.step(v.model, state, 1e-3);
      if (kind == IntegratorKind::kFastImplicit && !r.stable) return std::numeric_limits<double>::infinity();
      EXPECT_TRUE(r.stable) << r.failure;
      if (kind == IntegratorKind::kLinearlyImplicit) {
        EXPECT_TRUE(r.converged) << "step " << k;
      }
      if (factorisations) *factorisations += r.factorisations;
      if (max_iterations) *max_iterations = std::max(*max_iterations, r.iterations);
    }
    return (state.x.col(v.midVertex()) - v.model.rest_positions.col(v.midVertex())).dot(n) / target - 1.0;
  };
  int factorisations = 0, iterations = 0;
  const double fast = run(IntegratorKind::kFastImplicit, nullptr, nullptr);
  const double linear = run(IntegratorKind::kLinearlyImplicit, &factorisations, &iterations);
  std::printf("LF 50 mN, 60 steps: fast implicit %+.2f%%, linearly implicit %+.3f%% (%d factorisations, at most %d iteration a step)\n",
              100 * fast, 100 * linear, factorisations, iterations);
  EXPECT_LT(std::abs(linear), 0.01);
  EXPECT_EQ(iterations, 1);
  EXPECT_LT(factorisations, 30);
}

// linearize_free_motion: a step with no contact and no external load is
// linearly implicit's (one iteration, the same state to the bit), while a loaded
// step or one with a contact spring is implicit Euler's, iterated to the
// tolerance; the option belongs to implicit Euler only.
TEST(Integrator, LinearizedFreeMotionIsOneIterationOnlyWhileNothingActsFromOutside) {
  const ClampedVessel v((MaterialDef()));
  IntegratorDef iterated;  // implicit Euler
  iterated.newton_tolerance = 1e-6;
  IntegratorDef flagged = iterated;
  flagged.linearize_free_motion = true;
  IntegratorDef linear;
  linear.kind = IntegratorKind::kLinearlyImplicit;

  // A free recoil: the wall released from a 0.2 mm dent, nothing acting on it.
  MassSpringState dented = makeState(v.model);
  const Points3 normals = vertexNormals(v.mesh.vertices, v.mesh.triangles);
  dented.x.col(v.midVertex()) -= 2e-4 * normals.col(v.midVertex());
  auto free_run = [&](const IntegratorDef& def, int* max_iterations) {
    Integrator integrator(v.model, def);
    MassSpringState state = dented;
    for (int k = 0; k < 5; ++k) {
      const StepReport r = integrator.step(v.model, state, 1e-3);
      EXPECT_TRUE(r.stable && r.converged) << r.failure;
      *max_iterations = std::max(*max_iterations, r.iterations);
    }
    return state;
  };
  int it_flagged = 0, it_linear = 0, it_iterated = 0;
  const MassSpringState a = free_run(flagged, &it_flagged);
  const MassSpringState b = free_run(linear, &it_linear);
  const MassSpringState c = free_run(iterated, &it_iterated);
  EXPECT_EQ(it_flagged, 1);
  EXPECT_EQ(a.x, b.x);
  EXPECT_EQ(a.v, b.v);
  EXPECT_GT(it_iterated, 1);  // the plain step iterates, so the test above can fail
  EXPECT_GT((a.x - c.x).norm(), 0.0);

  // Under a load, or with a contact spring, the flag changes nothing.
  Integrator loaded_flagged(v.model, flagged), loaded_plain(v.model, iterated);
  EXPECT_EQ(loadedRun(v, v.model, loaded_flagged, 4).x, loadedRun(v, v.model, loaded_plain, 4).x);
  ContactSpring spring;
  spring.nodes = {v.midVertex(), -1, -1, -1};
  spring.weights = {1.0, 0.0, 0.0, 0.0};
  spring.normal_W = -normals.col(v.midVertex());  // pushes the wall inward
  spring.offset = 2e-4 - spring.normal_W.dot(v.model.rest_positions.col(v.midVertex()));
  spring.stiffness = 300.0;
  const std::vector<ContactSpring> springs{spring};
  Integrator contact_flagged(v.model, flagged), contact_plain(v.model, iterated);
  MassSpringState s0 = makeState(v.model), s1 = makeState(v.model);
  for (int k = 0; k < 4; ++k) {
    const StepReport r0 = contact_flagged.step(v.model, s0, 1e-3, springs);
    const StepReport r1 = contact_plain.step(v.model, s1, 1e-3, springs);
    EXPECT_EQ(r0.iterations, r1.iterations);
    EXPECT_GT(r0.iterations, 1) << "step " << k;
  }
  EXPECT_EQ(s0.x, s1.x);

  IntegratorDef wrong;
  wrong.kind = IntegratorKind::kFastImplicit;
  wrong.linearize_free_motion = true;
  try {
    validate(wrong, "integrator");
    ADD_FAILURE() << "fast_implicit with linearize_free_motion was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("integrator.linearize_free_motion"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace sutura::tissue
