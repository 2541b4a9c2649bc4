// Soft supports (MassSpringModel::supports): a zero-length spring from a free
// node to its rest position. Under a constant load the node settles at F / k in
// every integrator, the force, energy and tangent agree, a rigid pin next to it
// is unchanged, and a bad support is rejected naming the element.
#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/mass_spring.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace sutura::tissue {
namespace {

constexpr double kMass = 1e-6;     // kg: a vessel node
constexpr double kSupport = 50.0;  // N/m
const Vec3 kLoad(0.01, -0.02, 0.005);  // N
const Vec3 kRest(1e-3, -2e-3, 5e-3);   // m: off the origin, so the anchor is the rest position, not zero

// One free node on a support, with drag c (N s/m).
MassSpringModel supportedNode(double drag) {
  MassSpringModel model;
  model.mass = {kMass};
  model.drag = {drag};
  model.pinned = {0};
  model.rest_positions = kRest;
  model.supports.add(0, kSupport);
  return model;
}

// Node 0 rigidly pinned, node 1 on a support, an axial spring of stiffness ks between them along x.
MassSpringModel pinAndSupport(double ks, double drag) {
  MassSpringModel model;
  model.mass = {kMass, kMass};
  model.drag = {drag, drag};
  model.pinned = {1, 0};
  model.rest_positions = Points3::Zero(3, 2);
  model.rest_positions.col(0) = kRest;
  model.rest_positions.col(1) = kRest + Vec3(2e-3, 0, 0);
  model.springs.add(0, 1, ks, 2e-3, 0.0);
  model.supports.add(1, kSupport);
  return model;
}

struct Case {
  const char* name;
  IntegratorKind kind;
  double dt;     // s
  int steps;
  double drag;   // N s/m
};

// Explicit needs dt < 2 / omega = 2.8e-4 s (omega = sqrt(k / m) = 7071 rad/s) and
// critical drag 2 sqrt(k m) to settle; the implicit ones settle at the frame step.
const Case kCases[] = {
    {"symplectic_euler", IntegratorKind::kSymplecticEuler, 1e-5, 4000, 2.0 * std::sqrt(kSupport * kMass)},
    {"implicit_euler", IntegratorKind::kImplicitEuler, 1e-3, 50, 0.0},
    {"fast_implicit", IntegratorKind::kFastImplicit, 1e-3, 50, 0.0},
};

TEST(SoftSupport, SettlesAtLoadOverStiffnessInEveryIntegrator) {
  const Vec3 expected = kRest + kLoad / kSupport;
  for (const Case& c : kCases) {
    SCOPED_TRACE(c.name);
    const MassSpringModel model = supportedNode(c.drag);
    IntegratorDef def;
    def.kind = c.kind;
    Integrator integrator(model, def);
    MassSpringState state = makeState(model);
    state.f_ext.col(0) = kLoad;
    for (int i = 0; i < c.steps; ++i) {
      const StepReport r = integrator.step(model, state, c.dt);
      ASSERT_TRUE(r.stable) << r.failure;
      ASSERT_TRUE(r.converged) << r.failure;
    }
    // |F / k| = 4.6e-4 m; 1e-9 of it is the Newton tolerance's share.
    EXPECT_LT((state.x.col(0) - expected).norm(), 1e-9 * (kLoad / kSupport).norm());
    EXPECT_LT(state.v.col(0).norm(), 1e-9);
  }
}

// Contacts take the Newton path in both implicit integrators (fast implicit's
// rest matrix has no contact): a support pressed by a contact spring along +x,
// gap g = x_x + offset, settles where F_x = k (x_x - rest_x) + k_c g.
TEST(SoftSupport, SettlesUnderAContactOnTheNewtonPath) {
  const double k_c = 200.0, offset = 1e-4 - kRest.x();  // penetrating 0.1 mm at rest
  ContactSpring contact;
  contact.nodes = {0, 0, 0};
  contact.weights = {1.0, 0.0, 0.0};
  contact.normal_W = Vec3::UnitX();
  contact.offset = offset;
  contact.stiffness = k_c;
  // x_x: F_x - k (x_x - r) - k_c (x_x + offset) = 0.
  const double x_expected = (kLoad.x() + kSupport * kRest.x() - k_c * offset) / (kSupport + k_c);
  for (const IntegratorKind kind : {IntegratorKind::kImplicitEuler, IntegratorKind::kFastImplicit}) {
    SCOPED_TRACE(toString(kind));
    const MassSpringModel model = supportedNode(0.0);
    IntegratorDef def;
    def.kind = kind;
    Integrator integrator(model, def);
    MassSpringState state = makeState(model);
    state.f_ext.col(0) = kLoad;
    for (int i = 0; i < 50; ++i) {
      const StepReport r = integrator.step(model, state, 1e-3, {&contact, 1});
      ASSERT_TRUE(r.stable && r.converged) << r.failure;
    }
    const double tolerance = 1e-9 * (kLoad / kSupport).norm();
    EXPECT_NEAR(state.x(0, 0), x_expected, tolerance);
    EXPECT_NEAR(state.x(1, 0), kRest.y() + kLoad.y() / kSupport, tolerance);
    EXPECT_NEAR(state.x(2, 0), kRest.z() + kLoad.z() / kSupport, tolerance);
  }
}

TEST(SoftSupport, StaticSolveIsExact) {
  const MassSpringModel model = supportedNode(0.0);
  MassSpringState state = makeState(model);
  state.f_ext.col(0) = kLoad;
  // One Newton step on a linear problem; solveStatic's 1e-12 diagonal shift leaves a
  // relative residual of 1e-12, under its 1e-10 tolerance.
  EXPECT_LT(solveStatic(model, state), 1e-10);
  EXPECT_LT((state.x.col(0) - (kRest + kLoad / kSupport)).norm(), 1e-11 * (kLoad / kSupport).norm());
}

TEST(SoftSupport, ForceEnergyTangentAndReactionAgree) {
  const MassSpringModel model = supportedNode(0.0);
  Points3 x = kRest + Vec3(3e-4, -1e-4, 2e-4);
  const Vec3 d = x.col(0) - kRest;
  Points3 f;
  computeForces(model, x, Points3::Zero(3, 1), Points3::Zero(3, 1), f);
  EXPECT_LT((f.col(0) + kSupport * d).norm(), 1e-15);
  EXPECT_NEAR(elasticEnergy(model, x), 0.5 * kSupport * d.squaredNorm(), 1e-20);
  // The reaction is what the support exerts on the tissue: the same as the force on the node.
  EXPECT_LT((supportReaction(model, x) + kSupport * d).norm(), 1e-15);
  // -df/dx = k I.
  std::vector<Eigen::Triplet<double>> triplets;
  appendStiffness(model, x, 1.0, triplets);
  Eigen::SparseMatrix<double> K(3, 3);
  K.setFromTriplets(triplets.begin(), triplets.end());
  EXPECT_LT((Eigen::MatrixXd(K) - kSupport * Eigen::Matrix3d::Identity()).norm(), 1e-12);
  // The explicit stability limit sees it: lambda_max(M^-1 K) = k / m.
  EXPECT_NEAR(maxEigenvalueMinvK(model, x), kSupport / kMass, 1e-6 * kSupport / kMass);
}

TEST(SoftSupport, RigidPinBesideItIsUnchanged) {
  const double ks = 150.0;
  for (const Case& c : kCases) {
    SCOPED_TRACE(c.name);
    const MassSpringModel model = pinAndSupport(ks, c.drag);
    IntegratorDef def;
    def.kind = c.kind;
    Integrator integrator(model, def);
    MassSpringState state = makeState(model);
    const Vec3 load(0.01, 0.0, 0.0);  // along the spring: the chain is linear
    state.f_ext.col(1) = load;
    for (int i = 0; i < c.steps; ++i) ASSERT_TRUE(integrator.step(model, state, c.dt).stable);
    // The pin does not move, bit for bit.
    EXPECT_EQ(state.x.col(0), model.rest_positions.col(0));
    EXPECT_EQ(state.v.col(0), Vec3::Zero());
    // The supported node: the spring and the support in parallel.
    EXPECT_NEAR(state.x(0, 1) - model.rest_positions(0, 1), load.x() / (ks + kSupport), 1e-9 * load.x() / (ks + kSupport));
    // Force balance: the pin carries the spring's share, the support the rest.
    Points3 f;
    computeForces(model, state.x, Points3::Zero(3, 2), Points3::Zero(3, 2), f);
    const double pin_reaction = -f(0, 0), support = supportReaction(model, state.x).x();
    EXPECT_NEAR(pin_reaction + support, -load.x(), 1e-9 * load.x());
    EXPECT_NEAR(support, -load.x() * kSupport / (ks + kSupport), 1e-9 * load.x());
  }
}

TEST(SoftSupport, NoSupportMeansNoChange) {
  // The same chain without the support: identical to a model that never had the field.
  MassSpringModel model = pinAndSupport(150.0, 0.0);
  model.supports = {};
  Integrator integrator(model, IntegratorDef{});
  MassSpringState state = makeState(model);
  state.f_ext.col(1) = Vec3(0.01, 0, 0);
  for (int i = 0; i < 50; ++i) ASSERT_TRUE(integrator.step(model, state, 1e-3).stable);
  EXPECT_NEAR(state.x(0, 1) - model.rest_positions(0, 1), 0.01 / 150.0, 1e-9 * 0.01 / 150.0);
  EXPECT_EQ(supportReaction(model, state.x), Vec3::Zero());
}

std::string validationError(const MassSpringModel& model) {
  try {
    validate(model);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(SoftSupport, BadSupportsAreRejected) {
  for (const double k : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    MassSpringModel model = supportedNode(0.0);
    model.supports.stiffness[0] = k;
    const std::string what = validationError(model);
    EXPECT_NE(what.find("support 0"), std::string::npos) << what;
    EXPECT_NE(what.find("stiffness must be finite and > 0"), std::string::npos) << what;
    EXPECT_THROW(Integrator(model, IntegratorDef{}), InputError);
  }
  MassSpringModel out_of_range = supportedNode(0.0);
  out_of_range.supports.add(1, kSupport);
  EXPECT_NE(validationError(out_of_range).find("support 1: node index out of range"), std::string::npos);
  MassSpringModel negative = supportedNode(0.0);
  negative.supports.node[0] = -1;
  EXPECT_NE(validationError(negative).find("support 0: node index out of range"), std::string::npos);
  MassSpringModel on_pin = pinAndSupport(150.0, 0.0);
  on_pin.supports.add(0, kSupport);
  EXPECT_NE(validationError(on_pin).find("is pinned"), std::string::npos) << validationError(on_pin);
  MassSpringModel mismatched = supportedNode(0.0);
  mismatched.supports.stiffness.push_back(1.0);
  EXPECT_NE(validationError(mismatched).find("supports"), std::string::npos);
  EXPECT_EQ(validationError(supportedNode(0.0)), "");
}

}  // namespace
}  // namespace sutura::tissue
