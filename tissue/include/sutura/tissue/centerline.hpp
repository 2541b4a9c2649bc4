// The hybrid model's mass-spring centerline and the binding of every surface
// point to its nearest centerline point (section III of the paper).
#pragma once

#include <sutura/tissue/mesh.hpp>

#include <Eigen/Geometry>

#include <cstdint>
#include <vector>

namespace sutura::tissue {

// Stiffnesses of 0 mean "calibrate against the full surface model" (see
// calibrateCenterline); a scene may give fitted values to skip the fit.
struct CenterlineDef {
  int node_count = 0;              // 0: one node per mean axial edge length (57 on the default vessel)
  double stretch_stiffness = 0.0;  // N/m per segment
  double bending_stiffness = 0.0;  // N/m on the second difference x_{c-1} - 2 x_c + x_{c+1}
  double radial_stiffness = 0.0;   // N/m per surface point, zero-length spring to its bound offset
  // Ovalisation (docs/hybrid.md, "Ovalisation"): each node also carries the
  // amplitudes (a, b) of its cross-section's inextensional n = 2 distortion,
  // u_r = a cos 2t + b sin 2t, u_t = (b cos 2t - a sin 2t) / 2, which the wall
  // outside the regions is rebuilt with and the regions' boundary layer is tied
  // to. 0 (the default): no ovalisation, the cross-sections stay rigid.
  double ovalisation_stiffness = 0.0;  // N/m per node on its amplitudes (the ring's resistance)
  double ovalisation_coupling = 0.0;   // N/m per segment on the difference of its two nodes' amplitudes
};

// The n = 2 ovalisation's shape at a point with rest offset `offset` from the
// axis `axis`: the 3x3 matrix P taking a node's amplitudes (a, b, 0) to the
// point's displacement, in the rest frame (angle t measured from
// axis.unitOrthogonal()). The third column is zero.
Mat3 ovalisationShape(const Vec3& axis, const Vec3& offset);

// A surface point bound to the centerline point at `weight` along segment
// [segment, segment + 1], with its rest offset from that point in the rest
// (world) frame.
struct SurfaceBinding {
  int segment = 0;
  double weight = 0.0;
  Vec3 rest_offset = Vec3::Zero();
};

// A straight rest centerline along the mesh's longest bounding-box axis,
// through the bounding-box centre, spanning the mesh. Its end nodes are pinned
// when every surface point bound mostly to them is pinned; a pinned end also
// gets a pinned ghost node one spacing beyond it, so the bending spring there
// clamps the end's tangent (a clamped beam, not a hinged one).
struct Centerline {
  Vec3 axis = Vec3::UnitZ();
  Points3 rest;                       // real nodes first, then ghosts
  int real_count = 0;                 // nodes 0 .. real_count-1 lie on the axis
  int ghost_start = -1, ghost_end = -1;  // index of the ghost beyond node 0 / the last node, or -1
  double spacing = 0.0;               // m
  std::vector<std::uint8_t> pinned;   // per node (ghosts pinned)
  std::vector<SurfaceBinding> binding;  // per surface vertex
  // Per segment [c, c + 1] (real_count - 1 of them): 1 once a complete cut has
  // separated the wall there. A cut segment has no stretch spring, no bending
  // spring spans it, frames beside it are one-sided, and no binding uses it
  // with a nonzero weight on the far node (cutCenterline).
  std::vector<std::uint8_t> segment_cut;

  int nodeCount() const { return static_cast<int>(rest.cols()); }
  bool segmentCut(int c) const { return c >= 0 && c < static_cast<int>(segment_cut.size()) && segment_cut[c]; }
};

// The binding of a point at rest position p_rest to its nearest point on the
// rest centerline (as buildCenterline binds the mesh's vertices).
SurfaceBinding bindToCenterline(const Centerline& line, const Vec3& p_rest);

// A binding to node c alone (weight 0 on segment c, or 1 on segment c - 1 for
// the last node), with the rest offset of p_rest from it.
SurfaceBinding bindToNode(const Centerline& line, int node, const Vec3& p_rest);

// After a complete cut: `component` labels the surface vertices (0..count-1),
// `rest` their rest positions. Each real node is owned by the component with
// the most mass bound to it (a node with none by no component); segments
// between nodes of different owners, or at an unowned node, are cut; a vertex bound (with nonzero weight) to a node another component owns
// is re-bound to the nearest node its own component owns, at rest (a
// component owning none keeps its binding). Node mass lives in the model
// (rebuilt by the caller). Returns the segments newly cut.
std::vector<int> cutCenterline(Centerline& line, const std::vector<int>& component, int count, const Points3& rest,
                               const std::vector<double>& mass);

// Nearest centerline point of each vertex: its projection on the axis clamped
// to the segment span; on an exact node the lower segment wins (weight 1), a
// deterministic tie-break.
Centerline buildCenterline(const TriangleMesh& mesh, const std::vector<std::uint8_t>& surface_pinned, int node_count);

// Node frames: the minimal rotation carrying the rest tangent onto the current
// tangent (central differences; at an end, through its ghost if it has one,
// else one-sided).
void centerlineFrames(const Centerline& line, const Points3& p, std::vector<Eigen::Quaterniond>& frames);

// The blend: a point bound at weight w on segment c sits at
//   (1 - w) p_c + w p_{c+1} + nlerp(q_c, q_{c+1}, w) * rest_offset,
// so the frame turns continuously along the axis and a bent vessel has no seam.
Eigen::Quaterniond blendedFrame(const std::vector<Eigen::Quaterniond>& frames, const SurfaceBinding& b);
Vec3 rebuildPoint(const Points3& p, const std::vector<Eigen::Quaterniond>& frames, const SurfaceBinding& b);

}  // namespace sutura::tissue
