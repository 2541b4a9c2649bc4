// Thread-tissue detection against brute force: the same records (link, triangle,
// barycentric, points, normals, signed distance, side) as every link against every
// triangle with capsuleTriangle, on the vessel, for a thread weaving in and out of the
// wall, with and without a margin, for several chunk sizes, after the tissue moves;
// excluded links give no contact; analytic cases; bad input names the field.
#include <sutura/collision/capsule_triangle.hpp>
#include <sutura/collision/collision_world.hpp>
#include <sutura/collision/thread_contact.hpp>
#include <sutura/tissue/vessel.hpp>

#include "support/box_surface.hpp"
#include "support/where_of.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <vector>

namespace sutura::collision {
namespace {

constexpr double kRadius = 0.085e-3;  // m, a 4-0 thread

// 100 links of 0.5 mm winding around the vessel's axis with its distance from the
// axis swinging 0.6 mm either side of the wall (r = 3 mm), so links cross the wall
// both ways, lie along it and pass near it; small random jitter breaks symmetry.
Points3 weavingThread(int links, std::uint32_t seed, double z0 = 10e-3) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-0.05e-3, 0.05e-3);
  Points3 x(3, links + 1);
  Vec3 p(3e-3, 0.0, z0);
  x.col(0) = p;
  for (int i = 1; i <= links; ++i) {
    const double phi = 0.12 * i;
    const double r = 3e-3 + 0.6e-3 * std::sin(0.35 * i);
    const Vec3 target(r * std::cos(phi), r * std::sin(phi), z0 + 0.3e-3 * i);
    Vec3 d = target - p + Vec3(jitter(rng), jitter(rng), jitter(rng));
    p += 0.5e-3 * d.normalized();  // every link exactly 0.5 mm long, up to round-off
    x.col(i) = p;
  }
  return x;
}

void expectSame(const std::vector<ThreadContact>& got, const std::vector<ThreadContact>& want, const std::string& what) {
  ASSERT_EQ(got.size(), want.size()) << what;
  for (std::size_t i = 0; i < got.size(); ++i) {
    const ThreadContact &g = got[i], &w = want[i];
    EXPECT_EQ(g.link, w.link) << what << " #" << i;
    EXPECT_EQ(g.triangle, w.triangle) << what << " #" << i;
    // The same kernel on the same doubles: bit-identical, not merely close.
    EXPECT_EQ(g.signed_distance, w.signed_distance) << what << " #" << i;
    EXPECT_EQ(g.barycentric, w.barycentric) << what << " #" << i;
    EXPECT_EQ(g.point_W, w.point_W) << what << " #" << i;
    EXPECT_EQ(g.point_thread_W, w.point_thread_W) << what << " #" << i;
    EXPECT_EQ(g.normal_W, w.normal_W) << what << " #" << i;
    EXPECT_EQ(g.triangle_normal_W, w.triangle_normal_W) << what << " #" << i;
    EXPECT_EQ(g.core_crosses, w.core_crosses) << what << " #" << i;
    EXPECT_EQ(g.region, w.region) << what << " #" << i;
    EXPECT_EQ(g.side, w.side) << what << " #" << i;
  }
}

// The plainest reference: a double loop over links and triangles, no helper of the
// library but the kernel.
std::vector<ThreadContact> allPairs(const Points3& p_WV, const std::vector<Triangle>& tris, const Points3& nodes,
                                    double radius, double margin, const std::vector<std::uint8_t>& mask = {}) {
  std::vector<ThreadContact> out;
  for (int k = 0; k + 1 < nodes.cols(); ++k) {
    if (!mask.empty() && mask[k]) continue;
    for (int t = 0; t < static_cast<int>(tris.size()); ++t) {
      const TriangleGeom g{p_WV.col(tris[t][0]), p_WV.col(tris[t][1]), p_WV.col(tris[t][2])};
      const TriangleContact c = capsuleTriangle({nodes.col(k), nodes.col(k + 1), radius}, g);
      if (c.signed_distance > margin) continue;
      ThreadContact r;
      r.link = k;
      r.triangle = t;
      r.signed_distance = c.signed_distance;
      out.push_back(r);
    }
  }
  return out;
}

TEST(ThreadContact, EqualsBruteForceOnTheVesselForEveryChunkSizeAndMargin) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorld world(mesh.vertices, mesh.triangles);
  int total = 0;
  for (std::uint32_t seed : {1u, 2u, 3u}) {
    const Points3 x = weavingThread(100, seed);
    for (double margin : {0.0, 0.2e-3}) {
      std::vector<ThreadContact> brute;
      findThreadContacts(mesh.vertices, mesh.triangles, {x, kRadius}, margin, brute);
      // The library's brute force is the plain double loop.
      const std::vector<ThreadContact> loop = allPairs(mesh.vertices, mesh.triangles, x, kRadius, margin);
      ASSERT_EQ(brute.size(), loop.size());
      for (std::size_t i = 0; i < loop.size(); ++i) {
        EXPECT_EQ(brute[i].link, loop[i].link);
        EXPECT_EQ(brute[i].triangle, loop[i].triangle);
        EXPECT_EQ(brute[i].signed_distance, loop[i].signed_distance);
      }
      for (int per : {1, 5, 12, 16, 100, 1000}) {
        ThreadCollision tc({per, margin});
        ThreadContactOutput out;
        tc.query(world, mesh.vertices, mesh.triangles, {x, kRadius}, out);
        expectSame(out.contacts, brute, "seed " + std::to_string(seed) + " per " + std::to_string(per));
        EXPECT_EQ(out.profile.contacts, static_cast<int>(brute.size()));
        EXPECT_EQ(out.profile.chunks, (100 + per - 1) / per);
      }
      total += static_cast<int>(brute.size());
      // The weave really crosses the wall: some links pass through it, some only touch.
      int crossing = 0;
      for (const ThreadContact& c : brute) crossing += c.core_crosses;
      EXPECT_GT(crossing, 0);
      EXPECT_LT(crossing, static_cast<int>(brute.size()));
    }
  }
  EXPECT_GT(total, 100);
}

TEST(ThreadContact, EqualsBruteForceAfterTheTissueMovesAndTheThreadMoves) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorld world(mesh.vertices, mesh.triangles);
  ThreadCollision tc;  // one object over many queries: its proxies move, never rebuilt
  ThreadContactOutput out;
  std::vector<ThreadContact> brute;
  Points3 p = mesh.vertices;
  for (int step = 0; step < 40; ++step) {
    // The wall swells, bends and drifts: up to ~0.8 mm, more than the broad-phase slack.
    const double a = 0.02 * step;
    for (int v = 0; v < p.cols(); ++v) {
      const Vec3 r = mesh.vertices.col(v);
      const double swell = 1.0 + 0.15 * std::sin(a + 300.0 * r.z());
      p.col(v) = Vec3(swell * r.x() + 0.3e-3 * std::sin(a) , swell * r.y(), r.z() + 0.2e-3 * a);
    }
    world.refit(p);
    const Points3 x = weavingThread(100, 7u + step % 3, 10e-3 + 0.05e-3 * step);
    tc.query(world, p, mesh.triangles, {x, kRadius}, out);
    findThreadContacts(p, mesh.triangles, {x, kRadius}, 0.0, brute);
    expectSame(out.contacts, brute, "step " + std::to_string(step));
    EXPECT_GT(brute.size(), 0u);
    // The thread moves again over the same tissue (a response's re-detection): the
    // tissue's boxes are kept, the answer is still the brute force's.
    const Points3 y = weavingThread(100, 20u + step, 10.2e-3 + 0.05e-3 * step);
    tc.query(world, p, mesh.triangles, {y, kRadius}, out, true);
    findThreadContacts(p, mesh.triangles, {y, kRadius}, 0.0, brute);
    expectSame(out.contacts, brute, "step " + std::to_string(step) + ", tissue unchanged");
  }
  // The query answers for the positions it is given, whatever the world's last refit.
  const Points3 x = weavingThread(100, 11u);
  tc.query(world, mesh.vertices, mesh.triangles, {x, kRadius}, out);
  findThreadContacts(mesh.vertices, mesh.triangles, {x, kRadius}, 0.0, brute);
  expectSame(out.contacts, brute, "unrefit world");
}

TEST(ThreadContact, ExcludedLinksGiveNoContactAndTheRestAreUnchanged) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorld world(mesh.vertices, mesh.triangles);
  const Points3 x = weavingThread(100, 5u);
  std::vector<ThreadContact> all;
  findThreadContacts(mesh.vertices, mesh.triangles, {x, kRadius}, 0.0, all);
  // Exclude every link that crosses the wall (as a caller excludes the links through
  // its punctures and their neighbourhood), and a whole chunk's worth at the start.
  std::vector<std::uint8_t> mask(100, 0);
  for (const ThreadContact& c : all)
    if (c.core_crosses) mask[c.link] = 1;
  for (int k = 0; k < 12; ++k) mask[k] = 1;
  ThreadCollision tc;
  ThreadContactOutput out;
  tc.query(world, mesh.vertices, mesh.triangles, {x, kRadius, mask}, out);
  std::vector<ThreadContact> want;
  for (const ThreadContact& c : all)
    if (!mask[c.link]) want.push_back(c);
  expectSame(out.contacts, want, "masked");
  ASSERT_GT(want.size(), 0u);
  ASSERT_LT(want.size(), all.size());
  for (const ThreadContact& c : out.contacts) EXPECT_FALSE(mask[c.link]) << "link " << c.link;
  // Every link excluded: nothing at all, and the chunks count none.
  std::vector<std::uint8_t> every(100, 1);
  tc.query(world, mesh.vertices, mesh.triangles, {x, kRadius, every}, out);
  EXPECT_TRUE(out.contacts.empty());
  EXPECT_EQ(out.profile.chunks, 0);
  EXPECT_EQ(out.profile.pairs, 0);
}

// A flat face at z = 0 (the top of a box), links above, on and through it.
TEST(ThreadContact, AnalyticCasesOnAFlatFace) {
  const test::BoxSurface box = test::boxSurface(Vec3(0, 0, -5e-3), Vec3(5e-3, 5e-3, 5e-3), 4);
  CollisionWorld world(box.x, box.triangles);
  ThreadCollision tc({12, 0.1e-3});
  ThreadContactOutput out;
  for (const Vec3& offset : {Vec3(0, 0, 0), Vec3(0.37e-3, -1.1e-3, 0)}) {
    // A level link 50 um above the face: signed distance 50 um - r, normal +z, front.
    Points3 x(3, 2);
    x.col(0) = offset + Vec3(-0.3e-3, 0.2e-3, 50e-6);
    x.col(1) = offset + Vec3(0.3e-3, 0.2e-3, 50e-6);
    tc.query(world, box.x, box.triangles, {x, kRadius}, out);
    ASSERT_FALSE(out.contacts.empty());
    double nearest = std::numeric_limits<double>::infinity();
    for (const ThreadContact& c : out.contacts) {
      // Triangles beside the ones under the link are met at an edge, with a tilted
      // normal and a larger gap; those under it straight below.
      nearest = std::min(nearest, c.signed_distance);
      EXPECT_GE(c.signed_distance, 50e-6 - kRadius - 1e-15);
      EXPECT_LE(c.signed_distance, 0.1e-3);
      EXPECT_NEAR((c.triangle_normal_W - Vec3::UnitZ()).norm(), 0.0, 1e-12);
      EXPECT_EQ(c.side, Side::kFront);
      EXPECT_FALSE(c.core_crosses);
      EXPECT_NEAR(c.point_W.z(), 0.0, 1e-15);
      if (c.region != TriangleRegion::kFace) continue;
      EXPECT_NEAR(c.signed_distance, 50e-6 - kRadius, 1e-15);
      EXPECT_NEAR((c.normal_W - Vec3::UnitZ()).norm(), 0.0, 1e-12);
    }
    EXPECT_NEAR(nearest, 50e-6 - kRadius, 1e-15);
    // A link through the face, 0.2 mm above to 0.6 mm below: the centre segment meets
    // it; the kernel's shortest way out is down (its top end to the face, 0.2 mm,
    // against 0.6 mm up), by 0.2 mm + r, from the back: which is why the thread's
    // response chooses the side itself.
    // (At least 0.23 mm from every edge of the 2.5 mm grid and its diagonals, so the
    // way out across an edge is longer.)
    x.col(0) = offset + Vec3(0.9e-3, 0.3e-3, 0.2e-3);
    x.col(1) = offset + Vec3(0.9e-3, 0.3e-3, -0.6e-3);
    tc.query(world, box.x, box.triangles, {x, kRadius}, out);
    ASSERT_FALSE(out.contacts.empty());
    // One triangle holds the crossing; its neighbours within the margin meet the
    // capsule's side.
    int crossing = 0;
    for (const ThreadContact& c : out.contacts) {
      if (!c.core_crosses) {
        EXPECT_GT(c.signed_distance, -kRadius);
        continue;
      }
      ++crossing;
      EXPECT_EQ(c.region, TriangleRegion::kFace);
      EXPECT_NEAR(c.signed_distance, -(0.2e-3 + kRadius), 1e-15);
      EXPECT_NEAR((c.normal_W + Vec3::UnitZ()).norm(), 0.0, 1e-12);
      EXPECT_EQ(c.side, Side::kBack);
    }
    EXPECT_EQ(crossing, 1);
    // Beyond the margin: nothing.
    x.col(0) = offset + Vec3(-0.3e-3, 0.2e-3, kRadius + 0.1e-3 + 1e-6);
    x.col(1) = offset + Vec3(0.3e-3, 0.2e-3, kRadius + 0.1e-3 + 1e-6);
    tc.query(world, box.x, box.triangles, {x, kRadius}, out);
    EXPECT_TRUE(out.contacts.empty());
  }
}

using test::whereOf;

TEST(ThreadContact, BadInputNamesTheField) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorld world(mesh.vertices, mesh.triangles);
  ThreadCollision tc;
  ThreadContactOutput out;
  const Points3 good = weavingThread(20, 1u);
  auto query = [&](const Points3& x, double r, std::vector<std::uint8_t> mask = {}) {
    return whereOf([&] { tc.query(world, mesh.vertices, mesh.triangles, {x, r, mask}, out); });
  };
  EXPECT_EQ(query(good, kRadius), "accepted");
  Points3 bad = good;
  bad(1, 7) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(query(bad, kRadius), "ThreadGeometry::p_WN");
  bad(1, 7) = std::numeric_limits<double>::infinity();
  EXPECT_EQ(query(bad, kRadius), "ThreadGeometry::p_WN");
  EXPECT_EQ(query(good.leftCols(1), kRadius), "ThreadGeometry::p_WN");
  EXPECT_EQ(query(good, -1e-6), "ThreadGeometry::radius");
  EXPECT_EQ(query(good, std::numeric_limits<double>::quiet_NaN()), "ThreadGeometry::radius");
  EXPECT_EQ(query(good, kRadius, std::vector<std::uint8_t>(19, 0)), "ThreadGeometry::excluded");
  EXPECT_EQ(query(good, kRadius, std::vector<std::uint8_t>(21, 0)), "ThreadGeometry::excluded");
  EXPECT_EQ(query(good, 0.0, std::vector<std::uint8_t>(20, 0)), "accepted");  // a zero radius is a segment
  // Tissue that does not match the world.
  EXPECT_EQ(whereOf([&] { tc.query(world, mesh.vertices.leftCols(10), mesh.triangles, {good, kRadius}, out); }), "p_WV");
  std::vector<Triangle> fewer(mesh.triangles.begin(), mesh.triangles.end() - 1);
  EXPECT_EQ(whereOf([&] { tc.query(world, mesh.vertices, fewer, {good, kRadius}, out); }), "triangles");
  Points3 p = mesh.vertices;
  p(2, 33) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(whereOf([&] { tc.query(world, p, mesh.triangles, {good, kRadius}, out); }), "vertex 33");
  // The def and the brute force's own checks.
  EXPECT_EQ(whereOf([] { ThreadCollision({0}); }), "ThreadContactDef::links_per_chunk");
  EXPECT_EQ(whereOf([] { ThreadCollision({12, -1e-3}); }), "ThreadContactDef::margin");
  EXPECT_EQ(whereOf([] { ThreadCollision({12, 0.0, std::numeric_limits<double>::infinity()}); }),
            "ThreadContactDef::broad_phase_slack");
  std::vector<ThreadContact> brute;
  EXPECT_EQ(whereOf([&] { findThreadContacts(mesh.vertices, mesh.triangles, {bad, kRadius}, 0.0, brute); }),
            "ThreadGeometry::p_WN");
  EXPECT_EQ(whereOf([&] { findThreadContacts(mesh.vertices, mesh.triangles, {good, kRadius}, -1.0, brute); }), "margin");
  std::vector<Triangle> out_of_range = mesh.triangles;
  out_of_range[4][1] = 1 << 20;
  EXPECT_EQ(whereOf([&] { findThreadContacts(mesh.vertices, out_of_range, {good, kRadius}, 0.0, brute); }),
            "triangle 4");
  // A degenerate triangle the thread reaches is named by index: a link through the
  // face's centre vertex, and one of that vertex's triangles collapsed onto an edge.
  const test::BoxSurface box = test::boxSurface(Vec3(0, 0, -5e-3), Vec3(5e-3, 5e-3, 5e-3), 2);
  CollisionWorld box_world(box.x, box.triangles);
  int centre = 0;
  for (int v = 0; v < box.x.cols(); ++v)
    if (box.x.col(v).norm() < box.x.col(centre).norm()) centre = v;
  ASSERT_LT(box.x.col(centre).norm(), 1e-12);
  Points3 through(3, 2);
  through.col(0) = Vec3(0, 0, 1e-3);
  through.col(1) = Vec3(0, 0, -1e-3);
  int t = -1;
  for (int k = 0; k < static_cast<int>(box.triangles.size()) && t < 0; ++k)
    for (int c = 0; c < 3; ++c)
      if (box.triangles[k][c] == centre) t = k;
  ASSERT_GE(t, 0);
  std::vector<Triangle> degenerate = box.triangles;
  const int other = degenerate[t][0] == centre ? degenerate[t][1] : degenerate[t][0];
  degenerate[t] = {centre, centre, other};
  EXPECT_EQ(whereOf([&] { ThreadCollision().query(box_world, box.x, degenerate, {through, kRadius}, out); }),
            "triangle " + std::to_string(t));
  std::vector<ThreadContact> hits;
  EXPECT_EQ(whereOf([&] { findThreadContacts(box.x, degenerate, {through, kRadius}, 0.0, hits); }),
            "triangle " + std::to_string(t));
}

}  // namespace
}  // namespace sutura::collision
