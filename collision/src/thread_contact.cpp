#include <sutura/collision/thread_contact.hpp>

#include <sutura/collision/capsule_triangle.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>

namespace sutura::collision {

void validate(const ThreadContactDef& def) {
  if (def.links_per_chunk < 1)
    throw InputError("ThreadContactDef::links_per_chunk", "must be >= 1, got " + std::to_string(def.links_per_chunk));
  if (!std::isfinite(def.margin) || def.margin < 0.0) {
    std::ostringstream s;
    s << "must be finite and >= 0 m, got " << def.margin;
    throw InputError("ThreadContactDef::margin", s.str());
  }
  if (!std::isfinite(def.broad_phase_slack) || def.broad_phase_slack < 0.0) {
    std::ostringstream s;
    s << "must be finite and >= 0 m, got " << def.broad_phase_slack;
    throw InputError("ThreadContactDef::broad_phase_slack", s.str());
  }
}

namespace {

using Clock = std::chrono::steady_clock;

void checkThread(const ThreadGeometry& thread) {
  const Points3& p = thread.p_WN;
  if (p.cols() < 2)
    throw InputError("ThreadGeometry::p_WN", "needs at least two nodes (one link), got " + std::to_string(p.cols()));
  if (!p.allFinite()) {
    for (Eigen::Index i = 0; i < p.cols(); ++i) {
      if (p.col(i).allFinite()) continue;
      std::ostringstream s;
      s.precision(17);
      s << "node " << i << " is not finite (" << p.col(i).transpose() << ")";
      throw InputError("ThreadGeometry::p_WN", s.str());
    }
  }
  if (!std::isfinite(thread.radius) || thread.radius < 0.0) {
    std::ostringstream s;
    s << "must be finite and >= 0 m, got " << thread.radius;
    throw InputError("ThreadGeometry::radius", s.str());
  }
  if (!thread.excluded.empty() && static_cast<int>(thread.excluded.size()) != thread.linkCount())
    throw InputError("ThreadGeometry::excluded", "has " + std::to_string(thread.excluded.size()) + " entries for " +
                                                     std::to_string(thread.linkCount()) + " links");
}

void checkMargin(double margin) {
  if (!std::isfinite(margin) || margin < 0.0) {
    std::ostringstream s;
    s << "must be finite and >= 0 m, got " << margin;
    throw InputError("margin", s.str());
  }
}

bool excluded(const ThreadGeometry& thread, int link) { return !thread.excluded.empty() && thread.excluded[link] != 0; }

// Within this of the radius the link's centre segment counts as meeting the triangle
// (the kernel's own zero test is at ~1e-15 m for millimetre geometry).
constexpr double kCoreTouch = 1e-14;  // m

// The one conversion the brute force and the pipeline share, so their records stay
// field-for-field identical.
ThreadContact makeThreadContact(const TriangleContact& c, int link, int triangle, const TriangleGeom& geom,
                                double radius) {
  ThreadContact r;
  r.link = link;
  r.triangle = triangle;
  r.barycentric = c.barycentric;
  r.point_W = c.p_WT;
  r.point_thread_W = c.p_WS;
  r.normal_W = c.normal_W;
  r.triangle_normal_W = (geom.p_WB - geom.p_WA).cross(geom.p_WC - geom.p_WA).normalized();
  r.signed_distance = c.signed_distance;
  r.core_crosses = c.signed_distance + radius <= kCoreTouch;
  r.region = c.region;
  r.side = c.side;
  return r;
}

TriangleContact kernelAt(const Capsule& capsule, const TriangleGeom& geom, int triangle) {
  try {
    return capsuleTriangle(capsule, geom);
  } catch (const InputError& e) {
    if (e.where().rfind("TriangleGeom", 0) == 0) throw InputError("triangle " + std::to_string(triangle), e.what());
    throw;
  }
}

// Conservative rejection before the kernel (as collision_world.cpp does for tool
// capsules): every triangle point lies within rho of its centroid c, so
// dist(segment, triangle) >= dist(segment, c) - rho; and a segment whose ends both lie
// beyond `reach` on one side of the plane is farther than that too. `reach` is radius
// + margin + 1e-12 m, so rounding never drops a contact the brute force keeps.
bool segmentSeparated(const Vec3& a, const Vec3& b, double reach, const Vec3& p0, const Vec3& p1, const Vec3& p2) {
  const Vec3 c = (p0 + p1 + p2) / 3.0;
  const double rho = std::sqrt(std::max({(p0 - c).squaredNorm(), (p1 - c).squaredNorm(), (p2 - c).squaredNorm()}));
  const Vec3 ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0.0 ? std::clamp((c - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  if ((c - (a + t * ab)).norm() - rho > reach) return true;
  const Vec3 n = (p1 - p0).cross(p2 - p0);
  const double len = n.norm();
  if (!(len > 0.0)) return false;  // degenerate: let the kernel report it
  const double da = n.dot(a - p0) / len, db = n.dot(b - p0) / len;
  return (da > reach && db > reach) || (da < -reach && db < -reach);
}

Aabb linkBox(const Vec3& a, const Vec3& b, double reach) {
  return {a.cwiseMin(b).array() - reach, a.cwiseMax(b).array() + reach};
}

}  // namespace

void findThreadContacts(const Points3& p_WV, const std::vector<Triangle>& triangles, const ThreadGeometry& thread,
                        double margin, std::vector<ThreadContact>& out) {
  checkMargin(margin);
  checkThread(thread);
  out.clear();
  const int nv = static_cast<int>(p_WV.cols());
  for (int k = 0; k < static_cast<int>(triangles.size()); ++k)
    for (int i : triangles[k])
      if (i < 0 || i >= nv)
        throw InputError("triangle " + std::to_string(k),
                         "vertex index " + std::to_string(i) + " out of range [0, " + std::to_string(nv) + ")");
  for (int link = 0; link < thread.linkCount(); ++link) {
    if (excluded(thread, link)) continue;
    const Capsule capsule{thread.p_WN.col(link), thread.p_WN.col(link + 1), thread.radius};
    for (int k = 0; k < static_cast<int>(triangles.size()); ++k) {
      const Triangle& t = triangles[k];
      const TriangleGeom geom{p_WV.col(t[0]), p_WV.col(t[1]), p_WV.col(t[2])};
      const TriangleContact c = kernelAt(capsule, geom, k);
      if (c.signed_distance > margin) continue;
      out.push_back(makeThreadContact(c, link, k, geom, thread.radius));
    }
  }
}

struct ThreadCollision::Impl {
  ThreadContactDef def;
  BroadPhase broad;
  struct PatchProxy {
    ProxyId id;
    bool alive = false;
  };
  std::vector<PatchProxy> patch_proxies;  // by the world's patch index
  std::vector<ProxyId> chunk_proxies;
  std::vector<Aabb> chunk_boxes;
  std::vector<char> chunk_active;
  std::vector<Aabb> link_boxes;  // capsule box grown by the margin
  std::vector<ProxyPair> pairs;
  bool tissue_seen = false;  // a query has set the patch proxies

  explicit Impl(const ThreadContactDef& d) : def((validate(d), d)), broad(BroadPhaseDef{d.broad_phase_slack}) {}

  // A patch's box over its triangles' corners in p_WV. Triangle indices come from the
  // world, which checked them against the mesh it holds (sizes are checked in query).
  static Aabb patchBox(const Points3& p_WV, const std::vector<Triangle>& triangles, const std::vector<int>& tris) {
    constexpr double kInf = std::numeric_limits<double>::infinity();
    Vec3 lo = Vec3::Constant(kInf), hi = Vec3::Constant(-kInf);
    for (int t : tris) {
      for (int v : triangles[t]) {
        const auto p = p_WV.col(v);
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
      }
    }
    return {lo, hi};
  }

  static void throwNonFinite(const Points3& p_WV) {
    for (Eigen::Index v = 0; v < p_WV.cols(); ++v) {
      if (p_WV.col(v).allFinite()) continue;
      std::ostringstream s;
      s.precision(17);
      s << "ThreadCollision::query: non-finite position (" << p_WV.col(v).transpose() << ")";
      throw InputError("vertex " + std::to_string(v), s.str());
    }
  }
};

ThreadCollision::ThreadCollision(const ThreadContactDef& def) : impl_(std::make_unique<Impl>(def)) {}
ThreadCollision::~ThreadCollision() = default;
ThreadCollision::ThreadCollision(ThreadCollision&&) noexcept = default;
ThreadCollision& ThreadCollision::operator=(ThreadCollision&&) noexcept = default;
const ThreadContactDef& ThreadCollision::def() const { return impl_->def; }

void ThreadCollision::query(const CollisionWorld& world, const Points3& p_WV, const std::vector<Triangle>& triangles,
                            const ThreadGeometry& thread, ThreadContactOutput& out, bool tissue_unchanged) {
  const Clock::time_point t0 = Clock::now();
  Impl& w = *impl_;
  checkThread(thread);
  if (p_WV.cols() != world.vertexCount())
    throw InputError("p_WV", "has " + std::to_string(p_WV.cols()) + " vertices, the collision world " +
                                 std::to_string(world.vertexCount()));
  if (static_cast<int>(triangles.size()) != world.triangleCount())
    throw InputError("triangles", "has " + std::to_string(triangles.size()) + " triangles, the collision world " +
                                      std::to_string(world.triangleCount()));
  const int np = world.patchCount();
  const bool refresh = !tissue_unchanged || !w.tissue_seen || static_cast<int>(w.patch_proxies.size()) != np;
  // One vectorised pass: min/max below would pass a NaN over silently.
  if (refresh && !p_WV.allFinite()) Impl::throwNonFinite(p_WV);
  out.contacts.clear();
  ThreadContactProfile& prof = out.profile;
  prof = ThreadContactProfile{};

  // Patch proxies: their boxes at p_WV. A patch a cut emptied loses its proxy.
  if (refresh) w.tissue_seen = false;  // until every patch proxy is set again
  while (refresh && static_cast<int>(w.patch_proxies.size()) > np) {
    if (w.patch_proxies.back().alive) w.broad.destroyProxy(w.patch_proxies.back().id);
    w.patch_proxies.pop_back();
  }
  w.patch_proxies.resize(np);
  for (int p = 0; p < np && refresh; ++p) {
    Impl::PatchProxy& proxy = w.patch_proxies[p];
    const std::vector<int>& tris = world.patchTriangles(p);
    if (tris.empty()) {
      if (proxy.alive) w.broad.destroyProxy(proxy.id);
      proxy.alive = false;
      continue;
    }
    const Aabb box = Impl::patchBox(p_WV, triangles, tris);
    if (proxy.alive) {
      w.broad.moveProxy(proxy.id, box);
    } else {
      proxy.id = w.broad.createProxy(ProxyKind::kPatch, box, p);
      proxy.alive = true;
    }
  }

  w.tissue_seen = true;

  // Chunk proxies: consecutive links, each chunk's box the union of its tested links'.
  const int links = thread.linkCount();
  const int per = w.def.links_per_chunk;
  const int nc = (links + per - 1) / per;
  const double reach = thread.radius + w.def.margin;
  w.link_boxes.resize(links);
  w.chunk_boxes.resize(nc);
  w.chunk_active.assign(nc, 0);
  for (int c = 0; c < nc; ++c) {
    Aabb box{Vec3::Constant(std::numeric_limits<double>::infinity()),
             Vec3::Constant(-std::numeric_limits<double>::infinity())};
    for (int k = c * per; k < std::min(links, (c + 1) * per); ++k) {
      w.link_boxes[k] = linkBox(thread.p_WN.col(k), thread.p_WN.col(k + 1), reach);
      if (excluded(thread, k)) continue;
      box = box.merged(w.link_boxes[k]);
      w.chunk_active[c] = 1;
    }
    // An all-excluded chunk keeps its proxy where it was and its pairs are ignored.
    if (!w.chunk_active[c]) continue;
    ++prof.chunks;
    w.chunk_boxes[c] = box;
    if (c < static_cast<int>(w.chunk_proxies.size())) w.broad.moveProxy(w.chunk_proxies[c], box);
    else {
      while (static_cast<int>(w.chunk_proxies.size()) < c)  // chunks before c all excluded so far
        w.chunk_proxies.push_back(w.broad.createProxy(ProxyKind::kTool, box, static_cast<int>(w.chunk_proxies.size())));
      w.chunk_proxies.push_back(w.broad.createProxy(ProxyKind::kTool, box, c));
    }
  }
  while (static_cast<int>(w.chunk_proxies.size()) > nc) {
    w.broad.destroyProxy(w.chunk_proxies.back());
    w.chunk_proxies.pop_back();
  }

  w.broad.findPairs(w.pairs);
  const double pre_reach = reach + 1e-12;
  for (const ProxyPair& pr : w.pairs) {
    const int c = pr.tool;
    if (c >= nc || !w.chunk_active[c]) continue;
    ++prof.pairs;
    const Aabb& cb = w.chunk_boxes[c];
    const int k_end = std::min(links, (c + 1) * per);
    const std::vector<int>& tris = world.patchTriangles(pr.patch);
    prof.pair_triangles += static_cast<int>(tris.size());
    for (int t : tris) {
      const Triangle& tri = triangles[t];
      const TriangleGeom geom{p_WV.col(tri[0]), p_WV.col(tri[1]), p_WV.col(tri[2])};
      const Aabb tb{geom.p_WA.cwiseMin(geom.p_WB).cwiseMin(geom.p_WC), geom.p_WA.cwiseMax(geom.p_WB).cwiseMax(geom.p_WC)};
      if (!tb.overlaps(cb)) continue;
      for (int k = c * per; k < k_end; ++k) {
        if (excluded(thread, k) || !w.link_boxes[k].overlaps(tb)) continue;
        ++prof.cull_candidates;
        const Vec3 a = thread.p_WN.col(k), b = thread.p_WN.col(k + 1);
        if (segmentSeparated(a, b, pre_reach, geom.p_WA, geom.p_WB, geom.p_WC)) continue;
        ++prof.kernel_calls;
        const TriangleContact tc = kernelAt(Capsule{a, b, thread.radius}, geom, t);
        if (tc.signed_distance > w.def.margin) continue;
        out.contacts.push_back(makeThreadContact(tc, k, t, geom, thread.radius));
        if (tc.signed_distance <= 0.0) ++prof.touching;
      }
    }
  }
  // A link lies in one chunk and a triangle in one patch, so there are no duplicates;
  // sorting gives the brute force's order.
  std::sort(out.contacts.begin(), out.contacts.end(), [](const ThreadContact& x, const ThreadContact& y) {
    return x.link != y.link ? x.link < y.link : x.triangle < y.triangle;
  });
  prof.contacts = static_cast<int>(out.contacts.size());
  prof.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace sutura::collision
