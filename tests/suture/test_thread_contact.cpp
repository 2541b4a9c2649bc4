// Thread-tissue contact response: a slack span and a free tail hanging onto a flat
// box face come to rest on it (penetration within tolerance, links exact to
// round-off after every step); with a detector that finds nothing the step is bit
// for bit the one without; a taut span through tissue is counted, never moved; links
// through a hole excluded by the caller give no contact; bad input names the field.
#include <sutura/collision/collision_world.hpp>
#include <sutura/collision/thread_contact.hpp>
#include <sutura/suture/thread_contact.hpp>
#include <sutura/tissue/vessel.hpp>

#include "suture_test_util.hpp"
#include "support/box_surface.hpp"
#include "support/where_of.hpp"

#include <cstring>
#include <functional>
#include <limits>
#include <string>

namespace sutura::suture {
namespace {

using testing::expectInvariants;
using testing::linkRoundOff;
using testing::worstLinkError;

// A tissue block whose top face is z = 0, 30 x 30 mm, 10 mm deep; 2.5 mm triangles.
struct Block {
  test::BoxSurface box = test::boxSurface(Vec3(0, 0, -5e-3), Vec3(15e-3, 15e-3, 5e-3), 12);
  collision::CollisionWorld world{box.x, box.triangles};
  collision::ThreadCollision collider;
  collision::ThreadContactOutput out;
  std::vector<std::uint8_t> mask;
  std::vector<Vec3> holes;    // links within hole_reach of one are left out
  double hole_reach = 0.5e-3;  // m
  int queries = 0;

  ThreadContactDetector detector(double radius) {
    return [this, radius](const Points3& x, std::vector<collision::ThreadContact>& contacts) {
      mask.assign(x.cols() - 1, 0);
      for (int k = 0; k + 1 < x.cols(); ++k) {
        for (const Vec3& q : holes) {
          const Vec3 a = x.col(k), d = Vec3(x.col(k + 1)) - a;
          const double t = std::clamp((q - a).dot(d) / std::max(d.squaredNorm(), 1e-300), 0.0, 1.0);
          if ((a + t * d - q).norm() <= hole_reach) mask[k] = 1;
        }
      }
      collider.query(world, box.x, box.triangles, {x, radius, mask}, out);
      contacts = out.contacts;
      ++queries;
    };
  }
  // The deepest penetration of the thread's capsules into the face, every link but the
  // excluded ones, by brute force.
  double penetration(const Points3& x, double radius) {
    std::vector<collision::ThreadContact> all;
    detector(radius)(x, all);  // refreshes the mask
    collision::findThreadContacts(box.x, box.triangles, {x, radius, mask}, 0.0, all);
    double worst = 0.0;
    for (const collision::ThreadContact& c : all) worst = std::max(worst, -c.signed_distance);
    return worst;
  }
};

SutureDef hangingDef() {
  SutureDef def;
  def.link_count = 40;
  def.link_length = 0.5e-3;
  def.total_length = 20e-3;
  def.gravity = Vec3(0, 0, -9.81);
  return def;
}

// Needle at (-8, 0, 1) mm, holes at (-4, 0, 1) and (4, 0, 1) mm: a taut needle span,
// then 14 mm of thread over the 8 mm between the holes, which sags ~4.5 mm (through
// the face 1 mm below), then a 2 mm tail that hangs onto the face.
struct Hanging {
  SutureModel model = makeModel(hangingDef());
  SutureState state;
  SutureInput input;
  Hanging() {
    const Vec3 needle(-8e-3, 0, 1e-3);
    state = makeState(model, needle, Vec3::UnitX());
    addPuncture(model, state, Vec3(-4e-3, 0, 1e-3), 4e-3);
    addPuncture(model, state, Vec3(4e-3, 0, 1e-3), 18e-3);
    input.needle_point_W = needle;
    input.puncture_points_W = {Vec3(-4e-3, 0, 1e-3), Vec3(4e-3, 0, 1e-3)};
  }
};

TEST(ThreadContactResponse, SlackSpanAndTailComeToRestOnAFlatFace) {
  // Without contact the span sags through the face: what the response must undo.
  Hanging free;
  std::vector<Event> events;
  for (int k = 0; k < 300; ++k) step(free.model, free.state, free.input, events);
  EXPECT_LT(free.state.x_W.row(2).minCoeff(), -3e-3);

  Block block;
  block.holes = {Vec3(-4e-3, 0, 1e-3), Vec3(4e-3, 0, 1e-3)};
  Hanging h;
  const double r = h.model.thread_radius;
  h.input.detect_contacts = block.detector(r);
  int steps_in_contact = 0;
  for (int k = 0; k < 300; ++k) {
    step(h.model, h.state, h.input, events);
    // After every whole step: links exact, no span longer than its thread, out of
    // the face to within the response's tolerance.
    expectInvariants(h.model, h.state);
    ASSERT_TRUE(h.state.x_W.allFinite());
    const ThreadContactReport& rep = h.state.contact;
    steps_in_contact += rep.contacts > 0;
    EXPECT_TRUE(rep.resolved) << "step " << k;
    EXPECT_EQ(rep.taut_contacts, 0) << "step " << k;
    EXPECT_EQ(rep.runs_reverted, 0) << "step " << k;
    EXPECT_LE(rep.passes, h.model.contact.max_passes);
    if (k % 10 == 0) {
      EXPECT_LE(block.penetration(h.state.x_W, r), h.model.contact.tolerance * r) << "step " << k;
    }
  }
  EXPECT_EQ(steps_in_contact, 300);  // the catenary is placed anew each step and sags through again
  EXPECT_EQ(h.state.warning_count, 0);
  EXPECT_EQ(h.state.unresolved_contact_steps, 0);
  // The final state: measured penetration, and the thread resting on the face: the
  // span (nodes 9..35) swung about its chord until its lowest node touches it at one
  // radius (plus the skin), the tail (37..40) lying on it.
  const double pen = block.penetration(h.state.x_W, r);
  double span_low = 1.0, tail_low = 1.0;
  for (int i = 9; i <= 35; ++i) span_low = std::min(span_low, h.state.x_W(2, i));
  for (int i = 37; i <= 40; ++i) tail_low = std::min(tail_low, h.state.x_W(2, i));
  std::printf("resting on the face: penetration %.3g um (r = %.1f um), lowest span node %.4g um up, lowest tail "
              "node %.4g um up, %d passes, %d nodes moved, link error %.3g m\n",
              pen * 1e6, r * 1e6, span_low * 1e6, tail_low * 1e6, h.state.contact.passes, h.state.contact.nodes_moved,
              worstLinkError(h.model, h.state));
  EXPECT_LE(pen, 0.1 * r);
  EXPECT_GE(span_low, 0.9 * r);
  EXPECT_LE(span_low, (1.0 + h.model.contact.skin) * r + 1e-9);
  EXPECT_GE(tail_low, 0.9 * r);
  EXPECT_LE(tail_low, 2.0 * r);
  // It swung aside, not up: the span's lowest node is still far below its holes.
  EXPECT_LT(span_low, 1e-3 - 0.5e-3);
  EXPECT_LE(worstLinkError(h.model, h.state), linkRoundOff(h.state));
}

// The curved case: a slack span between two holes 0.5 mm above the top of the vessel
// (r = 3 mm, gravity -y) sags 1.7 mm, through the wall, and the tail hangs from the
// second hole onto it; the span must swing clear of the cylinder and the tail drape over
// it, with several passes where a plane of one triangle does not hold for the next.
TEST(ThreadContactResponse, SpanAndTailClearTheVesselWall) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  collision::CollisionWorld world(mesh.vertices, mesh.triangles);
  collision::ThreadCollision collider;
  collision::ThreadContactOutput out;
  std::vector<Vec3> holes{Vec3(0, 3.5e-3, 28e-3), Vec3(0, 3.5e-3, 32e-3)};
  std::vector<std::uint8_t> mask;
  auto maskOf = [&](const Points3& x) {
    mask.assign(x.cols() - 1, 0);
    for (int k = 0; k + 1 < x.cols(); ++k)
      for (const Vec3& q : holes) {
        const Vec3 a = x.col(k), d = Vec3(x.col(k + 1)) - a;
        const double t = std::clamp((q - a).dot(d) / d.squaredNorm(), 0.0, 1.0);
        if ((a + t * d - q).norm() <= 0.5e-3) mask[k] = 1;
      }
  };
  SutureDef def;
  def.link_count = 30;
  def.link_length = 0.5e-3;
  def.total_length = 15e-3;
  def.gravity = Vec3(0, -9.81, 0);
  const SutureModel model = makeModel(def);
  const double r = model.thread_radius;
  const Vec3 needle(0, 3.5e-3, 24e-3);
  SutureState st = makeState(model, needle, Vec3::UnitZ());
  addPuncture(model, st, holes[0], 4e-3);
  addPuncture(model, st, holes[1], 10e-3);
  SutureInput in;
  in.needle_point_W = needle;
  in.puncture_points_W = holes;
  in.detect_contacts = [&](const Points3& x, std::vector<collision::ThreadContact>& contacts) {
    maskOf(x);
    collider.query(world, mesh.vertices, mesh.triangles, {x, r, mask}, out);
    contacts = out.contacts;
  };
  std::vector<Event> ev;
  int max_passes = 0, in_contact = 0;
  double worst = 0.0;
  for (int k = 0; k < 200; ++k) {
    step(model, st, in, ev);
    expectInvariants(model, st);
    max_passes = std::max(max_passes, st.contact.passes);
    in_contact += st.contact.contacts > 0;
    EXPECT_EQ(st.contact.taut_contacts, 0) << "step " << k;
    EXPECT_EQ(st.contact.runs_reverted, 0) << "step " << k;
    std::vector<collision::ThreadContact> all;
    maskOf(st.x_W);
    collision::findThreadContacts(mesh.vertices, mesh.triangles, {st.x_W, r, mask}, 0.0, all);
    for (const collision::ThreadContact& c : all) worst = std::max(worst, -c.signed_distance);
  }
  std::printf("vessel: %d of 200 steps in contact, up to %d passes, worst penetration left %.3g um, "
              "unresolved steps %d\n", in_contact, max_passes, worst * 1e6, st.unresolved_contact_steps);
  EXPECT_EQ(in_contact, 200);
  EXPECT_EQ(st.unresolved_contact_steps, 0);
  EXPECT_LE(worst, model.contact.tolerance * r);
  // The holes are outside the wall, so all of the thread stays outside it.
  for (int i = 0; i <= 30; ++i) EXPECT_GT(std::hypot(st.x_W(0, i), st.x_W(1, i)), 3e-3 - 0.2e-3) << "node " << i;
}

TEST(ThreadContactResponse, ADetectorThatFindsNothingLeavesTheStepBitIdentical) {
  SutureScene plain = runningStitch();
  SutureScene with = plain;
  // The block far below the stitch: queried every step, never in contact.
  Block block;
  int found = 0;
  with.input.detect_contacts = [&](const Points3& x, std::vector<collision::ThreadContact>& out) {
    Points3 shifted = x;
    shifted.row(2).array() += 1.0;  // a metre above the block
    block.detector(with.model.thread_radius)(shifted, out);
    found += static_cast<int>(out.size());
  };
  std::vector<Event> ev_plain, ev_with;
  for (int k = 0; k < 400; ++k) {
    const Vec3 v(-20e-3, 0.0, 10e-3);
    plain.input.needle_point_W += v * plain.input.dt;
    with.input.needle_point_W += v * with.input.dt;
    step(plain.model, plain.state, plain.input, ev_plain);
    step(with.model, with.state, with.input, ev_with);
    ASSERT_EQ(std::memcmp(plain.state.x_W.data(), with.state.x_W.data(), sizeof(double) * plain.state.x_W.size()), 0)
        << "step " << k;
    ASSERT_EQ(plain.state.tension.tension, with.state.tension.tension) << "step " << k;
    EXPECT_EQ(with.state.contact.contacts, 0);
  }
  EXPECT_EQ(found, 0);
  EXPECT_EQ(block.queries, 400);
  EXPECT_EQ(ev_plain.size(), ev_with.size());
}

// A thread leaving the needle point along `direction`, through one hole, the
// needle held where it is.
SutureScene throughOneHole(const SutureModel& model, const Vec3& needle, const Vec3& direction, const Vec3& hole) {
  SutureScene sc{model, makeState(model, needle, direction), {}};
  addPuncture(model, sc.state, hole, (hole - needle).norm());
  sc.input.needle_point_W = needle;
  sc.input.puncture_points_W = {hole};
  return sc;
}

TEST(ThreadContactResponse, ATautSpanThroughTissueIsCountedNotMoved) {
  // Needle and holes above the face; the taut needle span dives through the block's
  // top face between its ends (the needle 1 mm below the face, the hole 1 mm above).
  SutureDef def = hangingDef();
  const SutureModel model = makeModel(def);
  const Vec3 needle(-6e-3, 0, -1e-3), hole(0, 0, 1e-3);
  SutureScene plain = throughOneHole(model, needle, Vec3::UnitX(), hole), with = plain;
  Block block;
  block.holes = {hole};
  with.input.detect_contacts = block.detector(model.thread_radius);
  std::vector<Event> ev;
  for (int k = 0; k < 5; ++k) {
    step(plain.model, plain.state, plain.input, ev);
    step(with.model, with.state, with.input, ev);
    ASSERT_TRUE(with.state.problem.span_taut[0]);
    // The needle span's nodes lie on its chord, as without contact.
    for (int i = 0; i <= 12; ++i) EXPECT_EQ(with.state.x_W.col(i), plain.state.x_W.col(i)) << "node " << i;
    EXPECT_GT(with.state.contact.taut_contacts, 0);
    expectInvariants(with.model, with.state);
  }
  EXPECT_EQ(with.state.taut_contact_steps, 5);
  EXPECT_GE(with.state.warning_count, 5);
}

TEST(ThreadContactResponse, LinksThroughAnExcludedHoleGiveNoContact) {
  // A hole in the top face itself: the thread comes down to it from the needle and its
  // tail hangs below the face, inside the block. The links within 0.5 mm of the hole
  // are excluded; no other link is near the face.
  SutureDef def = hangingDef();
  def.link_count = 20;
  def.total_length = 10e-3;  // 5 mm above the face, 5 mm below, inside the 10 mm block
  const SutureModel model = makeModel(def);
  const Vec3 needle(0, 0, 5e-3), hole(0.3e-3, 0.2e-3, 0.0);
  SutureScene plain = throughOneHole(model, needle, Vec3(0, 0, -1), hole), with = plain;
  Block block;
  block.holes = {hole};
  with.input.detect_contacts = block.detector(model.thread_radius);
  std::vector<Event> ev;
  for (int k = 0; k < 50; ++k) {
    step(plain.model, plain.state, plain.input, ev);
    step(with.model, with.state, with.input, ev);
    EXPECT_TRUE(with.state.contacts.empty()) << "step " << k;
    ASSERT_EQ(std::memcmp(plain.state.x_W.data(), with.state.x_W.data(), sizeof(double) * plain.state.x_W.size()), 0);
  }
  // Without the exclusion the links through the hole do touch the face.
  block.hole_reach = 0.0;
  block.holes.clear();
  std::vector<collision::ThreadContact> contacts;
  block.detector(model.thread_radius)(with.state.x_W, contacts);
  EXPECT_FALSE(contacts.empty());
  for (const collision::ThreadContact& c : contacts) EXPECT_LT(with.state.x_W.col(c.link).norm(), 2e-3);
}

using test::whereOf;

TEST(ThreadContactResponse, BadInputNamesTheField) {
  Points3 x = Points3::Zero(3, 5);
  for (int i = 0; i < 5; ++i) x(0, i) = 1e-3 * i;
  collision::ThreadContact c;
  c.link = 1;
  c.signed_distance = -1e-5;
  std::vector<collision::ThreadContact> contacts{c};
  const ThreadContactDetector none = [](const Points3&, std::vector<collision::ThreadContact>& out) { out.clear(); };
  const FreeRun tail{1, 4, Vec3::Zero(), Vec3::Zero(), 1e-3, 0.0, false};
  auto respond = [&](ThreadContactResponseDef def, const Points3& prev, FreeRun run) {
    return whereOf([&] {
      Points3 y = x;
      std::vector<collision::ThreadContact> cs = contacts;
      respondToContacts(def, 1e-4, 1e-3, std::span<const FreeRun>(&run, 1), prev, y, cs, none);
    });
  };
  EXPECT_EQ(respond({}, x, tail), "accepted");
  EXPECT_EQ(respond({0}, x, tail), "ThreadContactResponseDef::max_passes");
  EXPECT_EQ(respond({4, -1}, x, tail), "ThreadContactResponseDef::projection_iterations");
  EXPECT_EQ(respond({4, 8, -0.1}, x, tail), "ThreadContactResponseDef::skin");
  EXPECT_EQ(respond({4, 8, 0.05, std::numeric_limits<double>::quiet_NaN()}, x, tail),
            "ThreadContactResponseDef::tolerance");
  EXPECT_EQ(respond({4, 8, 0.05, 0.25, -1}, x, tail), "ThreadContactResponseDef::run_links");
  EXPECT_EQ(respond({}, x.leftCols(4), tail), "respondToContacts::x_prev_W");
  EXPECT_EQ(respond({}, x, FreeRun{2, 4, Vec3::Zero(), Vec3::Zero(), 1e-3, 0.0, false}), "respondToContacts::runs");
  // Bad thread geometry reaching detection through a step names the detector's field.
  Block block;
  Hanging h;
  h.input.detect_contacts = block.detector(-1.0);
  std::vector<Event> ev;
  EXPECT_EQ(whereOf([&] { step(h.model, h.state, h.input, ev); }), "ThreadGeometry::radius");
}

}  // namespace
}  // namespace sutura::suture
