#include <sutura/tissue/centerline.hpp>
#include <sutura/tissue/incision.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace sutura::tissue {

Centerline buildCenterline(const TriangleMesh& mesh, const std::vector<std::uint8_t>& surface_pinned, int node_count) {
  const Vec3 lo = mesh.vertices.rowwise().minCoeff();
  const Vec3 hi = mesh.vertices.rowwise().maxCoeff();
  Eigen::Index axis_index = 0;
  (hi - lo).maxCoeff(&axis_index);
  Centerline line;
  line.axis = Vec3::Unit(axis_index);
  const double s0 = lo[axis_index], s1 = hi[axis_index];
  Vec3 centre = 0.5 * (lo + hi);
  centre[axis_index] = 0.0;
  if (node_count <= 0) {
    // A ring-structured mesh (the vessel) gets one node per ring: count the
    // distinct axial coordinates. Otherwise one node per mean edge length.
    std::vector<double> s_values;
    for (int i = 0; i < mesh.vertexCount(); ++i) s_values.push_back(mesh.vertices.col(i).dot(line.axis));
    std::sort(s_values.begin(), s_values.end());
    std::vector<double> gaps;  // between consecutive distinct axial coordinates
    for (std::size_t k = 1; k < s_values.size(); ++k)
      if (s_values[k] - s_values[k - 1] > 1e-9 * (s1 - s0)) gaps.push_back(s_values[k] - s_values[k - 1]);
    const int distinct = static_cast<int>(gaps.size()) + 1;
    if (distinct <= mesh.vertexCount() / 4) {
      node_count = distinct;
      // Pieces apart along the axis (two vessel ends): one node per ring
      // spacing across the whole span, gap included, so the nodes stay on the
      // rings; nodes in the gap carry no mass and are cut away (cutCenterline).
      // One piece keeps one node per ring, however its rings are spaced.
      std::vector<double> sorted = gaps;
      std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
      const double ring_spacing = sorted.empty() ? 0.0 : sorted[sorted.size() / 2];
      std::vector<int> piece;
      if (ring_spacing > 0 && *std::max_element(gaps.begin(), gaps.end()) > 1.5 * ring_spacing &&
          connectedComponents(mesh.vertexCount(), mesh.triangles, piece) > 1)
        node_count = static_cast<int>(std::lround((s1 - s0) / ring_spacing)) + 1;
    } else {
      double edge_sum = 0.0;
      const std::vector<MeshEdge> edges = buildEdges(mesh);
      for (const MeshEdge& e : edges) edge_sum += (mesh.vertices.col(e.v1) - mesh.vertices.col(e.v0)).norm();
      const double mean_edge = edge_sum / std::max<std::size_t>(edges.size(), 1);
      node_count = std::max(2, static_cast<int>(std::lround((s1 - s0) / std::max(mean_edge, 1e-12))) + 1);
    }
  }
  if (node_count < 2) throw InputError("centerline.node_count", "needs at least 2 nodes, got " + std::to_string(node_count));
  line.real_count = node_count;
  line.spacing = (s1 - s0) / (node_count - 1);
  line.segment_cut.assign(node_count - 1, 0);

  const int n = mesh.vertexCount();
  line.binding.resize(n);
  std::vector<int> bound_mostly(node_count, 0), bound_pinned(node_count, 0);
  for (int i = 0; i < n; ++i) {
    const double s = (mesh.vertices.col(i).dot(line.axis) - s0) / line.spacing;
    int segment = std::clamp(static_cast<int>(std::floor(s)), 0, node_count - 2);
    double w = std::clamp(s - segment, 0.0, 1.0);
    SurfaceBinding& b = line.binding[i];
    b.segment = segment;
    b.weight = w;
    const Vec3 on_axis = centre + (s0 + (segment + w) * line.spacing) * line.axis;
    b.rest_offset = mesh.vertices.col(i) - on_axis;
    const int nearest = w < 0.5 ? segment : segment + 1;
    ++bound_mostly[nearest];
    if (!surface_pinned.empty() && surface_pinned[i]) ++bound_pinned[nearest];
  }

  const bool pin_start = bound_mostly[0] > 0 && bound_pinned[0] == bound_mostly[0];
  const bool pin_end = bound_mostly[node_count - 1] > 0 && bound_pinned[node_count - 1] == bound_mostly[node_count - 1];
  const int total = node_count + (pin_start ? 1 : 0) + (pin_end ? 1 : 0);
  line.rest.resize(3, total);
  line.pinned.assign(total, 0);
  for (int c = 0; c < node_count; ++c) line.rest.col(c) = centre + (s0 + c * line.spacing) * line.axis;
  int next = node_count;
  if (pin_start) {
    line.ghost_start = next;
    line.rest.col(next) = centre + (s0 - line.spacing) * line.axis;
    line.pinned[0] = line.pinned[next++] = 1;
  }
  if (pin_end) {
    line.ghost_end = next;
    line.rest.col(next) = centre + (s1 + line.spacing) * line.axis;
    line.pinned[node_count - 1] = line.pinned[next++] = 1;
  }
  return line;
}

void centerlineFrames(const Centerline& line, const Points3& p, std::vector<Eigen::Quaterniond>& frames) {
  const int n = line.real_count;
  frames.resize(n);
  for (int c = 0; c < n; ++c) {
    // Central differences everywhere; at a clamped end the ghost node stands in
    // for the missing neighbour, so the end frame is as accurate as the others.
    // Beside a cut segment the difference is one-sided, within the node's piece.
    int a = c - 1, b = c + 1;
    if (a < 0) a = line.ghost_start >= 0 ? line.ghost_start : 0;
    if (b >= n) b = line.ghost_end >= 0 ? line.ghost_end : n - 1;
    if (line.segmentCut(c - 1)) a = c;
    if (line.segmentCut(c)) b = c;
    if (a == b) {  // a node cut off on both sides keeps its rest orientation
      frames[c] = Eigen::Quaterniond::Identity();
      continue;
    }
    const Vec3 tangent = p.col(b) - p.col(a);
    const Vec3 rest_tangent = line.rest.col(b) - line.rest.col(a);
    frames[c] = Eigen::Quaterniond::FromTwoVectors(rest_tangent, tangent);
  }
}

Eigen::Quaterniond blendedFrame(const std::vector<Eigen::Quaterniond>& frames, const SurfaceBinding& b) {
  const Eigen::Quaterniond& q0 = frames[b.segment];
  Eigen::Quaterniond q1 = frames[b.segment + 1];
  if (q0.dot(q1) < 0) q1.coeffs() = -q1.coeffs();  // same hemisphere: the short way round
  Eigen::Quaterniond q;
  q.coeffs() = (1.0 - b.weight) * q0.coeffs() + b.weight * q1.coeffs();
  return q.normalized();
}

Vec3 rebuildPoint(const Points3& p, const std::vector<Eigen::Quaterniond>& frames, const SurfaceBinding& b) {
  return (1.0 - b.weight) * p.col(b.segment) + b.weight * p.col(b.segment + 1) + blendedFrame(frames, b) * b.rest_offset;
}

Mat3 ovalisationShape(const Vec3& axis, const Vec3& offset) {
  const Vec3 t = axis.normalized();
  const Vec3 radial = offset - offset.dot(t) * t;
  Mat3 P = Mat3::Zero();
  const double r = radial.norm();
  if (!(r > 0.0)) return P;  // a point on the axis does not move with the section's shape
  const Vec3 e1 = t.unitOrthogonal(), e2 = t.cross(e1);
  const Vec3 er = radial / r, et = t.cross(er);
  const double angle = std::atan2(radial.dot(e2), radial.dot(e1));
  const double c2 = std::cos(2.0 * angle), s2 = std::sin(2.0 * angle);
  // Inextensional: the hoop strain (u_r + du_t/dt) / r vanishes for both shapes.
  P.col(0) = c2 * er - 0.5 * s2 * et;
  P.col(1) = s2 * er + 0.5 * c2 * et;
  return P;
}

SurfaceBinding bindToCenterline(const Centerline& line, const Vec3& p_rest) {
  const Vec3 origin = line.rest.col(0);
  const double s = (p_rest - origin).dot(line.axis) / line.spacing;
  SurfaceBinding b;
  b.segment = std::clamp(static_cast<int>(std::floor(s)), 0, line.real_count - 2);
  b.weight = std::clamp(s - b.segment, 0.0, 1.0);
  b.rest_offset = p_rest - (origin + (b.segment + b.weight) * line.spacing * line.axis);
  return b;
}

SurfaceBinding bindToNode(const Centerline& line, int node, const Vec3& p_rest) {
  SurfaceBinding b;
  b.segment = node < line.real_count - 1 ? node : node - 1;
  b.weight = node < line.real_count - 1 ? 0.0 : 1.0;
  b.rest_offset = p_rest - line.rest.col(node);
  return b;
}

std::vector<int> cutCenterline(Centerline& line, const std::vector<int>& component, int count, const Points3& rest,
                               const std::vector<double>& mass) {
  const int n = line.real_count;
  const int vertices = static_cast<int>(line.binding.size());
  if (static_cast<int>(component.size()) != vertices || rest.cols() != vertices || static_cast<int>(mass.size()) != vertices)
    throw InputError("cutCenterline", "component, rest positions and masses must have one entry per bound vertex");
  // Owner of each node: the component with the most mass bound to it.
  std::vector<double> bound(static_cast<std::size_t>(n) * count, 0.0);
  for (int v = 0; v < vertices; ++v) {
    const SurfaceBinding& b = line.binding[v];
    const int k = component[v];
    if (k < 0 || k >= count) throw InputError("cutCenterline", "vertex " + std::to_string(v) + " has component " + std::to_string(k));
    bound[static_cast<std::size_t>(b.segment) * count + k] += (1.0 - b.weight) * mass[v];
    bound[static_cast<std::size_t>(b.segment + 1) * count + k] += b.weight * mass[v];
  }
  std::vector<int> owner(n, -1);
  for (int c = 0; c < n; ++c) {
    double best = 0.0;
    for (int k = 0; k < count; ++k) {
      if (bound[static_cast<std::size_t>(c) * count + k] > best) {
        best = bound[static_cast<std::size_t>(c) * count + k];
        owner[c] = k;
      }
    }
  }
  // A node no mass is bound to (in the gap between two pieces) belongs to no
  // piece: every segment at it is cut, so it carries no spring. (Left hanging
  // off a piece as a massless free chain, it made the implicit step diverge.)
  std::vector<int> newly_cut;
  for (int c = 0; c + 1 < n; ++c) {
    if ((owner[c] != owner[c + 1] || owner[c] < 0) && !line.segment_cut[c]) {
      line.segment_cut[c] = 1;
      newly_cut.push_back(c);
    }
  }
  // Re-bind every vertex that leans on a node of another piece, or across a cut.
  for (int v = 0; v < vertices; ++v) {
    SurfaceBinding& b = line.binding[v];
    const int k = component[v];
    const bool lower = b.weight < 1.0, upper = b.weight > 0.0;
    const bool foreign = (lower && owner[b.segment] != k) || (upper && owner[b.segment + 1] != k) ||
                         (lower && upper && line.segment_cut[b.segment]);
    if (!foreign) continue;
    // The nearest node of its own piece, measured along the axis from its binding point.
    const double at = b.segment + b.weight;
    int best = -1;
    double best_distance = std::numeric_limits<double>::infinity();
    for (int c = 0; c < n; ++c) {
      if (owner[c] != k) continue;
      const double d = std::abs(c - at);
      if (d < best_distance) {
        best_distance = d;
        best = c;
      }
    }
    if (best >= 0) b = bindToNode(line, best, rest.col(v));
  }
  return newly_cut;
}

}  // namespace sutura::tissue
