#include <sutura/tissue/centerline.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <cmath>

namespace sutura::tissue {
namespace {

std::vector<std::uint8_t> clampEnds(const TriangleMesh& mesh, double length) {
  std::vector<std::uint8_t> pinned(mesh.vertexCount(), 0);
  for (int i = 0; i < mesh.vertexCount(); ++i) pinned[i] = mesh.vertices(2, i) < 1e-9 || mesh.vertices(2, i) > length - 1e-9;
  return pinned;
}

TEST(Centerline, OneNodePerRingWithClampedGhostsAndDeterministicBinding) {
  const VesselDef def;
  const TriangleMesh mesh = makeVessel(def);
  const Centerline line = buildCenterline(mesh, clampEnds(mesh, def.length), 0);
  EXPECT_EQ(line.real_count, def.rings);
  EXPECT_EQ(line.nodeCount(), def.rings + 2);
  EXPECT_GE(line.ghost_start, 0);
  EXPECT_GE(line.ghost_end, 0);
  EXPECT_TRUE(line.pinned[0] && line.pinned[def.rings - 1]);
  EXPECT_FALSE(line.pinned[1]);
  EXPECT_NEAR(line.spacing, def.length / (def.rings - 1), 1e-15);
  // A vertex exactly on a node's plane binds to the lower segment at weight 0
  // (the last ring: segment rings-2 at weight 1): the tie-break is deterministic.
  for (int r = 0; r < def.rings; ++r) {
    for (int k = 0; k < def.around; ++k) {
      const SurfaceBinding& b = line.binding[r * def.around + k];
      if (r < def.rings - 1) {
        EXPECT_EQ(b.segment, r);
        EXPECT_NEAR(b.weight, 0.0, 1e-9);
      } else {
        EXPECT_EQ(b.segment, def.rings - 2);
        EXPECT_NEAR(b.weight, 1.0, 1e-9);
      }
      EXPECT_NEAR(b.rest_offset.norm(), def.radius, 1e-12);
      EXPECT_NEAR(b.rest_offset.z(), 0.0, 1e-12);
    }
  }
  // At rest the rebuild reproduces the mesh.
  std::vector<Eigen::Quaterniond> frames;
  centerlineFrames(line, line.rest, frames);
  for (int i = 0; i < mesh.vertexCount(); ++i) {
    EXPECT_LT((rebuildPoint(line.rest, frames, line.binding[i]) - mesh.vertices.col(i)).norm(), 1e-15);
  }
}

// The centerline bent into a 20 mm arc. A real bent tube's wall strains by
// +-r/R = 15% on the outside and inside of the bend, so raw edge strain cannot
// stay under 2%; what the blend must avoid is a seam: a jump between vertices
// bound to different nodes. The reference is the exact bent tube (every
// cross-section rotated with the arc's tangent), and the rebuilt surface's edge
// lengths must match it within 2% of the rest length.
TEST(Centerline, BentIntoA20mmArcTheRebuiltSurfaceHasNoSeam) {
  const VesselDef def;
  const TriangleMesh mesh = makeVessel(def);
  const Centerline line = buildCenterline(mesh, clampEnds(mesh, def.length), 0);
  const double R = 20e-3;
  auto arc = [&](double s) { return Vec3(R - R * std::cos(s / R), 0.0, R * std::sin(s / R)); };
  auto arcFrame = [&](double s) { return Eigen::Quaterniond(Eigen::AngleAxisd(s / R, Vec3::UnitY())); };
  Points3 p = line.rest;
  for (int c = 0; c < line.real_count; ++c) p.col(c) = arc(c * line.spacing);
  if (line.ghost_start >= 0) p.col(line.ghost_start) = arc(-line.spacing);
  if (line.ghost_end >= 0) p.col(line.ghost_end) = arc(line.real_count * line.spacing);
  std::vector<Eigen::Quaterniond> frames;
  centerlineFrames(line, p, frames);
  Points3 rebuilt(3, mesh.vertexCount()), exact(3, mesh.vertexCount());
  for (int i = 0; i < mesh.vertexCount(); ++i) {
    const SurfaceBinding& b = line.binding[i];
    rebuilt.col(i) = rebuildPoint(p, frames, b);
    const double s = (b.segment + b.weight) * line.spacing;
    exact.col(i) = arc(s) + arcFrame(s) * b.rest_offset;
  }
  double seam = 0.0, raw = 0.0;
  for (const MeshEdge& e : buildEdges(mesh)) {
    const double rest = (mesh.vertices.col(e.v0) - mesh.vertices.col(e.v1)).norm();
    const double l_rebuilt = (rebuilt.col(e.v0) - rebuilt.col(e.v1)).norm();
    const double l_exact = (exact.col(e.v0) - exact.col(e.v1)).norm();
    seam = std::max(seam, std::abs(l_rebuilt - l_exact) / rest);
    raw = std::max(raw, std::abs(l_rebuilt - rest) / rest);
  }
  std::printf("20 mm arc: max edge-length error against the exact bent tube %.3f%%, raw max edge strain %.1f%% (r/R = %.1f%%)\n",
              100 * seam, 100 * raw, 100 * def.radius / R);
  EXPECT_LT(seam, 0.02);
  EXPECT_LT(raw, 1.2 * def.radius / R);  // no more than the bending strain itself, plus the chord's sag
}

// Binding a point anywhere on the rest line: the same as buildCenterline's,
// and to one node alone with weight 0 (1 for the last node).
// Two vessel ends apart along the axis (the suture scene's): the nodes keep
// the rings' spacing across the gap, so every ring sits on a node, instead of
// one node per distinct ring spread over the whole span (22 nodes at 1.19 mm).
TEST(Centerline, TwoPiecesApartKeepOneNodePerRingAcrossTheGap) {
  VesselDef def;
  def.radius = 1.5e-3;
  def.length = 10e-3;
  def.rings = 11;
  def.around = 12;
  const TriangleMesh piece = makeVessel(def);
  TriangleMesh two;
  const int n = piece.vertexCount();
  two.vertices.resize(3, 2 * n);
  two.vertices.leftCols(n) = piece.vertices;
  two.vertices.rightCols(n) = piece.vertices.colwise() + Vec3(0, 0, 15e-3);
  two.triangles = piece.triangles;
  for (const Triangle& t : piece.triangles) two.triangles.push_back({t[0] + n, t[1] + n, t[2] + n});
  const Centerline line = buildCenterline(two, {}, 0);
  EXPECT_EQ(line.real_count, 26);
  EXPECT_NEAR(line.spacing, 1e-3, 1e-15);
  for (int v = 0; v < two.vertexCount(); ++v) {
    const double w = line.binding[v].weight;
    EXPECT_TRUE(std::abs(w) < 1e-9 || std::abs(w - 1.0) < 1e-9) << "vertex " << v << " weight " << w;
  }
  // One piece alone: one node per ring, as before.
  EXPECT_EQ(buildCenterline(piece, {}, 0).real_count, def.rings);
}

TEST(Centerline, BindToCenterlineAndToANode) {
  const VesselDef def;
  const TriangleMesh mesh = makeVessel(def);
  const Centerline line = buildCenterline(mesh, clampEnds(mesh, def.length), 0);
  for (int i = 0; i < mesh.vertexCount(); i += 7) {
    const SurfaceBinding a = bindToCenterline(line, mesh.vertices.col(i));
    const SurfaceBinding& b = line.binding[i];
    EXPECT_EQ(a.segment, b.segment);
    EXPECT_NEAR(a.weight, b.weight, 1e-12);
    EXPECT_LT((a.rest_offset - b.rest_offset).norm(), 1e-15);
  }
  const Vec3 p(1e-3, 2e-3, 10.4e-3);
  for (const int node : {0, 10, line.real_count - 1}) {
    const SurfaceBinding b = bindToNode(line, node, p);
    EXPECT_EQ(b.segment + static_cast<int>(b.weight), node);
    EXPECT_TRUE(b.weight == 0.0 || b.weight == 1.0);
    std::vector<Eigen::Quaterniond> frames;
    centerlineFrames(line, line.rest, frames);
    EXPECT_LT((rebuildPoint(line.rest, frames, b) - p).norm(), 1e-15);  // exact at rest
  }
}

// A complete cut between rings 30 and 31: the segment between them is cut, the
// vertices of each piece lean only on their own piece's nodes, frames beside
// the cut are one-sided (a piece bent on its own does not turn the other's).
TEST(Centerline, CompleteCutSplitsTheLineBetweenThePieces) {
  const VesselDef def;
  const TriangleMesh mesh = makeVessel(def);
  Centerline line = buildCenterline(mesh, clampEnds(mesh, def.length), 0);
  const int n = mesh.vertexCount();
  const double z_cut = 30.5 * line.spacing;  // between rings 30 and 31
  std::vector<int> component(n);
  for (int v = 0; v < n; ++v) component[v] = mesh.vertices(2, v) < z_cut ? 0 : 1;
  // Move one ring's vertices into the middle of the cut segment (a snapped lip).
  Points3 rest = mesh.vertices;
  for (int k = 0; k < def.around; ++k) {
    const int v = 30 * def.around + k;
    rest(2, v) = 30.3 * line.spacing;
    line.binding[v] = bindToCenterline(line, rest.col(v));
    EXPECT_EQ(line.binding[v].segment, 30);
    EXPECT_NEAR(line.binding[v].weight, 0.3, 1e-9);
  }
  const std::vector<double> mass(n, 1e-6);
  const std::vector<int> cut = cutCenterline(line, component, 2, rest, mass);
  ASSERT_EQ(cut.size(), 1u);
  EXPECT_EQ(cut[0], 30);
  EXPECT_TRUE(line.segmentCut(30));
  EXPECT_FALSE(line.segmentCut(29));
  EXPECT_FALSE(line.segmentCut(31));
  for (int v = 0; v < n; ++v) {
    const SurfaceBinding& b = line.binding[v];
    const int lo = b.segment, hi = b.segment + 1;
    if (component[v] == 0) {
      EXPECT_TRUE(hi <= 30 || b.weight == 0.0) << "vertex " << v;
      EXPECT_LE(lo, 30);
    } else {
      EXPECT_GE(lo + (b.weight > 0 ? 1 : 0), 31) << "vertex " << v;
    }
  }
  // The moved ring now hangs off node 30 alone, at its rest point.
  std::vector<Eigen::Quaterniond> frames;
  centerlineFrames(line, line.rest, frames);
  for (int k = 0; k < def.around; ++k) {
    const int v = 30 * def.around + k;
    EXPECT_EQ(line.binding[v].segment, 30);
    EXPECT_EQ(line.binding[v].weight, 0.0);
    EXPECT_LT((rebuildPoint(line.rest, frames, line.binding[v]) - rest.col(v)).norm(), 1e-15);
  }
  // Bend the upper piece only: the lower piece's frames stay at rest.
  Points3 p = line.rest;
  for (int c = 31; c < line.real_count; ++c) p(1, c) += 1e-4 * (c - 31) * (c - 31);
  centerlineFrames(line, p, frames);
  for (int c = 0; c <= 30; ++c) EXPECT_LT(frames[c].angularDistance(Eigen::Quaterniond::Identity()), 1e-15) << c;
  EXPECT_GT(frames[32].angularDistance(Eigen::Quaterniond::Identity()), 1e-3);
  // Cutting again with the same pieces cuts nothing new.
  EXPECT_TRUE(cutCenterline(line, component, 2, rest, mass).empty());
  // Bad labels are an error, not a crash.
  component[0] = 5;
  EXPECT_THROW(cutCenterline(line, component, 2, rest, mass), InputError);
  EXPECT_THROW(cutCenterline(line, std::vector<int>(3, 0), 2, rest, mass), InputError);
}

// The n = 2 shape: a unit amplitude a moves the point at angle 0 (from
// axis.unitOrthogonal()) out by 1 and the points at +-90 degrees in by 1, b
// does the same at 45 degrees, the axial offset does not matter, a point on
// the axis does not move, and the ring's perimeter does not change to first
// order (inextensional), where a pure radial 2-lobe would stretch it.
TEST(Centerline, OvalisationShapeIsInextensional) {
  const Vec3 t = Vec3(0.2, -0.3, 1.0).normalized();
  const Vec3 e1 = t.unitOrthogonal(), e2 = t.cross(e1);
  const double r = 3e-3;
  auto at = [&](double angle, double axial = 0.0) { return r * (std::cos(angle) * e1 + std::sin(angle) * e2) + axial * t; };
  const Mat3 P0 = ovalisationShape(t, at(0.0, 2e-3));
  EXPECT_LT((P0.col(0) - e1).norm(), 1e-12);
  EXPECT_LT((P0.col(1) - 0.5 * e2).norm(), 1e-12);
  EXPECT_EQ(P0.col(2).norm(), 0.0);
  EXPECT_LT((ovalisationShape(t, at(M_PI / 2)).col(0) + e2).norm(), 1e-12);  // at 90 degrees: in by 1
  const Vec3 d45 = (e1 + e2).normalized();
  EXPECT_NEAR(ovalisationShape(t, at(M_PI / 4)).col(1).dot(d45), 1.0, 1e-12);
  EXPECT_EQ(ovalisationShape(t, 1e-3 * t).norm(), 0.0);
  // Every edge of a 400-gon keeps its length to first order under amplitude
  // eps (hoop strain u_r + du_t/dt = 0), where the radial part alone stretches
  // them by up to eps / r.
  const int n = 400;
  const double eps = 1e-7;
  for (const Vec3& amp : {Vec3(1, 0, 0), Vec3(0, 1, 0)}) {
    double strain = 0.0, radial_strain = 0.0;
    for (int k = 0; k < n; ++k) {
      const Vec3 a = at(2 * M_PI * k / n), b = at(2 * M_PI * (k + 1) / n);
      const Vec3 ua = ovalisationShape(t, a) * amp, ub = ovalisationShape(t, b) * amp;
      const Vec3 ra = ua.dot(a.normalized()) * a.normalized(), rb = ub.dot(b.normalized()) * b.normalized();
      const double l = (b - a).norm();
      strain = std::max(strain, std::abs((b + eps * ub - a - eps * ua).norm() / l - 1.0));
      radial_strain = std::max(radial_strain, std::abs((b + eps * rb - a - eps * ra).norm() / l - 1.0));
    }
    EXPECT_LT(strain, 1e-3 * eps / r);
    EXPECT_GT(radial_strain, 0.9 * eps / r);
  }
}

}  // namespace
}  // namespace sutura::tissue
