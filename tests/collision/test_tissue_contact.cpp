#include <sutura/collision/tissue_contact.hpp>

#include "support/box_surface.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <random>

namespace sutura::collision {
namespace {

constexpr double kLength = 1e-12;  // m: millimetre geometry, ~1e-16 m rounding

// Vertices and triangles of a test surface (tests/support/box_surface.hpp).
using Surface = test::BoxSurface;
using test::boxSurface;

Surface merged(const Surface& a, const Surface& b) {
  Surface s;
  s.x.resize(3, a.x.cols() + b.x.cols());
  s.x << a.x, b.x;
  s.triangles = a.triangles;
  const int offset = static_cast<int>(a.x.cols());
  for (Triangle t : b.triangles) s.triangles.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  return s;
}

// A single triangle in z = 0 and a small tetrahedron whose lowest vertex (index 3)
// is at p: two parts, the probe vertex against the triangle.
Surface probe(const Vec3& p) {
  Surface s;
  s.x.resize(3, 7);
  s.x.col(0) = Vec3(0, 0, 0);
  s.x.col(1) = Vec3(4e-3, 0, 0);
  s.x.col(2) = Vec3(0, 4e-3, 0);
  const double e = 1e-3;  // the tetrahedron rises away from the triangle
  s.x.col(3) = p;
  s.x.col(4) = p + Vec3(e, 0, e);
  s.x.col(5) = p + Vec3(0, e, e);
  s.x.col(6) = p + Vec3(0, 0, 2 * e);
  s.triangles = {{0, 1, 2}, {3, 5, 4}, {3, 4, 6}, {3, 6, 5}, {4, 5, 6}};
  return s;
}

std::vector<TissueContact> contactsOfVertex(const std::vector<TissueContact>& all, int vertex) {
  std::vector<TissueContact> out;
  for (const TissueContact& c : all)
    if (c.vertex == vertex) out.push_back(c);
  return out;
}

TEST(TissueContact, ConnectedComponentsOfTwoBoxes) {
  const Surface a = boxSurface(Vec3::Zero(), Vec3(1e-3, 1e-3, 1e-3), 3);
  const Surface s = merged(a, boxSurface(Vec3(5e-3, 0, 0), Vec3(1e-3, 1e-3, 1e-3), 2));
  const std::vector<int> c = connectedComponents(s.triangles, static_cast<int>(s.x.cols()));
  for (Eigen::Index i = 0; i < s.x.cols(); ++i) EXPECT_EQ(c[i], i < a.x.cols() ? 0 : 1);
  // A vertex in no triangle is a part of its own.
  const std::vector<int> lone = connectedComponents(std::vector<Triangle>{{0, 1, 2}}, 4);
  EXPECT_EQ(lone, (std::vector<int>{0, 0, 0, 1}));
}

// Face region, front side: the probe vertex at height z above the triangle.
TEST(TissueContact, FaceAboveAndBelowTheTriangle) {
  const TissueProximityDef def;  // margin 0.1 mm, max depth 0.3 mm
  for (double z : {0.09e-3, 0.0, -0.05e-3}) {
    const Vec3 p(1e-3, 0.5e-3, z);
    Surface s = probe(Vec3(p.x(), p.y(), 0.05e-3));  // first seen from the front, within the margin
    TissueProximity finder(s.triangles, 7, def);
    std::vector<TissueContact> previous, out;
    finder.find(s.x, previous, previous);
    ASSERT_EQ(contactsOfVertex(previous, 3).size(), 1u);
    s.x.col(3) = p;
    finder.find(s.x, previous, out);
    const std::vector<TissueContact> mine = contactsOfVertex(out, 3);
    ASSERT_EQ(mine.size(), 1u) << z;
    const TissueContact& c = mine[0];
    EXPECT_EQ(c.triangle, 0);
    EXPECT_EQ(c.vertex_component, 1);
    EXPECT_EQ(c.triangle_component, 0);
    EXPECT_EQ(c.side, Side::kFront);
    EXPECT_EQ(c.region, TriangleRegion::kFace);
    EXPECT_NEAR((c.normal_W - Vec3::UnitZ()).norm(), 0.0, 1e-15);
    EXPECT_NEAR(c.depth, -z, kLength);
    EXPECT_NEAR(c.distance, std::abs(z), kLength);
    EXPECT_NEAR((c.point_W - Vec3(p.x(), p.y(), 0)).norm(), 0.0, kLength);
    EXPECT_NEAR((c.barycentric - Vec3(1 - 0.25 - 0.125, 0.25, 0.125)).norm(), 0.0, 1e-12);
  }
}

TEST(TissueContact, OutsideTheMarginOrTooDeepIsNotReported) {
  const TissueProximityDef def;
  std::vector<TissueContact> out;
  // Beyond the margin.
  Surface s = probe(Vec3(1e-3, 0.5e-3, 0.11e-3));
  TissueProximity finder(s.triangles, 7, def);
  finder.find(s.x, {}, out);
  EXPECT_TRUE(contactsOfVertex(out, 3).empty());
  // Found deep behind the triangle without a history: never starts a contact.
  s.x.col(3).z() = -0.2e-3;
  finder.find(s.x, {}, out);
  EXPECT_TRUE(contactsOfVertex(out, 3).empty());
  // With a front history, 0.2 mm deep is reported, 0.31 mm (past max_depth) is not.
  std::vector<TissueContact> previous(1);
  previous[0].vertex = 3;
  previous[0].triangle_component = 0;
  previous[0].side = Side::kFront;
  finder.find(s.x, previous, out);
  ASSERT_EQ(contactsOfVertex(out, 3).size(), 1u);
  EXPECT_NEAR(contactsOfVertex(out, 3)[0].depth, 0.2e-3, kLength);
  s.x.col(3).z() = -0.31e-3;
  finder.find(s.x, previous, out);
  EXPECT_TRUE(contactsOfVertex(out, 3).empty());
}

// Approaching from the back (the lumen side) within the margin: side kBack, normal
// turned to -n, depth measured from that side.
TEST(TissueContact, BackSideContact) {
  Surface s = probe(Vec3(1e-3, 0.5e-3, -0.04e-3));
  // Flip the tetrahedron below the triangle so only its vertex 3 is near.
  for (int i = 4; i < 7; ++i) s.x.col(i).z() = -0.04e-3 - (s.x.col(i).z() - s.x.col(3).z() + 0.04e-3);
  TissueProximity finder(s.triangles, 7, {});
  std::vector<TissueContact> out;
  finder.find(s.x, {}, out);
  const std::vector<TissueContact> mine = contactsOfVertex(out, 3);
  ASSERT_EQ(mine.size(), 1u);
  EXPECT_EQ(mine[0].side, Side::kBack);
  EXPECT_NEAR((mine[0].normal_W + Vec3::UnitZ()).norm(), 0.0, 1e-15);
  EXPECT_NEAR(mine[0].depth, -0.04e-3, kLength);
  // Once through to the front (history: back), it is 0.03 mm deep from the back.
  std::vector<TissueContact> previous = out;
  s.x.col(3).z() = 0.03e-3;
  finder.find(s.x, previous, out);
  ASSERT_EQ(contactsOfVertex(out, 3).size(), 1u);
  EXPECT_NEAR(contactsOfVertex(out, 3)[0].depth, 0.03e-3, kLength);
  EXPECT_EQ(contactsOfVertex(out, 3)[0].side, Side::kBack);
}

// Off the triangle: the closest point is on an edge or a vertex, and the depth is
// the height along the normal at that point.
TEST(TissueContact, EdgeAndVertexRegions) {
  struct Case {
    Vec3 p;
    TriangleRegion region;
    Vec3 q;
  };
  const Case cases[] = {
      {Vec3(2e-3, -0.05e-3, 0.05e-3), TriangleRegion::kEdgeAB, Vec3(2e-3, 0, 0)},
      {Vec3(-0.04e-3, -0.04e-3, 0.02e-3), TriangleRegion::kVertexA, Vec3(0, 0, 0)},
      {Vec3(-0.06e-3, 1e-3, -0.01e-3), TriangleRegion::kEdgeCA, Vec3(0, 1e-3, 0)},
  };
  for (const Case& k : cases) {
    Surface s = probe(k.p);
    TissueProximity finder(s.triangles, 7, {});
    std::vector<TissueContact> out;
    finder.find(s.x, {}, out);
    const std::vector<TissueContact> mine = contactsOfVertex(out, 3);
    ASSERT_EQ(mine.size(), 1u);
    EXPECT_EQ(mine[0].region, k.region);
    EXPECT_NEAR((mine[0].point_W - k.q).norm(), 0.0, kLength);
    EXPECT_NEAR(mine[0].distance, (k.p - k.q).norm(), kLength);
    const double height = k.p.z() - k.q.z();
    EXPECT_NEAR(mine[0].depth, mine[0].side == Side::kFront ? -height : height, kLength);
  }
}

// The grid against every pair, bit for bit, over random poses of two boxes that
// touch, penetrate and separate; the side history carried from step to step.
TEST(TissueContact, GridMatchesBruteForceOnTwoBoxes) {
  std::mt19937 rng(20240611);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Surface a = boxSurface(Vec3::Zero(), Vec3(1e-3, 1.5e-3, 1e-3), 6);
  const Surface b0 = boxSurface(Vec3::Zero(), Vec3(0.8e-3, 0.8e-3, 0.8e-3), 5);
  int nonempty = 0, total = 0;
  TissueProximityDef def;
  def.margin = 0.15e-3;
  std::vector<TissueContact> prev_grid, prev_brute;
  Surface s;
  std::optional<TissueProximity> finder;
  for (int trial = 0; trial < 60; ++trial) {
    // b's centre comes toward a along x from 1.9 mm (apart) to 1.6 mm (overlapping), tilted.
    const double gap = 1.9e-3 - 0.3e-3 * (trial % 20) / 19.0;
    const Eigen::Quaterniond R(Eigen::AngleAxisd(0.2 * u(rng), Vec3(u(rng), u(rng), u(rng)).normalized()));
    const Vec3 shift(gap, 0.3e-3 * u(rng), 0.3e-3 * u(rng));
    Surface b = b0;
    for (Eigen::Index i = 0; i < b.x.cols(); ++i) b.x.col(i) = R * b0.x.col(i) + shift;
    s = merged(a, b);
    if (!finder) finder.emplace(s.triangles, static_cast<int>(s.x.cols()), def);
    std::vector<TissueContact> grid, brute;
    TissueContactStats stats;
    finder->find(s.x, prev_grid, grid, &stats);
    findTissueContactsBruteForce(s.triangles, s.x, def, prev_brute, brute);
    ASSERT_EQ(grid.size(), brute.size()) << "trial " << trial;
    for (std::size_t k = 0; k < grid.size(); ++k) EXPECT_EQ(grid[k], brute[k]) << "trial " << trial << " contact " << k;
    EXPECT_GE(stats.candidate_pairs, static_cast<int>(grid.size()));
    total += static_cast<int>(grid.size());
    nonempty += !grid.empty();
    // Both ways round: each part's vertices against the other's triangles.
    bool a_on_b = false, b_on_a = false;
    for (const TissueContact& c : grid) (c.vertex_component == 0 ? a_on_b : b_on_a) = true;
    if (!grid.empty()) {
      EXPECT_TRUE(a_on_b || b_on_a);
    }
    prev_grid = grid;
    prev_brute = brute;
  }
  EXPECT_GT(nonempty, 20);
  EXPECT_GT(total, 100);
}

// One component folded onto itself: self-contact only when asked, never with
// the vertex's own neighbourhood, and the grid equals brute force.
TEST(TissueContact, SameComponentSelfContact) {
  // A strip of 12 x 2 quads in z = 0, folded about x = 3 mm so its far half lies
  // 0.05 mm above the near half, facing down.
  const int nx = 12, ny = 2;
  const double dx = 0.5e-3;
  Surface s;
  s.x.resize(3, (nx + 1) * (ny + 1));
  for (int i = 0; i <= nx; ++i)
    for (int j = 0; j <= ny; ++j) {
      const double x = i * dx;
      const Vec3 p = x <= 3e-3 ? Vec3(x, j * dx, 0) : Vec3(6e-3 - x + 0.01e-3, j * dx, 0.05e-3);
      s.x.col(i * (ny + 1) + j) = p;
    }
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j) {
      const int a = i * (ny + 1) + j, b = a + ny + 1;
      s.triangles.push_back({a, b, b + 1});
      s.triangles.push_back({a, b + 1, a + 1});
    }
  std::vector<TissueContact> grid, brute;
  TissueProximityDef def;
  TissueProximity off(s.triangles, static_cast<int>(s.x.cols()), def);
  off.find(s.x, {}, grid);
  EXPECT_TRUE(grid.empty());
  def.same_component = true;
  TissueProximity on(s.triangles, static_cast<int>(s.x.cols()), def);
  on.find(s.x, {}, grid);
  findTissueContactsBruteForce(s.triangles, s.x, def, {}, brute);
  EXPECT_EQ(grid, brute);
  EXPECT_FALSE(grid.empty());
  for (const TissueContact& c : grid) {
    // Never a triangle with a node within two edge hops of the vertex.
    std::vector<int> hops(s.x.cols(), -1);
    std::vector<int> queue{c.vertex};
    hops[c.vertex] = 0;
    for (std::size_t q = 0; q < queue.size(); ++q)
      for (const Triangle& t : s.triangles)
        for (int k = 0; k < 3; ++k)
          if (t[k] == queue[q])
            for (int w : {t[(k + 1) % 3], t[(k + 2) % 3]})
              if (hops[w] < 0) {
                hops[w] = hops[queue[q]] + 1;
                queue.push_back(w);
              }
    for (int k = 0; k < 3; ++k) EXPECT_GT(hops[s.triangles[c.triangle][k]], 2);
    if (c.region == TriangleRegion::kFace) {
      EXPECT_NEAR(c.distance, 0.05e-3, kLength);
    }
    EXPECT_EQ(c.side, Side::kFront);
  }
}

TEST(TissueContact, DegenerateTrianglesAreSkipped) {
  // The probe's tip within reach (0.3 mm) of where the triangle collapses to.
  Surface s = probe(Vec3(1e-3, 0.05e-3, 0.05e-3));
  s.x.col(2) = Vec3(2e-3, 0, 0);  // triangle 0 collapses onto a line
  TissueProximity finder(s.triangles, 7, {});
  std::vector<TissueContact> out;
  TissueContactStats stats;
  finder.find(s.x, {}, out, &stats);
  EXPECT_TRUE(contactsOfVertex(out, 3).empty());
  EXPECT_EQ(stats.degenerate_skipped, 1);
}

// Parts whose boxes are out of each other's reach are not searched at all: the
// same (empty) answer as the brute force, no pair looked at.
TEST(TissueContact, PartsOutOfReachAreNotSearched) {
  const Surface s = probe(Vec3(1e-3, 0.5e-3, 0.31e-3));  // 0.31 mm above the triangle's plane
  TissueProximity finder(s.triangles, 7, {});
  std::vector<TissueContact> out, brute;
  TissueContactStats stats;
  stats.candidate_pairs = -1;
  finder.find(s.x, {}, out, &stats);
  findTissueContactsBruteForce(s.triangles, s.x, {}, {}, brute);
  EXPECT_TRUE(out.empty());
  EXPECT_TRUE(brute.empty());
  EXPECT_EQ(stats.candidate_pairs, 0);
  // Brought within reach, the same vertex is found again.
  const Surface near = probe(Vec3(1e-3, 0.5e-3, 0.05e-3));
  finder.find(near.x, {}, out, &stats);
  EXPECT_FALSE(contactsOfVertex(out, 3).empty());
}

TEST(TissueContact, BadInputThrowsNamingTheField) {
  const Surface s = probe(Vec3(1e-3, 0.5e-3, 0.05e-3));
  auto where = [](auto&& f) {
    try {
      f();
    } catch (const InputError& e) {
      return e.where();
    }
    return std::string("no error");
  };
  TissueProximityDef bad;
  bad.margin = 0.0;
  EXPECT_EQ(where([&] { validate(bad); }), "TissueProximityDef::margin");
  bad = {};
  bad.max_depth = std::nan("");
  EXPECT_EQ(where([&] { validate(bad); }), "TissueProximityDef::max_depth");
  bad = {};
  bad.exclusion_rings = 0;
  EXPECT_EQ(where([&] { TissueProximity(s.triangles, 7, bad); }), "TissueProximityDef::exclusion_rings");
  EXPECT_EQ(where([&] { TissueProximity(s.triangles, 6, {}); }), "triangle 2");
  TissueProximity finder(s.triangles, 7, {});
  std::vector<TissueContact> out;
  Points3 x = s.x;
  x(1, 4) = INFINITY;
  EXPECT_EQ(where([&] { finder.find(x, {}, out); }), "TissueProximity::find.p_WV");
  EXPECT_EQ(where([&] { finder.find(Points3(s.x.leftCols(6)), {}, out); }), "TissueProximity::find.p_WV");
  std::vector<TissueEdgeContact> edges;
  EXPECT_EQ(where([&] { finder.findEdges(x, {}, edges); }), "TissueProximity::find.p_WV");
  bad = {};
  bad.feature_angle = -0.1;
  EXPECT_EQ(where([&] { validate(bad); }), "TissueProximityDef::feature_angle");
  Points3 rest = s.x;
  rest(2, 0) = NAN;
  EXPECT_EQ(where([&] { TissueProximity(s.triangles, rest, {}); }), "TissueProximity.rest_W");
}

// Two parts meeting edge on: triangle A in the xz-plane below its boundary edge
// along x, triangle B in the yz-plane above its boundary edge along y, the edges
// crossing over the origin d apart in z. No vertex comes near a face, so only the
// edge pair sees it: at the edges' middles, normal +z, distance d.
Surface crossedEdges(double d) {
  Surface s;
  s.x.resize(3, 6);
  s.x.col(0) = Vec3(-1e-3, 0, 0);
  s.x.col(1) = Vec3(1e-3, 0, 0);
  s.x.col(2) = Vec3(0, 0, -1e-3);
  s.x.col(3) = Vec3(0.2e-3, -1e-3, d);
  s.x.col(4) = Vec3(0.2e-3, 1e-3, d);
  s.x.col(5) = Vec3(0.2e-3, 0, d + 1e-3);
  s.triangles = {{0, 1, 2}, {3, 4, 5}};
  return s;
}

TEST(TissueEdgeContact, CrossedRimsAreSeenByTheEdgePairAlone) {
  const Surface s = crossedEdges(0.05e-3);
  TissueProximity finder(s.triangles, s.x, {});
  std::vector<TissueContact> vertex_pairs;
  finder.find(s.x, {}, vertex_pairs);
  EXPECT_TRUE(vertex_pairs.empty());
  std::vector<TissueEdgeContact> out;
  finder.findEdges(s.x, {}, out);
  ASSERT_EQ(out.size(), 1u);
  const TissueEdgeContact& c = out[0];
  const auto& fe = finder.featureEdges();
  EXPECT_EQ(fe[c.edge_a], (std::array<int, 2>{0, 1}));
  EXPECT_EQ(fe[c.edge_b], (std::array<int, 2>{3, 4}));
  EXPECT_EQ(c.component_a, 0);
  EXPECT_EQ(c.component_b, 1);
  EXPECT_NEAR(c.s, 0.6, 1e-12);  // x = 0.2 mm on [-1, 1] mm
  EXPECT_NEAR(c.t, 0.5, 1e-12);
  EXPECT_NEAR((c.point_a_W - Vec3(0.2e-3, 0, 0)).norm(), 0.0, kLength);
  EXPECT_NEAR((c.point_b_W - Vec3(0.2e-3, 0, 0.05e-3)).norm(), 0.0, kLength);
  EXPECT_NEAR((c.normal_W - Vec3::UnitZ()).norm(), 0.0, 1e-12);
  EXPECT_NEAR(c.distance, 0.05e-3, kLength);
  EXPECT_NEAR(c.depth, -0.05e-3, kLength);

  // Pushed through: the pair keeps its normal and reports the depth.
  const Surface through = crossedEdges(-0.08e-3);
  std::vector<TissueEdgeContact> next;
  finder.findEdges(through.x, out, next);
  ASSERT_EQ(next.size(), 1u);
  EXPECT_NEAR((next[0].normal_W - Vec3::UnitZ()).norm(), 0.0, 1e-12);
  EXPECT_NEAR(next[0].depth, 0.08e-3, kLength);
  // Seen for the first time, it takes the side it is on now (as a vertex does): a
  // gap below, the normal -z.
  finder.findEdges(through.x, {}, next);
  ASSERT_EQ(next.size(), 1u);
  EXPECT_NEAR((next[0].normal_W + Vec3::UnitZ()).norm(), 0.0, 1e-12);
  EXPECT_NEAR(next[0].depth, -0.08e-3, kLength);
  // Beyond max_depth (0.3 mm) it has gone through the wall: left alone.
  finder.findEdges(crossedEdges(-0.31e-3).x, out, next);
  EXPECT_TRUE(next.empty());
  // Outside the margin (0.1 mm): nothing, and nothing looked at.
  finder.findEdges(crossedEdges(0.11e-3).x, {}, next);
  EXPECT_TRUE(next.empty());
  // Turned off.
  TissueProximityDef off;
  off.edge_contact = false;
  TissueProximity no_edges(s.triangles, s.x, off);
  no_edges.findEdges(s.x, {}, next);
  EXPECT_TRUE(next.empty());
}

// Open rims have the wall's thickness: boundary edges meet once their centre lines
// come within rim_thickness (half each), so rims that would pass 0.3 mm apart meet.
TEST(TissueEdgeContact, OpenRimsMeetAtTheWallsThickness) {
  const Surface s = crossedEdges(0.3e-3);  // both edges are boundary edges
  TissueProximity thin(s.triangles, s.x, {});
  std::vector<TissueEdgeContact> out;
  thin.findEdges(s.x, {}, out);
  EXPECT_TRUE(out.empty());  // 0.3 mm apart, beyond the 0.1 mm margin
  TissueProximityDef def;
  def.rim_thickness = 0.5e-3;
  TissueProximity thick(s.triangles, s.x, def);
  thick.findEdges(s.x, {}, out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_NEAR(out[0].reach, 0.5e-3, kLength);
  EXPECT_NEAR(out[0].depth, 0.2e-3, kLength);  // 0.5 mm of wall, 0.3 mm apart
  EXPECT_NEAR((out[0].normal_W - Vec3::UnitZ()).norm(), 0.0, 1e-12);
  TissueProximityDef bad;
  bad.rim_thickness = -1e-3;
  EXPECT_THROW(validate(bad), InputError);
}

// Parallel rims (two capped ends face to face): the pair is taken at the middle of
// the stretch where the edges overlap, not at an end.
TEST(TissueEdgeContact, ParallelEdgesMeetAtTheMiddleOfTheirOverlap) {
  Surface s;
  s.x.resize(3, 6);
  s.x.col(0) = Vec3(0, 0, 0);
  s.x.col(1) = Vec3(2e-3, 0, 0);
  s.x.col(2) = Vec3(1e-3, 0, -1e-3);
  s.x.col(3) = Vec3(1e-3, 0, 0.05e-3);
  s.x.col(4) = Vec3(4e-3, 0, 0.05e-3);
  s.x.col(5) = Vec3(2e-3, 0, 1e-3);
  s.triangles = {{0, 1, 2}, {3, 4, 5}};
  TissueProximity finder(s.triangles, s.x, {});
  std::vector<TissueEdgeContact> out;
  finder.findEdges(s.x, {}, out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_NEAR(out[0].s, 0.75, 1e-12);        // overlap x in [1, 2] mm: middle 1.5 mm
  EXPECT_NEAR(out[0].t, 1.0 / 6.0, 1e-12);   // 1.5 mm on [1, 4] mm
  EXPECT_NEAR(out[0].distance, 0.05e-3, kLength);
  EXPECT_NEAR((out[0].normal_W - Vec3::UnitZ()).norm(), 0.0, 1e-9);
}

// Feature edges: boundary edges, and interior edges whose faces turn by more than
// feature_angle at rest; a flat or gently curved wall's edges are not.
TEST(TissueEdgeContact, FeatureEdgesAreBoundariesAndSharpFolds) {
  Surface s;
  s.x.resize(3, 4);
  s.x.col(0) = Vec3(0, 0, 0);
  s.x.col(1) = Vec3(1e-3, 0, 0);
  s.x.col(2) = Vec3(0, 1e-3, 0);
  s.x.col(3) = Vec3(1e-3, 1e-3, 0);  // flat square of two triangles
  s.triangles = {{0, 1, 2}, {1, 3, 2}};
  const TissueProximity flat(s.triangles, s.x, {});
  EXPECT_EQ(flat.featureEdges().size(), 4u);  // the four sides; the diagonal is smooth
  for (const auto& e : flat.featureEdges()) EXPECT_NE(e, (std::array<int, 2>{1, 2}));
  s.x.col(3) = Vec3(0.5e-3, 0.5e-3, 1e-3);   // folded up by ~110 degrees about the diagonal
  const TissueProximity folded(s.triangles, s.x, {});
  EXPECT_EQ(folded.featureEdges().size(), 5u);
  const TissueProximity topological(s.triangles, 4, {});  // no positions: boundaries only
  EXPECT_EQ(topological.featureEdges().size(), 4u);
  // A box: every edge of a face diagonal is smooth, every cube edge sharp (12 of 18).
  const Surface box = boxSurface(Vec3::Zero(), Vec3(1e-3, 1e-3, 1e-3), 1);
  const TissueProximity cube(box.triangles, box.x, {});
  EXPECT_EQ(cube.featureEdges().size(), 12u);
}

// Two open tubes on the z axis, rims facing: part A from z = -L to 0, part B from
// z = gap to gap + L, shifted by `offset` across the axis; 12 vertices a ring,
// triangles counter-clockwise seen from outside. Vertex i of A's rim (z = 0) is
// index 12 + i, of B's rim (z = gap) index 24 + i.
Surface facingTubes(double gap, const Vec3& offset = Vec3::Zero()) {
  constexpr int kAround = 12;
  constexpr double kRadius = 1.5e-3, kLength = 2e-3;
  Surface s;
  s.x.resize(3, 4 * kAround);
  const double z[4] = {-kLength, 0.0, gap, gap + kLength};
  for (int ring = 0; ring < 4; ++ring)
    for (int i = 0; i < kAround; ++i) {
      const double a = 2.0 * 3.14159265358979323846 * i / kAround;
      s.x.col(ring * kAround + i) =
          Vec3(kRadius * std::cos(a), kRadius * std::sin(a), z[ring]) + (ring >= 2 ? offset : Vec3::Zero());
    }
  for (int ring : {0, 2})
    for (int i = 0; i < kAround; ++i) {
      const int j = (i + 1) % kAround;
      const int a0 = ring * kAround + i, a1 = ring * kAround + j, b0 = a0 + kAround, b1 = a1 + kAround;
      s.triangles.push_back({a0, a1, b1});
      s.triangles.push_back({a0, b1, b0});
    }
  return s;
}

TissueProximityDef thickRims() {
  TissueProximityDef def;
  def.rim_thickness = 0.5e-3;
  return def;
}

// Rims end to end, 0.05 mm apart: every rim vertex is against the other part's face,
// pushed along the axis (A's toward -z, B's toward +z), at the closest point of the
// nearest rim edge (the facing vertex itself here), depth minus the gap.
TEST(TissueRimContact, OpenRimsMeetFaceToFaceAlongTheAxis) {
  const double gap = 0.05e-3;
  const Surface s = facingTubes(gap);
  TissueProximity finder(s.triangles, s.x, thickRims());
  std::vector<TissueRimContact> out;
  finder.findRims(s.x, {}, out);
  ASSERT_EQ(out.size(), 24u);
  for (int k = 0; k < 24; ++k) {
    const TissueRimContact& c = out[k];
    const bool on_a = k < 12;
    EXPECT_EQ(c.vertex, (on_a ? 12 : 24) + k % 12);
    EXPECT_EQ(c.vertex_component, on_a ? 0 : 1);
    EXPECT_EQ(c.edge_component, on_a ? 1 : 0);
    EXPECT_NEAR((c.normal_W - Vec3(0, 0, on_a ? -1.0 : 1.0)).norm(), 0.0, 1e-12);
    EXPECT_NEAR(c.depth, -gap, kLength);
    EXPECT_NEAR(c.lateral, 0.0, kLength);
    const int facing = (on_a ? 24 : 12) + k % 12;
    EXPECT_NEAR((c.point_W - s.x.col(facing)).norm(), 0.0, kLength);
    EXPECT_EQ(c.nodes[c.s < 0.5 ? 0 : 1], facing);
  }
  // The rims' parallel edge pairs are left to the faces.
  std::vector<TissueEdgeContact> edges;
  finder.findEdges(s.x, {}, edges);
  EXPECT_TRUE(edges.empty());
  // Thin rims (no thickness) have no faces: the edge pairs see them instead.
  TissueProximity thin(s.triangles, s.x, {});
  thin.findRims(s.x, {}, out);
  EXPECT_TRUE(out.empty());
  thin.findEdges(s.x, {}, edges);
  EXPECT_FALSE(edges.empty());
  // Beyond the margin (0.1 mm): nothing.
  finder.findRims(facingTubes(0.11e-3).x, {}, out);
  EXPECT_TRUE(out.empty());
}

// Offset across the axis by less than the wall's thickness the faces still meet, and
// the normal is still the face's (along the axis), not the direction between the
// rims, so the ends press end to end instead of sliding one inside the other. Past
// the thickness, the vertices off the other rim's wall are not taken.
TEST(TissueRimContact, RimsOffsetAcrossTheAxisPushEndToEnd) {
  const double gap = 0.05e-3;
  const Surface s = facingTubes(gap, Vec3(0.3e-3, 0, 0));
  TissueProximity finder(s.triangles, s.x, thickRims());
  std::vector<TissueRimContact> out;
  finder.findRims(s.x, {}, out);
  ASSERT_EQ(out.size(), 24u);
  for (const TissueRimContact& c : out) {
    EXPECT_NEAR(std::abs(c.normal_W.z()), 1.0, 1e-12);
    EXPECT_NEAR(c.depth, -gap, kLength);
    EXPECT_LE(std::abs(c.lateral), 0.3e-3 + kLength);
  }
  // A's vertex 12 (at +x) sits about 0.3 mm inside B's wall there (B's nearest
  // edge turns 15 degrees from the axis of the shift: -0.29 mm across it).
  EXPECT_EQ(out[0].vertex, 12);
  EXPECT_LT(out[0].lateral, -0.25e-3);
  EXPECT_GT(out[0].lateral, -0.3e-3);
  const Surface far = facingTubes(gap, Vec3(0.6e-3, 0, 0));
  finder.findRims(far.x, {}, out);
  EXPECT_FALSE(out.empty());
  EXPECT_LT(out.size(), 24u);
  for (const TissueRimContact& c : out) {
    EXPECT_NE(c.vertex, 12);  // 0.6 mm off B's wall
    EXPECT_LE(std::abs(c.lateral), 0.5e-3);
  }
}

// Pushed past the face: a pair seen before keeps its normal and reports the depth, up
// to max_depth; a pair seen first behind the face does not start.
TEST(TissueRimContact, PastTheFaceOnlyAKnownPairIsReported) {
  TissueProximity finder(facingTubes(0.05e-3).triangles, facingTubes(0.05e-3).x, thickRims());
  std::vector<TissueRimContact> before, out;
  finder.findRims(facingTubes(0.05e-3).x, {}, before);
  ASSERT_EQ(before.size(), 24u);
  const Surface through = facingTubes(-0.08e-3);
  finder.findRims(through.x, before, out);
  ASSERT_EQ(out.size(), 24u);
  for (const TissueRimContact& c : out) {
    EXPECT_NEAR(c.depth, 0.08e-3, kLength);
    EXPECT_NEAR(std::abs(c.normal_W.z()), 1.0, 1e-12);
  }
  EXPECT_NEAR((out[0].normal_W + Vec3::UnitZ()).norm(), 0.0, 1e-12);  // A still pushed toward -z
  finder.findRims(through.x, {}, out);
  EXPECT_TRUE(out.empty());
  finder.findRims(facingTubes(-0.31e-3).x, before, out);
  EXPECT_TRUE(out.empty());  // beyond max_depth (0.3 mm): through the wall
  // Turned off with the edge pairs.
  TissueProximityDef off = thickRims();
  off.edge_contact = false;
  TissueProximity none(facingTubes(0.05e-3).triangles, facingTubes(0.05e-3).x, off);
  none.findRims(facingTubes(0.05e-3).x, {}, out);
  EXPECT_TRUE(out.empty());
  std::vector<TissueRimContact> rims;
  Points3 bad = through.x;
  bad(0, 3) = NAN;
  EXPECT_THROW(finder.findRims(bad, {}, rims), InputError);
}

// The rim pairs are the geometry's, not the frame's: under 24 random rigid motions
// (rotations of any angle, translations up to 0.1 m) the same pairs come back, the
// depth and lateral offset to 1e-12 m, the normals turned with the tubes.
TEST(TissueRimContact, RigidMotionsMoveThePairsWithTheTubes) {
  const Surface s = facingTubes(0.04e-3, Vec3(0.25e-3, -0.1e-3, 0));
  TissueProximity finder(s.triangles, s.x, thickRims());
  std::vector<TissueRimContact> base, moved;
  finder.findRims(s.x, {}, base);
  ASSERT_EQ(base.size(), 24u);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 24; ++k) {
    const Eigen::Quaterniond R(Eigen::AngleAxisd(3.14159265358979323846 * u(rng), Vec3(u(rng), u(rng), u(rng)).normalized()));
    const Vec3 shift = 0.1 * Vec3(u(rng), u(rng), u(rng)) / std::sqrt(3.0);
    Points3 x = s.x;
    for (Eigen::Index i = 0; i < x.cols(); ++i) x.col(i) = R * s.x.col(i) + shift;
    finder.findRims(x, {}, moved);
    ASSERT_EQ(moved.size(), base.size()) << "motion " << k;
    for (std::size_t i = 0; i < base.size(); ++i) {
      EXPECT_EQ(moved[i].vertex, base[i].vertex);
      EXPECT_EQ(moved[i].edge, base[i].edge);
      EXPECT_NEAR(moved[i].depth, base[i].depth, kLength);
      EXPECT_NEAR(moved[i].lateral, base[i].lateral, kLength);
      EXPECT_NEAR(moved[i].s, base[i].s, 1e-9);
      EXPECT_NEAR((moved[i].normal_W - R * base[i].normal_W).norm(), 0.0, 1e-12);
      EXPECT_NEAR((moved[i].point_W - (R * base[i].point_W + shift)).norm(), 0.0, kLength);
    }
  }
}

// A face spans its edge: a vertex past the edge's end by more than the wall's
// thickness is not on it. Two single triangles with open rims along x facing each
// other 0.05 mm apart (A's below z = 0, B's above), B shifted along x.
TEST(TissueRimContact, AFaceEndsAtItsEdgesEnds) {
  auto strips = [](double shift) {
    Surface s;
    s.x.resize(3, 6);
    s.x.col(0) = Vec3(0, 0, 0);
    s.x.col(1) = Vec3(1e-3, 0, 0);
    s.x.col(2) = Vec3(0.5e-3, 0, -1e-3);
    s.x.col(3) = Vec3(shift, 0, 0.05e-3);
    s.x.col(4) = Vec3(shift + 1e-3, 0, 0.05e-3);
    s.x.col(5) = Vec3(shift + 0.5e-3, 0, 1.05e-3);
    s.triangles = {{0, 1, 2}, {3, 5, 4}};
    return s;
  };
  const Surface near = strips(1.3e-3);  // B's first vertex 0.3 mm past A's end
  TissueProximity finder(near.triangles, near.x, thickRims());
  std::vector<TissueRimContact> out;
  finder.findRims(near.x, {}, out);
  ASSERT_EQ(out.size(), 2u);  // A's vertex 1 on B's face, B's vertex 3 on A's
  EXPECT_EQ(out[0].vertex, 1);
  EXPECT_EQ(out[1].vertex, 3);
  for (const TissueRimContact& c : out) EXPECT_NEAR(c.depth, -0.05e-3, kLength);
  const Surface far = strips(1.6e-3);  // 0.6 mm past: beyond the 0.5 mm wall
  finder.findRims(far.x, {}, out);
  EXPECT_TRUE(out.empty());
}

// findAll is the three queries on positions checked and boxed once: the same pairs,
// step after step (each call fed the last one's result), and nothing for parts out
// of reach.
TEST(TissueContactSet, FindAllIsTheThreeQueriesAtOnce) {
  const Surface s = facingTubes(0.05e-3, Vec3(0.2e-3, 0, 0));
  TissueProximity finder(s.triangles, s.x, thickRims());
  TissueContactSet previous, all;
  std::vector<TissueContact> contacts;
  std::vector<TissueEdgeContact> edges;
  std::vector<TissueRimContact> rims;
  for (double gap : {0.05e-3, 0.02e-3, -0.04e-3}) {
    const Points3 x = facingTubes(gap, Vec3(0.2e-3, 0, 0)).x;
    finder.find(x, previous.contacts, contacts);
    finder.findEdges(x, previous.edges, edges);
    finder.findRims(x, previous.rims, rims);
    finder.findAll(x, previous, all);
    EXPECT_EQ(all.contacts, contacts) << gap;
    EXPECT_EQ(all.edges, edges) << gap;
    EXPECT_EQ(all.rims, rims) << gap;
    EXPECT_EQ(all.rims.size(), 24u) << gap;
    previous = all;
  }
  finder.findAll(facingTubes(2e-3).x, previous, all);
  EXPECT_TRUE(all.contacts.empty());
  EXPECT_TRUE(all.edges.empty());
  EXPECT_TRUE(all.rims.empty());
  Points3 bad = s.x;
  bad(2, 5) = INFINITY;
  EXPECT_THROW(finder.findAll(bad, previous, all), InputError);
}

}  // namespace
}  // namespace sutura::collision
