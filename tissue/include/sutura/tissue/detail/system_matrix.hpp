// The implicit system matrix M + c C + k K of a mass-spring model, assembled
// into a fixed sparsity pattern. The pattern (and, for each element, where its
// 3x3 blocks live in the value array) is computed once per topology, so a
// Newton iteration only scatters values: no triplet sort, no allocation.
#pragma once

#include <sutura/tissue/mass_spring.hpp>

#include <Eigen/SparseCore>

#include <array>
#include <cstdint>
#include <vector>

namespace sutura::tissue::detail {

class SystemMatrix {
 public:
  explicit SystemMatrix(const MassSpringModel& model);

  // A = mass_scale M + damping_scale C(x) + stiffness_scale K(x); rows and
  // columns of pinned nodes are identity. K is the PSD tangent of
  // appendStiffness (compressed springs lose their geometric term, bending is
  // Gauss-Newton), C the damping Jacobian of appendDamping.
  void assemble(const MassSpringModel& model, const Points3& x, double mass_scale, double damping_scale,
                double stiffness_scale);

  // Adds `value` to every free diagonal entry (a Levenberg shift).
  void addToDiagonal(double value);
  double maxDiagonal() const;

  const Eigen::SparseMatrix<double>& matrix() const { return A_; }
  // For terms assembled outside the model (the integrator's contact springs);
  // callers write only entries already in the pattern.
  Eigen::SparseMatrix<double>& mutableMatrix() { return A_; }

 private:
  // A 3x3 block (a, b) lives at values[slot + c * stride_[b] + r] for column c,
  // row r: the three scalar columns of node b have the same length (3 per
  // neighbour), so one offset per block is enough.
  using BlockSlot = int;
  BlockSlot slot(int a, int b) const;
  void assembleLinear(const MassSpringModel& model, double damping_scale, double stiffness_scale);
  void add(BlockSlot s, int b, const Mat3& block);
  void addScaledIdentity(BlockSlot s, int b, double value);

  Eigen::SparseMatrix<double> A_;
  std::vector<int> stride_;                       // per node: length of each of its scalar columns
  std::vector<int> neighbour_begin_, neighbours_;  // per node, the sorted block rows of its block column
  std::vector<BlockSlot> diagonal_;               // per node
  std::vector<std::array<BlockSlot, 4>> spring_;   // ii, jj, ij, ji
  std::vector<std::array<BlockSlot, 16>> bending_;  // (p, q) at 4 p + q
  std::vector<std::array<BlockSlot, 9>> linear_;    // (p, q) at 3 p + q, -1 for an unused node
  std::vector<std::uint8_t> pinned_;
};

}  // namespace sutura::tissue::detail
