// Broad phase: exact pairs against brute force on random boxes and random tool poses
// around the vessel, swept boxes that hold every intermediate pose, a tool that
// tunnels through the wall within one step, and bad input.
#include <sutura/collision/broad_phase.hpp>
#include <sutura/collision/collision_world.hpp>
#include <sutura/collision/mesh_contact.hpp>
#include <sutura/tissue/vessel.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <set>
#include <vector>

namespace sutura::collision {
namespace {

constexpr double kPi = 3.14159265358979323846;

Aabb randomBox(std::mt19937& rng, double extent, double max_size) {
  std::uniform_real_distribution<double> pos(-extent, extent), size(0.0, max_size);
  Aabb b;
  b.lo = Vec3(pos(rng), pos(rng), pos(rng));
  b.hi = b.lo + Vec3(size(rng), size(rng), size(rng));
  return b;
}

std::vector<ProxyPair> bruteForce(const std::vector<Aabb>& tools, const std::vector<Aabb>& patches,
                                  const std::vector<int>& tool_ids, const std::vector<int>& patch_ids) {
  std::vector<ProxyPair> out;
  for (std::size_t t = 0; t < tools.size(); ++t)
    for (std::size_t p = 0; p < patches.size(); ++p)
      if (tools[t].overlaps(patches[p])) out.push_back({tool_ids[t], patch_ids[p]});
  std::sort(out.begin(), out.end(),
            [](const ProxyPair& a, const ProxyPair& b) { return a.tool != b.tool ? a.tool < b.tool : a.patch < b.patch; });
  return out;
}

// Random boxes, moved by small steps (inside the slack: no re-insertion) and large
// jumps (re-insertion), with proxies destroyed and created: the pairs are always
// exactly the overlapping (tool, patch) boxes, whatever the tree's slack boxes hold.
TEST(BroadPhase, PairsEqualBruteForceOnRandomBoxes) {
  std::mt19937 rng(7);
  BroadPhase bp(BroadPhaseDef{0.5e-3});
  std::vector<Aabb> tools, patches;
  std::vector<ProxyId> tool_ids, patch_ids;
  std::vector<int> tool_user, patch_user;
  for (int i = 0; i < 12; ++i) {
    tools.push_back(randomBox(rng, 10e-3, 3e-3));
    tool_ids.push_back(bp.createProxy(ProxyKind::kTool, tools.back(), 100 + i));
    tool_user.push_back(100 + i);
  }
  for (int i = 0; i < 80; ++i) {
    patches.push_back(randomBox(rng, 10e-3, 2e-3));
    patch_ids.push_back(bp.createProxy(ProxyKind::kPatch, patches.back(), i));
    patch_user.push_back(i);
  }
  std::uniform_real_distribution<double> small(-0.2e-3, 0.2e-3), coin(0.0, 1.0);
  std::vector<ProxyPair> pairs;
  int total_pairs = 0;
  for (int step = 0; step < 300; ++step) {
    for (std::size_t i = 0; i < tools.size(); ++i) {
      if (coin(rng) < 0.3) {
        tools[i] = randomBox(rng, 10e-3, 3e-3);
      } else {
        const Vec3 d(small(rng), small(rng), small(rng));
        tools[i] = {tools[i].lo + d, tools[i].hi + d};
      }
      bp.moveProxy(tool_ids[i], tools[i]);
    }
    for (std::size_t i = 0; i < patches.size(); ++i) {
      const Vec3 d(small(rng), small(rng), small(rng));
      patches[i] = {patches[i].lo + d, patches[i].hi + d};
      bp.moveProxy(patch_ids[i], patches[i]);
    }
    if (step % 25 == 3) {  // destroy one patch and create another in a reused slot
      const std::size_t k = step % patches.size();
      bp.destroyProxy(patch_ids[k]);
      patches[k] = randomBox(rng, 10e-3, 2e-3);
      patch_user[k] = 1000 + step;
      patch_ids[k] = bp.createProxy(ProxyKind::kPatch, patches[k], patch_user[k]);
    }
    bp.findPairs(pairs);
    const std::vector<ProxyPair> expected = bruteForce(tools, patches, tool_user, patch_user);
    ASSERT_EQ(pairs, expected) << "step " << step;
    total_pairs += static_cast<int>(pairs.size());
  }
  EXPECT_GT(total_pairs, 300);  // the test exercised real overlaps
  EXPECT_GT(bp.reinsertions(), 0);
  EXPECT_EQ(bp.proxyCount(ProxyKind::kTool), 12);
  EXPECT_EQ(bp.proxyCount(ProxyKind::kPatch), 80);
}

// Touching boxes (a shared face) overlap, as in mesh_contact's cull.
TEST(BroadPhase, TouchingBoxesPair) {
  BroadPhase bp(BroadPhaseDef{0.0});
  bp.createProxy(ProxyKind::kTool, {Vec3(0, 0, 0), Vec3(1e-3, 1e-3, 1e-3)}, 0);
  bp.createProxy(ProxyKind::kPatch, {Vec3(1e-3, 0, 0), Vec3(2e-3, 1e-3, 1e-3)}, 5);
  bp.createProxy(ProxyKind::kPatch, {Vec3(1e-3 + 1e-12, 0, 0), Vec3(2e-3, 1e-3, 1e-3)}, 6);
  std::vector<ProxyPair> pairs;
  bp.findPairs(pairs);
  ASSERT_EQ(pairs.size(), 1u);
  EXPECT_EQ(pairs[0], (ProxyPair{0, 5}));
}

TEST(BroadPhase, StaleIdIsRefused) {
  BroadPhase bp;
  const ProxyId a = bp.createProxy(ProxyKind::kTool, {Vec3::Zero(), Vec3::Ones() * 1e-3}, 0);
  bp.destroyProxy(a);
  const ProxyId b = bp.createProxy(ProxyKind::kTool, {Vec3::Zero(), Vec3::Ones() * 1e-3}, 1);
  EXPECT_EQ(a.index, b.index);  // the slot is reused...
  EXPECT_THROW(bp.moveProxy(a, {Vec3::Zero(), Vec3::Ones() * 1e-3}), std::logic_error);  // ...the old id is not
  EXPECT_NO_THROW(bp.moveProxy(b, {Vec3::Zero(), Vec3::Ones() * 2e-3}));
}

// ------------------------------------------------------------ swept boxes

Shape needleCapsule(int k) {
  // A 3/8 arc of radius 5 mm in T's x-y plane, as 8 capsules of wire radius 0.2 mm.
  const double r = 5e-3, a0 = -0.375 * kPi, a1 = 0.375 * kPi;
  const double s0 = a0 + (a1 - a0) * k / 8.0, s1 = a0 + (a1 - a0) * (k + 1) / 8.0;
  return Capsule{Vec3(r * std::cos(s0), r * std::sin(s0), 0), Vec3(r * std::cos(s1), r * std::sin(s1), 0), 0.2e-3};
}

Pose randomPose(std::mt19937& rng, double extent) {
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u(-extent, extent);
  Pose X;
  X.R_WT = Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized();
  X.p_WT = Vec3(u(rng), u(rng), u(rng));
  return X;
}

template <class S>
S posedShape(const Pose& X, const S& s) {
  if constexpr (std::is_same_v<S, Sphere>) {
    return {X.apply(s.p_WC), s.radius};
  } else if constexpr (std::is_same_v<S, Capsule>) {
    return {X.apply(s.p_WA), X.apply(s.p_WB), s.radius};
  } else {
    S b = s;
    b.X_WB = X * s.X_WB;
    return b;
  }
}

// A needle rotating by up to 180 degrees in one step: the rigid-motion box holds the
// shape at 400 intermediate poses of the same motion; the union of the end boxes does
// not (the arc bulges out), which is why the rigid overload exists.
TEST(SweptBounds, RigidMotionHoldsEveryIntermediatePose) {
  std::mt19937 rng(11);
  int union_misses = 0;
  for (int trial = 0; trial < 60; ++trial) {
    const Pose X0 = randomPose(rng, 10e-3);
    Pose X1 = randomPose(rng, 10e-3);
    if (trial % 3 == 0) X1.R_WT = X0.R_WT;  // pure translation too
    Box blade;
    blade.X_WB.p_WT = Vec3(6e-3, 0, 0);
    blade.half_extents = Vec3(5e-3, 1.5e-3, 0.15e-3);
    std::vector<Shape> shapes = {needleCapsule(0), needleCapsule(5), Sphere{Vec3(5e-3, 0, 0), 0.3e-3}, blade};
    for (const Shape& s_T : shapes) {
      const Aabb swept = sweptBounds(s_T, X0, X1);
      const Aabb ends = boundsOf(std::visit([&](const auto& s) -> Shape { return posedShape(X0, s); }, s_T))
                            .merged(boundsOf(std::visit([&](const auto& s) -> Shape { return posedShape(X1, s); }, s_T)));
      bool union_ok = true;
      for (int i = 0; i <= 400; ++i) {
        const double t = i / 400.0;
        Pose X;
        X.R_WT = X0.R_WT.slerp(t, X1.R_WT);
        X.p_WT = (1 - t) * X0.p_WT + t * X1.p_WT;
        const Aabb b = boundsOf(std::visit([&](const auto& s) -> Shape { return posedShape(X, s); }, s_T));
        ASSERT_TRUE(swept.contains(b)) << "trial " << trial << " t " << t;
        union_ok = union_ok && ends.contains(b);
      }
      union_misses += union_ok ? 0 : 1;
    }
  }
  EXPECT_GT(union_misses, 10);
}

// Linear end-point motion: the union of the end boxes holds every intermediate shape.
TEST(SweptBounds, UnionHoldsLinearMotion) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-5e-3, 5e-3);
  for (int trial = 0; trial < 100; ++trial) {
    const Capsule c0{Vec3(u(rng), u(rng), u(rng)), Vec3(u(rng), u(rng), u(rng)), 0.2e-3};
    const Capsule c1{Vec3(u(rng), u(rng), u(rng)), Vec3(u(rng), u(rng), u(rng)), 0.2e-3};
    const Aabb swept = sweptBounds(Shape{c0}, Shape{c1});
    for (int i = 0; i <= 50; ++i) {
      const double t = i / 50.0;
      const Capsule c{(1 - t) * c0.p_WA + t * c1.p_WA, (1 - t) * c0.p_WB + t * c1.p_WB, 0.2e-3};
      ASSERT_TRUE(swept.contains(boundsOf(c)));
    }
  }
  EXPECT_THROW(sweptBounds(Shape{Sphere{}}, Shape{Capsule{}}), InputError);
}

// ------------------------------------------------------------ on the vessel

// Random tool poses around the vessel and random tissue motion: the world's pairs
// are exactly the (tool, patch) pairs whose boxes overlap, where the tool box is its
// sweep with the end shape, inflated by the margin, and each patch box holds its
// triangles at both the start and the end of the step.
TEST(BroadPhase, VesselPairsEqualBruteForceOnRandomPoses) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorldDef def;
  def.margin = 0.2e-3;
  CollisionWorld world(mesh.vertices, mesh.triangles, def);
  std::mt19937 rng(3);
  std::normal_distribution<double> wobble(0.0, 20e-6);
  std::uniform_real_distribution<double> ux(-7e-3, 7e-3), uz(-5e-3, 65e-3), speed(0.0, 4e-3);
  Points3 p_start = mesh.vertices;
  std::vector<ProxyPair> pairs;
  int total_pairs = 0;
  for (int step = 0; step < 200; ++step) {
    Points3 p_end = p_start;
    for (int v = 0; v < p_end.cols(); ++v) p_end.col(v) += Vec3(wobble(rng), wobble(rng), wobble(rng));
    std::vector<ToolShape> tools;
    for (int k = 0; k < 6; ++k) {
      Pose X0 = randomPose(rng, 1.0);
      X0.p_WT = Vec3(ux(rng), ux(rng), uz(rng));
      Pose X1 = X0;
      X1.p_WT += speed(rng) * Vec3(ux(rng), ux(rng), ux(rng)).normalized();
      X1.R_WT = (X0.R_WT * Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * (k - 2), Vec3::UnitZ()))).normalized();
      Box blade;
      blade.half_extents = Vec3(5e-3, 1.5e-3, 0.15e-3);
      const Shape s_T = k < 3 ? needleCapsule(k) : k < 5 ? Shape{blade} : Shape{Sphere{Vec3::Zero(), 0.5e-3}};
      tools.push_back(rigidSweep(k, s_T, X0, X1));
    }
    world.refit(p_end);
    world.updateTools(tools);
    world.findPairs(pairs);

    std::vector<Aabb> tool_boxes, patch_boxes;
    std::vector<int> tool_ids, patch_ids;
    for (int k = 0; k < 6; ++k) {
      tool_boxes.push_back(tools[k].swept_W.merged(boundsOf(tools[k].shape_W)).inflated(def.margin));
      tool_ids.push_back(k);
    }
    for (int p = 0; p < world.patchCount(); ++p) {
      const Aabb& b = world.patchBounds(p);
      patch_boxes.push_back(b);
      patch_ids.push_back(p);
      for (int t : world.patchTriangles(p))
        for (int c = 0; c < 3; ++c) {
          ASSERT_TRUE(b.contains({p_start.col(mesh.triangles[t][c]), p_start.col(mesh.triangles[t][c])}));
          ASSERT_TRUE(b.contains({p_end.col(mesh.triangles[t][c]), p_end.col(mesh.triangles[t][c])}));
        }
    }
    ASSERT_EQ(pairs, bruteForce(tool_boxes, patch_boxes, tool_ids, patch_ids)) << "step " << step;
    total_pairs += static_cast<int>(pairs.size());
    p_start = p_end;
  }
  EXPECT_GT(total_pairs, 200);
  // A random walk of 20 um per coordinate per step: most steps leave the tree alone.
  EXPECT_GT(world.rebases(), 0);
  EXPECT_LT(world.rebases(), 100);
}

// A capsule that jumps across the vessel in one step: the start (x = -8 mm) and end
// (x = +8 mm) poses both miss the mesh, the sweep crosses both walls. The pairs hold
// the patches of the wall triangles on the capsule's path; the end-pose contacts are
// empty, which is what tells the engine to sub-step that pair.
TEST(BroadPhase, FastToolTunnellingThroughTheWallIsPaired) {
  const tissue::TriangleMesh mesh = tissue::makeVessel();
  CollisionWorld world(mesh.vertices, mesh.triangles);
  const Capsule start{Vec3(-8e-3, 0, 29.5e-3), Vec3(-8e-3, 0, 30.5e-3), 0.2e-3};
  const Capsule end{Vec3(8e-3, 0, 29.5e-3), Vec3(8e-3, 0, 30.5e-3), 0.2e-3};

  // Neither end pose is near any triangle.
  for (const Capsule& c : {start, end}) {
    EXPECT_TRUE(findContacts(c, mesh.vertices, mesh.triangles, {0, 0.0}).empty());
  }
  // Without the sweep (end pose only), nothing pairs.
  CollisionOutput out;
  const std::vector<ToolShape> end_only = {{0, Shape{end}, boundsOf(end), {}}};
  world.step(mesh.vertices, end_only, out);
  EXPECT_TRUE(out.pairs.empty());

  const std::vector<ToolShape> tools = {linearSweep(0, Shape{start}, Shape{end})};
  world.step(mesh.vertices, tools, out);
  EXPECT_TRUE(out.contacts.empty());
  std::set<int> paired;
  for (const ProxyPair& p : out.pairs) paired.insert(p.patch);
  // The triangles the capsule's path crosses: those a capsule spanning the whole
  // path (from x = -8 mm to +8 mm at y = 0) touches, on both walls.
  const Capsule path{Vec3(-8e-3, 0, 30e-3), Vec3(8e-3, 0, 30e-3), 0.2e-3};
  const std::vector<Contact> crossed = findContacts(path, mesh.vertices, mesh.triangles, {0, 0.0});
  ASSERT_GE(crossed.size(), 2u);
  bool left = false, right = false;
  for (const Contact& c : crossed) {
    EXPECT_TRUE(paired.count(world.patchOf(c.triangle))) << "triangle " << c.triangle;
    (c.point_W.x() < 0 ? left : right) = true;
  }
  EXPECT_TRUE(left && right);
}

// ------------------------------------------------------------ bad input

TEST(BroadPhase, DegenerateInputThrows) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  BroadPhase bp;
  EXPECT_THROW(bp.createProxy(ProxyKind::kTool, {Vec3(nan, 0, 0), Vec3::Ones()}, 0), InputError);
  EXPECT_THROW(bp.createProxy(ProxyKind::kTool, {Vec3::Ones(), Vec3::Zero()}, 0), InputError);  // inverted
  EXPECT_THROW(BroadPhase(BroadPhaseDef{-1.0}), InputError);

  Pose bad;
  bad.p_WT = Vec3(inf, 0, 0);
  EXPECT_THROW(sweptBounds(Shape{Sphere{Vec3::Zero(), 1e-3}}, bad, Pose{}), InputError);
  Pose nonunit;
  nonunit.R_WT.coeffs() << 0, 0, 0, 2;
  EXPECT_THROW(sweptBounds(Shape{Sphere{Vec3::Zero(), 1e-3}}, Pose{}, nonunit), InputError);
  EXPECT_THROW(sweptBounds(Shape{Sphere{Vec3(nan, 0, 0), 1e-3}}, Shape{Sphere{Vec3::Zero(), 1e-3}}), InputError);
  EXPECT_THROW(sweptBounds(Shape{Capsule{Vec3::Zero(), Vec3::Ones(), -1.0}}, Pose{}, Pose{}), InputError);
}

}  // namespace
}  // namespace sutura::collision
