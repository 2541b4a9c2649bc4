#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace sutura::tissue {
namespace {

// Pin the end rings and cap apexes: a clamped vessel.
std::vector<std::uint8_t> clampEnds(const TriangleMesh& mesh, double length) {
  std::vector<std::uint8_t> pinned(mesh.vertexCount(), 0);
  for (int i = 0; i < mesh.vertexCount(); ++i) {
    const double z = mesh.vertices(2, i);
    pinned[i] = (z < 1e-9 || z > length - 1e-9) ? 1 : 0;
  }
  return pinned;
}

TEST(SurfaceModel, MassAndSpringCountsFollowTheMesh) {
  const VesselDef vessel;
  const TriangleMesh mesh = makeVessel(vessel);
  const MaterialDef material;
  MaterialMapping map;
  const MassSpringModel model = buildSurfaceModel(mesh, material, {}, Vec3::Zero(), &map);
  // Wall mass rho t A of the faceted tube plus its flat caps.
  double area = 0.0;
  for (const Triangle& t : mesh.triangles) {
    area += 0.5 * (mesh.vertices.col(t[1]) - mesh.vertices.col(t[0])).cross(mesh.vertices.col(t[2]) - mesh.vertices.col(t[0])).norm();
  }
  EXPECT_NEAR(model.totalMass(), material.density * material.thickness * area, 1e-15);
  // ~0.6 g for a 3 mm x 60 mm vessel with a 0.5 mm wall: ~0.5 mg per node.
  EXPECT_NEAR(model.totalMass(), 0.6e-3, 0.05e-3);
  EXPECT_EQ(model.springs.size(), 3420);  // E = V + F - 2
  EXPECT_EQ(model.bending.size(), 3420);  // closed: every edge is a hinge
  EXPECT_NEAR(map.bending_rigidity, 1e6 * std::pow(0.5e-3, 3) / (12 * (1 - 0.45 * 0.45)), 1e-18);
  // Unloaded rest state carries no force.
  MassSpringState state = makeState(model);
  Points3 f;
  computeForces(model, state.x, state.v, state.f_ext, f);
  EXPECT_LT(f.cwiseAbs().maxCoeff(), 1e-15);
}

// The clamped vessel under a small mid-span load against the thin-walled tube
// as a clamped-clamped beam. Euler-Bernoulli gives PL^3/(192 EI); at L/r = 20 shear
// adds PL/(4 kappa G A) (Timoshenko, kappa = 1/2 for a thin tube), about 30%
// more, so the reference is their sum. The edge-spring membrane realises an
// effective Poisson ratio near 1/3 (Van Gelder), which sets G = E / (2 (1 + 1/3)).
TEST(SurfaceModel, ClampedVesselMidSpanLoadAgreesWithThinWalledTubeBeam) {
  const VesselDef vessel;
  const TriangleMesh mesh = makeVessel(vessel);
  const MaterialDef material;
  const MassSpringModel model = buildSurfaceModel(mesh, material, clampEnds(mesh, vessel.length), Vec3::Zero());
  MassSpringState state = makeState(model);
  const double P = 1e-3;  // 1 mN: small against the wall's stiffness, linear regime
  const int mid_ring = vessel.rings / 2;
  for (int k = 0; k < vessel.around; ++k) state.f_ext(1, mid_ring * vessel.around + k) = -P / vessel.around;
  ASSERT_LT(solveStatic(model, state, 1e-11), 1e-9);
  double deflection = 0.0;
  for (int k = 0; k < vessel.around; ++k) {
    const int i = mid_ring * vessel.around + k;
    deflection += (state.x(1, i) - model.rest_positions(1, i)) / vessel.around;
  }
  const double E = material.youngs_modulus, t = material.thickness, r = vessel.radius, L = vessel.length;
  const double I = std::numbers::pi * r * r * r * t;
  const double A = 2 * std::numbers::pi * r * t;
  const double G = E / (2 * (1 + 1.0 / 3.0));
  const double bending = P * L * L * L / (192 * E * I);
  const double shear = P * L / (4 * 0.5 * G * A);
  const double expected = bending + shear;
  RecordProperty("deflection_m", std::to_string(-deflection));
  RecordProperty("euler_bernoulli_m", std::to_string(bending));
  RecordProperty("timoshenko_m", std::to_string(expected));
  std::printf("mid-span deflection %.4e m, Euler-Bernoulli %.4e m, Timoshenko %.4e m, ratio %.3f\n", -deflection,
              bending, expected, -deflection / expected);
  EXPECT_NEAR(-deflection / expected, 1.0, 0.15);
}

}  // namespace
}  // namespace sutura::tissue
