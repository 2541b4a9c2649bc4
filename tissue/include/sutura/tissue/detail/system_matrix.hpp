// The implicit system matrix M + c C + k K of a mass-spring model, assembled
// into a fixed sparsity pattern. The pattern (and, for each element, where its
// 3x3 blocks live in the value array) is computed once per topology, so a
// Newton iteration only scatters values: no triplet sort, no allocation.
#pragma once

#include <sutura/tissue/mass_spring.hpp>

#include <Eigen/SparseCore>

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

 private:
  // Offsets into A_.valuePtr() of the top row of block (a, b), one per block column.
  using BlockSlot = std::array<int, 3>;
  BlockSlot slot(int a, int b) const;
  void assembleLinear(const MassSpringModel& model, double damping_scale, double stiffness_scale);
  void add(const BlockSlot& s, const Mat3& block);

  Eigen::SparseMatrix<double> A_;
  std::vector<BlockSlot> diagonal_;             // per node
  std::vector<std::array<BlockSlot, 4>> spring_;   // ii, jj, ij, ji
  std::vector<std::array<BlockSlot, 16>> bending_;  // (p, q) at 4 p + q
  std::vector<std::array<BlockSlot, 9>> linear_;    // (p, q) at 3 p + q
  std::vector<std::uint8_t> pinned_;
};

}  // namespace sutura::tissue::detail
