// Surface tension (tissue/surface_tension.hpp) against hand sums and statics.
#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/surface_tension.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <vector>

namespace sutura::tissue {
namespace {

// Three nodes on a line, springs 0-1 and 1-2 stretched by different amounts:
// the middle node's tension is the difference of the two spring forces.
TEST(SurfaceTension, ChainMiddleNodeIsTheSpringForceDifference) {
  MassSpringModel m;
  m.mass = {1e-3, 1e-3, 1e-3};
  m.drag = {0, 0, 0};
  m.pinned = {0, 0, 0};
  m.rest_positions = Points3::Zero(3, 3);
  m.rest_positions.col(1) = Vec3(1e-3, 0, 0);
  m.rest_positions.col(2) = Vec3(2e-3, 0, 0);
  m.springs.add(0, 1, 100.0, 1e-3, 0.0);
  m.springs.add(1, 2, 300.0, 1e-3, 0.0);
  Points3 x = m.rest_positions;
  x.col(1).x() = 1.1e-3;  // spring 0-1 stretched 0.1 mm, 1-2 compressed 0.1 mm
  const std::vector<int> set = {1};
  const SurfaceTension t = surfaceTension(m, x, Points3(), set);
  // Spring 0-1 pulls node 1 back (-x) by 100 * 1e-4; spring 1-2 pushes it back by 300 * 1e-4.
  EXPECT_NEAR(t.force_W.x(), -(100.0 + 300.0) * 1e-4, 1e-15);
  EXPECT_NEAR(t.force_W.y(), 0.0, 1e-18);
  EXPECT_EQ(t.leaving_springs, 2);
  // The whole chain is one set: nothing leaves it, the resultant vanishes.
  const std::vector<int> all = {0, 1, 2};
  EXPECT_EQ(surfaceTension(m, x, Points3(), all).leaving_springs, 0);
  EXPECT_NEAR(surfaceTension(m, x, Points3(), all).magnitude, 0.0, 1e-18);
}

// At static equilibrium under a point load the tension of the loaded vertex
// (and of any set around it) balances the load: the quantity K is compared with.
TEST(SurfaceTension, BalancesThePointLoadAtStaticEquilibrium) {
  const TriangleMesh mesh = makeVessel();
  std::vector<std::uint8_t> pinned(mesh.vertexCount(), 0);
  for (int i = 0; i < mesh.vertexCount(); ++i)
    if (mesh.vertices(2, i) <= 1e-9 || mesh.vertices(2, i) >= 60e-3 - 1e-9) pinned[i] = 1;
  const MassSpringModel model = buildSurfaceModel(mesh, MaterialDef{}, pinned, Vec3::Zero());
  MassSpringState state = makeState(model);
  const int v = 570;
  const Vec3 load(0, -0.02, 0);
  state.f_ext.col(v) = load;
  ASSERT_LT(solveStatic(model, state, 1e-12), 1e-10);
  const std::vector<int> one = {v};
  const SurfaceTension t = surfaceTension(model, state.x, state.v, one);
  EXPECT_NEAR((t.force_W + load).norm() / load.norm(), 0.0, 1e-8);
  // A larger set around it (the vertex and its ring): the same resultant.
  std::vector<int> ring = {v};
  for (int e = 0; e < model.springs.size(); ++e) {
    if (model.springs.i[e] == v) ring.push_back(model.springs.j[e]);
    if (model.springs.j[e] == v) ring.push_back(model.springs.i[e]);
  }
  ASSERT_GE(ring.size(), 6u);
  const SurfaceTension tr = surfaceTension(model, state.x, state.v, ring);
  EXPECT_NEAR((tr.force_W + load).norm() / load.norm(), 0.0, 1e-8);
  EXPECT_GT(tr.leaving_springs, t.leaving_springs);
  // Unloaded at rest: no tension.
  const MassSpringState rest = makeState(model);
  EXPECT_EQ(surfaceTension(model, rest.x, rest.v, ring).magnitude, 0.0);
}

TEST(SurfaceTension, RejectsNodesOutOfRange) {
  const TriangleMesh mesh = makeVessel();
  const MassSpringModel model = buildSurfaceModel(mesh, MaterialDef{}, {}, Vec3::Zero());
  const std::vector<int> bad = {mesh.vertexCount()};
  try {
    surfaceTension(model, model.rest_positions, Points3(), bad);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "surfaceTension.contact_nodes");
  }
}

}  // namespace
}  // namespace sutura::tissue
