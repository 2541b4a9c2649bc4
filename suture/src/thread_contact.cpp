#include <sutura/suture/thread_contact.hpp>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

namespace sutura::suture {

void validate(const ThreadContactResponseDef& def) {
  auto bad = [](const char* field, const std::string& msg) { throw InputError(field, msg); };
  if (def.max_passes < 1) bad("ThreadContactResponseDef::max_passes", "must be >= 1, got " + std::to_string(def.max_passes));
  if (def.projection_iterations < 0)
    bad("ThreadContactResponseDef::projection_iterations",
        "must be >= 0, got " + std::to_string(def.projection_iterations));
  if (def.run_links < 0) bad("ThreadContactResponseDef::run_links", "must be >= 0, got " + std::to_string(def.run_links));
  auto fraction = [&](double v, const char* field) {
    if (!std::isfinite(v) || v < 0.0) {
      std::ostringstream s;
      s << "must be finite and >= 0, got " << v;
      bad(field, s.str());
    }
  };
  fraction(def.skin, "ThreadContactResponseDef::skin");
  fraction(def.tolerance, "ThreadContactResponseDef::tolerance");
}

namespace {

Vec3 unitOr(const Vec3& v, const Vec3& fallback) {
  const double n = v.norm();
  return n > 1e-300 ? Vec3(v / n) : fallback;
}

// A node held on the positive side of a plane: u . (x - p) >= target.
struct HalfSpace {
  int node;
  Vec3 u, p;
  double target;
};

struct Scratch {
  std::vector<int> node_run;  // per node: index of its run, -1 = a constraint or taut-span node
  std::vector<char> run_touched;
  std::vector<HalfSpace> half_spaces;
  Points3 placed;  // the nodes as placement left them (to count what moved)
};

double segmentLength(const FreeRun& run, int k, double l) {
  // Segment k joins point k - 1 and point k of the run's chain (point -1 = p_start,
  // point count = p_end); k = 0 .. count.
  if (k == 0) return run.first_length;
  if (k == run.count) return run.last_length;
  return l;
}

// Gauss-Seidel on the run's link lengths, the constraint points fixed.
void projectLengths(const FreeRun& run, double l, Points3& x) {
  const int segs = run.bounded ? run.count + 1 : run.count;
  for (int k = 0; k < segs; ++k) {
    const bool a_fixed = k == 0, b_fixed = k == run.count;
    const Vec3 a = a_fixed ? run.p_start_W : Vec3(x.col(run.first + k - 1));
    const Vec3 b = b_fixed ? run.p_end_W : Vec3(x.col(run.first + k));
    const Vec3 d = b - a;
    const double len = d.norm();
    if (!(len > 1e-300)) continue;
    const Vec3 corr = ((len - segmentLength(run, k, l)) / len) * d;
    if (a_fixed && b_fixed) continue;
    if (a_fixed) x.col(run.first + k) -= corr;
    else if (b_fixed) x.col(run.first + k - 1) += corr;
    else {
      x.col(run.first + k - 1) += 0.5 * corr;
      x.col(run.first + k) -= 0.5 * corr;
    }
  }
}

// The exact pass of a free tail: follow-the-leader from its start point, every
// segment its length to round-off, each node's half-spaces kept as it is placed: its
// direction d from the node before is turned toward u just enough that
// u . (prev + len d - p) >= target, i.e. u . d >= c, which keeps the length (d stays a
// unit vector). Only c > 1 (the node before lies too far behind) leaves it violated.
void exactTail(const FreeRun& run, double l, std::span<const HalfSpace> hs, Points3& x) {
  Vec3 prev = run.p_start_W;
  Vec3 fallback = Vec3::UnitX();
  for (int k = 0; k < run.count; ++k) {
    const int node = run.first + k;
    const double len = segmentLength(run, k, l);
    Vec3 d = unitOr(x.col(node) - prev, fallback);
    for (const HalfSpace& h : hs) {
      if (h.node != node || !(len > 0.0)) continue;
      const double c = (h.target - h.u.dot(prev - h.p)) / len;
      const double ud = h.u.dot(d);
      if (ud >= c || c > 1.0) continue;
      const Vec3 t = d - ud * h.u;
      const double tn = t.norm();
      const Vec3 t_hat = tn > 1e-300 ? Vec3(t / tn) : h.u.unitOrthogonal();
      d = (std::max(c, -1.0) * h.u + std::sqrt(std::max(0.0, 1.0 - c * c)) * t_hat).normalized();
    }
    fallback = d;
    x.col(node) = prev + len * d;
    prev = x.col(node);
  }
}

// A span between two constraint points turned rigidly about its chord by the smallest
// angle that puts every one of its half-spaces' nodes on the positive side: the ends
// are on the axis, so every segment keeps its length to round-off and the span still
// closes. Node i at angle theta: A + a_i e + cos(theta) w_i + sin(theta) e x w_i, so
// each half-space is c + alpha cos(theta) + beta sin(theta) >= 0. Returns false when no
// angle in [-pi, pi] satisfies them all (nothing is changed).
bool swingAboutChord(const FreeRun& run, std::span<const HalfSpace> hs, Points3& x) {
  const Vec3 A = run.p_start_W;
  const Vec3 chord = run.p_end_W - A;
  if (!(chord.norm() > 1e-300)) return false;
  const Vec3 e = chord.normalized();
  thread_local std::vector<Eigen::Vector3d> terms;  // (c, alpha, beta) per half-space
  terms.clear();
  for (const HalfSpace& h : hs) {
    const Vec3 r = x.col(h.node) - A;
    const Vec3 w = r - r.dot(e) * e;
    terms.emplace_back(h.u.dot(A + r.dot(e) * e - h.p) - h.target, h.u.dot(w), h.u.dot(e.cross(w)));
  }
  auto feasible = [&](double th) {
    const double c = std::cos(th), sn = std::sin(th);
    for (const Eigen::Vector3d& t : terms)
      if (t[0] + t[1] * c + t[2] * sn < 0.0) return false;
    return true;
  };
  constexpr double kPi = 3.14159265358979323846;
  constexpr int kSteps = 64;  // a grid of pi/64, then bisection to the boundary
  double theta = 0.0;
  bool found = false;
  for (int k = 1; k <= kSteps && !found; ++k) {
    for (double sign : {1.0, -1.0}) {
      const double th = sign * k * kPi / kSteps;
      if (!feasible(th)) continue;
      double lo = sign * (k - 1) * kPi / kSteps, hi = th;  // lo infeasible (or 0), hi feasible
      for (int it = 0; it < 40; ++it) {
        const double mid = 0.5 * (lo + hi);
        (feasible(mid) ? hi : lo) = mid;
      }
      theta = hi;
      found = true;
      break;
    }
  }
  if (!found) return false;
  const Eigen::AngleAxisd R(theta, e);
  for (int k = 0; k < run.count; ++k) x.col(run.first + k) = A + R * (x.col(run.first + k) - A);
  return true;
}

}  // namespace

ThreadContactReport respondToContacts(const ThreadContactResponseDef& def, double radius, double link_length,
                                      std::span<const FreeRun> runs, const Points3& x_prev_W, Points3& x_W,
                                      std::vector<collision::ThreadContact>& contacts,
                                      const ThreadContactDetector& detect) {
  validate(def);
  ThreadContactReport report;
  const int n = static_cast<int>(x_W.cols());
  auto penetrating = [](const collision::ThreadContact& c) { return c.signed_distance < 0.0; };
  for (const collision::ThreadContact& c : contacts) report.contacts += penetrating(c);
  if (report.contacts == 0) return report;  // the no-contact path: nothing touched

  if (x_prev_W.cols() != n)
    throw InputError("respondToContacts::x_prev_W",
                     "has " + std::to_string(x_prev_W.cols()) + " nodes, the thread " + std::to_string(n));
  thread_local Scratch s;
  s.node_run.assign(n, -1);
  for (int r = 0; r < static_cast<int>(runs.size()); ++r) {
    const FreeRun& run = runs[r];
    if (run.first < 0 || run.count < 0 || run.first + run.count > n)
      throw InputError("respondToContacts::runs", "run " + std::to_string(r) + " (nodes " + std::to_string(run.first) +
                                                      " + " + std::to_string(run.count) + ") outside the " +
                                                      std::to_string(n) + " nodes");
    for (int k = 0; k < run.count; ++k) s.node_run[run.first + k] = r;
  }
  auto freeNode = [&](int i) { return i >= 0 && i < n && s.node_run[i] >= 0; };
  auto movable = [&](const collision::ThreadContact& c) { return freeNode(c.link) || freeNode(c.link + 1); };
  for (const collision::ThreadContact& c : contacts) report.free_contacts += penetrating(c) && movable(c);
  s.placed = x_W;

  const double target = radius * (1.0 + def.skin);
  for (int pass = 0; pass < def.max_passes; ++pass) {
    s.half_spaces.clear();
    s.run_touched.assign(runs.size(), 0);
    for (const collision::ThreadContact& c : contacts) {
      if (!penetrating(c) || !movable(c)) continue;
      const int a = c.link, b = c.link + 1;
      Vec3 u = c.normal_W;
      if (c.core_crosses) {
        // Through the surface: back to the side the link was on at the start of the
        // step (the kernel's shortest way out may be through to the other side).
        const double h = c.triangle_normal_W.dot(0.5 * (x_prev_W.col(a) + x_prev_W.col(b)) - c.point_W);
        const double sign = std::abs(h) > 1e-12 ? (h > 0.0 ? 1.0 : -1.0) : (c.side == collision::Side::kFront ? 1.0 : -1.0);
        u = sign * c.triangle_normal_W;
      }
      for (int i : {a, b})
        if (freeNode(i)) s.half_spaces.push_back({i, u, c.point_W, target}), s.run_touched[s.node_run[i]] = 1;
      if (!c.core_crosses) continue;
      // The nodes behind the crossing, along the chain away from the link, while they
      // stay behind the plane (a sag through a face), in the same run.
      const bool a_behind = u.dot(x_W.col(a) - c.point_W) < u.dot(x_W.col(b) - c.point_W);
      const int from = a_behind ? a : b, step = a_behind ? -1 : 1;
      if (!freeNode(from)) continue;
      const int run = s.node_run[from];
      for (int k = 1, i = from + step; k <= def.run_links && freeNode(i) && s.node_run[i] == run; ++k, i += step) {
        if (u.dot(x_W.col(i) - c.point_W) >= target) break;
        s.half_spaces.push_back({i, u, c.point_W, target});
      }
    }
    if (s.half_spaces.empty()) break;
    // Half-spaces by run, in order, so each run sees its own.
    std::stable_sort(s.half_spaces.begin(), s.half_spaces.end(),
                     [&](const HalfSpace& x, const HalfSpace& y) { return s.node_run[x.node] < s.node_run[y.node]; });
    auto ofRun = [&](int r) {
      auto lo = std::partition_point(s.half_spaces.begin(), s.half_spaces.end(),
                                     [&](const HalfSpace& h) { return s.node_run[h.node] < r; });
      auto hi = std::partition_point(lo, s.half_spaces.end(), [&](const HalfSpace& h) { return s.node_run[h.node] <= r; });
      return std::span<const HalfSpace>(&*lo, static_cast<std::size_t>(hi - lo));
    };
    for (std::size_t r = 0; r < runs.size(); ++r) {
      if (!s.run_touched[r]) continue;
      const FreeRun& run = runs[r];
      const std::span<const HalfSpace> hs = ofRun(static_cast<int>(r));
      if (run.bounded) {
        if (!swingAboutChord(run, hs, x_W)) ++report.runs_reverted;
        continue;
      }
      // A free tail: alternating projections, then follow-the-leader that keeps the
      // half-spaces.
      auto applyHalfSpaces = [&] {
        for (const HalfSpace& h : hs) {
          const double gap = h.target - h.u.dot(x_W.col(h.node) - h.p);
          if (gap > 0.0) x_W.col(h.node) += gap * h.u;
        }
      };
      for (int it = 0; it < def.projection_iterations; ++it) {
        applyHalfSpaces();
        projectLengths(run, link_length, x_W);
      }
      exactTail(run, link_length, hs, x_W);
    }
    ++report.passes;
    detect(x_W, contacts);
  }

  for (int i = 0; i < n; ++i) report.nodes_moved += (x_W.col(i) != s.placed.col(i));
  for (const collision::ThreadContact& c : contacts) {
    if (!penetrating(c)) continue;
    if (movable(c)) report.max_penetration = std::max(report.max_penetration, -c.signed_distance);
    else ++report.taut_contacts;
  }
  report.resolved = report.max_penetration <= def.tolerance * radius && report.runs_reverted == 0;
  return report;
}

}  // namespace sutura::suture
