#include <sutura/tissue/detail/system_matrix.hpp>
#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/mass_spring.hpp>
#include <sutura/tissue/surface_tension.hpp>

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

namespace sutura::tissue {
namespace {

// Node 0 pinned at the origin, node 1 free on the x axis at the spring's rest length.
MassSpringModel oscillator(double m, double k, double c) {
  MassSpringModel model;
  model.mass = {m, m};
  model.drag = {0, 0};
  model.pinned = {1, 0};
  model.rest_positions = Points3::Zero(3, 2);
  model.rest_positions(0, 1) = 1e-3;
  model.springs.add(0, 1, k, 1e-3, c);
  return model;
}

// Times of successive upward zero crossings of x(t) - x0, linearly interpolated.
std::vector<double> upCrossings(const std::vector<double>& u, double dt) {
  std::vector<double> times;
  for (std::size_t i = 1; i < u.size(); ++i) {
    if (u[i - 1] < 0 && u[i] >= 0) times.push_back(dt * (i - 1 + u[i - 1] / (u[i - 1] - u[i])));
  }
  return times;
}

TEST(MassSpring, OscillatorPeriodMatchesClosedForm) {
  const double m = 0.5e-6, k = 400.0;  // a vessel node on one edge spring
  const double omega = std::sqrt(k / m), period = 2 * std::numbers::pi / omega;
  MassSpringModel model = oscillator(m, k, 0.0);
  IntegratorDef def;
  def.kind = IntegratorKind::kSymplecticEuler;
  def.max_speed = 1e3;
  Integrator integrator(model, def);
  MassSpringState state = makeState(model);
  state.x(0, 1) += 1e-5;  // 10 um pull
  const double dt = period / 2000;
  std::vector<double> u;
  for (int i = 0; i < 20000; ++i) {
    integrator.step(model, state, dt);
    u.push_back(state.x(0, 1) - 1e-3);
  }
  const auto t = upCrossings(u, dt);
  ASSERT_GE(t.size(), 8u);
  const double measured = (t.back() - t.front()) / (t.size() - 1);
  // Symplectic Euler's frequency error is O((omega dt)^2) = 1e-5 here.
  EXPECT_NEAR(measured / period, 1.0, 1e-4);
}

TEST(MassSpring, DampedDecayMatchesClosedForm) {
  const double m = 0.5e-6, k = 400.0, zeta = 0.05;
  const double omega = std::sqrt(k / m), c = 2 * zeta * std::sqrt(k * m);
  MassSpringModel model = oscillator(m, k, c);
  IntegratorDef def;
  def.kind = IntegratorKind::kImplicitEuler;  // converged Newton on a linear problem: exact BE
  def.newton_tolerance = 1e-12;
  Integrator integrator(model, def);
  MassSpringState state = makeState(model);
  state.x(0, 1) += 1e-5;
  const double dt = 2 * std::numbers::pi / omega / 4000;
  // Compare peaks: amplitude ratio over one damped period is exp(-zeta omega Td).
  std::vector<double> u;
  for (int i = 0; i < 40000; ++i) {
    integrator.step(model, state, dt);
    u.push_back(state.x(0, 1) - 1e-3);
  }
  std::vector<double> peaks;
  for (std::size_t i = 1; i + 1 < u.size(); ++i) {
    if (u[i] > u[i - 1] && u[i] >= u[i + 1] && u[i] > 0) peaks.push_back(u[i]);
  }
  ASSERT_GE(peaks.size(), 5u);
  const double omega_d = omega * std::sqrt(1 - zeta * zeta);
  const double expected = std::exp(-zeta * omega * 2 * std::numbers::pi / omega_d);
  // Backward Euler adds numerical damping ~ omega dt / 2 per radian: 0.08% per cycle here.
  EXPECT_NEAR(peaks[2] / peaks[1], expected, 0.005 * expected);
  const auto t = upCrossings(u, dt);
  EXPECT_NEAR((t[3] - t[1]) / 2, 2 * std::numbers::pi / omega_d, 1e-3 * 2 * std::numbers::pi / omega_d);
}

TEST(MassSpring, SymplecticEulerEnergyStaysBoundedOver1e5Steps) {
  // A free 4-node chain (both ends pinned), undamped: symplectic Euler conserves a
  // shadow energy, so the true energy oscillates within O(dt) but never drifts.
  MassSpringModel model;
  const int n = 6;
  model.mass.assign(n, 0.5e-6);
  model.drag.assign(n, 0.0);
  model.pinned.assign(n, 0);
  model.pinned[0] = model.pinned[n - 1] = 1;
  model.rest_positions = Points3::Zero(3, n);
  for (int i = 0; i < n; ++i) model.rest_positions(0, i) = 1e-3 * i;
  for (int i = 0; i + 1 < n; ++i) model.springs.add(i, i + 1, 400.0, 1e-3, 0.0);
  IntegratorDef def;
  def.kind = IntegratorKind::kSymplecticEuler;
  Integrator integrator(model, def);
  MassSpringState state = makeState(model);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> d(-2e-5, 2e-5);
  for (int i = 1; i + 1 < n; ++i) state.x.col(i) += Vec3(d(rng), d(rng), d(rng));
  const double e0 = elasticEnergy(model, state.x);
  const double lambda = maxEigenvalueMinvK(model, model.rest_positions);
  const double dt = 0.5 * 2 / std::sqrt(lambda);
  double lo = e0, hi = e0;
  for (int i = 0; i < 100000; ++i) {
    integrator.step(model, state, dt);
    const double e = elasticEnergy(model, state.x) + kineticEnergy(model, state.v);
    lo = std::min(lo, e);
    hi = std::max(hi, e);
  }
  EXPECT_LT(hi / e0, 1.5);
  EXPECT_GT(lo / e0, 0.5);
  // No drift: the last 1000 steps' mean is within the band of the first.
  EXPECT_NEAR(elasticEnergy(model, state.x) + kineticEnergy(model, state.v), e0, 0.5 * e0);
}

TEST(MassSpring, DihedralGradientMatchesFiniteDifferences) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> d(-1e-3, 1e-3);
  for (int trial = 0; trial < 50; ++trial) {
    std::array<Vec3, 4> p = {Vec3(0, 0, 0), Vec3(1e-3, 0, 0), Vec3(0.5e-3, 1e-3, 0), Vec3(0.5e-3, -1e-3, 0)};
    for (Vec3& q : p) q += 0.3 * Vec3(d(rng), d(rng), d(rng));
    std::array<Vec3, 4> g;
    const double theta = dihedralAngleGradient(p[0], p[1], p[2], p[3], g);
    EXPECT_DOUBLE_EQ(theta, dihedralAngle(p[0], p[1], p[2], p[3]));
    const double eps = 1e-9;
    for (int k = 0; k < 4; ++k) {
      for (int c = 0; c < 3; ++c) {
        auto plus = p, minus = p;
        plus[k][c] += eps;
        minus[k][c] -= eps;
        const double fd = (dihedralAngle(plus[0], plus[1], plus[2], plus[3]) -
                           dihedralAngle(minus[0], minus[1], minus[2], minus[3])) / (2 * eps);
        EXPECT_NEAR(g[k][c], fd, 1e-5 * (1 + std::abs(fd))) << "node " << k << " axis " << c;
      }
    }
  }
}

// Springs and hinges over `nodes` random nodes in a 1 mm box, with random
// loads, velocities, drag and gravity. Every hinge has four distinct nodes;
// nodes are shared between elements, so the scatter accumulates.
struct RandomBody {
  MassSpringModel model;
  Points3 x, v, f_ext;
};

RandomBody randomBody(int springs, int hinges, int nodes, double damping, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<int> pick(0, nodes - 1);
  RandomBody b;
  MassSpringModel& m = b.model;
  m.mass.assign(nodes, 1e-6);
  m.drag.assign(nodes, 1e-4);
  m.pinned.assign(nodes, 0);
  m.gravity = Vec3(0, -9.81, 0);
  m.rest_positions = Points3::Zero(3, nodes);
  b.x = Points3(3, nodes), b.v = Points3(3, nodes), b.f_ext = Points3(3, nodes);
  for (int i = 0; i < nodes; ++i) {
    for (int c = 0; c < 3; ++c) b.x(c, i) = 1e-3 * u(rng), b.v(c, i) = 1e-2 * u(rng), b.f_ext(c, i) = 1e-5 * u(rng);
  }
  for (int e = 0; e < springs; ++e) {
    const int a = pick(rng);
    int c = pick(rng);
    while (c == a) c = pick(rng);
    m.springs.add(a, c, 100.0 * (1.5 + u(rng)), 1e-3 * (1.0 + 0.5 * u(rng)), damping * (1.5 + u(rng)));
  }
  for (int e = 0; e < hinges; ++e) {
    std::array<int, 4> nd;
    for (int k = 0; k < 4; ++k) {
      bool repeated = true;
      while (repeated) {
        nd[k] = pick(rng);
        repeated = std::find(nd.begin(), nd.begin() + k, nd[k]) != nd.begin() + k;
      }
    }
    m.bending.nodes.push_back(nd);
    m.bending.stiffness.push_back(1e-4 * (1.5 + u(rng)));
    m.bending.rest_angle.push_back(u(rng));
    m.bending.damping.push_back(damping * 1e-6 * (1.5 + u(rng)));
  }
  return b;
}

// The force pass element by element, as scalar code: each spring's force
// magnitude along u = d / |d|, each hinge's from dihedralAngleGradient, added
// into f in element order.
Points3 referenceForces(const MassSpringModel& m, const Points3& x, const Points3& v, const Points3& f_ext) {
  Points3 f(3, m.nodeCount());
  for (int i = 0; i < m.nodeCount(); ++i) f.col(i) = f_ext.col(i) + m.mass[i] * m.gravity - m.drag[i] * v.col(i);
  const SpringSet& s = m.springs;
  for (int e = 0; e < s.size(); ++e) {
    const Vec3 d = x.col(s.i[e]) - x.col(s.j[e]);
    const double len2 = d.squaredNorm();
    if (len2 <= 0.0) continue;
    const double len = std::sqrt(len2);
    const Vec3 u = d * (1.0 / len);
    const double magnitude = s.stiffness[e] * (len - s.rest_length[e]) + s.damping[e] * u.dot(v.col(s.i[e]) - v.col(s.j[e]));
    const Vec3 fu = magnitude * u;
    f.col(s.i[e]) -= fu;
    f.col(s.j[e]) += fu;
  }
  const BendingSet& bs = m.bending;
  for (int e = 0; e < bs.size(); ++e) {
    const std::array<int, 4>& nd = bs.nodes[e];
    std::array<Vec3, 4> g;
    const double theta = dihedralAngleGradient(x.col(nd[0]), x.col(nd[1]), x.col(nd[2]), x.col(nd[3]), g);
    const double rate = g[0].dot(v.col(nd[0])) + g[1].dot(v.col(nd[1])) + g[2].dot(v.col(nd[2])) + g[3].dot(v.col(nd[3]));
    const double magnitude = bs.stiffness[e] * (theta - bs.rest_angle[e]) + bs.damping[e] * rate;
    for (int k = 0; k < 4; ++k) f.col(nd[k]) -= magnitude * g[k];
  }
  return f;
}

// computeForces handles springs in pairs and hinges in batches of 32, in
// pairs: counts below, at and past each boundary, odd and even, must give the
// scalar code's forces (the padded lane of an odd count applied nowhere, none
// lost). The lanes repeat the scalar operations in order, so on x86-64 (no
// fused multiply-add without -march) they are equal to the bit.
TEST(MassSpring, ForcePassMatchesTheScalarCodeAtEveryBatchBoundary) {
  for (int count : {1, 2, 3, 31, 32, 33, 63, 64, 65, 97}) {
    for (int springs : {count, count + 1}) {
      const RandomBody b = randomBody(springs, count, 24, 0.05, 100 + count);
      Points3 f;
      computeForces(b.model, b.x, b.v, b.f_ext, f);
      const Points3 expected = referenceForces(b.model, b.x, b.v, b.f_ext);
      ASSERT_EQ(f.cols(), expected.cols());
      EXPECT_LT((f - expected).cwiseAbs().maxCoeff(), 1e-13 * expected.norm()) << springs << " springs, " << count << " hinges";
#if defined(__x86_64__) || defined(_M_X64)
      EXPECT_EQ((f.array() != expected.array()).count(), 0) << springs << " springs, " << count << " hinges";
#endif
    }
  }
}

// Without damping or loads, the force pass is minus the gradient of
// elasticEnergy, for a hinge count that leaves a partial, odd last batch.
TEST(MassSpring, ForcesAreMinusTheEnergyGradientWithAPartialHingeBatch) {
  RandomBody b = randomBody(35, 37, 16, 0.0, 7);
  b.model.drag.assign(16, 0.0);
  b.model.gravity = Vec3::Zero();
  const Points3 zero = Points3::Zero(3, 16);
  Points3 f;
  computeForces(b.model, b.x, zero, zero, f);
  const double eps = 1e-10;
  for (int i = 0; i < 16; ++i) {
    for (int c = 0; c < 3; ++c) {
      Points3 plus = b.x, minus = b.x;
      plus(c, i) += eps;
      minus(c, i) -= eps;
      const double fd = -(elasticEnergy(b.model, plus) - elasticEnergy(b.model, minus)) / (2 * eps);
      EXPECT_NEAR(f(c, i), fd, 1e-6 * f.norm()) << "node " << i << " axis " << c;
    }
  }
}

// A spring between coincident nodes has no direction and exerts nothing, also
// when it shares its pair of lanes with a stretched spring or is the odd last one.
TEST(MassSpring, CoincidentSpringNodesGiveNoForce) {
  MassSpringModel m;
  m.mass.assign(6, 1e-6);
  m.drag.assign(6, 0.0);
  m.pinned.assign(6, 0);
  m.rest_positions = Points3::Zero(3, 6);
  m.rest_positions.col(3) = Vec3(2e-3, 0, 0);
  m.springs.add(0, 1, 100.0, 1e-3, 0.1);  // coincident, in a pair with the next
  m.springs.add(2, 3, 100.0, 1e-3, 0.1);  // stretched by 1 mm
  m.springs.add(4, 5, 100.0, 1e-3, 0.1);  // coincident, the odd last spring
  Points3 v = Points3::Zero(3, 6), f;
  v(1, 1) = v(1, 5) = 1.0;
  computeForces(m, m.rest_positions, v, Points3::Zero(3, 6), f);
  ASSERT_TRUE(f.allFinite());
  for (int i : {0, 1, 4, 5}) EXPECT_EQ(f.col(i).norm(), 0.0) << "node " << i;
  EXPECT_NEAR(f(0, 2), 100.0 * 1e-3, 1e-15);
  EXPECT_NEAR(f(0, 3), -100.0 * 1e-3, 1e-15);
}

TEST(MassSpring, HangingChainMatchesStaticClosedForm) {
  // Top node pinned; spring i (from the top) carries the weight of the nodes below it.
  const int n = 11;
  const double m = 1e-4, k = 50.0, l0 = 1e-3, g = 9.81;
  MassSpringModel model;
  model.mass.assign(n, m);
  model.drag.assign(n, 0.0);
  model.pinned.assign(n, 0);
  model.pinned[0] = 1;
  model.gravity = Vec3(0, 0, -g);
  model.rest_positions = Points3::Zero(3, n);
  for (int i = 0; i < n; ++i) model.rest_positions(2, i) = -l0 * i;
  for (int i = 0; i + 1 < n; ++i) model.springs.add(i, i + 1, k, l0, 0.0);
  MassSpringState state = makeState(model);
  const double residual = solveStatic(model, state, 1e-13);
  EXPECT_LT(residual, 1e-12);
  double z = 0.0;
  for (int i = 1; i < n; ++i) {
    z -= l0 + (n - i) * m * g / k;
    EXPECT_NEAR(state.x(2, i), z, 1e-14) << "node " << i;
  }
}

TEST(MassSpring, ValidateRejectsBadParameters) {
  MassSpringModel model = oscillator(1e-6, 100.0, 0.0);
  model.springs.stiffness[0] = -1.0;
  EXPECT_THROW(validate(model), InputError);
  model = oscillator(1e-6, 100.0, 0.0);
  model.mass[1] = 0.0;
  try {
    validate(model);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "node 1");
  }
  model = oscillator(1e-6, std::numeric_limits<double>::infinity(), 0.0);
  EXPECT_THROW(validate(model), InputError);
}


// A section spring: node 0 on a tube's wall at offset o (3 mm, along y) from
// the point at w = 0.3 of a 1 mm centerline segment from node 1 to node 2
// along z; node 3 is a spare node the spring does not touch.
MassSpringModel sectionSpring(double k, double c) {
  MassSpringModel model;
  model.mass = {1e-6, 1e-6, 1e-6, 1e-6};
  model.drag = {0, 0, 0, 0};
  model.pinned = {0, 0, 0, 0};
  model.rest_positions = Points3::Zero(3, 4);
  const Vec3 t = Vec3::UnitZ(), o(0, 3e-3, 0);
  model.rest_positions.col(1) = Vec3(0, 0, 0);
  model.rest_positions.col(2) = 1e-3 * t;
  model.rest_positions.col(0) = 0.3e-3 * t + o;
  model.rest_positions.col(3) = Vec3(1e-3, 1e-3, 1e-3);
  model.sections.add({0, 1, 2}, 0.3, o, SectionSpringSet::sectionCoupling(t, o, 1e-3), k, c);
  return model;
}

Points3 rotated(const Points3& x, const Eigen::AngleAxisd& r, const Vec3& about) {
  Points3 out = x;
  for (int i = 0; i < x.cols(); ++i) out.col(i) = about + r * (x.col(i) - about);
  return out;
}

// At rest the spring is slack; it is translation-invariant exactly and
// rotation-invariant to first order (the whole cross-section turning with its
// segment leaves a stretch of order |o| phi^2), where a world-frame tether
// would stretch by |o| phi.
TEST(SectionSpring, FollowsTheSectionsRotationToFirstOrder) {
  const MassSpringModel m = sectionSpring(100.0, 0.0);
  const SectionSpringSet& ss = m.sections;
  EXPECT_LT(ss.stretch(0, m.rest_positions).norm(), 1e-18);
  Points3 moved = m.rest_positions;
  for (int i = 0; i < 4; ++i) moved.col(i) += Vec3(2e-3, -1e-3, 5e-4);
  EXPECT_LT(ss.stretch(0, moved).norm(), 1e-18);
  const Vec3 about = m.rest_positions.col(1);
  for (double phi : {1e-3, 1e-2, 1e-1}) {
    // Bending about x tilts the segment toward the offset's direction (y).
    const Points3 x = rotated(m.rest_positions, Eigen::AngleAxisd(phi, Vec3::UnitX()), about);
    const double s = ss.stretch(0, x).norm();
    const double o = 3e-3;
    std::printf("phi %.0e rad: stretch %.3e m (|o| phi^2 / 2 = %.3e, world-frame tether %.3e)\n", phi, s,
                0.5 * o * phi * phi, (x.col(0) - (0.7 * x.col(1) + 0.3 * x.col(2)) - Vec3(0, o, 0)).norm());
    EXPECT_NEAR(s, 0.5 * o * phi * phi, 0.2 * 0.5 * o * phi * phi + 1e-15);
    EXPECT_GT((x.col(0) - (0.7 * x.col(1) + 0.3 * x.col(2)) - Vec3(0, o, 0)).norm(), 0.9 * o * phi);
  }
}

// Every force component on the first `nodes` nodes at x is minus the elastic
// energy's central difference.
void expectForcesAreMinusTheEnergyGradient(const MassSpringModel& m, const Points3& x, const Points3& f, int nodes) {
  const double eps = 1e-9;
  for (int i = 0; i < nodes; ++i) {
    for (int c = 0; c < 3; ++c) {
      Points3 plus = x, minus = x;
      plus(c, i) += eps;
      minus(c, i) -= eps;
      const double fd = -(elasticEnergy(m, plus) - elasticEnergy(m, minus)) / (2 * eps);
      EXPECT_NEAR(f(c, i), fd, 1e-6 * f.norm()) << "node " << i << " axis " << c;
    }
  }
}

// M + 0.5 C + 2 K at rest from the triplet assembly, the reference the block
// system matrix is compared with.
Eigen::MatrixXd tripletSystem(const MassSpringModel& m) {
  std::vector<Eigen::Triplet<double>> t;
  appendStiffness(m, m.rest_positions, 2.0, t);
  appendDamping(m, m.rest_positions, 0.5, t);
  for (int i = 0; i < m.nodeCount(); ++i)
    for (int r = 0; r < 3; ++r) t.emplace_back(3 * i + r, 3 * i + r, m.mass[i]);
  Eigen::SparseMatrix<double> A(3 * m.nodeCount(), 3 * m.nodeCount());
  A.setFromTriplets(t.begin(), t.end());
  return Eigen::MatrixXd(A);
}

// Forces are minus the energy's gradient, the forces on the three nodes sum to
// zero (no net force on the body) and their moment about any point is zero to
// first order in the stretch, the damping force follows the same Jacobian, and
// the spare node gets nothing.
TEST(SectionSpring, ForcesAreTheEnergyGradientAndBalance) {
  const MassSpringModel m = sectionSpring(250.0, 0.02);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> d(-1e-4, 1e-4);
  for (int trial = 0; trial < 20; ++trial) {
    Points3 x = m.rest_positions, v = Points3::Zero(3, 4), f, f_ext = Points3::Zero(3, 4);
    for (int i = 0; i < 3; ++i) x.col(i) += Vec3(d(rng), d(rng), d(rng));
    computeForces(m, x, v, f_ext, f);
    EXPECT_LT((f.col(0) + f.col(1) + f.col(2)).norm(), 1e-12 * f.norm());
    EXPECT_EQ(f.col(3).norm(), 0.0);
    expectForcesAreMinusTheEnergyGradient(m, x, f, 3);
    // Damping: with x at rest and velocities v, the force is -c J^T (J v).
    Points3 vel = Points3::Zero(3, 4);
    for (int i = 0; i < 3; ++i) vel.col(i) = Vec3(d(rng), d(rng), d(rng)) * 1e3;
    computeForces(m, m.rest_positions, vel, f_ext, f);
    const auto J = m.sections.jacobian(0);
    const Vec3 rate = J[0] * vel.col(0) + J[1] * vel.col(1) + J[2] * vel.col(2);
    for (int i = 0; i < 3; ++i) EXPECT_LT((f.col(i) + 0.02 * J[i].transpose() * rate).norm(), 1e-15);
  }
  // The tether's pull along the axis at offset o reaches the segment as a moment:
  // the wall point (at +y) pulled along +z is pulled back, and the segment gets
  // the axial pull plus a transverse pair whose moment about x is the pull's,
  // |o| F: -l f_y(node 2) = |o| F, f_y(node 1) = -f_y(node 2).
  Points3 x = m.rest_positions, v = Points3::Zero(3, 4), f, f_ext = Points3::Zero(3, 4);
  x(2, 0) += 1e-5;  // the wall point pulled 10 um along +z
  computeForces(m, x, v, f_ext, f);
  const double pull = 250.0 * 1e-5, o = 3e-3, l = 1e-3;
  EXPECT_NEAR(f(2, 0), -pull, 1e-12);
  EXPECT_NEAR(f(2, 1) + f(2, 2), pull, 1e-12);
  EXPECT_NEAR(-l * f(1, 2), o * pull, 1e-15);
  EXPECT_NEAR(f(1, 1) + f(1, 2), 0.0, 1e-12);
}

// The system matrix holds exactly the stiffness triplets' blocks (c J_p^T J_q),
// so the implicit solve and the force pass agree.
TEST(SectionSpring, SystemMatrixMatchesTheStiffnessTriplets) {
  MassSpringModel m = sectionSpring(250.0, 0.02);
  m.springs.add(1, 2, 1e3, 1e-3, 0.0);  // something else in the pattern too
  detail::SystemMatrix system(m);
  system.assemble(m, m.rest_positions, 1.0, 0.5, 2.0);
  const Eigen::MatrixXd reference = tripletSystem(m);
  EXPECT_LT((Eigen::MatrixXd(system.matrix()) - reference).norm(), 1e-12 * reference.norm());
}

TEST(SectionSpring, ValidateNamesTheBadSpring) {
  auto expectBad = [](MassSpringModel m, const std::string& where) {
    try {
      validate(m);
      FAIL() << "accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.where(), where);
    }
  };
  MassSpringModel m = sectionSpring(100.0, 0.0);
  EXPECT_NO_THROW(validate(m));
  m.sections.nodes[0][2] = 9;
  expectBad(m, "section spring 0");
  m = sectionSpring(-1.0, 0.0);
  expectBad(m, "section spring 0");
  m = sectionSpring(100.0, 0.0);
  m.sections.weight[0] = 1.5;
  expectBad(m, "section spring 0");
  m = sectionSpring(100.0, 0.0);
  m.sections.coupling[0](0, 0) = std::nan("");
  expectBad(m, "section spring 0");
  m = sectionSpring(100.0, 0.0);
  m.sections.damping.pop_back();
  expectBad(m, "section springs");
}

// The same spring with its cross-section's mode nodes: nodes 3 and 4 carry
// mode coordinates (amplitudes, m), P maps them to the wall point's
// displacement. Node 5 is a spare.
MassSpringModel modalSectionSpring(double k, double c, Mat3* shape = nullptr) {
  MassSpringModel model = sectionSpring(k, c);
  model.sections = SectionSpringSet{};
  model.mass = {1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6};
  model.drag.assign(6, 0.0);
  model.pinned.assign(6, 0);
  model.rest_positions.conservativeResize(3, 6);
  model.rest_positions.col(3).setZero();  // amplitudes at rest
  model.rest_positions.col(4).setZero();
  model.rest_positions.col(5) = Vec3(1e-3, 1e-3, 1e-3);
  const Vec3 t = Vec3::UnitZ(), o(0, 3e-3, 0);
  Mat3 P;
  P << 0.2, -0.5, 0.0, 1.0, 0.3, 0.0, 0.0, 0.1, 0.0;
  if (shape) *shape = P;
  model.sections.add({0, 1, 2}, 0.3, o, SectionSpringSet::sectionCoupling(t, o, 1e-3), k, c, {3, 4}, P);
  return model;
}

// With modes the stretch is the plain one minus P times the blended amplitudes,
// forces are still minus the energy's gradient on all five nodes, the spare gets
// nothing, and the system matrix holds exactly the triplets' blocks.
TEST(SectionSpring, ModeNodesDeformTheSection) {
  Mat3 P;
  const MassSpringModel m = modalSectionSpring(250.0, 0.02, &P);
  ASSERT_NO_THROW(validate(m));
  const SectionSpringSet& ss = m.sections;
  EXPECT_TRUE(ss.hasModes(0));
  EXPECT_EQ(ss.nodeCount(0), 5);
  // Amplitudes a at node 3, b at node 4: the anchor moves by P (0.7 a + 0.3 b),
  // so a wall point moved by that much is slack again.
  Points3 x = m.rest_positions;
  const Vec3 a(1e-4, -2e-4, 0.0), b(-3e-4, 1e-4, 0.0);
  x.col(3) = a;
  x.col(4) = b;
  const Vec3 shift = P * (0.7 * a + 0.3 * b);
  EXPECT_LT((ss.stretch(0, x) + shift).norm(), 1e-18);
  x.col(0) += shift;
  EXPECT_LT(ss.stretch(0, x).norm(), 1e-18);

  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> d(-1e-4, 1e-4);
  for (int trial = 0; trial < 10; ++trial) {
    Points3 y = m.rest_positions, v = Points3::Zero(3, 6), f, f_ext = Points3::Zero(3, 6);
    for (int i = 0; i < 5; ++i) y.col(i) += Vec3(d(rng), d(rng), d(rng));
    computeForces(m, y, v, f_ext, f);
    EXPECT_EQ(f.col(5).norm(), 0.0);
    expectForcesAreMinusTheEnergyGradient(m, y, f, 5);
  }
  MassSpringModel with_spring = m;
  with_spring.springs.add(1, 2, 1e3, 1e-3, 0.0);
  detail::SystemMatrix system(with_spring);
  system.assemble(with_spring, with_spring.rest_positions, 1.0, 0.5, 2.0);
  const Eigen::MatrixXd dense = tripletSystem(with_spring);
  EXPECT_GT((dense.block<3, 3>(0, 9).norm()), 0.0);  // the wall point couples to a mode node
  EXPECT_LT((Eigen::MatrixXd(system.matrix()) - dense).norm(), 1e-12 * dense.norm());
  // The tension readout sees the spring from a mode node too.
  const std::vector<int> set = {3};
  Points3 z = m.rest_positions;
  z(0, 0) += 1e-5;
  EXPECT_GT(surfaceTension(m, z, Points3::Zero(3, 6), set).force_W.norm(), 0.0);
}

TEST(SectionSpring, ValidateNamesABadModeNode) {
  MassSpringModel m = modalSectionSpring(100.0, 0.0);
  m.sections.nodes[0][4] = -1;  // one mode node without the other
  EXPECT_THROW(validate(m), InputError);
  m = modalSectionSpring(100.0, 0.0);
  m.sections.nodes[0][3] = 6;
  try {
    validate(m);
    FAIL() << "accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "section spring 0");
  }
  m = modalSectionSpring(100.0, 0.0);
  m.sections.mode_shape[0](1, 1) = std::nan("");
  EXPECT_THROW(validate(m), InputError);
  m = modalSectionSpring(100.0, 0.0);
  m.sections.mode_shape.pop_back();
  EXPECT_THROW(validate(m), InputError);
}

}  // namespace
}  // namespace sutura::tissue
