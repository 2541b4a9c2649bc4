// Piercing (tissue/piercing.hpp): the threshold on surface tension, one puncture per
// piercing, snapping, shaft friction and hold, release when the tail passes.
#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/piercing.hpp>
#include <sutura/tissue/surface_model.hpp>
#include <sutura/tissue/surface_tension.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace sutura::tissue {
namespace {

// A short clamped vessel (15 mm, 16 rings): stiff enough for a newton at statics, quick to solve.
TriangleMesh shortVessel() {
  VesselDef d;
  d.length = 15e-3;
  d.rings = 16;
  return makeVessel(d);
}

struct Patch {
  TriangleMesh mesh = shortVessel();
  MassSpringModel model;
  MassSpringState state;
  int tri = -1;  // a side triangle on top of the vessel, mid-span
  Vec3 centroid = Vec3::Zero();

  Patch() {
    std::vector<std::uint8_t> pinned(mesh.vertexCount(), 0);
    for (int i = 0; i < mesh.vertexCount(); ++i)
      if (mesh.vertices(2, i) <= 1e-9 || mesh.vertices(2, i) >= 15e-3 - 1e-9) pinned[i] = 1;
    model = buildSurfaceModel(mesh, MaterialDef{}, pinned, Vec3::Zero());
    state = makeState(model);
    double best = -1.0;
    for (int t = 0; t < mesh.triangleCount(); ++t) {
      Vec3 c = Vec3::Zero();
      for (int k : mesh.triangles[t]) c += mesh.vertices.col(k) / 3.0;
      const double score = c.y() - std::abs(c.z() - 7.5e-3);
      if (score > best) best = score, tri = t, centroid = c;
    }
  }
  // Static equilibrium under a downward load F spread over the triangle at its centroid.
  void press(double F) {
    state.f_ext.setZero();
    for (int k : mesh.triangles[tri]) state.f_ext.col(k) = Vec3(0, -F / 3.0, 0);
    ASSERT_LT(solveStatic(model, state, 1e-13), 1e-10);
    state.v.setZero();
  }
  Vec3 point(const Vec3& b) const {
    const Triangle& t = mesh.triangles[tri];
    return b[0] * state.x.col(t[0]) + b[1] * state.x.col(t[1]) + b[2] * state.x.col(t[2]);
  }
  // The tip's contact: shape point at the polyline's tip, on the triangle at b.
  collision::Contact tipContact(const Vec3& b, const std::vector<Vec3>& shaft, double depth = 1e-4) const {
    collision::Contact c;
    c.id = 0;
    c.tool_feature = 7;
    c.triangle = tri;
    c.barycentric = b;
    c.point_W = point(b);
    c.point_shape_W = shaft.back();
    c.normal_W = Vec3::UnitY();
    c.depth = depth;
    return c;
  }
};

// A vertical straight needle, tail above, tip at `tip`.
std::vector<Vec3> verticalShaft(const Vec3& tip) {
  return {tip + Vec3(0, 4e-3, 0), tip + Vec3(0, 2e-3, 0), tip + Vec3(0, 1e-3, 0), tip};
}

ShaftView view(const std::vector<Vec3>& pts, const Vec3& v = Vec3::Zero()) {
  ShaftView s;
  s.tool_feature = 7;
  s.points_W = pts;
  s.p_WO = pts.front();
  s.v_W = v;
  return s;
}

// The state after the shaft's tip, in contact with the patch at b, was checked
// once for piercing (the caller checks the puncture is there).
PiercingState pierceAt(const Patch& patch, const PiercingDef& def, const std::vector<Vec3>& shaft, const Vec3& b) {
  PiercingState st = makePiercingState(1);
  const ShaftView needle = view(shaft);
  const collision::Contact contact = patch.tipContact(b, shaft);
  std::vector<Event> events;
  updatePiercing(def, patch.model, patch.mesh.triangles, st, patch.state.x, patch.state.v, {&contact, 1}, {&needle, 1},
                 0, events);
  return st;
}

TEST(Piercing, ValidateNamesTheField) {
  PiercingDef d;
  d.threshold = -0.1;
  try {
    validate(d, "PiercingDef");
    FAIL() << "negative threshold accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.where(), "PiercingDef.threshold");
  }
  d = PiercingDef{};
  d.friction_speed = 0.0;
  EXPECT_THROW(validate(d), InputError);
  d = PiercingDef{};
  d.hole_radius = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(validate(d), InputError);
  EXPECT_NO_THROW(validate(PiercingDef{}));
}

// Loads rising by 0.05 N a step: no puncture while T <= threshold, exactly one on the
// step T first exceeds it, with T within one step's increment of the threshold.
TEST(Piercing, PiercesOnceTheStepTensionExceedsTheThreshold) {
  Patch patch;
  PiercingDef def;
  def.threshold = 0.52;
  PiercingState st = makePiercingState(1);
  const Vec3 b(0.3, 0.3, 0.4);
  const double dF = 0.05;
  int pierced_at = -1;
  double T_before = 0.0, T_at = 0.0;
  for (int k = 1; k <= 20 && pierced_at < 0; ++k) {
    patch.press(k * dF);
    const std::vector<Vec3> shaft = verticalShaft(patch.point(b));
    const ShaftView needle = view(shaft);
    std::vector<collision::Contact> contacts = {patch.tipContact(b, shaft)};
    dropContactsAtPunctures(def, st, patch.state.x, {&needle, 1}, contacts);
    std::vector<Event> events;
    updatePiercing(def, patch.model, patch.mesh.triangles, st, patch.state.x, patch.state.v, contacts, {&needle, 1},
                   k * 1e-3, events);
    if (st.punctures.empty()) {
      EXPECT_EQ(st.phase[0], TipPhase::kPressing);
      EXPECT_LE(st.tip_tension[0], def.threshold);
      EXPECT_TRUE(events.empty());
      T_before = st.tip_tension[0];
    } else {
      pierced_at = k;
      T_at = st.tip_tension[0];
      ASSERT_EQ(events.size(), 1u);
      EXPECT_EQ(events[0].kind, EventKind::kPiercing);
      EXPECT_NEAR(events[0].force_W.norm(), T_at, 1e-12);
      EXPECT_NEAR((events[0].point_W - patch.point(b)).norm(), 0.0, 1e-15);
      EXPECT_NEAR(events[0].time, k * 1e-3, 1e-15);
    }
  }
  ASSERT_GT(pierced_at, 0);
  // T balances the load at statics: the puncture comes at 0.55 N, the first load over 0.52 N.
  EXPECT_EQ(pierced_at, 11);
  EXPECT_GT(T_at, def.threshold);
  EXPECT_LE(T_at - def.threshold, dF * (1.0 + 1e-6));
  EXPECT_LE(T_before, def.threshold);
  ASSERT_EQ(st.punctures.size(), 1u);
  const TissuePuncture& p = st.punctures[0];
  EXPECT_EQ(p.triangle, patch.tri);
  EXPECT_EQ(p.needle, 0);
  EXPECT_FALSE(p.snapped);
  EXPECT_DOUBLE_EQ(p.weights[0] + p.weights[1] + p.weights[2], 1.0);

  // Pressing on: the tip's contacts at the hole no longer push and no second puncture is made.
  for (int k = 0; k < 5; ++k) {
    patch.press((pierced_at + k) * dF);
    const std::vector<Vec3> shaft = verticalShaft(patch.point(b));
    const ShaftView needle = view(shaft);
    std::vector<collision::Contact> contacts = {patch.tipContact(b, shaft)};
    EXPECT_EQ(dropContactsAtPunctures(def, st, patch.state.x, {&needle, 1}, contacts), 1);
    EXPECT_TRUE(contacts.empty());
    std::vector<Event> events;
    updatePiercing(def, patch.model, patch.mesh.triangles, st, patch.state.x, patch.state.v, contacts, {&needle, 1},
                   0.1, events);
    EXPECT_EQ(st.punctures.size(), 1u);
    EXPECT_EQ(st.phase[0], TipPhase::kFree);
  }
}

// The threshold exactly reached is not exceeded: no puncture.
TEST(Piercing, ExactlyAtTheThresholdDoesNotPierce) {
  Patch patch;
  patch.press(0.4);
  const Vec3 b(1.0 / 3, 1.0 / 3, 1.0 / 3);
  const std::vector<Vec3> shaft = verticalShaft(patch.point(b));
  const ShaftView needle = view(shaft);
  const std::vector<collision::Contact> contacts = {patch.tipContact(b, shaft)};
  PiercingState st = makePiercingState(1);
  std::vector<Event> events;
  PiercingDef def;
  def.threshold = 1e9;
  updatePiercing(def, patch.model, patch.mesh.triangles, st, patch.state.x, patch.state.v, contacts, {&needle, 1}, 0,
                 events);
  def.threshold = st.tip_tension[0];
  updatePiercing(def, patch.model, patch.mesh.triangles, st, patch.state.x, patch.state.v, contacts, {&needle, 1}, 0,
                 events);
  EXPECT_TRUE(st.punctures.empty());
  EXPECT_NEAR(st.tip_tension[0], 0.4, 1e-8);
  def.threshold = std::nextafter(st.tip_tension[0], 0.0);
  updatePiercing(def, patch.model, patch.mesh.triangles, st, patch.state.x, patch.state.v, contacts, {&needle, 1}, 0,
                 events);
  EXPECT_EQ(st.punctures.size(), 1u);
}

// The side of the shaft pressing harder than the threshold does not pierce.
TEST(Piercing, OnlyTheTipPierces) {
  Patch patch;
  patch.press(2.0);
  const Vec3 b(0.2, 0.5, 0.3);
  // Shaft lying along z through the contact point: the contact is at its middle.
  const Vec3 c = patch.point(b);
  const std::vector<Vec3> shaft = {c - Vec3(0, 0, 3e-3), c - Vec3(0, 0, 1e-3), c + Vec3(0, 0, 1e-3),
                                   c + Vec3(0, 0, 3e-3)};
  const ShaftView needle = view(shaft);
  collision::Contact contact = patch.tipContact(b, shaft);
  contact.point_shape_W = c + Vec3(0, 0.2e-3, 0);
  PiercingState st = makePiercingState(1);
  std::vector<Event> events;
  updatePiercing(PiercingDef{}, patch.model, patch.mesh.triangles, st, patch.state.x, patch.state.v, {&contact, 1},
                 {&needle, 1}, 0, events);
  EXPECT_TRUE(st.punctures.empty());
  EXPECT_EQ(st.phase[0], TipPhase::kFree);
}

// A needle path that never meets tissue: a documented no-op.
TEST(Piercing, NoContactsIsANoOp) {
  Patch patch;
  const std::vector<Vec3> shaft = verticalShaft(Vec3(0, 0.05, 7.5e-3));
  const ShaftView needle = view(shaft, Vec3(0, -0.01, 0));
  PiercingState st = makePiercingState(1);
  std::vector<Event> events;
  Points3 f = Points3::Zero(3, patch.model.nodeCount());
  std::vector<ContactSpring> holds;
  std::vector<int> feature;
  applyShaftForces(PiercingDef{}, st, patch.state.x, patch.state.v, {&needle, 1}, 1e-3, f, holds, feature);
  updatePiercing(PiercingDef{}, patch.model, patch.mesh.triangles, st, patch.state.x, patch.state.v, {},
                 {&needle, 1}, 0, events);
  EXPECT_TRUE(st.punctures.empty());
  EXPECT_TRUE(events.empty());
  EXPECT_TRUE(holds.empty());
  EXPECT_EQ(f.norm(), 0.0);
}

// A hit within snap_distance of a vertex binds to that vertex: the hole moves at
// most snap_distance (here 0.05 mm) from where the tip hit.
TEST(Piercing, SnapsToANearbyNodeWithinTheSnapDistance) {
  Patch patch;
  patch.press(1.0);
  const Triangle& t = patch.mesh.triangles[patch.tri];
  const Vec3 corner = patch.state.x.col(t[1]);
  // 0.05 mm from vertex 1 toward the centroid.
  const Vec3 c = patch.point(Vec3(1.0 / 3, 1.0 / 3, 1.0 / 3));
  const double u = 0.05e-3 / (c - corner).norm();
  const Vec3 b(u / 3, 1.0 - 2.0 * u / 3, u / 3);
  const std::vector<Vec3> shaft = verticalShaft(patch.point(b));
  const ShaftView needle = view(shaft);
  const collision::Contact contact = patch.tipContact(b, shaft);
  PiercingState st = makePiercingState(1);
  std::vector<Event> events;
  PiercingDef def;
  def.threshold = 0.5;
  updatePiercing(def, patch.model, patch.mesh.triangles, st, patch.state.x, patch.state.v, {&contact, 1},
                 {&needle, 1}, 0, events);
  ASSERT_EQ(st.punctures.size(), 1u);
  EXPECT_TRUE(st.punctures[0].snapped);
  EXPECT_EQ(st.punctures[0].weights[1], 1.0);
  const double jump = (puncturePoint(st.punctures[0], patch.state.x) - contact.point_W).norm();
  EXPECT_NEAR(jump, 0.05e-3, 1e-12);
  EXPECT_LE(jump, def.snap_distance);
}

// The shaft tests' set-up: the patch pressed with 0.8 N and pierced at b by a vertical
// shaft (threshold 0.5 N), one puncture held.
class PiercedPatch : public ::testing::Test {
 protected:
  void SetUp() override {
    patch.press(0.8);
    shaft = verticalShaft(patch.point(b));
    def.threshold = 0.5;
    st = pierceAt(patch, def, shaft, b);
    ASSERT_EQ(st.punctures.size(), 1u);
  }
  Patch patch;
  const Vec3 b{0.3, 0.3, 0.4};
  std::vector<Vec3> shaft;
  PiercingDef def;
  PiercingState st;
};

// Friction: against the relative motion, equal and opposite, regularised, zero at rest.
// The hold: a linear transverse spring pulling the hole onto the shaft, no axial part.
TEST_F(PiercedPatch, ShaftFrictionAndHold) {
  const TissuePuncture& p = st.punctures[0];
  for (double speed : {0.0, 1e-4, 1e-3, 0.1, -0.1}) {
    // Needle moving down (-y, into the tissue) at `speed`; the tissue at rest.
    const ShaftView needle = view(shaft, Vec3(0, -speed, 0));
    Points3 f = Points3::Zero(3, patch.model.nodeCount());
    std::vector<ContactSpring> holds;
    std::vector<int> feature;
    applyShaftForces(def, st, patch.state.x, patch.state.v, {&needle, 1}, 1e-3, f, holds, feature);
    Vec3 on_tissue = Vec3::Zero();
    for (int i = 0; i < f.cols(); ++i) on_tissue += f.col(i);
    const double expected = def.friction * speed / std::sqrt(speed * speed + def.friction_speed * def.friction_speed);
    EXPECT_NEAR(on_tissue.y(), -expected, 1e-15) << speed;
    EXPECT_NEAR(on_tissue.x(), 0.0, 1e-15);
    EXPECT_NEAR((on_tissue + st.friction_on_needle_W[0]).norm(), 0.0, 1e-18);
    if (speed == 0.0) {
      EXPECT_EQ(on_tissue.norm(), 0.0);
    }
    if (std::abs(speed) == 0.1) {
      EXPECT_NEAR(std::abs(on_tissue.y()), def.friction, 1e-4 * def.friction);
    }
    // At each node by the puncture's weights.
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(f(1, p.nodes[k]), -expected * p.weights[k], 1e-15);

    ASSERT_EQ(holds.size(), 2u);
    EXPECT_EQ(feature, std::vector<int>(2, 7));
    // Displace the tissue sideways and along the shaft: only the sideways part is pulled back.
    Points3 x = patch.state.x;
    const Vec3 shift(0.1e-3, 0.2e-3, -0.05e-3);
    for (int k = 0; k < 3; ++k) x.col(p.nodes[k]) += shift;
    Vec3 hold_force = Vec3::Zero();
    for (const ContactSpring& s : holds) hold_force -= s.force(x) * s.normal_W;
    const Vec3 offset = puncturePoint(p, x) - closestShaftPoint(shaft, puncturePoint(p, x)).point_W;
    const Vec3 transverse(offset.x(), 0.0, offset.z());
    EXPECT_NEAR((hold_force + def.hold_stiffness * transverse).norm(), 0.0, 1e-12);
  }
}

// Implicit friction: one saturating spring per held puncture, anchored where the
// needle carries the hole over the step, whose force at the step's end is the
// regularised law F u / sqrt(u^2 + u0^2) of the relative speed over the step, never
// past F; read back, the needle gets the reaction and the law's slope as damping.
TEST_F(PiercedPatch, ImplicitShaftFrictionIsTheRegularisedLawAtTheStepsEnd) {
  const TissuePuncture& p = st.punctures[0];
  const double dt = 1e-3, speed = 3e-3, u0 = def.friction_speed;
  const ShaftView needle = view(shaft, Vec3(0, -speed, 0));  // down the shaft (tail to tip is -y)
  Points3 f = Points3::Zero(3, patch.model.nodeCount());
  std::vector<ContactSpring> holds, friction;
  std::vector<int> feature;
  applyShaftForces(def, st, patch.state.x, patch.state.v, {&needle, 1}, dt, f, holds, feature, &friction);
  EXPECT_EQ(f.norm(), 0.0);  // nothing explicit
  ASSERT_EQ(friction.size(), 1u);
  ASSERT_EQ(st.friction_loads.size(), 1u);
  EXPECT_EQ(holds.size(), 2u);
  for (double hole_speed : {0.0, 1e-3, 3e-3, 4e-3, 50e-3, -50e-3}) {
    // The hole's nodes moved down by dt * hole_speed over the step.
    Points3 x = patch.state.x;
    for (int k = 0; k < 3; ++k) x.col(p.nodes[k]) += Vec3(0, -dt * hole_speed, 0);
    const double u = speed - hole_speed;
    const double expected = def.friction * u / std::sqrt(u * u + u0 * u0);
    const ContactSpring& s = friction[0];
    const Vec3 on_tissue = -s.force(x) * s.normal_W;
    EXPECT_NEAR(on_tissue.y(), -expected, 1e-12 * def.friction) << hole_speed;  // along the needle's motion
    EXPECT_NEAR(on_tissue.x(), 0.0, 1e-15);
    EXPECT_LE(on_tissue.norm(), def.friction);
    readShaftFriction(st, friction, x, dt);
    EXPECT_NEAR((st.friction_loads[0].on_needle_W + on_tissue).norm(), 0.0, 1e-18);
    EXPECT_NEAR((st.friction_on_needle_W[0] + on_tissue).norm(), 0.0, 1e-18);
    const double slope = def.friction * u0 * u0 / std::pow(u * u + u0 * u0, 1.5);
    EXPECT_NEAR(st.friction_loads[0].damping_W(1, 1), slope, 1e-9 * slope) << hole_speed;
    EXPECT_NEAR(st.friction_loads[0].damping_W(0, 0), 0.0, 1e-15);
  }
  EXPECT_THROW(readShaftFriction(st, {}, patch.state.x, dt), InputError);
  EXPECT_THROW(applyShaftForces(def, st, patch.state.x, patch.state.v, {&needle, 1}, 0.0, f, holds, feature, &friction),
               InputError);
}

// Stability where the explicit law fails: a needle sliding at a steady 2 mm/s
// through a hole, its shaft along the vessel's axis (in the wall's plane, where the
// wall is stiff). Explicit, the friction's slope F / u0 (50 N s/m) on a node of a
// fraction of a milligram throws the hole's speed about from step to step: a period-2
// cycle whose friction flips sign each step. Implicit, the hole is drawn along until
// the wall holds the friction, its speed steadily to zero.
TEST(Piercing, ImplicitShaftFrictionDragsTheHoleWithoutAPeriodTwoCycle) {
  const double dt = 1e-3, speed = 2e-3;
  for (const bool implicit : {false, true}) {
    Patch patch;
    patch.press(0.8);
    const Vec3 b(0.3, 0.3, 0.4);
    PiercingDef def;
    def.threshold = 0.5;
    PiercingState st = pierceAt(patch, def, verticalShaft(patch.point(b)), b);
    ASSERT_EQ(st.punctures.size(), 1u);
    const TissuePuncture& p = st.punctures[0];
    patch.state.x = patch.model.rest_positions;  // pierced, the wall back at rest
    patch.state.f_ext.setZero();
    const Vec3 hole = patch.point(b);
    const std::vector<Vec3> shaft = {hole - Vec3(0, 0, 4e-3), hole - Vec3(0, 0, 2e-3), hole + Vec3(0, 0, 1e-3)};
    const ShaftView needle = view(shaft, Vec3(0, 0, speed));
    Integrator integrator(patch.model, IntegratorDef{});
    std::vector<double> hole_speed, drag;
    for (int step = 0; step < 100; ++step) {
      patch.state.f_ext.setZero();
      std::vector<ContactSpring> springs, friction;
      std::vector<int> feature;
      applyShaftForces(def, st, patch.state.x, patch.state.v, {&needle, 1}, dt, patch.state.f_ext, springs, feature,
                       implicit ? &friction : nullptr);
      springs.insert(springs.end(), friction.begin(), friction.end());
      const StepReport report = integrator.step(patch.model, patch.state, dt, springs);
      ASSERT_TRUE(report.stable && report.converged) << report.failure;
      if (implicit) readShaftFriction(st, friction, patch.state.x, dt);
      hole_speed.push_back(punctureVelocity(p, patch.state.v).z());
      drag.push_back(-st.friction_on_needle_W[0].z());  // on the tissue, along +z when dragging
    }
    int flips = 0;  // sign changes of the step-to-step change of the hole's speed, last 30 steps
    for (std::size_t k = hole_speed.size() - 30; k < hole_speed.size(); ++k) {
      const double d0 = hole_speed[k - 1] - hole_speed[k - 2], d1 = hole_speed[k] - hole_speed[k - 1];
      flips += d0 * d1 < 0.0;
    }
    if (!implicit) {
      // +-117 mm/s about the shaft's 2 mm/s, the friction +-F.
      EXPECT_GE(flips, 25) << "the explicit law is expected to cycle here";
      EXPECT_GT(std::abs(hole_speed.back() - hole_speed[hole_speed.size() - 2]), 10 * speed);
      continue;
    }
    EXPECT_LE(flips, 2);
    EXPECT_LT(std::abs(hole_speed.back()), 0.01 * speed);  // held by the wall
    for (double d : drag) EXPECT_LE(std::abs(d), def.friction * (1.0 + 1e-12));
    // The shaft slides past the held hole at u = 2 u0: 2 F / sqrt(5), along the needle.
    EXPECT_NEAR(drag.back(), 2.0 * def.friction / std::sqrt(5.0), 0.01 * def.friction);
  }
}

// A stuck needle (carried by its holes) drags nothing along its shaft: the holds
// stay, the friction goes, whatever its velocity.
TEST_F(PiercedPatch, AStuckNeedleHasHoldsButNoShaftFriction) {
  ShaftView needle = view(shaft, Vec3(0, -0.1, 0));
  needle.stuck = true;
  Points3 f = Points3::Zero(3, patch.model.nodeCount());
  std::vector<ContactSpring> holds;
  std::vector<int> feature;
  applyShaftForces(def, st, patch.state.x, patch.state.v, {&needle, 1}, 1e-3, f, holds, feature);
  EXPECT_EQ(f.norm(), 0.0);
  EXPECT_EQ(st.friction_on_needle_W[0].norm(), 0.0);
  EXPECT_TRUE(st.friction_loads.empty());
  EXPECT_EQ(holds.size(), 2u);
}

Vec3 rotated(const Mat3& R, const Vec3& c, const Vec3& t, const Vec3& p) { return c + R * (p - c) + t; }

// The rigid motion carrying stuck shaft points onto their holes: exact for a rigid
// motion of the holes (three points fix it), translation only for one hole, and for
// two no turn about the line through them (the holds do not fix it).
TEST(CarriedMotion, RecoversARigidMotionOfTheHoles) {
  const std::vector<Vec3> points = {Vec3(1e-3, 2e-3, 0.5e-3), Vec3(-2e-3, 1e-3, 1e-3), Vec3(0.5e-3, -1.5e-3, -1e-3)};
  Vec3 centre = Vec3::Zero();
  for (const Vec3& p : points) centre += p / 3.0;
  const Vec3 axis = Vec3(0.3, -0.5, 0.8).normalized();
  for (double angle : {0.0, 1e-4, 1e-2, 0.1}) {
    const Mat3 R = Eigen::AngleAxisd(angle, axis).toRotationMatrix();
    const Vec3 t(20e-6, -35e-6, 5e-6);
    std::vector<Vec3> holes;
    for (const Vec3& p : points) holes.push_back(rotated(R, centre, t, p));
    const CarriedMotion m = carriedMotion(points, holes, 4);
    EXPECT_NEAR((m.centre_W - centre).norm(), 0.0, 1e-18);
    EXPECT_NEAR((m.translation_W - t).norm(), 0.0, 1e-12) << angle;
    EXPECT_NEAR((m.rotation_W - angle * axis).norm(), 0.0, 1e-9 + 1e-9 * angle) << angle;
    EXPECT_LT(m.residual, 1e-12) << angle;
  }
}

TEST(CarriedMotion, OneHoleTranslatesAndTwoDoNotTurnAboutTheirLine) {
  const Vec3 p(1e-3, 2e-3, 3e-3), shift(-40e-6, 10e-6, 25e-6);
  const std::vector<Vec3> one = {p}, one_hole = {p + shift};
  const CarriedMotion a = carriedMotion(one, one_hole);
  EXPECT_NEAR((a.translation_W - shift).norm(), 0.0, 1e-12);
  EXPECT_LT(a.rotation_W.norm(), 1e-15);
  EXPECT_LT(a.residual, 1e-12);
  // Two holes, moved by a turn of 0.01 rad about an axis across their line plus a shift.
  const std::vector<Vec3> two = {Vec3(-2e-3, 0, 0), Vec3(2e-3, 0, 0)};
  const Mat3 R = Eigen::AngleAxisd(0.01, Vec3::UnitZ()).toRotationMatrix();
  const std::vector<Vec3> holes = {rotated(R, Vec3::Zero(), shift, two[0]), rotated(R, Vec3::Zero(), shift, two[1])};
  const CarriedMotion b = carriedMotion(two, holes, 4);
  EXPECT_LT(b.residual, 1e-12);
  EXPECT_NEAR(b.rotation_W.x(), 0.0, 1e-9);  // about their own line: nothing fixes it, none is made
  EXPECT_NEAR(b.rotation_W.z(), 0.01, 1e-9);
  EXPECT_NEAR((b.translation_W - shift).norm(), 0.0, 1e-12);
  // Holes farther apart than the points (the wall stretched between them): the
  // least-squares pose centres the points between the holes.
  const std::vector<Vec3> apart = {Vec3(-2.01e-3, 0, 0), Vec3(2.01e-3, 0, 0)};
  const CarriedMotion c = carriedMotion(two, apart);
  EXPECT_NEAR(c.translation_W.norm(), 0.0, 1e-15);
  EXPECT_NEAR(c.rotation_W.norm(), 0.0, 1e-12);
  EXPECT_NEAR(c.residual, 1e-5, 1e-12);
}

// The tail passing the hole releases it (kExit), once; its contacts push again.
TEST(Piercing, ReleasedWhenTheTailPasses) {
  Patch patch;
  patch.press(0.8);
  const Vec3 b(0.3, 0.3, 0.4);
  PiercingDef def;
  def.threshold = 0.5;
  PiercingState st = makePiercingState(1);
  std::vector<Event> events;
  {
    const std::vector<Vec3> shaft = verticalShaft(patch.point(b));
    const ShaftView needle = view(shaft);
    const collision::Contact contact = patch.tipContact(b, shaft);
    updatePiercing(def, patch.model, patch.mesh.triangles, st, patch.state.x, patch.state.v, {&contact, 1},
                   {&needle, 1}, 0, events);
    ASSERT_EQ(st.punctures.size(), 1u);
  }
  const Vec3 hole = puncturePoint(st.punctures[0], patch.state.x);
  // Needle pushed down until its tail is 0.1 mm above the hole, then 0.1 mm below.
  for (double tail_height : {1e-3, 0.1e-3, -0.1e-3, -1e-3}) {
    const std::vector<Vec3> shaft = verticalShaft(hole + Vec3(0, tail_height - 4e-3, 0));
    const ShaftView needle = view(shaft);
    events.clear();
    updatePiercing(def, patch.model, patch.mesh.triangles, st, patch.state.x, patch.state.v, {}, {&needle, 1}, 1.0,
                   events);
    if (tail_height > 0) {
      EXPECT_EQ(st.punctures[0].needle, 0);
      EXPECT_TRUE(st.released_this_step.empty());
    } else if (tail_height == -0.1e-3) {
      EXPECT_EQ(st.punctures[0].needle, -1);
      EXPECT_EQ(st.released_this_step, std::vector<int>{0});
      ASSERT_EQ(events.size(), 1u);
      EXPECT_EQ(events[0].kind, EventKind::kExit);
    } else {
      EXPECT_TRUE(st.released_this_step.empty());
      EXPECT_TRUE(events.empty());
    }
  }
  const std::vector<Vec3> shaft = verticalShaft(hole);
  const ShaftView needle = view(shaft);
  std::vector<collision::Contact> contacts = {patch.tipContact(b, shaft)};
  EXPECT_EQ(dropContactsAtPunctures(def, st, patch.state.x, {&needle, 1}, contacts), 0);
  EXPECT_EQ(contacts.size(), 1u);
}

}  // namespace
}  // namespace sutura::tissue
