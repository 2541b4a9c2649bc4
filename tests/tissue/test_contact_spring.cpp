// A 4-node contact spring (tissue::ContactSpring) between two sets of nodes that
// no element of the model joins: a triangle's three nodes and a vertex V of
// another part, each node on a soft support. Gap g = n . (sum_j b_j x_j - x_V) +
// offset, weights (b0, b1, b2, -1). Its tangent couples V with the triangle, blocks
// the model's pattern does not hold: the integrator adds them for the step and
// keeps them (and the symbolic analysis) while the coupled pairs are unchanged.
#include <sutura/tissue/detail/system_matrix.hpp>
#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/mass_spring.hpp>

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <utility>
#include <vector>

namespace sutura::tissue {
namespace {

constexpr double kMass = 1e-6;       // kg per node
constexpr double kSupport = 50.0;    // N/m per node
constexpr double kContact = 200.0;   // N/m
constexpr double kDepth = 1e-5;      // m, penetration at rest
constexpr double kEps = std::numeric_limits<double>::epsilon();

// Nodes 0..2: a triangle (joined by edge springs when `edges`), node 3: the
// vertex V, away from it. Every free node on a support of kSupport.
MassSpringModel triangleAndVertex(bool edges, bool pin_vertex) {
  MassSpringModel model;
  model.mass.assign(4, kMass);
  model.drag.assign(4, 0.0);
  model.pinned = {0, 0, 0, static_cast<std::uint8_t>(pin_vertex ? 1 : 0)};
  model.rest_positions.resize(3, 4);
  model.rest_positions.col(0) = Vec3(1e-3, 2e-3, -1e-3);
  model.rest_positions.col(1) = Vec3(3e-3, 2.5e-3, -0.5e-3);
  model.rest_positions.col(2) = Vec3(1.5e-3, 4e-3, 0.5e-3);
  model.rest_positions.col(3) = Vec3(2e-3, 3e-3, 2e-3);
  if (edges) {
    for (auto [a, b] : {std::pair{0, 1}, std::pair{1, 2}, std::pair{2, 0}})
      model.springs.add(a, b, 30.0, (model.rest_positions.col(a) - model.rest_positions.col(b)).norm(), 0.0);
  }
  for (int i = 0; i < 4; ++i)
    if (!model.pinned[i]) model.supports.add(i, kSupport);
  return model;
}

// The pair's spring along an oblique unit normal n, penetrating by kDepth at rest.
ContactSpring pairSpring(const MassSpringModel& model, const std::array<double, 3>& b, int vertex = 3) {
  ContactSpring s;
  s.nodes = {0, 1, 2, vertex};
  s.weights = {b[0], b[1], b[2], -1.0};
  s.normal_W = Vec3(0.3, -0.5, 0.8).normalized();
  s.stiffness = kContact;
  s.offset = 0.0;
  s.offset = kDepth - s.gap(model.rest_positions);
  return s;
}

// Force on each node as the integrator applies it: -k g w_j n.
std::array<Vec3, 4> nodeForces(const ContactSpring& s, const Points3& x) {
  std::array<Vec3, 4> f;
  for (int j = 0; j < 4; ++j) f[j] = -(s.force(x) * s.weights[j]) * s.normal_W;
  return f;
}

struct StaticCase {
  const char* name;
  bool edges;        // edge springs on the triangle
  bool pin_vertex;   // V rigidly pinned
  std::array<double, 3> b;
};

// Static equilibrium along n, each node on kSupport: k_s u_j = -k g b_j,
// k_s u_V = k g (u_V = 0 if pinned), g = kDepth + sum_j b_j u_j - u_V, so
//   g = kDepth / (1 + (k / k_s) (sum_j b_j^2 + [V free])).
// With edge springs the weights are equal: the triangle translates rigidly
// along n, its edges keep their length, and the springs add nothing.
const StaticCase kStaticCases[] = {
    {"free_nodes_generic_point", false, false, {0.2, 0.3, 0.5}},
    {"edge_triangle_centroid", true, false, {1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0}},
    {"pinned_vertex_generic_point", false, true, {0.6, 0.1, 0.3}},
};

TEST(ContactSpring4, SettlesAtTheAnalyticStaticSolutionWithForcesEqualAndOpposite) {
  for (const StaticCase& c : kStaticCases) {
    SCOPED_TRACE(c.name);
    const MassSpringModel model = triangleAndVertex(c.edges, c.pin_vertex);
    const ContactSpring spring = pairSpring(model, c.b);
    IntegratorDef def;
    def.newton_tolerance = 1e-12;
    Integrator integrator(model, def);
    MassSpringState state = makeState(model);
    for (int k = 0; k < 40; ++k) {
      const StepReport r = integrator.step(model, state, 1e-3, {&spring, 1});
      ASSERT_TRUE(r.stable && r.converged) << "step " << k << ": " << r.failure;
    }
    const double bb = c.b[0] * c.b[0] + c.b[1] * c.b[1] + c.b[2] * c.b[2];
    const double ratio = kContact / kSupport;
    const double g = kDepth / (1.0 + ratio * (bb + (c.pin_vertex ? 0.0 : 1.0)));
    const Vec3& n = spring.normal_W;
    const double scale = ratio * g;  // m, the vertex's displacement
    EXPECT_NEAR(spring.gap(state.x), g, 1e-9 * g);
    for (int j = 0; j < 3; ++j) {
      const Vec3 expected = model.rest_positions.col(j) - ratio * g * c.b[j] * n;
      EXPECT_LT((state.x.col(j) - expected).norm(), 1e-9 * scale) << "node " << j;
    }
    const Vec3 expected_v = model.rest_positions.col(3) + (c.pin_vertex ? 0.0 : ratio * g) * n;
    EXPECT_LT((state.x.col(3) - expected_v).norm(), 1e-9 * scale);
    EXPECT_LT(state.v.norm(), 1e-9);
    // Newton's third law to round-off: the weights sum to zero, so the forces do.
    const std::array<Vec3, 4> f = nodeForces(spring, state.x);
    const Vec3 net = f[0] + f[1] + f[2] + f[3];
    EXPECT_NEAR(f[3].norm(), kContact * g, 1e-9 * kContact * g);
    EXPECT_LT(net.norm(), 8 * kEps * f[3].norm());
  }
}

// A saturating spring (max_force, the shaft friction's form): its force k g /
// sqrt(1 + (k g / F)^2) is k g while small, never past F, its tangent that law's
// slope; stepped to rest on the supports it settles where the bounded force balances
// them: g solves g = kDepth - phi(g) (sum_j b_j^2 + 1) / k_s.
TEST(ContactSpring4, ASaturatingSpringSettlesWhereItsBoundedForceBalancesTheSupports) {
  const MassSpringModel model = triangleAndVertex(false, false);
  const std::array<double, 3> b{0.2, 0.3, 0.5};
  ContactSpring spring = pairSpring(model, b);
  const double F = 0.2 * kContact * kDepth;  // a fifth of the linear force at rest
  spring.max_force = F;
  auto phi = [&](double g) { return kContact * g / std::sqrt(1.0 + std::pow(kContact * g / F, 2)); };
  // The law and its slope against the closed form and a central difference.
  Points3 x = model.rest_positions;
  for (double g : {-3 * kDepth, -0.01 * kDepth, 0.0, 0.01 * kDepth, kDepth, 50 * kDepth}) {
    x.col(3) = model.rest_positions.col(3) - (g - kDepth) * spring.normal_W;  // the vertex sets the gap
    ASSERT_NEAR(spring.gap(x), g, 1e-12 * kDepth);
    EXPECT_NEAR(spring.force(x), phi(g), 1e-12 * F);
    EXPECT_LE(std::abs(spring.force(x)), F);
    const double h = 1e-4 * kDepth;
    const double slope = (phi(g + h) - phi(g - h)) / (2 * h);
    EXPECT_NEAR(spring.tangentStiffness(x), slope, 1e-6 * kContact) << g;
  }
  EXPECT_NEAR(spring.force(x) / F, 1.0, 1e-3);  // 50 depths: saturated
  // Statics by bisection on the scalar balance, then the integrator's rest state.
  const double bb = b[0] * b[0] + b[1] * b[1] + b[2] * b[2];
  double lo = 0.0, hi = kDepth;
  for (int it = 0; it < 200; ++it) {
    const double mid = 0.5 * (lo + hi);
    (mid - (kDepth - phi(mid) * (bb + 1.0) / kSupport) > 0.0 ? hi : lo) = mid;
  }
  const double g_star = 0.5 * (lo + hi);
  IntegratorDef def;
  def.newton_tolerance = 1e-12;
  Integrator integrator(model, def);
  MassSpringState state = makeState(model);
  for (int k = 0; k < 60; ++k) {
    const StepReport r = integrator.step(model, state, 1e-3, {&spring, 1});
    ASSERT_TRUE(r.stable && r.converged) << "step " << k << ": " << r.failure;
  }
  EXPECT_NEAR(spring.gap(state.x), g_star, 1e-9 * kDepth);
  EXPECT_NEAR(spring.force(state.x), phi(g_star), 1e-9 * F);
  EXPECT_LT(spring.force(state.x), F);
  // A bound that is not positive names the field.
  spring.max_force = 0.0;
  try {
    integrator.step(model, state, 1e-3, {&spring, 1});
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "contacts[0].max_force");
  }
  spring.max_force = std::nan("");
  EXPECT_THROW(integrator.step(model, state, 1e-3, {&spring, 1}), InputError);
}

// One analysis on the first step and one each time a contact couples a pair the
// pattern does not hold; none while the coupled pairs stay within it. Pairs that
// stop pushing keep their (zero) blocks until they outnumber the live ones by
// more than 8 pairs. A tool-like 3-node spring on the edge triangle adds no block.
TEST(ContactSpring4, PatternIsReanalysedOnlyWhenACoupledPairIsNew) {
  MassSpringModel model = triangleAndVertex(true, false);
  // Nodes 4..6: three more vertices, each on its own support.
  model.rest_positions.conservativeResize(3, 7);
  for (int i = 4; i < 7; ++i) {
    model.mass.push_back(kMass);
    model.drag.push_back(0.0);
    model.pinned.push_back(0);
    model.rest_positions.col(i) = model.rest_positions.col(3) + Vec3(0.4e-3 * (i - 3), -0.3e-3, 0.2e-3);
    model.supports.add(i, kSupport);
  }
  std::vector<ContactSpring> on;  // on[v]: vertex v against the triangle
  for (int v = 0; v < 7; ++v) on.push_back(pairSpring(model, {0.2, 0.3, 0.5}, v < 3 ? 3 : v));
  ContactSpring tool;
  tool.nodes = {0, 1, 2, -1};
  tool.weights = {0.2, 0.3, 0.5, 0.0};
  tool.normal_W = on[3].normal_W;
  tool.stiffness = kContact;
  tool.offset = kDepth - tool.gap(model.rest_positions);

  Integrator integrator(model, IntegratorDef{});
  MassSpringState state = makeState(model);
  auto analyses = [&](std::vector<ContactSpring> springs) {
    const StepReport r = integrator.step(model, state, 1e-3, springs);
    EXPECT_TRUE(r.stable && r.converged) << r.failure;
    return r.analyses;
  };
  EXPECT_EQ(analyses({tool}), 1);  // the first step analyses the model's pattern
  EXPECT_EQ(analyses({tool}), 0);
  EXPECT_EQ(analyses({on[3]}), 1);  // V = 3 coupled with the triangle: 3 new pairs
  for (int k = 0; k < 5; ++k) EXPECT_EQ(analyses({on[3]}), 0) << "step " << k;
  EXPECT_EQ(analyses({on[3], on[4], tool}), 1);  // adds V = 4
  EXPECT_EQ(analyses({on[3], on[4], tool}), 0);
  EXPECT_EQ(analyses({on[4]}), 0);  // V = 3's blocks are held ...
  EXPECT_EQ(analyses({on[3]}), 0);  // ... so it toggles back for free
  EXPECT_EQ(analyses({on[3], on[4], on[5], on[6]}), 1);  // 12 pairs
  EXPECT_EQ(analyses({on[3], on[4], on[5], on[6]}), 0);
  EXPECT_EQ(analyses({tool}), 1);  // 12 stale pairs > 8: back to the model's pattern
  EXPECT_EQ(analyses({}), 0);
}

// Fast implicit: contact steps take the Newton path on the widened pattern;
// after them the rest matrix is refactored for a new step size on the model's
// pattern, as a fresh integrator does, so contact-free steps from the same
// state agree bit for bit.
TEST(ContactSpring4, FastImplicitAfterAPatternChangeMatchesAFreshIntegrator) {
  const MassSpringModel model = triangleAndVertex(false, false);
  const ContactSpring spring = pairSpring(model, {0.2, 0.3, 0.5});
  IntegratorDef def;
  def.kind = IntegratorKind::kFastImplicit;
  Integrator used(model, def);
  MassSpringState state = makeState(model);
  state.f_ext.col(0) = Vec3(0.0, 0.0, -1e-3);
  ASSERT_TRUE(used.step(model, state, 1e-3).stable);  // builds the rest factor
  for (int k = 0; k < 3; ++k) ASSERT_TRUE(used.step(model, state, 1e-3, {&spring, 1}).converged);
  MassSpringState copy = state;
  Integrator fresh(model, def);
  for (int k = 0; k < 5; ++k) {
    ASSERT_TRUE(used.step(model, state, 2e-3).stable);
    ASSERT_TRUE(fresh.step(model, copy, 2e-3).stable);
  }
  EXPECT_EQ(state.x, copy.x);
  EXPECT_EQ(state.v, copy.v);
}

TEST(ContactSpring4, UnusedSlotMayHoldMinusOneAUsedOneMayNot) {
  const MassSpringModel model = triangleAndVertex(false, false);
  Integrator integrator(model, IntegratorDef{});
  MassSpringState state = makeState(model);
  ContactSpring s = pairSpring(model, {0.2, 0.3, 0.5});
  s.nodes[3] = -1;  // V's slot still weighs -1
  EXPECT_THROW(integrator.step(model, state, 1e-3, {&s, 1}), InputError);
  s.weights[3] = 0.0;  // now unused
  EXPECT_NO_THROW(integrator.step(model, state, 1e-3, {&s, 1}));
  s.nodes[3] = 4;  // out of range even where it weighs nothing
  EXPECT_THROW(integrator.step(model, state, 1e-3, {&s, 1}), InputError);
}

// SystemMatrix with extra blocks: the same assembled values as without (the
// extra blocks zero until written), the same solve, and a write outside the
// pattern refused instead of inserted.
TEST(ContactSpring4, ExtraBlocksWidenThePatternOnly) {
  const MassSpringModel model = triangleAndVertex(true, false);
  detail::SystemMatrix plain(model), wide(model);
  const std::vector<std::pair<int, int>> extra = {{0, 3}, {1, 3}, {2, 3}};
  EXPECT_FALSE(plain.hasBlock(0, 3));
  EXPECT_THROW(plain.addBlock(0, 3, Mat3::Identity()), std::logic_error);
  wide.reset(model, extra);
  EXPECT_EQ(wide.extraBlocks(), extra);
  for (const auto& [a, b] : extra) {
    EXPECT_TRUE(wide.hasBlock(a, b) && wide.hasBlock(b, a));
    EXPECT_FALSE(wide.inModelPattern(a, b));
  }
  EXPECT_TRUE(wide.inModelPattern(0, 1));
  Points3 x = model.rest_positions;
  x(2, 1) += 1e-4;  // a stretched edge: geometric terms in K
  plain.assemble(model, x, 1.0, 1e-3, 1e-6);
  wide.assemble(model, x, 1.0, 1e-3, 1e-6);
  EXPECT_EQ(Eigen::MatrixXd(plain.matrix()), Eigen::MatrixXd(wide.matrix()));
  const Mat3 coupling = -1e-5 * Mat3::Identity();  // small against the ~8e-5 diagonal: still SPD
  wide.addBlock(0, 3, coupling);
  wide.addBlock(3, 0, coupling);
  Eigen::MatrixXd dense = Eigen::MatrixXd(plain.matrix());
  dense.block<3, 3>(0, 9) += coupling;
  dense.block<3, 3>(9, 0) += coupling;
  EXPECT_EQ(Eigen::MatrixXd(wide.matrix()), dense);
  detail::BlockLdlt ldlt;
  ldlt.analyze(wide);
  ASSERT_TRUE(ldlt.factorize(wide));
  const Eigen::VectorXd rhs = Eigen::VectorXd::LinSpaced(12, -1.0, 1.0);
  Eigen::VectorXd solution;
  ldlt.solve(rhs, solution);
  EXPECT_LT((dense * solution - rhs).norm(), 1e-12 * rhs.norm());
}

}  // namespace
}  // namespace sutura::tissue
