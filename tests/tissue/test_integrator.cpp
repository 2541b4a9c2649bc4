#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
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

}  // namespace
}  // namespace sutura::tissue
