// Node snapping on a triangle surface (docs/cutting.md, "Topology").
#include <sutura/tissue/incision.hpp>

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <numbers>
#include <numeric>
#include <span>
#include <stdexcept>
#include <string>

namespace sutura::tissue {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kRadToDeg = 180.0 / std::numbers::pi;
// Exempt (apex) triangles only have to stay above validateMesh's degeneracy floor.
constexpr double kExemptAreaFraction = 1e-6;
// A move shorter than this fraction of its edge is no move: the vertex is on the sheet.
constexpr double kNoMoveFraction = 1e-9;

std::uint64_t edgeKey(int a, int b) {
  if (a > b) std::swap(a, b);
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(a)) << 32) | static_cast<std::uint32_t>(b);
}
int keyLo(std::uint64_t k) { return static_cast<int>(k >> 32); }
int keyHi(std::uint64_t k) { return static_cast<int>(k & 0xffffffffu); }

bool contains(const Triangle& t, int v) { return t[0] == v || t[1] == v || t[2] == v; }
int cornerOf(const Triangle& t, int v) { return t[0] == v ? 0 : (t[1] == v ? 1 : (t[2] == v ? 2 : -1)); }
// a -> b is one of the triangle's directed (counter-clockwise) edges.
bool hasDirected(const Triangle& t, int a, int b) {
  const int c = cornerOf(t, a);
  return c >= 0 && t[(c + 1) % 3] == b;
}
int thirdVertex(const Triangle& t, int a, int b) {
  for (int v : t) {
    if (v != a && v != b) return v;
  }
  return -1;
}

Vec3 crossOf(const Vec3& p0, const Vec3& p1, const Vec3& p2) { return (p1 - p0).cross(p2 - p0); }

// Smallest interior angle in degrees: the angle opposite the shortest edge (the
// larger side faces the larger angle), so one atan2 instead of three; atan2 of
// |cross| and dot stays accurate for the near-0 and near-180 degree angles the
// floor is about.
double minAngleDeg(const Vec3& p0, const Vec3& p1, const Vec3& p2) {
  const Vec3* p[3] = {&p0, &p1, &p2};
  const double l0 = (p2 - p1).squaredNorm(), l1 = (p0 - p2).squaredNorm(), l2 = (p1 - p0).squaredNorm();
  const int k = l0 <= l1 && l0 <= l2 ? 0 : (l1 <= l2 ? 1 : 2);  // the corner facing the shortest edge
  const Vec3 u = *p[(k + 1) % 3] - *p[k], w = *p[(k + 2) % 3] - *p[k];
  return kRadToDeg * std::atan2(u.cross(w).norm(), u.dot(w));
}

// 0 * d is 0 (or -0) for every finite d and NaN for an infinity or a NaN, so
// the sum is 0 exactly when every coefficient is finite: Eigen's sum is a
// packet reduction, where allFinite's short-circuit loop was a fifth of a call
// that cuts nothing.
bool anyNonFinite(const Points3& m) { return !((m.array() * 0.0).sum() == 0.0); }

void requireFinite(const Vec3& p, const char* where) {
  if (!p.allFinite()) throw InputError(where, "non-finite coordinate");
}

struct Crossing {
  int a = -1, b = -1;  // a < b
  double s = 0.0;      // crossing at (1 - s) x_a + s x_b
  double u = 0.0, w = 0.0;  // sheet coordinates: along the edge, along the sweep
  std::array<int, 2> next{-1, -1};
  int degree() const { return (next[0] >= 0) + (next[1] >= 0); }
};

// One triangle of a cut sheet: corners in W, their sheet coordinates (u along the
// edge, w along the sweep), its normal and squared normal length.
struct SheetTri {
  Vec3 p[3];
  std::array<double, 3> u, w;
  Vec3 n;
  double nn;
};

struct Path {
  std::vector<int> vertices;
  bool closed = false;
};

struct FlipRecord {
  int a, b, c, d, t0, t1, spring, hinge;
  Triangle old0, old1;
  std::array<int, 4> old_nodes;
  double old_area;
};

struct Quality {
  bool ok = false;
  bool inverted = false;  // a triangle of the fan would turn over: no flip can repair that
  double rank = -kInf;  // smallest angle over every affected triangle, deg
};

// One edit. Holds references to the caller's data; every array change goes
// through it so the derived indices in IncisionState stay in sync.
class Editor {
 public:
  Editor(const SpringConstants& k, const IncisionDef& def, TriangleMesh& mesh, MassSpringModel& model,
         MassSpringState& state, IncisionState& inc)
      : k_(k), def_(def), mesh_(mesh), model_(model), state_(state), inc_(inc) {}

  IncisionResult run(std::span<const CutSheet> sheets);

 private:
  // --- geometry and adjacency
  Vec3 rest(int v) const { return mesh_.vertices.col(v); }
  double area(int t) const {
    const Triangle& tri = mesh_.triangles[t];
    return 0.5 * crossOf(rest(tri[0]), rest(tri[1]), rest(tri[2])).norm();
  }
  double meanArea() const { return inc_.rest_area / mesh_.triangleCount(); }
  bool exempt(const Triangle& t) const { return inc_.apex[t[0]] || inc_.apex[t[1]] || inc_.apex[t[2]]; }
  // Triangles holding edge (a, b): up to two; returns their count.
  int edgeTriangles(int a, int b, std::array<int, 2>& out) const {
    int n = 0;
    for (int t : inc_.vertex_triangles[a]) {
      if (contains(mesh_.triangles[t], b)) {
        if (n < 2) out[n] = t;
        ++n;
      }
    }
    return n;
  }
  int edgeTriangleCount(int a, int b) const {
    std::array<int, 2> tmp{};
    return edgeTriangles(a, b, tmp);
  }
  bool boundaryVertex(int v) const {
    for (int t : inc_.vertex_triangles[v]) {
      const Triangle& tri = mesh_.triangles[t];
      for (int u : tri) {
        if (u != v && edgeTriangleCount(v, u) < 2) return true;
      }
    }
    return false;
  }
  bool fresh(int v) const { return inc_.vertex_stamp[v] == inc_.stamp; }
  void markFresh(int v) { inc_.vertex_stamp[v] = inc_.stamp; }
  bool isTip(int v) const { return std::find(inc_.tips.begin(), inc_.tips.end(), v) != inc_.tips.end(); }
  bool pending(std::uint64_t key) const {
    return std::find(inc_.pending_cut_edges.begin(), inc_.pending_cut_edges.end(), key) != inc_.pending_cut_edges.end();
  }

  // --- energy bookkeeping: every slot is recorded once, before its first change
  double springEnergy(int s) const {
    const SpringSet& sp = model_.springs;
    const double d = (state_.x.col(sp.i[s]) - state_.x.col(sp.j[s])).norm() - sp.rest_length[s];
    return 0.5 * sp.stiffness[s] * d * d;
  }
  double hingeEnergy(int h) const {
    const BendingSet& bs = model_.bending;
    const auto& n = bs.nodes[h];
    const double d =
        dihedralAngle(state_.x.col(n[0]), state_.x.col(n[1]), state_.x.col(n[2]), state_.x.col(n[3])) - bs.rest_angle[h];
    return 0.5 * bs.stiffness[h] * d * d;
  }
  void touchEdge(int a, int b) {
    const std::uint64_t key = edgeKey(a, b);
    if (const int s = inc_.spring_of_edge.find(key); s >= 0) {
      if (inc_.spring_stamp[s] != inc_.stamp) {
        inc_.spring_stamp[s] = inc_.stamp;
        touched_springs_.push_back(s);
        energy_before_ += springEnergy(s);
      }
    }
    if (const int h = inc_.bending_of_edge.find(key); h >= 0) {
      if (inc_.bending_stamp[h] != inc_.stamp) {
        inc_.bending_stamp[h] = inc_.stamp;
        touched_hinges_.push_back(h);
        energy_before_ += hingeEnergy(h);
      }
    }
  }
  void touchTriangle(int t) {
    const Triangle& tri = mesh_.triangles[t];
    touchEdge(tri[0], tri[1]);
    touchEdge(tri[1], tri[2]);
    touchEdge(tri[2], tri[0]);
    touched_triangles_.push_back(t);  // deduplicated when reported
  }
  void remakeSpring(int s);
  void remakeHinge(int h);

  // --- stages
  void findCrossings(std::span<const CutSheet> sheets);
  std::vector<std::vector<int>> chains(std::vector<bool>& closed);
  int resolveCrossing(const Crossing& c);
  Quality quality(int p, const Vec3& r_new) const;
  Quality fanQuality(int p, const std::vector<FlipRecord>& flips) const;
  bool triangleOk(int t) const;
  bool tryFlip(int a, int b, FlipRecord& rec, double& gain);
  void applyFlip(FlipRecord& rec);
  void undoFlip(const FlipRecord& rec);
  bool snapWithFlips(int p, const Vec3& r_new);
  void commitMove(int p, int q, double f);
  void linkToTips(std::vector<Path>& paths);
  void split(const std::vector<std::uint64_t>& cut);

  const SpringConstants& k_;
  const IncisionDef& def_;
  TriangleMesh& mesh_;
  MassSpringModel& model_;
  MassSpringState& state_;
  IncisionState& inc_;

  std::vector<Crossing> crossings_;
  std::vector<std::uint8_t> outcode_;
  std::vector<std::uint64_t> keys_;
  std::vector<SheetTri> sheet_tris_;
  std::vector<std::uint64_t> crossing_keys_;
  std::vector<int> sheet_triangles_;  // mesh triangles with a crossed edge
  std::vector<int> touched_springs_, touched_hinges_, touched_triangles_;
  std::vector<EdgeFlip> committed_flips_;
  double energy_before_ = 0.0;
  IncisionResult result_;
};

void Editor::remakeSpring(int s) {
  SpringSet& sp = model_.springs;
  const int a = sp.i[s], b = sp.j[s];
  std::array<int, 2> tris{};
  const int n = std::min(edgeTriangles(a, b, tris), 2);
  double sum_area = 0.0;
  for (int q = 0; q < n; ++q) sum_area += area(tris[q]);
  const double rest_len = (rest(a) - rest(b)).norm();
  sp.rest_length[s] = rest_len;
  sp.stiffness[s] = k_.membrane_stiffness * sum_area / (rest_len * rest_len);
  sp.damping[s] = k_.stiffness_damping * sp.stiffness[s];
}

void Editor::remakeHinge(int h) {
  BendingSet& bs = model_.bending;
  int e0 = bs.nodes[h][0], e1 = bs.nodes[h][1];
  std::array<int, 2> tris{};
  if (edgeTriangles(e0, e1, tris) != 2) {
    throw std::logic_error("incision: hinge " + std::to_string(h) + " lost a triangle");
  }
  // The hinge runs e0 -> e1 as in its first triangle (buildSurfaceModel's convention).
  if (!hasDirected(mesh_.triangles[tris[0]], e0, e1)) {
    if (hasDirected(mesh_.triangles[tris[1]], e0, e1)) {
      std::swap(tris[0], tris[1]);
    } else {
      std::swap(e0, e1);
    }
  }
  const int o0 = thirdVertex(mesh_.triangles[tris[0]], e0, e1);
  const int o1 = thirdVertex(mesh_.triangles[tris[1]], e0, e1);
  bs.nodes[h] = {e0, e1, o0, o1};
  const double len2 = (rest(e0) - rest(e1)).squaredNorm();
  bs.stiffness[h] = 3.0 * k_.bending_rigidity * len2 / (2.0 * (area(tris[0]) + area(tris[1])));
  bs.rest_angle[h] = dihedralAngle(rest(e0), rest(e1), rest(o0), rest(o1));
  bs.damping[h] = k_.stiffness_damping * bs.stiffness[h];
}

// Sheet triangles (A0, B0, B1) and (A0, B1, A1) of every sheet; an edge crosses one
// when its ends lie on opposite sides of its plane (a point on the plane counts as the
// positive side, so every crossing is counted exactly once) and the crossing point
// lies inside it. An edge crossing several sheets (they may overlap) takes the first.
void Editor::findCrossings(std::span<const CutSheet> sheets) {
  std::vector<SheetTri>& st = sheet_tris_;
  st.clear();
  Vec3 lo = Vec3::Constant(kInf), hi = Vec3::Constant(-kInf);
  for (const CutSheet& sheet : sheets) {
    const Vec3 a0 = sheet.start.p_WA, b0 = sheet.start.p_WB, a1 = sheet.end.p_WA, b1 = sheet.end.p_WB;
    SheetTri pair[2] = {{{a0, b0, b1}, {0, 1, 1}, {0, 0, 1}, Vec3::Zero(), 0.0},
                        {{a0, b1, a1}, {0, 1, 0}, {0, 1, 1}, Vec3::Zero(), 0.0}};
    const double scale = std::max({(b0 - a0).norm(), (b1 - a1).norm(), (a1 - a0).norm(), (b1 - b0).norm()});
    int live = 0;
    for (SheetTri& t : pair) {
      t.n = crossOf(t.p[0], t.p[1], t.p[2]);
      t.nn = t.n.squaredNorm();
      // Area below 1e-12 of the sheet's squared size: a zero-length or motionless sheet.
      if (!(std::sqrt(t.nn) > 1e-12 * scale * scale) || scale == 0.0) continue;
      st.push_back(t);
      ++live;
    }
    if (live == 0) continue;
    const Vec3 pad = Vec3::Constant(1e-9 * scale);
    lo = lo.cwiseMin(a0.cwiseMin(b0).cwiseMin(a1).cwiseMin(b1) - pad);
    hi = hi.cwiseMax(a0.cwiseMax(b0).cwiseMax(a1).cwiseMax(b1) + pad);
  }
  if (st.empty()) return;
  // Sheet coordinates with several sheets: along the first sheet's end edge and along
  // its sweep (start edge midpoint to end edge midpoint), from its start.A.
  const CutSheet& first = sheets.front();
  const Vec3 origin = first.start.p_WA;
  const Vec3 u_axis = (first.end.p_WB - first.end.p_WA).normalized();
  const Vec3 w_axis = (first.end.p_WA + first.end.p_WB - first.start.p_WA - first.start.p_WB).normalized();

  const Points3& x = state_.x;
  sheet_triangles_.clear();
  std::vector<std::uint64_t>& keys = keys_;
  keys.clear();
  // Outcodes (Cohen-Sutherland): a triangle misses the sheets' box exactly when
  // all three vertices are beyond the same face of it; one pass over vertices
  // and a byte AND per triangle instead of a box per triangle.
  std::vector<std::uint8_t>& code = outcode_;
  code.resize(x.cols());
  // On the raw column-major data with the bounds in locals: the cutter asks
  // every friction step, and through Eigen's indexing this pass was most of a
  // step that cuts nothing.
  const double *px = x.data(), lx = lo.x(), ly = lo.y(), lz = lo.z(), hx = hi.x(), hy = hi.y(), hz = hi.z();
  const Eigen::Index nv = x.cols();
  for (Eigen::Index v = 0; v < nv; ++v) {
    const double* q = px + 3 * v;
    code[v] = static_cast<std::uint8_t>((q[0] < lx) | (q[0] > hx) << 1 | (q[1] < ly) << 2 | (q[1] > hy) << 3 |
                                        (q[2] < lz) << 4 | (q[2] > hz) << 5);
  }
  for (int t = 0; t < mesh_.triangleCount(); ++t) {
    const Triangle& tri = mesh_.triangles[t];
    if (code[tri[0]] & code[tri[1]] & code[tri[2]]) continue;
    sheet_triangles_.push_back(t);
    for (int c = 0; c < 3; ++c) keys.push_back(edgeKey(tri[c], tri[(c + 1) % 3]));
  }
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());

  for (std::uint64_t key : keys) {
    const int a = keyLo(key), b = keyHi(key);
    const Vec3 pa = x.col(a), pb = x.col(b);
    for (const SheetTri& t : st) {
      const double da = t.n.dot(pa - t.p[0]), db = t.n.dot(pb - t.p[0]);
      if ((da >= 0.0) == (db >= 0.0)) continue;
      const double s = da / (da - db);
      const Vec3 q = pa + s * (pb - pa);
      const double l0 = t.n.dot(crossOf(q, t.p[1], t.p[2])) / t.nn;
      const double l1 = t.n.dot(crossOf(q, t.p[2], t.p[0])) / t.nn;
      const double l2 = 1.0 - l0 - l1;
      constexpr double tol = -1e-12;
      if (l0 < tol || l1 < tol || l2 < tol) continue;
      Crossing c;
      c.a = a;
      c.b = b;
      c.s = std::clamp(s, 0.0, 1.0);
      if (sheets.size() == 1) {
        c.u = l0 * t.u[0] + l1 * t.u[1] + l2 * t.u[2];
        c.w = l0 * t.w[0] + l1 * t.w[1] + l2 * t.w[2];
      } else {
        // Several sheets: one frame for all, the first sheet's, so chains running
        // from one sheet into another are ordered as on one sheet.
        c.u = u_axis.dot(q - origin);
        c.w = w_axis.dot(q - origin);
      }
      crossings_.push_back(c);
      crossing_keys_.push_back(key);
      break;
    }
  }
}

// Crossings linked through the triangles they share, walked into chains in
// sweep order (open chains start at their end nearest the sheet's start edge).
std::vector<std::vector<int>> Editor::chains(std::vector<bool>& closed) {
  auto crossingOf = [&](int a, int b) {
    const std::uint64_t key = edgeKey(a, b);
    auto it = std::lower_bound(crossing_keys_.begin(), crossing_keys_.end(), key);
    return (it != crossing_keys_.end() && *it == key) ? static_cast<int>(it - crossing_keys_.begin()) : -1;
  };
  auto link = [&](int i, int j) {
    Crossing &ci = crossings_[i], &cj = crossings_[j];
    if (ci.degree() == 2 || cj.degree() == 2 || ci.next[0] == j || ci.next[1] == j) return;
    ci.next[ci.next[0] < 0 ? 0 : 1] = j;
    cj.next[cj.next[0] < 0 ? 0 : 1] = i;
  };
  std::vector<int> kept;
  for (int t : sheet_triangles_) {
    const Triangle& tri = mesh_.triangles[t];
    int ids[3], n = 0;
    for (int c = 0; c < 3; ++c) {
      const int id = crossingOf(tri[c], tri[(c + 1) % 3]);
      if (id >= 0) ids[n++] = id;
    }
    if (n == 0) continue;
    kept.push_back(t);
    if (n == 2) {
      link(ids[0], ids[1]);
    } else if (n == 3) {
      // Only where the two sheet triangles meet at a fold: keep the closest pair.
      auto point = [&](int id) {
        const Crossing& c = crossings_[id];
        return Vec3((1.0 - c.s) * state_.x.col(c.a) + c.s * state_.x.col(c.b));
      };
      int best = 0;
      double best_d = kInf;
      for (int q = 0; q < 3; ++q) {
        const double d = (point(ids[q]) - point(ids[(q + 1) % 3])).squaredNorm();
        if (d < best_d) best_d = d, best = q;
      }
      link(ids[best], ids[(best + 1) % 3]);
    }
  }
  sheet_triangles_ = kept;
  for (int t : sheet_triangles_) inc_.triangle_stamp[t] = inc_.stamp;

  const int n = static_cast<int>(crossings_.size());
  std::vector<bool> seen(n, false);
  std::vector<std::vector<int>> out;
  auto walk = [&](int start) {
    std::vector<int> chain;
    int prev = -1, cur = start;
    while (cur >= 0 && !seen[cur]) {
      seen[cur] = true;
      chain.push_back(cur);
      const Crossing& c = crossings_[cur];
      const int nxt = (c.next[0] >= 0 && c.next[0] != prev) ? c.next[0] : (c.next[1] != prev ? c.next[1] : -1);
      prev = cur;
      cur = nxt;
    }
    return chain;
  };
  auto before = [&](int i, int j) {
    const Crossing &a = crossings_[i], &b = crossings_[j];
    return a.w != b.w ? a.w < b.w : a.u < b.u;
  };
  for (int i = 0; i < n; ++i) {
    if (seen[i] || crossings_[i].degree() == 2) continue;
    std::vector<int> chain = walk(i);
    if (chain.size() > 1 && before(chain.back(), chain.front())) std::reverse(chain.begin(), chain.end());
    out.push_back(std::move(chain));
    closed.push_back(false);
  }
  for (int i = 0; i < n; ++i) {
    if (seen[i]) continue;
    out.push_back(walk(i));
    closed.push_back(true);
  }
  return out;
}

bool Editor::triangleOk(int t) const {
  const Triangle& tri = mesh_.triangles[t];
  const Vec3 p0 = rest(tri[0]), p1 = rest(tri[1]), p2 = rest(tri[2]);
  const double a = 0.5 * crossOf(p0, p1, p2).norm();
  if (exempt(tri)) return a > kExemptAreaFraction * meanArea();
  return a >= def_.min_area_fraction * meanArea() && minAngleDeg(p0, p1, p2) >= def_.min_angle_deg;
}

// Quality of p's fan with p moved to r_new (rest positions).
Quality Editor::quality(int p, const Vec3& r_new) const {
  Quality q;
  q.ok = true;
  q.rank = kInf;
  const double mean = meanArea();
  for (int t : inc_.vertex_triangles[p]) {
    const Triangle& tri = mesh_.triangles[t];
    Vec3 pts[3];
    for (int c = 0; c < 3; ++c) pts[c] = tri[c] == p ? r_new : rest(tri[c]);
    const Vec3 n_new = crossOf(pts[0], pts[1], pts[2]);
    const Vec3 n_old = crossOf(rest(tri[0]), rest(tri[1]), rest(tri[2]));
    const double a = 0.5 * n_new.norm();
    const double angle = minAngleDeg(pts[0], pts[1], pts[2]);
    q.rank = std::min(q.rank, angle);
    if (!(n_new.dot(n_old) > 0.0)) q.ok = false, q.inverted = true;
    if (exempt(tri)) {
      if (!(a > kExemptAreaFraction * mean)) q.ok = false;
    } else if (!(a >= def_.min_area_fraction * mean && angle >= def_.min_angle_deg)) {
      q.ok = false;
    }
  }
  return q;
}

Quality Editor::fanQuality(int p, const std::vector<FlipRecord>& flips) const {
  Quality q;
  q.ok = true;
  for (int t : inc_.vertex_triangles[p]) q.ok = q.ok && triangleOk(t);
  for (const FlipRecord& r : flips) q.ok = q.ok && triangleOk(r.t0) && triangleOk(r.t1);
  return q;
}

// A flip of edge (a, b) that raises the smaller minimum angle of its two
// triangles; the sheet's triangles, cut edges and the lips are never flipped.
bool Editor::tryFlip(int a, int b, FlipRecord& rec, double& gain) {
  std::array<int, 2> tris{};
  if (edgeTriangles(a, b, tris) != 2) return false;
  if (inc_.triangle_stamp[tris[0]] == inc_.stamp || inc_.triangle_stamp[tris[1]] == inc_.stamp) return false;
  if ((inc_.on_cut[a] || fresh(a)) && (inc_.on_cut[b] || fresh(b))) return false;
  if (pending(edgeKey(a, b))) return false;
  if (inc_.vertex_triangles[a].size() < 4 || inc_.vertex_triangles[b].size() < 4) return false;
  if (!hasDirected(mesh_.triangles[tris[0]], a, b)) std::swap(tris[0], tris[1]);
  if (!hasDirected(mesh_.triangles[tris[0]], a, b)) return false;
  const int c = thirdVertex(mesh_.triangles[tris[0]], a, b);
  const int d = thirdVertex(mesh_.triangles[tris[1]], a, b);
  if (c == d || edgeTriangleCount(c, d) > 0) return false;
  const Vec3 ra = rest(a), rb = rest(b), rc = rest(c), rd = rest(d);
  const Vec3 n_sum = crossOf(ra, rb, rc) + crossOf(rb, ra, rd);
  const Vec3 n0 = crossOf(rd, rb, rc), n1 = crossOf(ra, rd, rc);
  if (!(n0.dot(n_sum) > 0.0 && n1.dot(n_sum) > 0.0)) return false;
  const double before = std::min(minAngleDeg(ra, rb, rc), minAngleDeg(rb, ra, rd));
  const double after = std::min(minAngleDeg(rd, rb, rc), minAngleDeg(ra, rd, rc));
  if (!(after > before)) return false;
  gain = after - before;
  rec.a = a, rec.b = b, rec.c = c, rec.d = d, rec.t0 = tris[0], rec.t1 = tris[1];
  return true;
}

void Editor::applyFlip(FlipRecord& r) {
  const int a = r.a, b = r.b, c = r.c, d = r.d;
  for (auto [p, q] : {std::pair{a, b}, {b, c}, {c, a}, {a, d}, {d, b}}) touchEdge(p, q);
  r.old0 = mesh_.triangles[r.t0];
  r.old1 = mesh_.triangles[r.t1];
  r.old_area = area(r.t0) + area(r.t1);
  mesh_.triangles[r.t0] = {d, b, c};
  mesh_.triangles[r.t1] = {a, d, c};
  inc_.rest_area += area(r.t0) + area(r.t1) - r.old_area;
  auto erase = [](std::vector<int>& v, int x) { v.erase(std::find(v.begin(), v.end(), x)); };
  erase(inc_.vertex_triangles[a], r.t0);
  erase(inc_.vertex_triangles[b], r.t1);
  inc_.vertex_triangles[c].push_back(r.t1);
  inc_.vertex_triangles[d].push_back(r.t0);
  const std::uint64_t old_key = edgeKey(a, b), new_key = edgeKey(c, d);
  r.spring = inc_.spring_of_edge.at(old_key);
  inc_.spring_of_edge.erase(old_key);
  inc_.spring_of_edge.set(new_key, r.spring);
  model_.springs.i[r.spring] = std::min(c, d);
  model_.springs.j[r.spring] = std::max(c, d);
  r.hinge = inc_.bending_of_edge.at(old_key);
  inc_.bending_of_edge.erase(old_key);
  inc_.bending_of_edge.set(new_key, r.hinge);
  r.old_nodes = model_.bending.nodes[r.hinge];
  model_.bending.nodes[r.hinge] = {c, d, b, a};
  for (int t : {r.t0, r.t1}) touchTriangle(t);
}

void Editor::undoFlip(const FlipRecord& r) {
  inc_.rest_area += r.old_area - area(r.t0) - area(r.t1);
  mesh_.triangles[r.t0] = r.old0;
  mesh_.triangles[r.t1] = r.old1;
  auto erase = [](std::vector<int>& v, int x) { v.erase(std::find(v.begin(), v.end(), x)); };
  inc_.vertex_triangles[r.a].push_back(r.t0);
  inc_.vertex_triangles[r.b].push_back(r.t1);
  erase(inc_.vertex_triangles[r.c], r.t1);
  erase(inc_.vertex_triangles[r.d], r.t0);
  const std::uint64_t old_key = edgeKey(r.a, r.b), new_key = edgeKey(r.c, r.d);
  inc_.spring_of_edge.erase(new_key);
  inc_.spring_of_edge.set(old_key, r.spring);
  model_.springs.i[r.spring] = std::min(r.a, r.b);
  model_.springs.j[r.spring] = std::max(r.a, r.b);
  inc_.bending_of_edge.erase(new_key);
  inc_.bending_of_edge.set(old_key, r.hinge);
  model_.bending.nodes[r.hinge] = r.old_nodes;
}

// Moves p's rest position to r_new and flips edges around it until its fan
// (and the flipped triangles) meet the floor; undoes everything on failure.
bool Editor::snapWithFlips(int p, const Vec3& r_new) {
  const Vec3 r_old = rest(p);
  // Rest area bookkeeping of the move itself.
  double fan_before = 0.0;
  for (int t : inc_.vertex_triangles[p]) fan_before += area(t);
  mesh_.vertices.col(p) = r_new;
  double fan_after = 0.0;
  for (int t : inc_.vertex_triangles[p]) fan_after += area(t);
  inc_.rest_area += fan_after - fan_before;

  std::vector<FlipRecord> flips;
  bool ok = fanQuality(p, flips).ok;
  for (int iter = 0; !ok && iter < def_.max_flips_per_snap; ++iter) {
    std::vector<int> failing;
    for (int t : inc_.vertex_triangles[p]) {
      if (!triangleOk(t)) failing.push_back(t);
    }
    for (const FlipRecord& r : flips) {
      for (int t : {r.t0, r.t1}) {
        if (!triangleOk(t)) failing.push_back(t);
      }
    }
    FlipRecord best{};
    double best_gain = 0.0;
    bool found = false;
    for (int t : failing) {
      const Triangle tri = mesh_.triangles[t];
      for (int c = 0; c < 3; ++c) {
        FlipRecord rec{};
        double gain = 0.0;
        if (tryFlip(tri[c], tri[(c + 1) % 3], rec, gain) && gain > best_gain) {
          best = rec, best_gain = gain, found = true;
        }
      }
    }
    if (!found) break;
    applyFlip(best);
    flips.push_back(best);
    ok = fanQuality(p, flips).ok;
  }
  if (ok) {
    for (const FlipRecord& r : flips) {
      committed_flips_.push_back({{std::min(r.a, r.b), std::max(r.a, r.b)}, {std::min(r.c, r.d), std::max(r.c, r.d)}, {r.t0, r.t1}});
    }
    return true;
  }
  for (auto it = flips.rbegin(); it != flips.rend(); ++it) undoFlip(*it);
  // Slots touched by undone flips stay in the touched lists: re-made from the
  // restored mesh, they come back as they were.
  fan_after = 0.0;
  for (int t : inc_.vertex_triangles[p]) fan_after += area(t);
  mesh_.vertices.col(p) = r_old;
  fan_before = 0.0;
  for (int t : inc_.vertex_triangles[p]) fan_before += area(t);
  inc_.rest_area += fan_before - fan_after;
  return false;
}

// p (rest already moved, flips done) takes the material point a fraction f
// from p toward q: current position and velocity follow the same point.
void Editor::commitMove(int p, int q, double f) {
  for (int t : inc_.vertex_triangles[p]) touchTriangle(t);
  state_.x.col(p) = (1.0 - f) * state_.x.col(p) + f * state_.x.col(q);
  state_.v.col(p) = (1.0 - f) * state_.v.col(p) + f * state_.v.col(q);
  model_.rest_positions.col(p) = mesh_.vertices.col(p);
  result_.snapped.push_back(p);
}

// The path vertex for one crossing: an endpoint already on this path, an old
// cut vertex nearer than the other end, or the endpoint whose snap keeps the
// best minimum angle. -1: no endpoint can take it.
int Editor::resolveCrossing(const Crossing& c) {
  const int ends[2] = {c.a, c.b};
  const double frac[2] = {c.s, 1.0 - c.s};  // move of each end toward the other, edge fractions
  if (fresh(c.a) || fresh(c.b)) {
    if (fresh(c.a) && fresh(c.b)) return c.s <= 0.5 ? c.a : c.b;
    return fresh(c.a) ? c.a : c.b;
  }
  for (int e = 0; e < 2; ++e) {
    if (inc_.on_cut[ends[e]] && frac[e] <= 0.5) return ends[e];
  }
  for (int e = 0; e < 2; ++e) {
    // Already on the sheet: no move, so pinned or boundary vertices may take it too.
    if (frac[e] < kNoMoveFraction && !inc_.on_cut[ends[e]]) {
      markFresh(ends[e]);
      return ends[e];
    }
  }
  struct Option {
    int e;
    Vec3 r_new;
    Quality q;
  };
  Option opts[2];
  int n = 0;
  for (int e = 0; e < 2; ++e) {
    const int p = ends[e], other = ends[1 - e];
    if (model_.pinned[p] || inc_.on_cut[p] || boundaryVertex(p)) continue;
    const Vec3 r_new = (1.0 - frac[e]) * rest(p) + frac[e] * rest(other);
    const Quality q = quality(p, r_new);
    if (!q.inverted) opts[n++] = {e, r_new, q};
  }
  if (n == 2 && (opts[1].q.ok > opts[0].q.ok || (opts[1].q.ok == opts[0].q.ok && opts[1].q.rank > opts[0].q.rank))) {
    std::swap(opts[0], opts[1]);
  }
  for (int k = 0; k < n; ++k) {
    const int p = ends[opts[k].e], other = ends[1 - opts[k].e];
    if (snapWithFlips(p, opts[k].r_new)) {
      commitMove(p, other, frac[opts[k].e]);
      markFresh(p);
      return p;
    }
  }
  for (int e = 0; e < 2; ++e) {
    if (inc_.on_cut[ends[e]]) return ends[e];
  }
  return -1;
}

// A fresh path end joins a crack tip it shares an edge with, or a free vertex
// with: that is where the previous step's cut stopped.
void Editor::linkToTips(std::vector<Path>& paths) {
  std::vector<int> used;
  auto available = [&](int t) { return std::find(used.begin(), used.end(), t) == used.end(); };
  for (Path& path : paths) {
    if (path.closed) continue;
    const int ends = path.vertices.size() == 1 ? 1 : 2;
    for (int end = 0; end < ends; ++end) {
      std::vector<int>& pv = path.vertices;
      const int p = end == 0 ? pv.front() : pv.back();
      if (inc_.on_cut[p]) continue;  // only vertices new to the cut extend it
      int best_tip = -1, best_via = -1;
      double best_d = kInf;
      for (int t : inc_.tips) {
        if (t == p || !available(t) || std::find(pv.begin(), pv.end(), t) != pv.end()) continue;
        const double d = (rest(t) - rest(p)).norm();
        if (d >= best_d) continue;
        if (edgeTriangleCount(t, p) == 2) {
          best_tip = t, best_via = -1, best_d = d;
          continue;
        }
        for (int tri : inc_.vertex_triangles[p]) {
          for (int w : mesh_.triangles[tri]) {
            if (w == p || w == t || inc_.on_cut[w] || fresh(w)) continue;
            if (edgeTriangleCount(p, w) == 2 && edgeTriangleCount(w, t) == 2) {
              best_tip = t, best_via = w, best_d = d;
            }
          }
        }
      }
      if (best_tip < 0) continue;
      used.push_back(best_tip);
      std::vector<int> link = {best_tip};
      if (best_via >= 0) {
        link.push_back(best_via);
        markFresh(best_via);
      }
      if (end == 0) {
        pv.insert(pv.begin(), link.begin(), link.end());
      } else {
        pv.insert(pv.end(), link.rbegin(), link.rend());
      }
    }
  }
}

// Duplicates every vertex of a cut edge once per wedge of its fan (wedges are
// separated by cut and boundary edges); springs and hinges follow the triangles.
void Editor::split(const std::vector<std::uint64_t>& cut) {
  auto isCut = [&](int a, int b) { return std::binary_search(cut.begin(), cut.end(), edgeKey(a, b)); };
  std::vector<int> verts;
  for (std::uint64_t key : cut) {
    verts.push_back(keyLo(key));
    verts.push_back(keyHi(key));
  }
  std::sort(verts.begin(), verts.end());
  verts.erase(std::unique(verts.begin(), verts.end()), verts.end());

  // Pass 1: wedges (as triangle lists). The partition of a vertex's triangles
  // does not depend on the order the vertices are split in, so all can be
  // found first and the arrays grown once.
  struct Wedges {
    int v;
    std::vector<std::vector<int>> tris;
  };
  std::vector<Wedges> plan;
  int copies = 0;
  for (int v : verts) {
    const std::vector<int>& fan = inc_.vertex_triangles[v];
    const int n = static_cast<int>(fan.size());
    std::vector<int> parent(n);
    std::iota(parent.begin(), parent.end(), 0);
    auto find = [&](int q) {
      while (parent[q] != q) q = parent[q] = parent[parent[q]];
      return q;
    };
    for (int i = 0; i < n; ++i) {
      for (int j = i + 1; j < n; ++j) {
        const Triangle &ti = mesh_.triangles[fan[i]], &tj = mesh_.triangles[fan[j]];
        for (int u : ti) {
          if (u != v && contains(tj, u) && !isCut(v, u)) parent[find(i)] = find(j);
        }
      }
    }
    std::vector<int> root_slot(n, -1);
    Wedges w{v, {}};
    // Sorting the fan first makes wedge 0 the one with the lowest triangle id.
    std::vector<int> order(n);
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int i, int j) { return fan[i] < fan[j]; });
    for (int i : order) {
      const int r = find(i);
      if (root_slot[r] < 0) {
        root_slot[r] = static_cast<int>(w.tris.size());
        w.tris.emplace_back();
      }
      w.tris[root_slot[r]].push_back(fan[i]);
    }
    if (w.tris.size() > 1) {
      copies += static_cast<int>(w.tris.size()) - 1;
      plan.push_back(std::move(w));
    }
  }
  if (plan.empty()) return;

  const int n_old = mesh_.vertexCount();
  const int n_new = n_old + copies;
  mesh_.vertices.conservativeResize(3, n_new);
  model_.rest_positions.conservativeResize(3, n_new);
  state_.x.conservativeResize(3, n_new);
  state_.v.conservativeResize(3, n_new);
  const bool has_fext = state_.f_ext.cols() == n_old;
  if (has_fext) state_.f_ext.conservativeResize(3, n_new);
  model_.mass.resize(n_new);
  model_.drag.resize(n_new);
  model_.pinned.resize(n_new);
  inc_.on_cut.resize(n_new, 1);
  inc_.apex.resize(n_new, 0);
  inc_.vertex_triangles.resize(n_new);
  inc_.vertex_stamp.resize(n_new, 0);

  struct LipSide {
    int t, corner;  // the lip is edge (corner, corner + 1) of triangle t
  };
  std::vector<LipSide> lips;
  std::vector<int> changed;
  int next_id = n_old;
  for (const Wedges& w : plan) {
    const int v = w.v;
    const int nw = static_cast<int>(w.tris.size());
    std::vector<int> id(nw);
    id[0] = v;
    for (int q = 1; q < nw; ++q) id[q] = next_id++;
    auto wedgeOf = [&](int t) {
      for (int q = 0; q < nw; ++q) {
        if (std::find(w.tris[q].begin(), w.tris[q].end(), t) != w.tris[q].end()) return q;
      }
      return -1;
    };

    // Mass and loads by wedge area, the last copy taking the remainder so the
    // total is conserved to round-off.
    std::vector<double> wedge_area(nw, 0.0);
    double total = 0.0;
    for (int q = 0; q < nw; ++q) {
      for (int t : w.tris[q]) wedge_area[q] += area(t);
      total += wedge_area[q];
    }
    const double m = model_.mass[v];
    const Vec3 f = has_fext ? Vec3(state_.f_ext.col(v)) : Vec3::Zero();
    double m_left = m;
    Vec3 f_left = f;
    for (int q = nw - 1; q >= 0; --q) {
      const double share = q == 0 ? 1.0 : wedge_area[q] / total;
      const double mq = q == 0 ? m_left : m * share;
      const Vec3 fq = q == 0 ? f_left : Vec3(f * share);
      m_left -= mq;
      f_left -= fq;
      const int c = id[q];
      model_.mass[c] = mq;
      if (has_fext) state_.f_ext.col(c) = fq;
      if (q == 0) continue;
      model_.drag[c] = model_.drag[v];
      model_.pinned[c] = model_.pinned[v];
      mesh_.vertices.col(c) = mesh_.vertices.col(v);
      model_.rest_positions.col(c) = model_.rest_positions.col(v);
      state_.x.col(c) = state_.x.col(v);
      state_.v.col(c) = state_.v.col(v);
      inc_.apex[c] = inc_.apex[v];
      inc_.on_cut[c] = 1;
      inc_.vertex_stamp[c] = inc_.stamp;
      result_.duplicates.emplace_back(c, v);
    }

    // Edges through v: relabel, or split in two where the wedges part.
    std::vector<int> nbrs;
    for (int t : inc_.vertex_triangles[v]) {
      for (int u : mesh_.triangles[t]) {
        if (u != v) nbrs.push_back(u);
      }
    }
    std::sort(nbrs.begin(), nbrs.end());
    nbrs.erase(std::unique(nbrs.begin(), nbrs.end()), nbrs.end());
    SpringSet& sp = model_.springs;
    BendingSet& bs = model_.bending;
    auto removeHinge = [&](std::uint64_t key) {
      const int h = inc_.bending_of_edge.find(key), last = bs.size() - 1;
      if (h < 0) return;
      inc_.bending_of_edge.erase(key);
      if (h != last) {
        bs.nodes[h] = bs.nodes[last];
        bs.stiffness[h] = bs.stiffness[last];
        bs.rest_angle[h] = bs.rest_angle[last];
        bs.damping[h] = bs.damping[last];
        inc_.bending_of_edge.set(edgeKey(bs.nodes[h][0], bs.nodes[h][1]), h);
        inc_.bending_stamp[h] = inc_.bending_stamp[last];
      }
      bs.nodes.pop_back();
      inc_.bending_stamp.pop_back();
      bs.stiffness.pop_back();
      bs.rest_angle.pop_back();
      bs.damping.pop_back();
      ++result_.bending_removed;
    };
    auto relabel = [](int& slot, int from, int to) {
      if (slot == from) slot = to;
    };
    for (int u : nbrs) {
      std::array<int, 2> tris{};
      const int nt = edgeTriangles(v, u, tris);
      const std::uint64_t key = edgeKey(v, u);
      const int s = inc_.spring_of_edge.at(key);
      const int w0 = wedgeOf(tris[0]), w1 = nt == 2 ? wedgeOf(tris[1]) : w0;
      if (w0 == w1) {
        if (id[w0] != v) {
          relabel(sp.i[s], v, id[w0]);
          relabel(sp.j[s], v, id[w0]);
          inc_.spring_of_edge.erase(key);
          inc_.spring_of_edge.set(edgeKey(id[w0], u), s);
          if (const int h = inc_.bending_of_edge.find(key); h >= 0) {
            relabel(bs.nodes[h][0], v, id[w0]);
            relabel(bs.nodes[h][1], v, id[w0]);
            inc_.bending_of_edge.erase(key);
            inc_.bending_of_edge.set(edgeKey(id[w0], u), h);
          }
        }
        continue;
      }
      // A cut edge opens: each side keeps its own triangle's Van Gelder share.
      removeHinge(key);
      const double a0 = area(tris[0]), a1 = area(tris[1]);
      const double k_total = sp.stiffness[s];
      const double k0 = k_total * a0 / (a0 + a1), k1 = k_total - k0;
      relabel(sp.i[s], v, id[w0]);
      relabel(sp.j[s], v, id[w0]);
      sp.stiffness[s] = k0;
      sp.damping[s] = k_.stiffness_damping * k0;
      inc_.spring_of_edge.erase(key);
      inc_.spring_of_edge.set(edgeKey(id[w0], u), s);
      const int s1 = sp.size();
      sp.add(std::min(id[w1], u), std::max(id[w1], u), k1, sp.rest_length[s], k_.stiffness_damping * k1);
      inc_.spring_stamp.push_back(0);
      inc_.spring_of_edge.set(edgeKey(id[w1], u), s1);
      ++result_.split_edges;
      for (int q = 0; q < 2; ++q) {
        const Triangle& tri = mesh_.triangles[tris[q]];
        const int cv = cornerOf(tri, v), cu = cornerOf(tri, u);
        lips.push_back({tris[q], (cu == (cv + 1) % 3) ? cv : cu});
      }
    }
    // Hinges with v as an opposite vertex: over the far edge of each fan triangle.
    for (int t : inc_.vertex_triangles[v]) {
      const int q = wedgeOf(t);
      if (id[q] == v) continue;
      const Triangle& tri = mesh_.triangles[t];
      const int cv = cornerOf(tri, v);
      const int x = tri[(cv + 1) % 3], y = tri[(cv + 2) % 3];
      const int h = inc_.bending_of_edge.find(edgeKey(x, y));
      if (h < 0) continue;
      auto& nd = bs.nodes[h];
      if (nd[0] == x && nd[1] == y) {
        relabel(nd[2], v, id[q]);
      } else {
        relabel(nd[3], v, id[q]);
      }
    }
    // Triangles last: the lookups above use v's current fan.
    for (int q = 1; q < nw; ++q) {
      for (int t : w.tris[q]) {
        mesh_.triangles[t][cornerOf(mesh_.triangles[t], v)] = id[q];
        changed.push_back(t);
      }
      inc_.vertex_triangles[id[q]] = w.tris[q];
    }
    inc_.vertex_triangles[v] = w.tris[0];
  }

  for (const LipSide& l : lips) {
    const Triangle& tri = mesh_.triangles[l.t];
    const int a = tri[l.corner], b = tri[(l.corner + 1) % 3];
    result_.lip_edges.push_back({std::min(a, b), std::max(a, b)});
  }
  std::sort(result_.lip_edges.begin(), result_.lip_edges.end());
  result_.lip_edges.erase(std::unique(result_.lip_edges.begin(), result_.lip_edges.end()), result_.lip_edges.end());
  result_.remap.changed_triangles.insert(result_.remap.changed_triangles.end(), changed.begin(), changed.end());
}

IncisionResult Editor::run(std::span<const CutSheet> sheets) {
  const int n_old = mesh_.vertexCount();

  // Stamps: stamp = "this call" for vertices, springs, hinges and sheet
  // triangles; stamp + 1 = touched triangle. Two values per call.
  if (inc_.stamp >= std::numeric_limits<std::uint32_t>::max() - 3) {
    inc_.stamp = 0;
    std::fill(inc_.vertex_stamp.begin(), inc_.vertex_stamp.end(), 0);
    std::fill(inc_.triangle_stamp.begin(), inc_.triangle_stamp.end(), 0);
    std::fill(inc_.spring_stamp.begin(), inc_.spring_stamp.end(), 0);
    std::fill(inc_.bending_stamp.begin(), inc_.bending_stamp.end(), 0);
  }
  inc_.stamp += 2;

  if (def_.report_total_energy) result_.elastic_energy_before_snap = elasticEnergy(model_, state_.x);

  findCrossings(sheets);
  std::vector<bool> closed;
  const std::vector<std::vector<int>> chain_list = chains(closed);

  // Snap along each chain; a crossing nobody can take breaks the path.
  std::vector<Path> paths;
  for (std::size_t ci = 0; ci < chain_list.size(); ++ci) {
    std::vector<Path> pieces(1);
    bool broken = false;
    for (int id : chain_list[ci]) {
      const int v = resolveCrossing(crossings_[id]);
      if (v < 0) {
        ++result_.skipped_crossings;
        broken = true;
        pieces.emplace_back();
        continue;
      }
      markFresh(v);
      std::vector<int>& pv = pieces.back().vertices;
      if (!pv.empty() && pv.back() == v) continue;
      if (!pv.empty() && edgeTriangleCount(pv.back(), v) == 0) {
        broken = true;
        pieces.emplace_back();
      }
      std::vector<int>& cur = pieces.back().vertices;
      // A vertex met again closes a loop off the path: drop the loop.
      auto again = std::find(cur.begin(), cur.end(), v);
      if (!cur.empty() && again == cur.begin() && closed[ci] && !broken && pieces.size() == 1) continue;  // the loop closes
      if (again != cur.end()) {
        cur.erase(again + 1, cur.end());
      } else {
        cur.push_back(v);
      }
    }
    if (closed[ci] && !broken && pieces.size() == 1) {
      std::vector<int>& pv = pieces[0].vertices;
      if (pv.size() > 1 && pv.front() == pv.back()) pv.pop_back();
      pieces[0].closed = pv.size() >= 3 && edgeTriangleCount(pv.front(), pv.back()) > 0;
    }
    for (Path& p : pieces) {
      if (!p.vertices.empty()) paths.push_back(std::move(p));
    }
  }
  // fresh() marks vertices on this call's path, which it did not mean before
  // snapping for absorbed old cut vertices: those are told apart by on_cut.
  linkToTips(paths);

  // Springs and hinges the snaps and flips touched, re-made from the new rest mesh.
  for (int s : touched_springs_) remakeSpring(s);
  for (int h : touched_hinges_) remakeHinge(h);
  double energy_after = 0.0;
  for (int s : touched_springs_) energy_after += springEnergy(s);
  for (int h : touched_hinges_) energy_after += hingeEnergy(h);
  result_.snap_energy_delta = energy_after - energy_before_;
  if (def_.report_total_energy) {
    result_.elastic_energy_after_snap =
        result_.snapped.empty() && committed_flips_.empty() ? result_.elastic_energy_before_snap
                                                            : elasticEnergy(model_, state_.x);
  }

  // Cut edges: consecutive path vertices across an interior edge, at least one
  // of them new to the cut or a crack tip (a path along an old cut cuts nothing).
  std::vector<std::uint64_t> cut;
  auto newToCut = [&](int v) { return !inc_.on_cut[v] || isTip(v); };
  for (const Path& p : paths) {
    const int n = static_cast<int>(p.vertices.size());
    for (int k = 0; k + 1 < n + (p.closed ? 1 : 0); ++k) {
      const int a = p.vertices[k], b = p.vertices[(k + 1) % n];
      if (edgeTriangleCount(a, b) != 2) continue;
      if (newToCut(a) || newToCut(b)) cut.push_back(edgeKey(a, b));
    }
  }
  std::sort(cut.begin(), cut.end());
  cut.erase(std::unique(cut.begin(), cut.end()), cut.end());
  for (std::uint64_t key : cut) result_.cut_edges.push_back({keyLo(key), keyHi(key)});
  std::vector<std::uint64_t> all_cut = cut;
  all_cut.insert(all_cut.end(), inc_.pending_cut_edges.begin(), inc_.pending_cut_edges.end());
  std::sort(all_cut.begin(), all_cut.end());
  all_cut.erase(std::unique(all_cut.begin(), all_cut.end()), all_cut.end());

  // A cut can only separate the surface where it closes a loop: a closed path,
  // or a path touching the old cut or boundary at two vertices. A slit grown
  // from one tip cannot, so components are left alone then (O(vertices) saved).
  bool may_separate = false;
  for (const Path& p : paths) {
    int attached = 0;
    for (int v : p.vertices) attached += inc_.on_cut[v] || boundaryVertex(v);
    may_separate = may_separate || p.closed || attached >= 2;
  }

  // Path ends that were interior before the split can become crack tips.
  std::vector<int> candidate_tips;
  for (const Path& p : paths) {
    if (p.closed) continue;
    for (int v : {p.vertices.front(), p.vertices.back()}) {
      if (!inc_.on_cut[v] && !boundaryVertex(v)) candidate_tips.push_back(v);
    }
  }

  split(all_cut);

  // Pending: cut edges still interior (neither end was duplicated).
  inc_.pending_cut_edges.clear();
  for (std::uint64_t key : all_cut) {
    if (edgeTriangleCount(keyLo(key), keyHi(key)) == 2) inc_.pending_cut_edges.push_back(key);
  }
  for (const Path& p : paths) {
    for (int v : p.vertices) inc_.on_cut[v] = 1;
  }
  std::vector<int> tips = inc_.tips;
  tips.insert(tips.end(), candidate_tips.begin(), candidate_tips.end());
  std::vector<int> duplicated;
  for (const auto& [copy, original] : result_.duplicates) duplicated.push_back(original);
  std::sort(duplicated.begin(), duplicated.end());
  std::sort(tips.begin(), tips.end());
  tips.erase(std::unique(tips.begin(), tips.end()), tips.end());
  inc_.tips.clear();
  for (int t : tips) {
    if (!std::binary_search(duplicated.begin(), duplicated.end(), t)) inc_.tips.push_back(t);
  }

  // Remap and report.
  for (const EdgeFlip& f : committed_flips_) {
    result_.remap.changed_triangles.push_back(f.triangles[0]);
    result_.remap.changed_triangles.push_back(f.triangles[1]);
  }
  auto& ct = result_.remap.changed_triangles;
  std::sort(ct.begin(), ct.end());
  ct.erase(std::unique(ct.begin(), ct.end()), ct.end());
  result_.flips = committed_flips_;

  result_.changed = !result_.snapped.empty() || !result_.flips.empty() || !result_.duplicates.empty();
  if (result_.changed) ++inc_.topology_version;
  if (may_separate && !result_.duplicates.empty()) {
    inc_.component_count = connectedComponents(mesh_.vertexCount(), mesh_.triangles, inc_.component);
  } else {
    // Copies belong to their original's component.
    inc_.component.resize(mesh_.vertexCount());
    for (const auto& [copy, original] : result_.duplicates) inc_.component[copy] = inc_.component[original];
  }
  result_.topology_version = inc_.topology_version;
  result_.component_count = inc_.component_count;
  if (!result_.changed) return std::move(result_);
  // The tables only an edit needs: old ids are kept (copies are appended,
  // triangles keep their ids), so both maps are the identity over the old
  // range. The cutter asks every friction step, and most steps cut nothing:
  // these O(vertices) copies are made only for an edit.
  result_.remap.vertex_new_of_old.resize(n_old);
  std::iota(result_.remap.vertex_new_of_old.begin(), result_.remap.vertex_new_of_old.end(), 0);
  result_.remap.triangle_new_of_old.resize(mesh_.triangles.size());
  std::iota(result_.remap.triangle_new_of_old.begin(), result_.remap.triangle_new_of_old.end(), 0);
  result_.component = inc_.component;

  result_.min_angle_deg = kInf;
  result_.min_area_fraction = kInf;
  std::vector<int> report = touched_triangles_;
  report.insert(report.end(), ct.begin(), ct.end());
  std::sort(report.begin(), report.end());
  report.erase(std::unique(report.begin(), report.end()), report.end());
  const double mean = meanArea();
  for (int t : report) {
    const Triangle& tri = mesh_.triangles[t];
    if (exempt(tri)) continue;
    result_.min_angle_deg = std::min(result_.min_angle_deg, minAngleDeg(rest(tri[0]), rest(tri[1]), rest(tri[2])));
    result_.min_area_fraction = std::min(result_.min_area_fraction, area(t) / mean);
  }
  return std::move(result_);
}

void checkSizes(const TriangleMesh& mesh, const MassSpringModel& model, const MassSpringState& state,
                const IncisionState& inc) {
  const int n = mesh.vertexCount();
  auto count = [](auto size) { return std::to_string(size); };
  if (model.nodeCount() != n || model.rest_positions.cols() != n || static_cast<int>(model.drag.size()) != n ||
      static_cast<int>(model.pinned.size()) != n) {
    throw InputError("MassSpringModel", "has " + count(model.nodeCount()) + " nodes, the mesh " + count(n) + " vertices");
  }
  if (state.x.cols() != n || state.v.cols() != n) {
    throw InputError("MassSpringState::x", "has " + count(state.x.cols()) + " columns (v " + count(state.v.cols()) +
                                               "), the mesh " + count(n) + " vertices");
  }
  if (state.f_ext.cols() != n && state.f_ext.cols() != 0) {
    throw InputError("MassSpringState::f_ext", "has " + count(state.f_ext.cols()) + " columns, the mesh " + count(n));
  }
  if (static_cast<int>(inc.on_cut.size()) != n || static_cast<int>(inc.vertex_triangles.size()) != n ||
      static_cast<int>(inc.triangle_stamp.size()) != mesh.triangleCount() ||
      static_cast<int>(inc.spring_stamp.size()) != model.springs.size() ||
      static_cast<int>(inc.bending_stamp.size()) != model.bending.size()) {
    throw InputError("IncisionState", "was made for another mesh or model (or missed an edit): " + count(inc.on_cut.size()) +
                                          " vertices, the mesh has " + count(n));
  }
}

}  // namespace

void EdgeIndex::reserve(std::size_t n) {
  std::size_t capacity = 16;
  while (capacity < 2 * n) capacity *= 2;
  if (capacity > table_.size()) rehash(capacity);
}

// Fibonacci hashing: the top bits of key times 2^64 / phi.
std::size_t EdgeIndex::home(std::uint64_t key) const {
  return static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ull) >> shift_);
}

int EdgeIndex::find(std::uint64_t key) const {
  if (table_.empty()) return -1;
  const std::size_t mask = table_.size() - 1;
  for (std::size_t i = home(key);; i = (i + 1) & mask) {
    const Entry& e = table_[i];
    if (e.key == key) return e.slot;
    if (e.key == kEmpty) return -1;
  }
}

int EdgeIndex::at(std::uint64_t key) const {
  const int slot = find(key);
  if (slot < 0) throw std::out_of_range("EdgeIndex::at: no entry for edge (" + std::to_string(keyLo(key)) + ", " +
                                        std::to_string(keyHi(key)) + ")");
  return slot;
}

void EdgeIndex::set(std::uint64_t key, int slot) {
  if (2 * (size_ + 1) > table_.size()) rehash(std::max<std::size_t>(16, 2 * table_.size()));
  const std::size_t mask = table_.size() - 1;
  for (std::size_t i = home(key);; i = (i + 1) & mask) {
    Entry& e = table_[i];
    if (e.key == key) {
      e.slot = slot;
      return;
    }
    if (e.key == kEmpty) {
      e = {key, slot};
      ++size_;
      return;
    }
  }
}

bool EdgeIndex::erase(std::uint64_t key) {
  if (table_.empty()) return false;
  const std::size_t mask = table_.size() - 1;
  std::size_t i = home(key);
  while (table_[i].key != key) {
    if (table_[i].key == kEmpty) return false;
    i = (i + 1) & mask;
  }
  // Backward shift: move up every later entry of the run that may sit in the
  // hole (its home is not in (hole, its place]), so lookups never meet a gap.
  std::size_t hole = i;
  for (std::size_t j = (i + 1) & mask; table_[j].key != kEmpty; j = (j + 1) & mask) {
    const std::size_t h = home(table_[j].key);
    const bool stays = hole <= j ? (hole < h && h <= j) : (hole < h || h <= j);
    if (stays) continue;
    table_[hole] = table_[j];
    hole = j;
  }
  table_[hole].key = kEmpty;
  --size_;
  return true;
}

void EdgeIndex::rehash(std::size_t capacity) {
  std::vector<Entry> old = std::move(table_);
  table_.assign(capacity, Entry{kEmpty, -1});
  shift_ = 64 - std::countr_zero(capacity);
  size_ = 0;
  for (const Entry& e : old)
    if (e.key != kEmpty) set(e.key, e.slot);
}

CutSheet cutSheetOf(const collision::BladeView& blade) { return {blade.start, blade.end}; }

SpringConstants springConstants(const MaterialDef& material, const MaterialMapping& mapping) {
  return {material.youngs_modulus * material.thickness, mapping.bending_rigidity, mapping.stiffness_damping};
}

void validate(const SpringConstants& k) {
  auto check = [](double v, const char* where) {
    if (!std::isfinite(v) || v < 0) throw InputError(where, "must be finite and >= 0, is " + std::to_string(v));
  };
  check(k.membrane_stiffness, "SpringConstants::membrane_stiffness");
  check(k.bending_rigidity, "SpringConstants::bending_rigidity");
  check(k.stiffness_damping, "SpringConstants::stiffness_damping");
}

void validate(const IncisionDef& def) {
  if (!std::isfinite(def.min_angle_deg) || def.min_angle_deg < 0 || def.min_angle_deg >= 60) {
    throw InputError("IncisionDef::min_angle_deg", "must be in [0, 60), is " + std::to_string(def.min_angle_deg));
  }
  if (!std::isfinite(def.min_area_fraction) || def.min_area_fraction < 0 || def.min_area_fraction >= 1) {
    throw InputError("IncisionDef::min_area_fraction", "must be in [0, 1), is " + std::to_string(def.min_area_fraction));
  }
  if (def.apex_valence < 3) {
    throw InputError("IncisionDef::apex_valence", "must be >= 3, is " + std::to_string(def.apex_valence));
  }
  if (def.max_flips_per_snap < 0) {
    throw InputError("IncisionDef::max_flips_per_snap", "must be >= 0, is " + std::to_string(def.max_flips_per_snap));
  }
}

IncisionState makeIncisionState(const TriangleMesh& mesh, const MassSpringModel& model, const IncisionDef& def) {
  validate(def);
  const int n = mesh.vertexCount();
  if (model.nodeCount() != n || model.rest_positions.cols() != n) {
    throw InputError("MassSpringModel", "has " + std::to_string(model.nodeCount()) + " nodes, the mesh " +
                                            std::to_string(n) + " vertices");
  }
  IncisionState inc;
  // Room for the duplicates of a long cut, so growing does not move every fan.
  inc.vertex_triangles.reserve(n + n / 4);
  inc.vertex_triangles.resize(n);
  for (int t = 0; t < mesh.triangleCount(); ++t) {
    const Triangle& tri = mesh.triangles[t];
    for (int v : tri) {
      if (v < 0 || v >= n) throw InputError("triangle " + std::to_string(t), "vertex index out of range");
      inc.vertex_triangles[v].push_back(t);
    }
    inc.rest_area += 0.5 * crossOf(mesh.vertices.col(tri[0]), mesh.vertices.col(tri[1]), mesh.vertices.col(tri[2])).norm();
  }
  inc.apex.assign(n, 0);
  for (int v = 0; v < n; ++v) inc.apex[v] = static_cast<int>(inc.vertex_triangles[v].size()) >= def.apex_valence;
  inc.on_cut.assign(n, 0);
  // Room for the springs a long cut adds, so no edit pays for a rehash of the whole map.
  inc.spring_of_edge.reserve(model.springs.size() + model.springs.size() / 4);
  inc.bending_of_edge.reserve(model.bending.size());
  for (int s = 0; s < model.springs.size(); ++s) {
    inc.spring_of_edge.set(edgeKey(model.springs.i[s], model.springs.j[s]), s);
  }
  for (int h = 0; h < model.bending.size(); ++h) {
    inc.bending_of_edge.set(edgeKey(model.bending.nodes[h][0], model.bending.nodes[h][1]), h);
  }
  for (const MeshEdge& e : buildEdges(mesh)) {
    if (!inc.spring_of_edge.contains(edgeKey(e.v0, e.v1))) {
      throw InputError("MassSpringModel::springs", "no spring on mesh edge (" + std::to_string(e.v0) + ", " +
                                                       std::to_string(e.v1) + ")");
    }
    if (e.tri1 >= 0 && !inc.bending_of_edge.contains(edgeKey(e.v0, e.v1))) {
      throw InputError("MassSpringModel::bending", "no hinge on interior edge (" + std::to_string(e.v0) + ", " +
                                                       std::to_string(e.v1) + ")");
    }
  }
  inc.vertex_stamp.assign(n, 0);
  inc.triangle_stamp.assign(mesh.triangles.size(), 0);
  inc.spring_stamp.assign(model.springs.size(), 0);
  inc.bending_stamp.assign(model.bending.size(), 0);
  inc.component_count = connectedComponents(n, mesh.triangles, inc.component);
  return inc;
}

IncisionResult applyIncision(const CutSheet& sheet, const SpringConstants& constants, const IncisionDef& def,
                             TriangleMesh& mesh, MassSpringModel& model, MassSpringState& state,
                             IncisionState& incision) {
  return applyIncision(std::span<const CutSheet>(&sheet, 1), constants, def, mesh, model, state, incision);
}

IncisionResult applyIncision(std::span<const CutSheet> sheets, const SpringConstants& constants,
                             const IncisionDef& def, TriangleMesh& mesh, MassSpringModel& model,
                             MassSpringState& state, IncisionState& incision) {
  for (std::size_t i = 0; i < sheets.size(); ++i) {
    // One sheet keeps the plain field name; several name their index.
    const std::string at = sheets.size() == 1 ? "CutSheet::" : "CutSheet[" + std::to_string(i) + "]::";
    const CutSheet& sheet = sheets[i];
    if (sheet.start.p_WA.allFinite() && sheet.start.p_WB.allFinite() && sheet.end.p_WA.allFinite() &&
        sheet.end.p_WB.allFinite()) {
      continue;
    }
    requireFinite(sheet.start.p_WA, (at + "start.p_WA").c_str());
    requireFinite(sheet.start.p_WB, (at + "start.p_WB").c_str());
    requireFinite(sheet.end.p_WA, (at + "end.p_WA").c_str());
    requireFinite(sheet.end.p_WB, (at + "end.p_WB").c_str());
  }
  validate(constants);
  validate(def);
  checkSizes(mesh, model, state, incision);
  for (const auto& [field, m] : {std::pair{"MassSpringState::x", &state.x}, std::pair{"MassSpringState::v", &state.v}}) {
    if (!anyNonFinite(*m)) continue;  // the loop below only names the column
    for (Eigen::Index i = 0; i < m->cols(); ++i) {
      if (!m->col(i).allFinite()) throw InputError(field, "column " + std::to_string(i) + " is not finite");
    }
  }
  Editor editor(constants, def, mesh, model, state, incision);
  return editor.run(sheets);
}

int connectedComponents(int vertex_count, const std::vector<Triangle>& triangles, std::vector<int>& label) {
  std::vector<int> parent(vertex_count);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int q) {
    while (parent[q] != q) q = parent[q] = parent[parent[q]];
    return q;
  };
  for (const Triangle& t : triangles) {
    for (int c = 1; c < 3; ++c) {
      const int r0 = find(t[0]), r = find(t[c]);
      if (r != r0) parent[std::max(r, r0)] = std::min(r, r0);
    }
  }
  label.assign(vertex_count, -1);
  int count = 0;
  std::vector<int> id_of_root(vertex_count, -1);
  for (int v = 0; v < vertex_count; ++v) {
    const int r = find(v);
    if (id_of_root[r] < 0) id_of_root[r] = count++;
    label[v] = id_of_root[r];
  }
  return count;
}

}  // namespace sutura::tissue
