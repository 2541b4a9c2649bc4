#include <sutura/collision/collision_world.hpp>

#include <sutura/collision/box_triangle.hpp>
#include <sutura/collision/capsule_triangle.hpp>
#include <sutura/collision/sphere_triangle.hpp>

#include "checks.hpp"
#include "detail_patches.hpp"

#include <fcl/math/bv/utility.h>
#include <fcl/geometry/bvh/BVH_model.h>
#include <fcl/math/bv/AABB.h>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <string>
#include <unordered_map>

namespace sutura::collision {

void validate(const CollisionWorldDef& def) {
  if (def.triangles_per_patch < 1) {
    throw InputError("CollisionWorldDef::triangles_per_patch",
                     "must be >= 1, got " + std::to_string(def.triangles_per_patch));
  }
  if (!std::isfinite(def.margin) || def.margin < 0.0) {
    std::ostringstream s;
    s << "must be finite and >= 0 m, got " << def.margin;
    throw InputError("CollisionWorldDef::margin", s.str());
  }
  validate(BroadPhaseDef{def.broad_phase_slack});
  if (!std::isfinite(def.cull_slack) || def.cull_slack < 0.0) {
    std::ostringstream s;
    s << "must be finite and >= 0 m, got " << def.cull_slack;
    throw InputError("CollisionWorldDef::cull_slack", s.str());
  }
}

ToolShape linearSweep(int tool_feature, const Shape& start_W, const Shape& end_W) {
  return {tool_feature, end_W, sweptBounds(start_W, end_W), {}};
}

ToolShape rigidSweep(int tool_feature, const Shape& shape_T, const Pose& X_WT0, const Pose& X_WT1) {
  ToolShape out;
  out.tool_feature = tool_feature;
  out.swept_W = sweptBounds(shape_T, X_WT0, X_WT1);
  out.shape_W = std::visit(
      [&](const auto& s) -> Shape {
        using S = std::decay_t<decltype(s)>;
        if constexpr (std::is_same_v<S, Sphere>) {
          return Sphere{X_WT1.apply(s.p_WC), s.radius};
        } else if constexpr (std::is_same_v<S, Capsule>) {
          return Capsule{X_WT1.apply(s.p_WA), X_WT1.apply(s.p_WB), s.radius};
        } else {
          Box b = s;
          b.X_WB = X_WT1 * s.X_WB;
          return b;
        }
      },
      shape_T);
  return out;
}

namespace {

using Clock = std::chrono::steady_clock;
double seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

using Bvh = fcl::BVHModel<fcl::AABBd>;
// Spare tree vertices per patch: a cut re-points a patch's triangles onto at most a
// few new (duplicated) vertices at a time; when they run out the patch is rebuilt.
// A progressing cut adds about two per edit to the patches along it: with 4 slots
// every other edit of the hybrid cut scene (cut.json) rebuilt a patch (remap 30-45 us against 5-10
// us), with 8 none of its later edits does.
constexpr int kSpareSlots = 8;
// Changed triangles one patch can re-point in one call (more: it is rebuilt).
constexpr int kRepointTriangles = 16;

struct Patch {
  std::vector<int> triangles;  // global ids, ascending
  std::vector<int> tree_triangles;  // global ids in the FCL tree's primitive order
  std::vector<int> vertices;   // global ids; position = the vertex's id in the FCL tree
  // The last free_slots entries of `vertices` are spare tree vertices no triangle uses
  // (a copy of vertices[0]): a cut's duplicate takes one without a new tree.
  int free_slots = 0;
  std::unique_ptr<Bvh> bvh;    // over the patch's triangles in local vertex ids
  std::uint64_t fitted_to = 0;  // positions revision the FCL tree was last fitted to
  std::uint64_t revision = 0;   // bumped on each rebuild
  ProxyId proxy;
  bool alive = false;
  Aabb ref_box;                // its vertices' box at the last rebase; the proxy is this + inflation
  Aabb exact;                  // this step's box, fattened by the step's motion (computed on demand)
  std::uint64_t exact_at = 0;  // positions revision `exact` belongs to
};

void checkSkip(const ToolShape& tool, int i, std::size_t triangles) {
  if (tool.skip_triangles.empty() || tool.skip_triangles.size() == triangles) return;
  throw InputError("ToolShape[" + std::to_string(i) + "].skip_triangles",
                   "has " + std::to_string(tool.skip_triangles.size()) + " entries, the mesh " +
                       std::to_string(triangles) + " triangles");
}

void checkShape(const Shape& shape, int i) {
  const std::string where = "ToolShape[" + std::to_string(i) + "]";
  try {
    std::visit(
        [](const auto& s) {
          using S = std::decay_t<decltype(s)>;
          if constexpr (std::is_same_v<S, Sphere>) {
            detail::checkFinite(s.p_WC, "Sphere::p_WC");
            detail::checkRadius(s.radius, "Sphere::radius");
          } else if constexpr (std::is_same_v<S, Capsule>) {
            detail::checkFinite(s.p_WA, "Capsule::p_WA");
            detail::checkFinite(s.p_WB, "Capsule::p_WB");
            detail::checkRadius(s.radius, "Capsule::radius");
          } else {
            detail::checkBox(s);
          }
        },
        shape);
  } catch (const InputError& e) {
    throw InputError(where + "." + e.where(), e.what());
  }
}

TriangleContact kernel(const Sphere& s, const TriangleGeom& t) { return sphereTriangle(s, t); }
TriangleContact kernel(const Capsule& c, const TriangleGeom& t) { return capsuleTriangle(c, t); }
TriangleContact kernel(const Box& b, const TriangleGeom& t) { return boxTriangle(b, t); }

// The box's own separating axes (its three axes and the triangle's normal), checked
// before the 0.9 us box kernel: a triangle separated from the box by more than the
// margin along any axis is farther than the margin, so brute force would not report
// it either. The 1e-12 m allowance keeps rounding from dropping a borderline one.
struct BoxAxes {
  Mat3 R = Mat3::Identity();
  Vec3 c = Vec3::Zero(), h = Vec3::Zero();
  double reach = 0.0;  // margin + allowance
};
bool boxSeparated(const BoxAxes& b, const Vec3& a, const Vec3& v1, const Vec3& v2) {
  for (int k = 0; k < 3; ++k) {
    const Vec3 u = b.R.col(k);
    const double d0 = u.dot(a - b.c), d1 = u.dot(v1 - b.c), d2 = u.dot(v2 - b.c);
    const double lim = b.h[k] + b.reach;
    if (std::min({d0, d1, d2}) > lim || std::max({d0, d1, d2}) < -lim) return true;
  }
  const Vec3 n = (v1 - a).cross(v2 - a);
  const double len = n.norm();
  if (!(len > 0.0)) return false;  // degenerate: let the kernel report it
  const Vec3 nu = n / len;
  const double r = b.h[0] * std::abs(nu.dot(b.R.col(0))) + b.h[1] * std::abs(nu.dot(b.R.col(1))) +
                   b.h[2] * std::abs(nu.dot(b.R.col(2)));
  return std::abs(nu.dot(b.c - a)) > r + b.reach;
}

// The same idea for spheres and capsules (a sphere is a zero-length segment): every
// triangle point lies within rho of the centroid c, so dist(segment, triangle) >=
// dist(segment, c) - rho; and a segment whose ends both lie beyond radius + margin on
// one side of the triangle's plane is farther than that too. Either rejects a
// candidate without the ~0.2 us kernel.
struct SegmentReach {
  Vec3 a, b;
  double reach;  // radius + margin + allowance
};
bool segmentSeparated(const SegmentReach& s, const Vec3& p0, const Vec3& p1, const Vec3& p2) {
  const Vec3 c = (p0 + p1 + p2) / 3.0;
  const double rho = std::sqrt(std::max({(p0 - c).squaredNorm(), (p1 - c).squaredNorm(), (p2 - c).squaredNorm()}));
  const Vec3 ab = s.b - s.a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0.0 ? std::clamp((c - s.a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  if ((c - (s.a + t * ab)).norm() - rho > s.reach) return true;
  const Vec3 n = (p1 - p0).cross(p2 - p0);
  const double len = n.norm();
  if (!(len > 0.0)) return false;  // degenerate: let the kernel report it
  const double da = n.dot(s.a - p0) / len, db = n.dot(s.b - p0) / len;
  return (da > s.reach && db > s.reach) || (da < -s.reach && db < -s.reach);
}

// One pass over n doubles: copies x into out and returns max |x - ref| and
// sum |x - ref|. The sum is non-finite iff some x is (ref is finite): x86's max drops
// NaNs, the sum keeps them. Four accumulator pairs hide the max/add latency; this one
// pass replaced three Eigen passes (sum, max, copy) that cost about twice as much.
struct DriftScan {
  double max = 0.0, sum = 0.0;
};
DriftScan scanDrift(const double* x, const double* ref, double* out, int n) {
  DriftScan r;
  int i = 0;
#if defined(__SSE2__)
  const __m128d sign = _mm_set1_pd(-0.0);
  __m128d m0 = _mm_setzero_pd(), m1 = m0, m2 = m0, m3 = m0, s0 = m0, s1 = m0, s2 = m0, s3 = m0;
  for (; i + 7 < n; i += 8) {
    const __m128d x0 = _mm_loadu_pd(x + i), x1 = _mm_loadu_pd(x + i + 2), x2 = _mm_loadu_pd(x + i + 4),
                  x3 = _mm_loadu_pd(x + i + 6);
    const __m128d d0 = _mm_andnot_pd(sign, _mm_sub_pd(x0, _mm_loadu_pd(ref + i)));
    const __m128d d1 = _mm_andnot_pd(sign, _mm_sub_pd(x1, _mm_loadu_pd(ref + i + 2)));
    const __m128d d2 = _mm_andnot_pd(sign, _mm_sub_pd(x2, _mm_loadu_pd(ref + i + 4)));
    const __m128d d3 = _mm_andnot_pd(sign, _mm_sub_pd(x3, _mm_loadu_pd(ref + i + 6)));
    m0 = _mm_max_pd(m0, d0), m1 = _mm_max_pd(m1, d1), m2 = _mm_max_pd(m2, d2), m3 = _mm_max_pd(m3, d3);
    s0 = _mm_add_pd(s0, d0), s1 = _mm_add_pd(s1, d1), s2 = _mm_add_pd(s2, d2), s3 = _mm_add_pd(s3, d3);
    _mm_storeu_pd(out + i, x0), _mm_storeu_pd(out + i + 2, x1), _mm_storeu_pd(out + i + 4, x2),
        _mm_storeu_pd(out + i + 6, x3);
  }
  alignas(16) double mm[2], ss[2];
  _mm_store_pd(mm, _mm_max_pd(_mm_max_pd(m0, m1), _mm_max_pd(m2, m3)));
  _mm_store_pd(ss, _mm_add_pd(_mm_add_pd(s0, s1), _mm_add_pd(s2, s3)));
  r.max = std::max(mm[0], mm[1]);
  r.sum = ss[0] + ss[1];
#endif
  for (; i < n; ++i) {
    const double d = std::abs(x[i] - ref[i]);
    r.max = std::max(r.max, d);
    r.sum += d;
    out[i] = x[i];
  }
  return r;
}

}  // namespace

struct CollisionWorld::Impl {
  // Persistent contact ids: (tool feature, triangle) -> id of the last step's contacts.
  static std::uint64_t pairKey(int tool_feature, int triangle) {
    return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(tool_feature)) << 32) | static_cast<std::uint32_t>(triangle);
  }
  std::unordered_map<std::uint64_t, std::int64_t> live_ids, next_live_ids;
  std::int64_t next_persistent_id = 0;
  CollisionWorldDef def;
  BroadPhase broad;
  std::vector<Triangle> triangles;
  Points3 p_WV;                 // positions at the last refit (the next step's start)
  Points3 spare;                // after a refit: the positions before it (the step's start)
  Points3 ref;                  // positions at the last rebase
  double inflation = 0.0;       // m; patch proxies are ref_box grown by this
  double last_drift = 0.0;      // m; D of the last refit, largest coordinate drift from ref
  std::int64_t rebases = 0;
  std::vector<Aabb> tool_boxes;  // exact tool proxy boxes of this step
  std::vector<ProxyPair> raw_pairs;
  std::uint64_t positions_revision = 1;
  std::vector<Patch> patches;
  std::vector<int> patch_of;    // triangle -> patch
  std::vector<ProxyId> tool_proxies;
  // Scratch reused every step: no allocation in the steady state.
  std::vector<fcl::Vector3d> local_points;
  std::vector<int> stack;
  std::vector<int> candidates;
  explicit Impl(const CollisionWorldDef& d) : def(d), broad(BroadPhaseDef{d.broad_phase_slack}) {}

  // The patch's box this step: its vertices' box grown by their largest motion in the
  // last refit (Euclidean), so it holds the patch at every instant of the step.
  Aabb exactBox(const Patch& patch) const {
    using A2 = Eigen::Array2d;  // (x, y) in one SSE register, z beside it
    constexpr double kInf = std::numeric_limits<double>::infinity();
    const double* x = p_WV.data();
    const double* x0 = spare.data();
    A2 lo = A2::Constant(kInf), hi = A2::Constant(-kInf);
    double zlo = kInf, zhi = -kInf, m2 = 0.0;
    for (int v : patch.vertices) {
      const double* p = x + 3 * v;
      const double* q = x0 + 3 * v;
      const A2 xy = Eigen::Map<const A2>(p);
      lo = lo.min(xy), hi = hi.max(xy);
      zlo = std::min(zlo, p[2]), zhi = std::max(zhi, p[2]);
      const double dx = p[0] - q[0], dy = p[1] - q[1], dz = p[2] - q[2];
      m2 = std::max(m2, dx * dx + dy * dy + dz * dz);
    }
    const double m = std::sqrt(m2);
    return {Vec3(lo[0] - m, lo[1] - m, zlo - m), Vec3(hi[0] + m, hi[1] + m, zhi + m)};
  }
  const Aabb& cachedExact(Patch& patch) {
    if (patch.exact_at != positions_revision) {
      patch.exact = exactBox(patch);
      patch.exact_at = positions_revision;
    }
    return patch.exact;
  }

  // Takes the current positions as the new reference: every patch's reference box is
  // recomputed and its proxy set to it grown by the slack plus room for this step's
  // motion. The only pass over every patch's vertices, and it runs only when the
  // tissue has drifted past the slack since the last one.
  void rebase(double motion_inf) {
    ref = p_WV;
    inflation = def.broad_phase_slack + std::sqrt(3.0) * motion_inf;
    for (Patch& patch : patches) {
      if (!patch.alive) continue;
      patch.ref_box = vertexBounds(patch);
      broad.moveProxy(patch.proxy, patch.ref_box.inflated(inflation));
    }
    ++rebases;
  }

  void checkPositions(const Points3& p, const char* what) const {
    if (!p.allFinite()) {
      for (int v = 0; v < p.cols(); ++v) {
        if (!p.col(v).allFinite()) {
          std::ostringstream s;
          s.precision(17);
          s << what << ": non-finite position (" << p.col(v).transpose() << ")";
          throw InputError("vertex " + std::to_string(v), s.str());
        }
      }
    }
  }

  static void checkTriangles(const std::vector<Triangle>& tris, int nv) {
    for (int k = 0; k < static_cast<int>(tris.size()); ++k) {
      for (int i : tris[k]) {
        if (i < 0 || i >= nv) {
          throw InputError("triangle " + std::to_string(k),
                           "vertex index " + std::to_string(i) + " out of range [0, " + std::to_string(nv) + ")");
        }
      }
    }
  }

  static Aabb boundsIn(const Points3& p, const Patch& patch) {
    Aabb b{Vec3::Constant(std::numeric_limits<double>::infinity()),
           Vec3::Constant(-std::numeric_limits<double>::infinity())};
    for (int v : patch.vertices) {
      b.lo = b.lo.cwiseMin(p.col(v));
      b.hi = b.hi.cwiseMax(p.col(v));
    }
    return b;
  }
  Aabb vertexBounds(const Patch& patch) const { return boundsIn(p_WV, patch); }
  Aabb referenceBounds(const Patch& patch) const { return boundsIn(ref, patch); }

  bool appendOnly(const TopologyRemap& remap, int nv, int nt) const;
  bool repoint(Patch& patch, const std::vector<int>& changed, const std::vector<Triangle>& old_triangles);
  RemapResult applyAppendOnly(const TopologyRemap& remap, const Points3& p_WV, const std::vector<Triangle>& triangles);

  // (Re)builds a patch's vertex list, FCL tree and box from its triangle list.
  void rebuild(Patch& patch) {
    std::vector<int>& vs = patch.vertices;
    vs.clear();
    for (int t : patch.triangles) vs.insert(vs.end(), triangles[t].begin(), triangles[t].end());
    std::sort(vs.begin(), vs.end());
    vs.erase(std::unique(vs.begin(), vs.end()), vs.end());
    const std::size_t used = vs.size();
    std::vector<fcl::Vector3d> points(used + kSpareSlots);
    for (std::size_t i = 0; i < used; ++i) points[i] = p_WV.col(vs[i]);
    for (int k = 0; k < kSpareSlots; ++k) points[used + k] = points[0];
    std::vector<fcl::Triangle> local;
    local.reserve(patch.triangles.size());
    patch.tree_triangles = patch.triangles;
    for (int t : patch.tree_triangles) {
      int l[3];
      for (int k = 0; k < 3; ++k) {
        l[k] = static_cast<int>(std::lower_bound(vs.begin(), vs.end(), triangles[t][k]) - vs.begin());
      }
      local.emplace_back(l[0], l[1], l[2]);
    }
    vs.insert(vs.end(), kSpareSlots, vs[0]);
    patch.free_slots = kSpareSlots;
    patch.bvh = std::make_unique<Bvh>();
    patch.bvh->beginModel(static_cast<int>(local.size()), static_cast<int>(points.size()));
    patch.bvh->addSubModel(points, local);
    patch.bvh->endModel();
    patch.fitted_to = positions_revision;
    patch.exact_at = 0;
    ++patch.revision;
    // From the reference positions, like every other patch's box: the refit's drift
    // bound is measured from them (ref must cover every vertex here).
    patch.ref_box = referenceBounds(patch);
    if (patch.alive) {
      broad.moveProxy(patch.proxy, patch.ref_box.inflated(inflation));
    } else {
      // No slack of the broad phase's own: the box is already conservative and moves
      // only at a rebase.
      patch.proxy = broad.createProxy(ProxyKind::kPatch, patch.ref_box.inflated(inflation),
                                      static_cast<int>(&patch - patches.data()), 0.0);
      patch.alive = true;
    }
  }

  // Refits the FCL tree to the current positions (its structure stays) if a vertex
  // moved more than cull_slack along an axis since the last fit; returns whether it
  // did. FCL's refit costs ~1.3 us for a 36-triangle patch (out-of-line calls per
  // node), more than the check. The replace API is used, not the update API: FCL's
  // update keeps the previous frame and fits each leaf around both frames, and for a
  // patch last touched many steps ago that "previous frame" would be stale.
  bool fit(Patch& patch) {
    if (patch.fitted_to == positions_revision) return false;
    const fcl::Vector3d* fitted = patch.bvh->vertices;
    double drift = 0.0;
    for (std::size_t i = 0; i < patch.vertices.size(); ++i) {
      drift = std::max(drift, (p_WV.col(patch.vertices[i]) - fitted[i]).cwiseAbs().maxCoeff());
    }
    if (drift <= def.cull_slack) {
      patch.fitted_to = positions_revision;
      return false;
    }
    local_points.resize(patch.vertices.size());
    for (std::size_t i = 0; i < patch.vertices.size(); ++i) local_points[i] = p_WV.col(patch.vertices[i]);
    patch.bvh->beginReplaceModel();
    patch.bvh->replaceSubModel(local_points);
    patch.bvh->endReplaceModel(true, true);
    patch.fitted_to = positions_revision;
    return true;
  }

  void rebuildPatchOf() {
    patch_of.assign(triangles.size(), -1);
    for (int p = 0; p < static_cast<int>(patches.size()); ++p)
      for (int t : patches[p].triangles) patch_of[t] = p;
  }
};

CollisionWorld::CollisionWorld(const Points3& p_WV, const std::vector<Triangle>& triangles,
                               const CollisionWorldDef& def) {
  validate(def);
  if (triangles.empty()) throw InputError("CollisionWorld", "empty mesh: no triangles");
  impl_ = std::make_unique<Impl>(def);
  impl_->checkPositions(p_WV, "CollisionWorld");
  Impl::checkTriangles(triangles, static_cast<int>(p_WV.cols()));
  impl_->triangles = triangles;
  impl_->p_WV = p_WV;
  impl_->spare = p_WV;
  impl_->ref = p_WV;
  impl_->inflation = def.broad_phase_slack;

  std::vector<int> all(triangles.size());
  for (int k = 0; k < static_cast<int>(all.size()); ++k) all[k] = k;
  const std::vector<std::vector<int>> groups = detail::clusterTriangles(p_WV, triangles, all, def.triangles_per_patch);
  impl_->patches.resize(groups.size());
  for (std::size_t p = 0; p < groups.size(); ++p) {
    impl_->patches[p].triangles = groups[p];
    std::sort(impl_->patches[p].triangles.begin(), impl_->patches[p].triangles.end());
    impl_->rebuild(impl_->patches[p]);
  }
  impl_->rebuildPatchOf();
}

CollisionWorld::~CollisionWorld() = default;
CollisionWorld::CollisionWorld(CollisionWorld&&) noexcept = default;
CollisionWorld& CollisionWorld::operator=(CollisionWorld&&) noexcept = default;

void CollisionWorld::refit(const Points3& p_WV) {
  Impl& w = *impl_;
  if (p_WV.cols() != w.p_WV.cols()) {
    throw InputError("p_WV", "has " + std::to_string(p_WV.cols()) + " vertices, the mesh " +
                                 std::to_string(w.p_WV.cols()));
  }
  // One vectorised reduction over the flat arrays instead of a pass over every patch:
  // D, the largest drift of a coordinate since the last rebase. A coordinate's motion
  // in this step is at most D + D_prev (both measured from the same reference), so a
  // patch's box this step (its vertices' box grown by their largest Euclidean motion,
  // <= sqrt(3) (D + D_prev)) lies within its reference box grown by
  // D + sqrt(3) (D + D_prev). While that stays within the proxies' inflation the
  // broad-phase tree needs no update; exact boxes are computed only for the patches
  // it pairs (findPairs). Stored positions are always finite and change only after
  // the input is checked, so refused input leaves the world as it was.
  // Eigen's NaN-propagating max is not vectorised in Eigen 3.4 (2.8x slower than a
  // sum plus a fast max, measured), hence the hand-written scan.
  const int n = 3 * static_cast<int>(p_WV.cols());
  const DriftScan scan = scanDrift(p_WV.data(), w.ref.data(), w.spare.data(), n);  // spare: no allocation
  if (!std::isfinite(scan.sum)) {
    try {
      w.checkPositions(p_WV, "refit");
    } catch (const InputError&) {
      // The scan wrote the refused positions into the spare buffer, which holds the
      // step's start positions between refits; put back a finite state (no motion).
      w.spare = w.p_WV;
      throw;
    }
  }
  const double drift = scan.max;
  w.p_WV.swap(w.spare);  // double buffer
  ++w.positions_revision;
  const double motion_bound = drift + w.last_drift;
  w.last_drift = drift;
  // 1e-12 m covers the rounding of the differences (coordinates ~0.1 m, ulp ~1e-17 m).
  if (drift + std::sqrt(3.0) * motion_bound > w.inflation - 1e-12) {
    // The room left for this step's motion uses the motion itself (one more pass, only
    // here): D + D_prev can be far larger and would inflate every proxy for good.
    const Eigen::Map<const Eigen::ArrayXd> now(w.p_WV.data(), n), before(w.spare.data(), n);
    w.rebase(n > 0 ? (now - before).abs().maxCoeff() : 0.0);
    w.last_drift = 0.0;
  }
}

void CollisionWorld::updateTools(std::span<const ToolShape> tools) {
  Impl& w = *impl_;
  for (int i = 0; i < static_cast<int>(tools.size()); ++i) {
    checkShape(tools[i].shape_W, i);
    checkSkip(tools[i], i, w.triangles.size());
    const Aabb& s = tools[i].swept_W;
    if (!s.isFinite() || (s.lo.array() > s.hi.array()).any()) {
      throw InputError("ToolShape[" + std::to_string(i) + "].swept_W", "must be finite with lo <= hi");
    }
  }
  while (w.tool_proxies.size() > tools.size()) {
    w.broad.destroyProxy(w.tool_proxies.back());
    w.tool_proxies.pop_back();
  }
  for (int i = 0; i < static_cast<int>(tools.size()); ++i) {
    // The end shape is added to the sweep in case the caller's bound left it out, and
    // the margin so that a triangle within the margin of the end shape always pairs.
    const Aabb b = tools[i].swept_W.merged(boundsOf(tools[i].shape_W)).inflated(w.def.margin);
    w.tool_boxes.resize(tools.size());
    w.tool_boxes[i] = b;
    if (i < static_cast<int>(w.tool_proxies.size())) {
      w.broad.moveProxy(w.tool_proxies[i], b);
    } else {
      w.tool_proxies.push_back(w.broad.createProxy(ProxyKind::kTool, b, i));
    }
  }
}

void CollisionWorld::findPairs(std::vector<ProxyPair>& pairs) {
  Impl& w = *impl_;
  // The tree holds conservative patch boxes; the exact ones decide.
  w.broad.findPairs(w.raw_pairs);
  pairs.clear();
  for (const ProxyPair& pr : w.raw_pairs) {
    if (w.tool_boxes[pr.tool].overlaps(w.cachedExact(w.patches[pr.patch]))) pairs.push_back(pr);
  }
}

void CollisionWorld::narrowPhase(std::span<const ToolShape> tools, const std::vector<ProxyPair>& pairs,
                                 CollisionOutput& out) {
  Impl& w = *impl_;
  CollisionProfile& prof = out.profile;
  out.contacts.clear();
  prof.pairs = static_cast<int>(pairs.size());
  prof.pair_triangles = prof.patches_refit = prof.fcl_candidates = prof.cull_candidates = prof.kernel_calls =
      prof.contacts = prof.touching = 0;
  prof.cull_s = prof.kernel_s = 0.0;
  const double margin = w.def.margin;
  std::size_t k = 0;
  while (k < pairs.size()) {
    const int tool = pairs[k].tool;
    if (tool < 0 || tool >= static_cast<int>(tools.size())) {
      throw std::logic_error("CollisionWorld::narrowPhase: pair names tool " + std::to_string(tool) +
                             " but only " + std::to_string(tools.size()) + " were given");
    }
    const Clock::time_point t0 = Clock::now();
    const Shape& shape = tools[tool].shape_W;
    const std::span<const std::uint8_t> skip = tools[tool].skip_triangles;
    checkSkip(tools[tool], tool, w.triangles.size());
    // The same query box as findContacts, so the candidates are the same triangles.
    Aabb q = boundsOf(shape);
    q.lo.array() -= margin;
    q.hi.array() += margin;
    // FCL trees may be up to cull_slack stale, so they are asked with the box grown
    // by that much, and what they return is re-checked against the current triangle
    // box with findContacts' own test.
    const fcl::AABBd query(q.lo.array() - w.def.cull_slack, q.hi.array() + w.def.cull_slack);
    w.candidates.clear();
    for (; k < pairs.size() && pairs[k].tool == tool; ++k) {
      Patch& patch = w.patches[pairs[k].patch];
      prof.pair_triangles += static_cast<int>(patch.triangles.size());
      if (w.fit(patch)) ++prof.patches_refit;
      // Our own descent over FCL's tree: FCL's collide() would run its own
      // mesh-shape narrow phase (libccd, no margin); we only want the culled leaves.
      // The nodes are read in place (getBV(i) is bvs[i], one array): FCL's accessors
      // and AABB::overlap are out-of-line calls into the shared library, which made
      // this descent cost more than the kernels in a profile.
      const fcl::BVNode<fcl::AABBd>* nodes = &patch.bvh->getBV(0);
      const Vec3 qlo = query.min_, qhi = query.max_;
      w.stack.clear();
      w.stack.push_back(0);
      while (!w.stack.empty()) {
        const fcl::BVNode<fcl::AABBd>& node = nodes[w.stack.back()];
        w.stack.pop_back();
        // The same closed-box test as fcl::AABB::overlap.
        if ((node.bv.min_.array() > qhi.array()).any() || (qlo.array() > node.bv.max_.array()).any()) continue;
        if (node.first_child < 0) {  // a leaf: BVNodeBase::isLeaf / primitiveId
          ++prof.fcl_candidates;
          const int t = patch.tree_triangles[-(node.first_child + 1)];
          if (!skip.empty() && skip[t]) continue;
          const Triangle& tri = w.triangles[t];
          const Vec3 a = w.p_WV.col(tri[0]), b = w.p_WV.col(tri[1]), c = w.p_WV.col(tri[2]);
          const Vec3 lo = a.cwiseMin(b).cwiseMin(c), hi = a.cwiseMax(b).cwiseMax(c);
          if ((lo.array() > q.hi.array()).any() || (hi.array() < q.lo.array()).any()) continue;
          w.candidates.push_back(t);
        } else {
          w.stack.push_back(node.first_child + 1);
          w.stack.push_back(node.first_child);
        }
      }
    }
    std::sort(w.candidates.begin(), w.candidates.end());
    prof.cull_candidates += static_cast<int>(w.candidates.size());
    const Clock::time_point t1 = Clock::now();

    const bool is_box = std::holds_alternative<Box>(shape);
    BoxAxes axes;
    SegmentReach seg{Vec3::Zero(), Vec3::Zero(), 0.0};
    if (is_box) {
      const Box& b = std::get<Box>(shape);
      axes = {b.X_WB.R_WT.normalized().toRotationMatrix(), b.X_WB.p_WT, b.half_extents, margin + 1e-12};
    } else if (const Capsule* c = std::get_if<Capsule>(&shape)) {
      seg = {c->p_WA, c->p_WB, c->radius + margin + 1e-12};
    } else {
      const Sphere& sp = std::get<Sphere>(shape);
      seg = {sp.p_WC, sp.p_WC, sp.radius + margin + 1e-12};
    }
    for (int t : w.candidates) {
      const Triangle& tri = w.triangles[t];
      const TriangleGeom geom{w.p_WV.col(tri[0]), w.p_WV.col(tri[1]), w.p_WV.col(tri[2])};
      if (is_box ? boxSeparated(axes, geom.p_WA, geom.p_WB, geom.p_WC)
                 : segmentSeparated(seg, geom.p_WA, geom.p_WB, geom.p_WC)) {
        continue;
      }
      ++prof.kernel_calls;
      TriangleContact c;
      try {
        c = std::visit([&](const auto& s) { return kernel(s, geom); }, shape);
      } catch (const InputError& e) {
        if (e.where().rfind("TriangleGeom", 0) == 0) throw InputError("triangle " + std::to_string(t), e.what());
        throw;
      }
      if (c.signed_distance > margin) continue;
      out.contacts.push_back(makeContact(c, static_cast<int>(out.contacts.size()), tools[tool].tool_feature, t));
      if (c.signed_distance <= 0.0) ++prof.touching;
    }
    const Clock::time_point t2 = Clock::now();
    prof.cull_s += seconds(t0, t1);
    prof.kernel_s += seconds(t1, t2);
  }
  prof.contacts = static_cast<int>(out.contacts.size());
  w.next_live_ids.clear();
  for (Contact& c : out.contacts) {
    const std::uint64_t key = Impl::pairKey(c.tool_feature, c.triangle);
    const auto it = w.live_ids.find(key);
    c.persistent_id = it != w.live_ids.end() ? it->second : w.next_persistent_id++;
    w.next_live_ids.emplace(key, c.persistent_id);
  }
  w.live_ids.swap(w.next_live_ids);
}

void CollisionWorld::step(const Points3& p_WV, std::span<const ToolShape> tools, CollisionOutput& out) {
  const std::int64_t rebases_before = impl_->rebases;
  const Clock::time_point t0 = Clock::now();
  refit(p_WV);
  const Clock::time_point t1 = Clock::now();
  updateTools(tools);
  findPairs(out.pairs);
  const Clock::time_point t2 = Clock::now();
  narrowPhase(tools, out.pairs, out);
  out.profile.rebases = static_cast<int>(impl_->rebases - rebases_before);
  out.profile.refit_s = seconds(t0, t1);
  out.profile.broad_phase_s = seconds(t1, t2);
}

// A cut's usual table (the incision's: tissue/incision.hpp): every old vertex and
// triangle keeps its id and vertices are only appended. Two compare loops decide it.
bool CollisionWorld::Impl::appendOnly(const TopologyRemap& remap, int nv, int nt) const {
  const int old_nv = static_cast<int>(p_WV.cols());
  const int old_nt = static_cast<int>(triangles.size());
  if (nv < old_nv || nt != old_nt) return false;
  // Branch-free OR-reductions: they vectorise, an early-exit loop does not.
  int diff = 0;
  for (int v = 0; v < old_nv; ++v) diff |= remap.vertex_new_of_old[v] ^ v;
  for (int t = 0; t < old_nt; ++t) diff |= remap.triangle_new_of_old[t] ^ t;
  return diff == 0;
}

// The append-only remap, incrementally: only the patches holding a changed triangle
// are rebuilt (vertex list, FCL tree, proxy); every other patch, proxy and the
// broad-phase tree stay as they are. The reference positions the proxies were fitted
// to are kept (new vertices take their current position as reference), and the
// drift of the cut's positions from them becomes the last refit's drift, so the next
// refit's motion bound (see refit) stays exact without the rebase of every patch the
// general path ends with. The remaining O(mesh) work is two compare loops, one fused
// drift/finiteness/copy scan of the positions and one copy of them.
// A patch whose triangles keep their ids but some now use new (duplicated) vertices:
// the triangles are re-pointed in the FCL tree without rebuilding it. A new vertex
// takes a spare tree vertex, given the fitted position of the corner it replaces, so
// every leaf box still bounds its triangle's fitted corners and the tree stays valid;
// the next query refits it if the new vertex has drifted past cull_slack (fit()).
// Returns false (nothing changed) when the patch has too few spare vertices.
bool CollisionWorld::Impl::repoint(Patch& patch, const std::vector<int>& changed,
                                   const std::vector<Triangle>& old_triangles) {
  struct Edit {
    int leaf, corner, local;
  };
  Edit edits[3 * kRepointTriangles];
  int n_edits = 0, slots = patch.free_slots;
  std::vector<int>& vs = patch.vertices;
  const int first_free = static_cast<int>(vs.size()) - patch.free_slots;
  std::pair<int, int> added[kSpareSlots];  // (global id, slot) taken in this call
  int n_added = 0;
  for (std::size_t k = 0; k < changed.size(); ++k) {
    const int t = changed[k];
    const int leaf = static_cast<int>(std::find(patch.tree_triangles.begin(), patch.tree_triangles.end(), t) -
                                      patch.tree_triangles.begin());
    if (leaf == static_cast<int>(patch.tree_triangles.size())) {
      throw std::logic_error("CollisionWorld: triangle " + std::to_string(t) + " is not in its patch's tree");
    }
    for (int c = 0; c < 3; ++c) {
      const int g = triangles[t][c];
      if (g == old_triangles[k][c]) continue;
      int l = static_cast<int>(std::find(vs.begin(), vs.begin() + first_free, g) - vs.begin());
      if (l == first_free) {
        l = -1;
        for (int a = 0; a < n_added; ++a)
          if (added[a].first == g) l = added[a].second;
        if (l < 0) {
          if (slots == 0 || n_edits == 3 * kRepointTriangles) return false;
          l = first_free + (patch.free_slots - slots);
          --slots;
          added[n_added++] = {g, l};
        }
      }
      if (n_edits == 3 * kRepointTriangles) return false;
      edits[n_edits++] = {leaf, c, l};
    }
  }
  // Committed: the spare slots taken, their fitted positions, the leaves' corners.
  fcl::Vector3d* fitted = patch.bvh->vertices;
  fcl::Triangle* leaves = patch.bvh->tri_indices;
  for (int a = 0; a < n_added; ++a) vs[added[a].second] = added[a].first;
  for (int e = 0; e < n_edits; ++e) {
    const Edit& ed = edits[e];
    const int old_local = static_cast<int>(leaves[ed.leaf][ed.corner]);
    if (ed.local >= first_free) fitted[ed.local] = fitted[old_local];
    leaves[ed.leaf][ed.corner] = static_cast<std::size_t>(ed.local);
  }
  patch.free_slots = slots;
  patch.exact_at = 0;
  ++patch.revision;
  return true;
}

RemapResult CollisionWorld::Impl::applyAppendOnly(const TopologyRemap& remap, const Points3& p_new,
                                                  const std::vector<Triangle>& tris) {
  const int old_nv = static_cast<int>(p_WV.cols());
  const int nv = static_cast<int>(p_new.cols());
  const int nt = static_cast<int>(tris.size());
  // Checks before any change, as in the general path.
  std::vector<int> changed = remap.changed_triangles;
  std::sort(changed.begin(), changed.end());
  changed.erase(std::unique(changed.begin(), changed.end()), changed.end());
  for (int t : changed) {
    if (t < 0 || t >= nt) {
      throw InputError("TopologyRemap::changed_triangles",
                       "triangle " + std::to_string(t) + " outside [0, " + std::to_string(nt) + ")");
    }
    for (int i : tris[t]) {
      if (i < 0 || i >= nv) {
        throw InputError("triangle " + std::to_string(t),
                         "vertex index " + std::to_string(i) + " out of range [0, " + std::to_string(nv) + ")");
      }
    }
  }
  // Every unlisted triangle must be the old one: memcmp over the runs between the
  // listed ones (Triangle is three ints, no padding), the cause found only on failure.
  static_assert(sizeof(Triangle) == 3 * sizeof(int));
  int from = 0;
  for (std::size_t k = 0; k <= changed.size(); ++k) {
    const int to = k < changed.size() ? changed[k] : nt;
    if (to > from && std::memcmp(tris.data() + from, triangles.data() + from, (to - from) * sizeof(Triangle)) != 0) {
      for (int t = from; t < to; ++t) {
        if (tris[t] == triangles[t]) continue;
        throw InputError("TopologyRemap", "triangle " + std::to_string(t) + " (old " + std::to_string(t) +
                                              ") differs from its mapped old vertices but is not in changed_triangles");
      }
    }
    from = to + 1;
  }
  // Drift of the old vertices from the reference, finiteness and the copy in one scan
  // into the spare buffer (the step's start positions, restored if refused).
  spare.resize(3, nv);
  const DriftScan scan = scanDrift(p_new.data(), ref.data(), spare.data(), 3 * old_nv);
  const auto added = p_new.rightCols(nv - old_nv);
  if (!std::isfinite(scan.sum) || !added.allFinite()) {
    spare = p_WV;
    checkPositions(p_new, "applyRemap");
  }
  spare.rightCols(nv - old_nv) = added;

  p_WV.swap(spare);
  spare = p_WV;  // no motion until the next refit
  ref.conservativeResize(3, nv);
  ref.rightCols(nv - old_nv) = added;
  last_drift = scan.max;
  ++positions_revision;  // FCL trees check their fit before their next query
  std::vector<Triangle> old_triangles;
  old_triangles.reserve(changed.size());
  for (int t : changed) {
    old_triangles.push_back(triangles[t]);
    triangles[t] = tris[t];
  }

  // Changed triangles by patch (patch_of is unchanged: every triangle keeps its patch).
  std::vector<std::pair<int, int>> by_patch;  // (patch, index into changed)
  by_patch.reserve(changed.size());
  for (std::size_t k = 0; k < changed.size(); ++k) by_patch.emplace_back(patch_of[changed[k]], static_cast<int>(k));
  std::sort(by_patch.begin(), by_patch.end());
  RemapResult result;
  std::vector<int> mine;
  std::vector<Triangle> mine_old;
  for (std::size_t b = 0; b < by_patch.size();) {
    const int p = by_patch[b].first;
    mine.clear();
    mine_old.clear();
    for (; b < by_patch.size() && by_patch[b].first == p; ++b) {
      mine.push_back(changed[by_patch[b].second]);
      mine_old.push_back(old_triangles[by_patch[b].second]);
    }
    Patch& patch = patches[p];
    if (repoint(patch, mine, mine_old)) {
      // The new vertices' reference positions may widen the patch's reference box.
      const Aabb box = referenceBounds(patch);
      if (!patch.ref_box.contains(box)) {
        patch.ref_box = patch.ref_box.merged(box);
        broad.moveProxy(patch.proxy, patch.ref_box.inflated(inflation));
      }
    } else {
      rebuild(patch);
    }
    result.rebuilt_patches.push_back(p);
  }
  // A changed triangle's contacts start anew; every other keeps its id.
  std::erase_if(live_ids, [&](const auto& entry) {
    return std::binary_search(changed.begin(), changed.end(), static_cast<int>(entry.first & 0xffffffffu));
  });
  return result;
}

RemapResult CollisionWorld::applyRemap(const TopologyRemap& remap, const Points3& p_WV,
                                       const std::vector<Triangle>& triangles) {
  Impl& w = *impl_;
  const int old_nv = static_cast<int>(w.p_WV.cols());
  const int old_nt = static_cast<int>(w.triangles.size());
  const int nv = static_cast<int>(p_WV.cols());
  const int nt = static_cast<int>(triangles.size());
  // All checks come before any change, so a bad table leaves the world as it was.
  if (static_cast<int>(remap.vertex_new_of_old.size()) != old_nv) {
    throw InputError("TopologyRemap::vertex_new_of_old", "has " + std::to_string(remap.vertex_new_of_old.size()) +
                                                             " entries, the mesh had " + std::to_string(old_nv) +
                                                             " vertices");
  }
  if (static_cast<int>(remap.triangle_new_of_old.size()) != old_nt) {
    throw InputError("TopologyRemap::triangle_new_of_old",
                     "has " + std::to_string(remap.triangle_new_of_old.size()) + " entries, the mesh had " +
                         std::to_string(old_nt) + " triangles");
  }
  if (nt == 0) throw InputError("CollisionWorld", "empty mesh: no triangles");
  if (w.appendOnly(remap, nv, nt)) return w.applyAppendOnly(remap, p_WV, triangles);
  w.checkPositions(p_WV, "applyRemap");
  Impl::checkTriangles(triangles, nv);
  for (int v = 0; v < old_nv; ++v) {
    const int n = remap.vertex_new_of_old[v];
    if (n < -1 || n >= nv) {
      throw InputError("TopologyRemap::vertex_new_of_old", "vertex " + std::to_string(v) + " maps to " +
                                                               std::to_string(n) + ", outside [-1, " +
                                                               std::to_string(nv) + ")");
    }
  }
  std::vector<char> changed(nt, 0), image(nt, 0);
  for (int t : remap.changed_triangles) {
    if (t < 0 || t >= nt) {
      throw InputError("TopologyRemap::changed_triangles", "triangle " + std::to_string(t) + " outside [0, " +
                                                               std::to_string(nt) + ")");
    }
    changed[t] = 1;
  }
  for (int t = 0; t < old_nt; ++t) {
    const int n = remap.triangle_new_of_old[t];
    if (n == -1) continue;
    if (n < -1 || n >= nt || image[n]) {
      throw InputError("TopologyRemap::triangle_new_of_old",
                       "triangle " + std::to_string(t) + " maps to " + std::to_string(n) +
                           (n >= 0 && n < nt ? " (already the image of another)" : " (out of range)"));
    }
    image[n] = 1;
    if (changed[n]) continue;
    // An unlisted triangle keeps its patch and its FCL tree untouched, so it must be
    // exactly the old one renumbered; anything else would leave a stale tree behind.
    const Triangle& o = w.triangles[t];
    for (int c = 0; c < 3; ++c) {
      if (remap.vertex_new_of_old[o[c]] != triangles[n][c]) {
        throw InputError("TopologyRemap", "triangle " + std::to_string(n) + " (old " + std::to_string(t) +
                                              ") differs from its mapped old vertices but is not in changed_triangles");
      }
    }
  }
  for (int t = 0; t < nt; ++t) {
    if (!image[t] && !changed[t]) {
      throw InputError("TopologyRemap::changed_triangles",
                       "triangle " + std::to_string(t) + " is new but not listed as changed");
    }
  }

  // Which patches are touched: they lost a triangle or hold one that changed.
  const int np = static_cast<int>(w.patches.size());
  std::vector<char> affected(np, 0);
  for (int p = 0; p < np; ++p) {
    for (int t : w.patches[p].triangles) {
      const int n = remap.triangle_new_of_old[t];
      if (n == -1 || changed[n]) {
        affected[p] = 1;
        break;
      }
    }
    // A tree vertex no triangle uses any more (left by repoint) may have been removed.
    for (int v : w.patches[p].vertices) {
      if (remap.vertex_new_of_old[v] == -1) {
        affected[p] = 1;
        break;
      }
    }
  }
  w.triangles = triangles;
  w.p_WV = p_WV;
  w.spare = p_WV;
  w.ref = p_WV;  // the rebuilds below take their boxes from it; rebase() follows
  ++w.positions_revision;  // every FCL tree refits before its next query

  // Renumber every patch; unaffected ones keep their tree (local ids are unchanged).
  for (int p = 0; p < np; ++p) {
    Patch& patch = w.patches[p];
    std::vector<int> kept;
    kept.reserve(patch.triangles.size());
    for (int t : patch.triangles) {
      const int n = remap.triangle_new_of_old[t];
      if (n != -1) kept.push_back(n);
    }
    std::sort(kept.begin(), kept.end());
    patch.triangles = std::move(kept);
    if (!affected[p]) {
      // Renumbered in place: positions in these lists are the FCL tree's local ids.
      for (int& v : patch.vertices) v = remap.vertex_new_of_old[v];
      for (int& t : patch.tree_triangles) t = remap.triangle_new_of_old[t];
    }
  }
  // New triangles (images of none) go to the nearest affected patch: a cut's new
  // triangles lie where it removed or changed old ones.
  std::vector<int> fresh;
  for (int t = 0; t < nt; ++t)
    if (!image[t]) fresh.push_back(t);
  for (int t : fresh) {
    const Vec3 c = (p_WV.col(triangles[t][0]) + p_WV.col(triangles[t][1]) + p_WV.col(triangles[t][2])) / 3.0;
    int best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    for (int pass = 0; pass < 2 && best < 0; ++pass) {
      for (int p = 0; p < np; ++p) {
        if (!w.patches[p].alive || (pass == 0 && !affected[p])) continue;
        const Aabb& b = w.patches[p].ref_box;
        const double d = (c - c.cwiseMax(b.lo).cwiseMin(b.hi)).squaredNorm();
        if (d < best_d) best_d = d, best = p;
      }
    }
    if (best < 0) best = 0;
    affected[best] = 1;
    w.patches[best].triangles.push_back(t);
  }

  RemapResult result;
  for (int p = 0; p < np; ++p) {
    if (!affected[p]) continue;
    Patch& patch = w.patches[p];
    std::sort(patch.triangles.begin(), patch.triangles.end());
    if (patch.triangles.empty()) {
      if (patch.alive) w.broad.destroyProxy(patch.proxy);
      patch.alive = false;
      patch.vertices.clear();
      patch.tree_triangles.clear();
      patch.bvh.reset();
      ++patch.revision;
      result.emptied_patches.push_back(p);
      continue;
    }
    if (static_cast<int>(patch.triangles.size()) > 2 * w.def.triangles_per_patch) {
      // Re-cluster an over-full patch; the first group keeps its id.
      std::vector<std::vector<int>> groups =
          detail::clusterTriangles(p_WV, triangles, patch.triangles, w.def.triangles_per_patch);
      for (std::size_t g = 1; g < groups.size(); ++g) {
        w.patches.emplace_back();
        w.patches.back().triangles = std::move(groups[g]);
        std::sort(w.patches.back().triangles.begin(), w.patches.back().triangles.end());
        result.created_patches.push_back(static_cast<int>(w.patches.size()) - 1);
      }
      std::sort(groups[0].begin(), groups[0].end());
      w.patches[p].triangles = std::move(groups[0]);
    }
    w.rebuild(w.patches[p]);
    result.rebuilt_patches.push_back(p);
  }
  for (int p : result.created_patches) {
    w.rebuild(w.patches[p]);
    result.rebuilt_patches.push_back(p);
  }
  // A cut may move vertices of triangles it did not re-index: every reference box is
  // refreshed from the new positions, which start the next step.
  w.spare = p_WV;
  w.rebase(0.0);
  w.last_drift = 0.0;
  w.rebuildPatchOf();
  // Live contacts keep their ids through the cut on triangles it mapped
  // faithfully; a changed triangle's contacts start anew.
  std::vector<std::uint8_t> rewired(triangles.size(), 0);
  for (int t : remap.changed_triangles) rewired[t] = 1;
  w.next_live_ids.clear();
  for (const auto& [key, id] : w.live_ids) {
    const int old_t = static_cast<int>(key & 0xffffffffu);
    const int new_t = old_t < old_nt ? remap.triangle_new_of_old[old_t] : -1;
    if (new_t < 0 || rewired[new_t]) continue;
    w.next_live_ids.emplace(Impl::pairKey(static_cast<int>(key >> 32), new_t), id);
  }
  w.live_ids.swap(w.next_live_ids);
  return result;
}

int CollisionWorld::patchCount() const { return static_cast<int>(impl_->patches.size()); }
int CollisionWorld::patchOf(int triangle) const { return impl_->patch_of.at(triangle); }
const std::vector<int>& CollisionWorld::patchTriangles(int patch) const { return impl_->patches.at(patch).triangles; }
Aabb CollisionWorld::patchBounds(int patch) const { return impl_->exactBox(impl_->patches.at(patch)); }
std::int64_t CollisionWorld::rebases() const { return impl_->rebases; }
std::uint64_t CollisionWorld::patchRevision(int patch) const { return impl_->patches.at(patch).revision; }
int CollisionWorld::triangleCount() const { return static_cast<int>(impl_->triangles.size()); }
int CollisionWorld::vertexCount() const { return static_cast<int>(impl_->p_WV.cols()); }

}  // namespace sutura::collision
