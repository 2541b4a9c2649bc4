// The implicit system matrix M + c C + k K of a mass-spring model, assembled
// into a fixed sparsity pattern. The pattern (and, for each element, where its
// 3x3 blocks live in the value array) is computed once per topology, so a
// Newton iteration only scatters values: no triplet sort, no allocation.
#pragma once

#include <sutura/tissue/mass_spring.hpp>

#include <Eigen/SparseCore>

#include <array>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

namespace sutura::tissue::detail {

class BlockLdlt;

class SystemMatrix {
 public:
  explicit SystemMatrix(const MassSpringModel& model);

  // Re-targets the matrix to another model (a rebuilt region): a new pattern in
  // the storage already held, so a rebuild no larger than the last touches no
  // fresh pages (~5 us each on this machine).
  void reset(const MassSpringModel& model);
  // The same with the blocks (a, b) and (b, a) of every pair in `extra` added
  // to the pattern: couplings the model's elements do not make (the
  // integrator's tissue-tissue contact springs). Pairs with a pinned node are
  // left out, as for the model's own. `extra` must not alias extraBlocks().
  // @pre every pair in range, first < second, sorted and unique.
  void reset(const MassSpringModel& model, std::span<const std::pair<int, int>> extra);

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
  // block(r, c) added to A(3a + r, 3b + c).
  // @throws std::logic_error if (a, b) is not in the pattern (an insertion
  // would move every later value away from its element's slot).
  void addBlock(int a, int b, const Mat3& block);
  bool hasBlock(int a, int b) const { return slot(a, b) >= 0; }
  // Whether the model's own elements (not extraBlocks()) put (a, b) in the pattern.
  bool inModelPattern(int a, int b) const;
  // The pairs the last reset added to the model's pattern.
  const std::vector<std::pair<int, int>>& extraBlocks() const { return extra_; }

 private:
  friend class BlockLdlt;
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
  std::vector<std::array<BlockSlot, SectionSpringSet::kNodes * SectionSpringSet::kNodes>> section_;  // (p, q) at 5 p + q
  std::vector<std::uint8_t> pinned_;
  std::vector<std::pair<int, int>> extra_;  // sorted, first < second
  std::vector<int> count_, rows_, fill_, pos_;  // pattern scratch, kept for the next reset
};

// Sparse block Cholesky of a SystemMatrix in 3x3 node blocks, A = G G^T with
// G block-lower triangular and lower-triangular pivot blocks C_k (the LDL^T
// A = L D L^T with D_k = C_k C_k^T, G = L C). Every node's three scalar rows share one
// pattern, so ordering (AMD on the node graph), elimination tree and symbolic
// factor are computed on a graph 9x smaller than the scalar one, and each
// stored index carries a dense 3x3 block: the back-substitution reads one index
// per 9 values, where a scalar simplicial factor reads one per value.
// The symbolic phase also records, for every row of L, its pattern in
// topological order and where each entry goes, so a refactorisation is pure
// arithmetic. Storage is reused across analyze() calls.
class BlockLdlt {
 public:
  // Ordering and symbolic factor of `a`'s pattern.
  void analyze(const SystemMatrix& a);
  // The same in two parts (for work spread over frames): the ordering, then
  // the symbolic factor, both of the same pattern.
  void analyzeOrdering(const SystemMatrix& a);
  void analyzeSymbolic(const SystemMatrix& a);
  // Numeric factor of `a` (same pattern as analyzed). False if a pivot block
  // is not positive definite (the system matrices here are SPD).
  bool factorize(const SystemMatrix& a);
  // The same factorisation in slices, so that it can be spread over frames:
  // beginFactorize(), then continueFactorize() until it returns kDone (or
  // kFailed). Each call factors rows in order until about `updates` 3x3 block
  // operations (as counted by factorUpdates) are spent (at least one row). `a` must not change
  // between the slices; factorized() is true only after the last one.
  enum class Progress { kMore, kDone, kFailed };
  void beginFactorize();
  Progress continueFactorize(const SystemMatrix& a, std::int64_t updates);
  // Block operations still to do in the factorisation under way (all of
  // factorUpdates() right after beginFactorize).
  std::int64_t remainingUpdates() const;
  // x <- A^-1 x.
  void solveInPlace(Eigen::Ref<Eigen::VectorXd> x) const;
  // out = A^-1 b (out may not alias b).
  void solve(const Eigen::VectorXd& b, Eigen::VectorXd& out) const {
    out = b;
    solveInPlace(out);
  }
  bool analyzed() const { return analyzed_; }
  bool factorized() const { return factorized_; }
  int nodes() const { return n_; }
  std::int64_t factorBlocks() const { return static_cast<std::int64_t>(l_row_.size()); }
  // 3x3 block operations in one factorisation (its cost, ~27 FMA each): the
  // multiply-subtracts, plus per entry its triangular solve and per row its pivot.
  std::int64_t factorUpdates() const { return row_updates_.empty() ? 0 : row_updates_.back(); }

 private:
  int n_ = 0;
  bool analyzed_ = false, factorized_ = false;
  int next_row_ = 0;                   // the next row continueFactorize factors
  std::vector<std::int64_t> row_updates_;  // per row k: block updates up to row k (prefix sums; size n + 1)
  std::vector<int> perm_, iperm_;  // perm_[new] = old node, iperm_[old] = new
  std::vector<int> parent_, visited_;
  std::vector<int> l_begin_, l_row_;   // strictly lower G by block columns (new indices)
  std::vector<double> l_value_;        // 9 per block, column major
  std::vector<double> pivot_;          // 9 per node: C_k, lower triangular, D_k = C_k C_k^T
  // Per new column k: the blocks of A above the diagonal (new row, value offset, stride).
  std::vector<int> a_begin_, a_row_, a_offset_;
  std::vector<int> a_diagonal_;        // value offset of A(k, k)
  // Per row k of L: its column pattern in topological order and each entry's slot in l_value_.
  std::vector<int> r_begin_, r_column_, r_slot_;
  std::vector<double> work_;           // 9 per node, zero between rows
  mutable std::vector<double> x_;      // 3 per node, permuted solve vector
  Eigen::SparseMatrix<double, Eigen::ColMajor, int> graph_;  // node graph for AMD
};

}  // namespace sutura::tissue::detail
