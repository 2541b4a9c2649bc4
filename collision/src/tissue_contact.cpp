#include <sutura/collision/tissue_contact.hpp>

#include <sutura/collision/broad_phase.hpp>
#include <sutura/collision/point_triangle.hpp>
#include <sutura/collision/segment_segment.hpp>

#include "checks.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

namespace sutura::collision {

void validate(const TissueProximityDef& def) {
  if (!std::isfinite(def.margin) || !(def.margin > 0.0))
    throw InputError("TissueProximityDef::margin", "must be finite and > 0 m, got " + std::to_string(def.margin));
  if (!std::isfinite(def.max_depth) || def.max_depth < 0.0)
    throw InputError("TissueProximityDef::max_depth", "must be finite and >= 0 m, got " + std::to_string(def.max_depth));
  if (def.exclusion_rings < 1)
    throw InputError("TissueProximityDef::exclusion_rings", "must be >= 1, got " + std::to_string(def.exclusion_rings));
  if (!std::isfinite(def.rim_thickness) || def.rim_thickness < 0.0)
    throw InputError("TissueProximityDef::rim_thickness", "must be finite and >= 0 m, got " + std::to_string(def.rim_thickness));
  if (!(def.feature_angle >= 0.0 && def.feature_angle <= 3.14159265358979323846))
    throw InputError("TissueProximityDef::feature_angle", "must be in [0, pi] rad, got " + std::to_string(def.feature_angle));
}

std::vector<int> connectedComponents(std::span<const Triangle> triangles, int vertex_count) {
  std::vector<int> parent(vertex_count);
  std::iota(parent.begin(), parent.end(), 0);
  auto root = [&](int v) {
    while (parent[v] != v) v = parent[v] = parent[parent[v]];
    return v;
  };
  for (const Triangle& t : triangles) {
    for (int k = 0; k < 3; ++k) {
      const int a = root(t[k]), b = root(t[(k + 1) % 3]);
      // The lower root wins, so a component's root is its lowest vertex.
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
  }
  std::vector<int> component(vertex_count, -1);
  int next = 0;
  for (int v = 0; v < vertex_count; ++v) {
    const int r = root(v);
    if (component[r] < 0) component[r] = next++;
    component[v] = component[r];
  }
  return component;
}

namespace {

struct Candidate {
  int triangle = -1;
  int component = -1;
  PointTriangleResult closest;
  Vec3 n_W = Vec3::UnitZ();
};

// Zero-area triangles (a cut's sliver, a collapsed element) have no normal: the
// same threshold as closestPointOnTriangle, checked first so they are skipped
// rather than thrown on.
bool degenerate(const TriangleGeom& t) {
  const Vec3 ab = t.p_WB - t.p_WA, ac = t.p_WC - t.p_WA, bc = t.p_WC - t.p_WB;
  const double longest2 = std::max({ab.squaredNorm(), ac.squaredNorm(), bc.squaredNorm()});
  return !(ab.cross(ac).norm() > 1e-14 * longest2);
}

// The reported contact for the nearest triangle of one part, or nothing.
bool makeTissueContact(int vertex, int vertex_component, const Candidate& c, const Vec3& p_WV,
                       const TissueProximityDef& def, std::span<const TissueContact> previous, TissueContact& out) {
  const Vec3 gap = p_WV - c.closest.p_WQ;
  const double height = c.n_W.dot(gap);
  // Side from the last query for this vertex and part, else from where it is now.
  auto it = std::lower_bound(previous.begin(), previous.end(), std::pair{vertex, c.component},
                             [](const TissueContact& a, const std::pair<int, int>& key) {
                               return a.vertex != key.first ? a.vertex < key.first : a.triangle_component < key.second;
                             });
  Side side;
  if (it != previous.end() && it->vertex == vertex && it->triangle_component == c.component) {
    side = it->side;
  } else {
    if (!(c.closest.distance < def.margin)) return false;
    side = height >= 0.0 ? Side::kFront : Side::kBack;
  }
  const Vec3 normal = side == Side::kFront ? c.n_W : Vec3(-c.n_W);
  const double along = normal.dot(gap);
  const double signed_distance = along >= 0.0 ? c.closest.distance : -c.closest.distance;
  if (!(signed_distance < def.margin) || !(signed_distance > -def.max_depth)) return false;
  out.vertex = vertex;
  out.triangle = c.triangle;
  out.vertex_component = vertex_component;
  out.triangle_component = c.component;
  out.barycentric = c.closest.barycentric;
  out.point_W = c.closest.p_WQ;
  out.normal_W = normal;
  out.depth = -along;
  out.distance = c.closest.distance;
  out.region = c.closest.region;
  out.side = side;
  return true;
}

void checkPositions(const Points3& p_WV, int vertex_count) {
  if (p_WV.cols() != vertex_count)
    throw InputError("TissueProximity::find.p_WV", "has " + std::to_string(p_WV.cols()) + " columns, the mesh " +
                                                      std::to_string(vertex_count) + " vertices");
  if (!p_WV.allFinite()) throw InputError("TissueProximity::find.p_WV", "non-finite position");
}

}  // namespace

TissueProximity::TissueProximity(std::span<const Triangle> triangles, int vertex_count, const TissueProximityDef& def)
    : def_(def), triangles_(triangles.begin(), triangles.end()) {
  validate(def);
  if (vertex_count < 0) throw InputError("TissueProximity.vertex_count", "must be >= 0");
  for (std::size_t t = 0; t < triangles_.size(); ++t)
    for (int k = 0; k < 3; ++k)
      if (triangles_[t][k] < 0 || triangles_[t][k] >= vertex_count)
        throw InputError("triangle " + std::to_string(t), "vertex " + std::to_string(triangles_[t][k]) + " out of range");
  component_ = connectedComponents(triangles_, vertex_count);
  component_count_ = component_.empty() ? 0 : *std::max_element(component_.begin(), component_.end()) + 1;
  // Vertex graph for the ring exclusion: both directions of every edge, deduplicated.
  std::vector<std::pair<int, int>> edges;
  edges.reserve(6 * triangles_.size());
  for (const Triangle& t : triangles_)
    for (int k = 0; k < 3; ++k) {
      edges.emplace_back(t[k], t[(k + 1) % 3]);
      edges.emplace_back(t[(k + 1) % 3], t[k]);
    }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  adjacency_begin_.assign(vertex_count + 1, 0);
  for (const auto& e : edges) ++adjacency_begin_[e.first + 1];
  std::partial_sum(adjacency_begin_.begin(), adjacency_begin_.end(), adjacency_begin_.begin());
  adjacency_.resize(edges.size());
  for (std::size_t k = 0; k < edges.size(); ++k) adjacency_[k] = edges[k].second;
  ring_stamp_.assign(vertex_count, -1);
  findFeatureEdges(nullptr);
}

TissueProximity::TissueProximity(std::span<const Triangle> triangles, const Points3& rest_W, const TissueProximityDef& def)
    : TissueProximity(triangles, static_cast<int>(rest_W.cols()), def) {
  if (!rest_W.allFinite()) throw InputError("TissueProximity.rest_W", "non-finite position");
  findFeatureEdges(&rest_W);
}

void TissueProximity::findFeatureEdges(const Points3* rest_W) {
  feature_edges_.clear();
  boundary_edge_.clear();
  rim_triangle_.clear();
  // (lower node, higher node, triangle) for every triangle edge, grouped by edge.
  std::vector<std::array<int, 3>> edges;
  edges.reserve(3 * triangles_.size());
  for (std::size_t t = 0; t < triangles_.size(); ++t)
    for (int k = 0; k < 3; ++k) {
      const int a = triangles_[t][k], b = triangles_[t][(k + 1) % 3];
      edges.push_back({std::min(a, b), std::max(a, b), static_cast<int>(t)});
    }
  std::sort(edges.begin(), edges.end());
  const double cos_limit = std::cos(def_.feature_angle);
  auto normal = [&](int t) {
    const Triangle& tri = triangles_[t];
    const Vec3 n = (rest_W->col(tri[1]) - rest_W->col(tri[0])).cross(rest_W->col(tri[2]) - rest_W->col(tri[0]));
    const double len = n.norm();
    return len > 0.0 ? Vec3(n / len) : Vec3::Zero();
  };
  for (std::size_t i = 0; i < edges.size();) {
    std::size_t j = i + 1;
    while (j < edges.size() && edges[j][0] == edges[i][0] && edges[j][1] == edges[i][1]) ++j;
    bool feature = j - i != 2;  // a boundary edge, or a non-manifold one
    // Two faces: sharp where their normals turn by more than feature_angle.
    if (!feature && rest_W) feature = normal(edges[i][2]).dot(normal(edges[i + 1][2])) < cos_limit;
    if (feature) {
      feature_edges_.push_back({edges[i][0], edges[i][1]});
      boundary_edge_.push_back(j - i == 1);
      rim_triangle_.push_back(j - i == 1 ? edges[i][2] : -1);
    }
    i = j;
  }
}

// Whether a same-component triangle lies in the vertex's own neighbourhood:
// a node within exclusion_rings hops. One breadth-first search per vertex, cached
// for consecutive calls with the same vertex.
bool TissueProximity::excluded(int vertex, int triangle) {
  if (ring_vertex_ != vertex) {
    ring_vertex_ = vertex;
    ring_queue_.clear();
    ring_queue_.push_back(vertex);
    ring_stamp_[vertex] = vertex;
    std::size_t begin = 0;
    for (int ring = 0; ring < def_.exclusion_rings; ++ring) {
      const std::size_t end = ring_queue_.size();
      for (std::size_t q = begin; q < end; ++q) {
        const int u = ring_queue_[q];
        for (int k = adjacency_begin_[u]; k < adjacency_begin_[u + 1]; ++k) {
          const int w = adjacency_[k];
          if (ring_stamp_[w] != vertex) {
            ring_stamp_[w] = vertex;
            ring_queue_.push_back(w);
          }
        }
      }
      begin = end;
    }
  }
  const Triangle& t = triangles_[triangle];
  return ring_stamp_[t[0]] == vertex || ring_stamp_[t[1]] == vertex || ring_stamp_[t[2]] == vertex;
}

namespace {

// The nearest triangle per part for one vertex, kept in a small list; the
// scan order does not matter (ties go to the lower triangle index).
void offer(std::vector<Candidate>& best, int triangle, int component, const PointTriangleResult& r, const Vec3& n_W) {
  for (Candidate& c : best) {
    if (c.component != component) continue;
    if (r.distance < c.closest.distance || (r.distance == c.closest.distance && triangle < c.triangle))
      c = {triangle, component, r, n_W};
    return;
  }
  best.push_back({triangle, component, r, n_W});
}

// Each part's (connected component's) bounding box at p_WV.
void partBoxes(const Points3& p_WV, const std::vector<int>& component, int count, std::vector<Aabb>& part) {
  part.assign(count, Aabb{Vec3::Constant(INFINITY), Vec3::Constant(-INFINITY)});
  for (int v = 0; v < static_cast<int>(component.size()); ++v) {
    Aabb& b = part[component[v]];
    b.lo = b.lo.cwiseMin(p_WV.col(v));
    b.hi = b.hi.cwiseMax(p_WV.col(v));
  }
}

TriangleGeom geomOf(const Triangle& t, const Points3& p_WV) { return {p_WV.col(t[0]), p_WV.col(t[1]), p_WV.col(t[2])}; }

// Whether a box of part `component` comes within reach of another part's box.
bool nearAnotherPart(const Aabb& box, int component, const std::vector<Aabb>& part, double reach) {
  for (int k = 0; k < static_cast<int>(part.size()); ++k)
    if (k != component && box.overlaps(part[k].inflated(reach))) return true;
  return false;
}

Aabb edgeBox(const Points3& p_WV, const std::array<int, 2>& edge) {
  const Vec3 p = p_WV.col(edge[0]), q = p_WV.col(edge[1]);
  return {p.cwiseMin(q), p.cwiseMax(q)};
}

void emit(int vertex, int vertex_component, std::vector<Candidate>& best, const Vec3& p_WV,
          const TissueProximityDef& def, std::span<const TissueContact> previous, std::vector<TissueContact>& out) {
  std::sort(best.begin(), best.end(), [](const Candidate& a, const Candidate& b) { return a.component < b.component; });
  for (const Candidate& c : best) {
    TissueContact contact;
    if (makeTissueContact(vertex, vertex_component, c, p_WV, def, previous, contact)) out.push_back(contact);
  }
}

}  // namespace

void TissueProximity::find(const Points3& p_WV, std::span<const TissueContact> previous, std::vector<TissueContact>& out,
                           TissueContactStats* stats) {
  checkPositions(p_WV, static_cast<int>(component_.size()));
  partBoxes(p_WV, component_, component_count_, part_);
  findVertices(p_WV, previous, out, stats);
}

void TissueProximity::findEdges(const Points3& p_WV, std::span<const TissueEdgeContact> previous,
                                std::vector<TissueEdgeContact>& out) {
  checkPositions(p_WV, static_cast<int>(component_.size()));
  partBoxes(p_WV, component_, component_count_, part_);
  findEdgePairs(p_WV, previous, out);
}

void TissueProximity::findRims(const Points3& p_WV, std::span<const TissueRimContact> previous,
                               std::vector<TissueRimContact>& out) {
  checkPositions(p_WV, static_cast<int>(component_.size()));
  partBoxes(p_WV, component_, component_count_, part_);
  findRimPairs(p_WV, previous, out);
}

void TissueProximity::findAll(const Points3& p_WV, const TissueContactSet& previous, TissueContactSet& out,
                              TissueContactStats* stats) {
  checkPositions(p_WV, static_cast<int>(component_.size()));
  partBoxes(p_WV, component_, component_count_, part_);
  // No two parts within the widest reach of any query: nothing to look at.
  const double reach = std::max(def_.margin, def_.max_depth) + def_.rim_thickness;
  bool any = def_.same_component;
  for (int a = 0; a < component_count_ && !any; ++a)
    for (int b = a + 1; b < component_count_ && !any; ++b) any = part_[a].inflated(reach).overlaps(part_[b]);
  if (!any) {
    out.contacts.clear();
    out.edges.clear();
    out.rims.clear();
    if (stats) *stats = {};
    return;
  }
  findVertices(p_WV, previous.contacts, out.contacts, stats);
  findEdgePairs(p_WV, previous.edges, out.edges);
  findRimPairs(p_WV, previous.rims, out.rims);
}

void TissueProximity::findVertices(const Points3& p_WV, std::span<const TissueContact> previous,
                                   std::vector<TissueContact>& out, TissueContactStats* stats) {
  const int n = static_cast<int>(component_.size());
  out.clear();
  TissueContactStats local;
  const double reach = std::max(def_.margin, def_.max_depth);

  // Part boxes: with different parts only, a triangle matters only where it comes
  // within reach of another part's box, and a vertex only inside one; this keeps
  // the grid to the region where the parts meet.
  const std::vector<Aabb>& part = part_;
  if (!def_.same_component) {
    // No two parts within reach of each other: nothing can touch, so no triangle or
    // vertex is looked at (two vessel ends apart cost the boxes alone).
    bool any = false;
    for (int a = 0; a < component_count_ && !any; ++a)
      for (int b = a + 1; b < component_count_ && !any; ++b) any = part[a].inflated(reach).overlaps(part[b]);
    if (!any) {
      if (stats) *stats = local;
      return;
    }
  }
  auto nearOtherPart = [&](const Aabb& box, int component) {
    return def_.same_component || nearAnotherPart(box, component, part, reach);
  };

  // Uniform grid over the candidate triangles' boxes grown by the reach. The cell
  // is about one triangle plus the reach wide, so a triangle covers at most two
  // cells per axis and a vertex looks into its own cell only.
  // The candidates' normals are taken once here, for every vertex that tests them
  // (positions were checked finite and degenerate triangles are left out, so the
  // kernel runs without its own checks).
  thread_local std::vector<int> tri_ids;
  thread_local std::vector<Aabb> tri_box;
  thread_local std::vector<Vec3> tri_normal;
  tri_ids.clear();
  tri_box.clear();
  tri_normal.clear();
  double extent = 0.0;
  for (std::size_t t = 0; t < triangles_.size(); ++t) {
    const TriangleGeom g = geomOf(triangles_[t], p_WV);
    const Aabb box = Aabb{g.p_WA.cwiseMin(g.p_WB).cwiseMin(g.p_WC), g.p_WA.cwiseMax(g.p_WB).cwiseMax(g.p_WC)}.inflated(reach);
    if (!nearOtherPart(box, component_[triangles_[t][0]])) continue;
    if (degenerate(g)) {
      ++local.degenerate_skipped;
      continue;
    }
    tri_ids.push_back(static_cast<int>(t));
    tri_box.push_back(box);
    tri_normal.push_back((g.p_WB - g.p_WA).cross(g.p_WC - g.p_WA).normalized());
    extent += (box.hi - box.lo).maxCoeff();
  }
  std::vector<Candidate> best;
  if (!tri_ids.empty()) {
    const double cell = std::max(extent / static_cast<double>(tri_ids.size()), 1e-9);
    constexpr std::uint64_t kMask = (1u << 21) - 1;
    auto cellOf = [&](double x) { return static_cast<std::int64_t>(std::floor(x / cell)); };
    auto key = [&](std::int64_t i, std::int64_t j, std::int64_t k) {
      // Wrapping into 21 bits per axis only ever merges far cells: candidates are
      // re-checked against their boxes, so it costs time, never an answer.
      return (static_cast<std::uint64_t>(i) & kMask) | ((static_cast<std::uint64_t>(j) & kMask) << 21) |
             ((static_cast<std::uint64_t>(k) & kMask) << 42);
    };
    cells_.clear();
    std::vector<int> oversize;  // boxes spanning too many cells are tested against every vertex
    for (std::size_t q = 0; q < tri_ids.size(); ++q) {
      const Aabb& b = tri_box[q];
      const std::int64_t i0 = cellOf(b.lo.x()), i1 = cellOf(b.hi.x()), j0 = cellOf(b.lo.y()), j1 = cellOf(b.hi.y()),
                         k0 = cellOf(b.lo.z()), k1 = cellOf(b.hi.z());
      if ((i1 - i0 + 1) * (j1 - j0 + 1) * (k1 - k0 + 1) > 64) {
        oversize.push_back(static_cast<int>(q));
        continue;
      }
      for (std::int64_t i = i0; i <= i1; ++i)
        for (std::int64_t j = j0; j <= j1; ++j)
          for (std::int64_t k = k0; k <= k1; ++k) cells_.emplace_back(key(i, j, k), static_cast<int>(q));
    }
    std::sort(cells_.begin(), cells_.end());

    for (int v = 0; v < n; ++v) {
      const Vec3 p = p_WV.col(v);
      const Aabb point{p, p};
      if (!def_.same_component && !nearAnotherPart(point, component_[v], part, reach)) continue;
      best.clear();
      auto test = [&](int q) {
        const int t = tri_ids[q];
        if (!tri_box[q].overlaps(point)) return;
        const int tc = component_[triangles_[t][0]];
        if (tc == component_[v] && (!def_.same_component || excluded(v, t))) return;
        const TriangleGeom g = geomOf(triangles_[t], p_WV);
        ++local.candidate_pairs;
        offer(best, t, tc, detail::closestPointOnCheckedTriangle(p, g, tri_normal[q]), tri_normal[q]);
      };
      const std::uint64_t k = key(cellOf(p.x()), cellOf(p.y()), cellOf(p.z()));
      auto range = std::equal_range(cells_.begin(), cells_.end(), std::pair<std::uint64_t, int>{k, -1},
                                    [](const auto& a, const auto& b) { return a.first < b.first; });
      for (auto it = range.first; it != range.second; ++it) test(it->second);
      for (int q : oversize) test(q);
      emit(v, component_[v], best, p, def_, previous, out);
    }
  }
  if (stats) *stats = local;
}

namespace {

// Closest points of two edges, with parallel ones (within ~1e-3 rad) taken at the
// middle of the stretch where they overlap, so a parallel pair has an interior
// answer where it has one at all.
SegmentSegmentResult closestEdgePoints(const Vec3& a0, const Vec3& a1, const Vec3& b0, const Vec3& b1) {
  const Vec3 da = a1 - a0, db = b1 - b0;
  const double la2 = da.squaredNorm(), lb2 = db.squaredNorm();
  if (da.cross(db).squaredNorm() > 1e-6 * la2 * lb2 || !(la2 > 0.0) || !(lb2 > 0.0))
    return closestPointsSegmentSegment(a0, a1, b0, b1);
  const double u0 = da.dot(b0 - a0) / la2, u1 = da.dot(b1 - a0) / la2;
  const double lo = std::max(0.0, std::min(u0, u1)), hi = std::min(1.0, std::max(u0, u1));
  SegmentSegmentResult r;
  r.s = lo <= hi ? 0.5 * (lo + hi) : (hi < 0.0 ? 0.0 : 1.0);  // no overlap: an end (not interior)
  r.p_W1 = a0 + r.s * da;
  r.t = std::clamp(db.dot(r.p_W1 - b0) / lb2, 0.0, 1.0);
  r.p_W2 = b0 + r.t * db;
  r.distance = (r.p_W2 - r.p_W1).norm();
  return r;
}

}  // namespace

void TissueProximity::findEdgePairs(const Points3& p_WV, std::span<const TissueEdgeContact> previous,
                                    std::vector<TissueEdgeContact>& out) {
  out.clear();
  if (!def_.edge_contact || feature_edges_.empty() || component_count_ < 2) return;
  const double reach = std::max(def_.margin, def_.max_depth) + def_.rim_thickness;
  const std::vector<Aabb>& part = part_;
  // An edge matters only within reach of another part's box.
  thread_local std::vector<int> near;
  thread_local std::vector<Aabb> box;
  near.clear();
  box.clear();
  for (std::size_t e = 0; e < feature_edges_.size(); ++e) {
    const Aabb b = edgeBox(p_WV, feature_edges_[e]);
    if (!nearAnotherPart(b, component_[feature_edges_[e][0]], part, reach)) continue;
    near.push_back(static_cast<int>(e));
    box.push_back(b);
  }
  constexpr double kInterior = 1e-9;
  constexpr double kCos45 = 0.7071067811865476;
  for (std::size_t i = 0; i < near.size(); ++i) {
    for (std::size_t j = i + 1; j < near.size(); ++j) {
      int ea = near[i], eb = near[j];
      int ca = component_[feature_edges_[ea][0]], cb = component_[feature_edges_[eb][0]];
      if (ca == cb || !box[i].inflated(reach).overlaps(box[j])) continue;
      if (ca > cb) std::swap(ea, eb), std::swap(ca, cb);
      const std::array<int, 2>& na = feature_edges_[ea];
      const std::array<int, 2>& nb = feature_edges_[eb];
      // Open rims within 45 degrees of parallel meet face to face (findRims).
      if (def_.rim_thickness > 0.0 && boundary_edge_[ea] && boundary_edge_[eb]) {
        const Vec3 da = p_WV.col(na[1]) - p_WV.col(na[0]), db = p_WV.col(nb[1]) - p_WV.col(nb[0]);
        if (std::abs(da.dot(db)) > kCos45 * da.norm() * db.norm()) continue;
      }
      const SegmentSegmentResult r = closestEdgePoints(p_WV.col(na[0]), p_WV.col(na[1]), p_WV.col(nb[0]), p_WV.col(nb[1]));
      if (!(r.s > kInterior && r.s < 1.0 - kInterior && r.t > kInterior && r.t < 1.0 - kInterior)) continue;
      const Vec3 d = r.p_W2 - r.p_W1;
      const double contact_reach = 0.5 * def_.rim_thickness * (boundary_edge_[ea] + boundary_edge_[eb]);
      auto it = std::lower_bound(previous.begin(), previous.end(), std::pair{ea, eb},
                                 [](const TissueEdgeContact& c, const std::pair<int, int>& key) {
                                   return c.edge_a != key.first ? c.edge_a < key.first : c.edge_b < key.second;
                                 });
      Vec3 normal;
      if (it != previous.end() && it->edge_a == ea && it->edge_b == eb) {
        normal = it->normal_W;
      } else {
        // First seen: within the margin and apart, so the side is known.
        if (!(r.distance < def_.margin + contact_reach) || !(r.distance > 1e-12)) continue;
        normal = d / r.distance;
      }
      const double signed_distance = normal.dot(d) - contact_reach;
      if (!(signed_distance < def_.margin) || !(signed_distance > -def_.max_depth)) continue;
      TissueEdgeContact c;
      c.edge_a = ea;
      c.edge_b = eb;
      c.nodes_a = na;
      c.nodes_b = nb;
      c.component_a = ca;
      c.component_b = cb;
      c.s = r.s;
      c.t = r.t;
      c.point_a_W = r.p_W1;
      c.point_b_W = r.p_W2;
      c.normal_W = normal;
      c.depth = -signed_distance;
      c.distance = r.distance;
      c.reach = contact_reach;
      out.push_back(c);
    }
  }
  std::sort(out.begin(), out.end(), [](const TissueEdgeContact& x, const TissueEdgeContact& y) {
    return x.edge_a != y.edge_a ? x.edge_a < y.edge_a : x.edge_b < y.edge_b;
  });
}

void TissueProximity::findRimPairs(const Points3& p_WV, std::span<const TissueRimContact> previous,
                                   std::vector<TissueRimContact>& out) {
  out.clear();
  const double t = def_.rim_thickness;
  if (!def_.edge_contact || !(t > 0.0) || component_count_ < 2) return;
  const double reach = std::max(def_.margin, def_.max_depth) + t;
  const std::vector<Aabb>& part = part_;
  // The rim edges within reach of another part, with their faces now: the wall's
  // normal n_w and the face normal n_f (in the wall, across the edge, out of the mesh).
  struct Face {
    int edge;
    Vec3 b0, b1, n_w, n_f;
    Aabb box;
  };
  thread_local std::vector<Face> faces;
  faces.clear();
  for (std::size_t e = 0; e < feature_edges_.size(); ++e) {
    if (rim_triangle_[e] < 0) continue;
    const Aabb box = edgeBox(p_WV, feature_edges_[e]);
    if (!nearAnotherPart(box, component_[feature_edges_[e][0]], part, reach)) continue;
    const Vec3 b0 = p_WV.col(feature_edges_[e][0]), b1 = p_WV.col(feature_edges_[e][1]);
    const Triangle& tri = triangles_[rim_triangle_[e]];
    const TriangleGeom g = geomOf(tri, p_WV);
    if (degenerate(g)) continue;  // no wall normal: no face
    const Vec3 n_w = (g.p_WB - g.p_WA).cross(g.p_WC - g.p_WA).normalized();
    const Vec3 edge = b1 - b0;
    const int apex = tri[0] + tri[1] + tri[2] - feature_edges_[e][0] - feature_edges_[e][1];
    Vec3 n_f = edge.cross(n_w).normalized();
    if (n_f.dot(b0 - p_WV.col(apex)) < 0.0) n_f = -n_f;
    faces.push_back({static_cast<int>(e), b0, b1, n_w, n_f, box.inflated(reach)});
  }
  if (faces.empty()) return;
  // Each rim vertex's own outward direction: the sum of its rim faces' normals.
  thread_local std::vector<std::pair<int, Vec3>> rim_vertices;
  rim_vertices.clear();
  for (const Face& f : faces)
    for (int node : feature_edges_[f.edge]) rim_vertices.emplace_back(node, f.n_f);
  std::sort(rim_vertices.begin(), rim_vertices.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  constexpr double kHoldCos = 0.906;  // cos 25 degrees
  for (std::size_t i = 0; i < rim_vertices.size();) {
    const int v = rim_vertices[i].first;
    Vec3 outward = Vec3::Zero();
    for (; i < rim_vertices.size() && rim_vertices[i].first == v; ++i) outward += rim_vertices[i].second;
    const Vec3 p = p_WV.col(v);
    const int cv = component_[v];
    // The nearest taking face per other part.
    const std::size_t first = out.size();
    for (const Face& f : faces) {
      const int cf = component_[feature_edges_[f.edge][0]];
      if (cf == cv || !f.box.overlaps(Aabb{p, p}) || !(outward.dot(f.n_f) < 0.0)) continue;
      const Vec3 edge = f.b1 - f.b0;
      const double along = edge.dot(p - f.b0) / edge.squaredNorm();
      // Past the face's end by more than the wall's thickness: the next face's vertex.
      if (!(std::max(-along, along - 1.0) * edge.norm() <= t)) continue;
      const double s = std::clamp(along, 0.0, 1.0);
      const Vec3 q = f.b0 + s * edge;
      const Vec3 d = p - q;
      const double lateral = f.n_w.dot(d);
      if (!(std::abs(lateral) <= t)) continue;
      auto it = std::lower_bound(previous.begin(), previous.end(), std::pair{v, cf},
                                 [](const TissueRimContact& c, const std::pair<int, int>& key) {
                                   return c.vertex != key.first ? c.vertex < key.first : c.edge_component < key.second;
                                 });
      const bool seen = it != previous.end() && it->vertex == v && it->edge_component == cf;
      const Vec3 normal = seen && it->normal_W.dot(f.n_f) > kHoldCos ? it->normal_W : f.n_f;
      const double ahead = normal.dot(d);
      // A new pair starts in front of the face only, so its side is known.
      if (!(ahead < def_.margin) || !(ahead > (seen ? -def_.max_depth : 0.0))) continue;
      TissueRimContact c;
      c.vertex = v;
      c.edge = f.edge;
      c.nodes = feature_edges_[f.edge];
      c.vertex_component = cv;
      c.edge_component = cf;
      c.s = s;
      c.point_W = q;
      c.normal_W = normal;
      c.depth = -ahead;
      c.lateral = lateral;
      // One per part: the nearest (ties to the lower edge; faces are in edge order).
      auto same = std::find_if(out.begin() + first, out.end(), [&](const TissueRimContact& o) { return o.edge_component == cf; });
      if (same == out.end()) {
        out.push_back(c);
      } else if (d.squaredNorm() < (p - same->point_W).squaredNorm()) {
        *same = c;
      }
    }
    std::sort(out.begin() + first, out.end(),
              [](const TissueRimContact& a, const TissueRimContact& b) { return a.edge_component < b.edge_component; });
  }
}

void findTissueContactsBruteForce(std::span<const Triangle> triangles, const Points3& p_WV, const TissueProximityDef& def,
                                  std::span<const TissueContact> previous, std::vector<TissueContact>& out) {
  TissueProximity topology(triangles, static_cast<int>(p_WV.cols()), def);
  const std::vector<int>& component = topology.components();
  const int n = static_cast<int>(p_WV.cols());
  checkPositions(p_WV, n);
  out.clear();
  std::vector<Candidate> best;
  for (int v = 0; v < n; ++v) {
    best.clear();
    // Same rule as the grid path: the vertices within exclusion_rings hops.
    std::vector<int> seen{v};
    if (def.same_component) {
      std::vector<int> frontier{v};
      for (int ring = 0; ring < def.exclusion_rings; ++ring) {
        std::vector<int> next;
        for (int u : frontier)
          for (const Triangle& s : triangles)
            for (int k = 0; k < 3; ++k)
              if (s[k] == u)
                for (int w : {s[(k + 1) % 3], s[(k + 2) % 3]})
                  if (std::find(seen.begin(), seen.end(), w) == seen.end()) {
                    seen.push_back(w);
                    next.push_back(w);
                  }
        frontier = std::move(next);
      }
    }
    for (std::size_t t = 0; t < triangles.size(); ++t) {
      const int tc = component[triangles[t][0]];
      if (tc == component[v]) {
        if (!def.same_component) continue;
        bool near = false;
        for (int k = 0; k < 3; ++k) near = near || std::find(seen.begin(), seen.end(), triangles[t][k]) != seen.end();
        if (near) continue;
      }
      const TriangleGeom g = geomOf(triangles[t], p_WV);
      if (degenerate(g)) continue;
      offer(best, static_cast<int>(t), tc, closestPointOnTriangle(p_WV.col(v), g), triangleNormal(g));
    }
    emit(v, component[v], best, p_WV.col(v), def, previous, out);
  }
}

}  // namespace sutura::collision
