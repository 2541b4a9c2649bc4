// The mass-spring model of the paper's eq. (1):
//   m_i x_i'' + d_i x_i' + sum_j k_ij dl_ij = F_i
// plus dihedral bending springs and stiffness-proportional spring damping.
// Model (constant parameters) is apart from state (positions, velocities,
// loads), as in MuJoCo's mjModel / mjData.
#pragma once

#include <sutura/core/types.hpp>

#include <Eigen/SparseCore>

#include <array>
#include <cstdint>
#include <vector>

namespace sutura::tissue {

// Axial springs between node pairs, structure-of-arrays.
struct SpringSet {
  std::vector<int> i, j;
  std::vector<double> stiffness;    // N/m
  std::vector<double> rest_length;  // m
  std::vector<double> damping;      // N s/m, on the relative velocity along the spring

  int size() const { return static_cast<int>(i.size()); }
  void add(int a, int b, double k, double rest, double c) {
    i.push_back(a);
    j.push_back(b);
    stiffness.push_back(k);
    rest_length.push_back(rest);
    damping.push_back(c);
  }
};

// Dihedral bending springs, E = 1/2 k (theta - theta0)^2 over a hinge edge.
// nodes = {e0, e1, o0, o1}: the hinge runs e0 -> e1 as it appears in the first
// triangle (e0, e1, o0); the second triangle is (e1, e0, o1). theta is the
// signed angle between the two outward normals.
struct BendingSet {
  std::vector<std::array<int, 4>> nodes;
  std::vector<double> stiffness;   // N m / rad^2 (energy per squared radian)
  std::vector<double> rest_angle;  // rad
  std::vector<double> damping;     // N m s / rad^2

  int size() const { return static_cast<int>(nodes.size()); }
};

// Linear springs E = 1/2 k |sum_j a_j x_j - o|^2 over up to three nodes. With
// a = (1, -1) and o the rest offset this is a zero-length tether to an offset;
// with a = (1, -2, 1) a discrete curvature (bending) spring of a straight
// centerline; with a = (1, -(1 - w), -w) a surface point bound to a point of a
// centerline segment. Unused node slots have index -1 and coefficient 0.
// The offset o is in the world frame: a caller that rotates frames updates it.
struct LinearSpringSet {
  std::vector<std::array<int, 3>> nodes;
  std::vector<std::array<double, 3>> coefficients;
  std::vector<Vec3> offset;       // m
  std::vector<double> stiffness;  // N/m
  std::vector<double> damping;    // N s/m

  int size() const { return static_cast<int>(nodes.size()); }
  void add(const std::array<int, 3>& n, const std::array<double, 3>& a, const Vec3& o, double k, double c) {
    nodes.push_back(n);
    coefficients.push_back(a);
    offset.push_back(o);
    stiffness.push_back(k);
    damping.push_back(c);
  }
};

// Section springs: a node tied to a point carried by a centerline segment's
// cross-section, E = 1/2 k |s|^2 with
//   s = x_v - (1 - w) x_a - w x_b - o + S (x_b - x_a) - P ((1 - w) m_a + w m_b),
//   S = (t o^T - (t . o) I) / l,
// t the segment's rest direction (unit), l its rest length and o the node's
// rest offset from its point on the segment. S d is minus the first-order turn
// of o when the segment's vector d = x_b - x_a tilts (theta = t x d / l; plane
// sections stay plane), and vanishes at rest (d = l t). So the tether follows
// the section's rotation, and an axial pull at offset o reaches the segment as
// the moment of a lever of arm |o| (a transverse pair on a and b). A
// world-frame tether (a LinearSpringSet entry with a = (1, -(1 - w), -w)) holds
// the point at p + o unrotated instead: it resists every tilt of the section
// and passes no moment. Optionally the cross-section also deforms: m_a and m_b
// are the segment ends' cross-section mode nodes (their coordinates are mode
// amplitudes, not positions) and P maps amplitudes to the point's displacement
// (the hybrid's ovalisation, docs/hybrid.md); without them (mode nodes -1) the
// term is absent. Linear in the positions, so its Jacobian blocks are
// constant: J_v = I, J_a = -(1 - w) I - S, J_b = -w I + S, J_ma = -(1 - w) P,
// J_mb = -w P. Exact to first order in the segment's rotation.
struct SectionSpringSet {
  static constexpr int kNodes = 5;
  std::vector<std::array<int, kNodes>> nodes;  // {v, a, b, m_a, m_b}; m_a = m_b = -1 without modes
  std::vector<double> weight;             // w in [0, 1]
  std::vector<Vec3> offset;               // o, m
  std::vector<Mat3> coupling;             // S, dimensionless
  std::vector<Mat3> mode_shape;           // P, m per unit of a mode node's coordinates (zero without modes)
  std::vector<double> stiffness;          // N/m
  std::vector<double> damping;            // N s/m

  int size() const { return static_cast<int>(nodes.size()); }
  // S for rest direction t (unit), offset o and rest length l (m, > 0).
  static Mat3 sectionCoupling(const Vec3& t, const Vec3& o, double l) {
    return (t * o.transpose() - t.dot(o) * Mat3::Identity()) / l;
  }
  void add(const std::array<int, 3>& n, double w, const Vec3& o, const Mat3& S, double k, double c) {
    add(n, w, o, S, k, c, {-1, -1}, Mat3::Zero());
  }
  // With the cross-section mode nodes {m_a, m_b} of the segment's ends and their shape P.
  void add(const std::array<int, 3>& n, double w, const Vec3& o, const Mat3& S, double k, double c,
           const std::array<int, 2>& modes, const Mat3& P) {
    nodes.push_back({n[0], n[1], n[2], modes[0], modes[1]});
    weight.push_back(w);
    offset.push_back(o);
    coupling.push_back(S);
    mode_shape.push_back(P);
    stiffness.push_back(k);
    damping.push_back(c);
  }
  bool hasModes(int e) const { return nodes[e][3] >= 0; }
  // Nodes the spring uses: 5 with modes, else 3.
  int nodeCount(int e) const { return hasModes(e) ? kNodes : 3; }
  // The Jacobian blocks d s / d x_{v, a, b, m_a, m_b} (the last two zero without modes).
  std::array<Mat3, kNodes> jacobian(int e) const {
    const Mat3& S = coupling[e];
    const double w = weight[e];
    return {Mat3::Identity(), -(1.0 - w) * Mat3::Identity() - S, -w * Mat3::Identity() + S,
            -(1.0 - w) * mode_shape[e], -w * mode_shape[e]};
  }
  // s at positions x; combine(e, v) is its rate at velocities v.
  Vec3 stretch(int e, const Points3& x) const { return combine(e, x) - offset[e]; }
  Vec3 combine(int e, const Points3& x) const {
    const auto& n = nodes[e];
    const Vec3 d = x.col(n[2]) - x.col(n[1]);
    Vec3 s = x.col(n[0]) - x.col(n[1]) - weight[e] * d + coupling[e] * d;
    if (n[3] >= 0) s -= mode_shape[e] * ((1.0 - weight[e]) * x.col(n[3]) + weight[e] * x.col(n[4]));
    return s;
  }
};

// Soft supports: node i tied to its rest position by a zero-length 3-D spring,
// E = 1/2 k |x_i - x_rest_i|^2, force -k (x_i - x_rest_i), Hessian k I on the
// node's diagonal block (always in the system's pattern). A clamp through soft
// tissue or a compliant fixture, where a pin would be rigid. A supported node is
// free (not pinned); its support's force on it is the clamp's reaction.
// Indices are node ids: a cut that appends duplicates keeps them valid (the
// duplicates are not supported). The LR and hybrid bodies do not read this set.
struct SupportSet {
  std::vector<int> node;
  std::vector<double> stiffness;  // N/m, finite and > 0

  int size() const { return static_cast<int>(node.size()); }
  void add(int i, double k) {
    node.push_back(i);
    stiffness.push_back(k);
  }
};

struct MassSpringModel {
  std::vector<double> mass;         // kg per node
  std::vector<double> drag;         // N s/m per node (d_i of eq. 1)
  std::vector<std::uint8_t> pinned; // 1: node held at its rest position
  SupportSet supports;              // soft supports to the rest position (free nodes only)
  SpringSet springs;
  BendingSet bending;
  LinearSpringSet linear;
  SectionSpringSet sections;
  Vec3 gravity = Vec3::Zero();      // m/s^2
  Points3 rest_positions;           // m
  // Massless free nodes are quasi-static: fine for the implicit integrators
  // (their springs keep the system matrix definite), rejected by the explicit one.
  // The hybrid's centerline nodes are massless when every point bound to them is simulated.
  bool allow_massless = false;

  int nodeCount() const { return static_cast<int>(mass.size()); }
  double totalMass() const;
};

// Throws InputError naming the element on negative or non-finite parameters,
// zero mass on a free node, out-of-range indices or mismatched array sizes, and
// on a support that is not finite and > 0 or that sits on a pinned node.
void validate(const MassSpringModel& model);

struct MassSpringState {
  Points3 x;      // m
  Points3 v;      // m/s
  Points3 f_ext;  // N, external loads, set by the caller before each step
  double time = 0.0;
};

MassSpringState makeState(const MassSpringModel& model);

// Dihedral angle and its gradient with respect to the four hinge nodes.
double dihedralAngle(const Vec3& e0, const Vec3& e1, const Vec3& o0, const Vec3& o1);
double dihedralAngleGradient(const Vec3& e0, const Vec3& e1, const Vec3& o0, const Vec3& o1,
                             std::array<Vec3, 4>& grad);

// Total force on every node: springs, bending, supports, damping, drag, gravity
// and f_ext. Pinned nodes receive their force too (it is the clamp's reaction).
void computeForces(const MassSpringModel& model, const Points3& x, const Points3& v, const Points3& f_ext,
                   Points3& f);

// Springs, bending, linear and section springs, and supports.
double elasticEnergy(const MassSpringModel& model, const Points3& x);
// N, total force the soft supports exert on the tissue at x: sum -k (x_i - x_rest_i).
Vec3 supportReaction(const MassSpringModel& model, const Points3& x);
double kineticEnergy(const MassSpringModel& model, const Points3& v);

// -df/dx (tangent stiffness) and -df/dv (damping) as 3n x 3n triplets, scaled
// by the given factors and appended to `out`. The stiffness drops the negative
// geometric term of compressed springs and the curvature term of bending
// (Gauss-Newton), so it stays positive semi-definite; residuals stay exact.
void appendStiffness(const MassSpringModel& model, const Points3& x, double scale,
                     std::vector<Eigen::Triplet<double>>& out);
void appendDamping(const MassSpringModel& model, const Points3& x, double scale,
                   std::vector<Eigen::Triplet<double>>& out);

// Largest eigenvalue of M^-1 K over the free nodes at configuration x, by power
// iteration (deterministic start vector). The explicit (symplectic Euler) step
// is stable for dt < 2 / sqrt(lambda_max) without damping.
double maxEigenvalueMinvK(const MassSpringModel& model, const Points3& x, int iterations = 500);

}  // namespace sutura::tissue
