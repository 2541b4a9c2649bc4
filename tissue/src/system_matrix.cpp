#include <sutura/tissue/detail/system_matrix.hpp>

#include <Eigen/Cholesky>
#include <Eigen/OrderingMethods>

#include <algorithm>
#include <limits>
#include <stdexcept>
#include <string>

namespace sutura::tissue::detail {

SystemMatrix::SystemMatrix(const MassSpringModel& model) { reset(model); }

void SystemMatrix::reset(const MassSpringModel& model) { reset(model, {}); }

void SystemMatrix::reset(const MassSpringModel& model, std::span<const std::pair<int, int>> extra) {
  pinned_.assign(model.pinned.begin(), model.pinned.end());
  const int n = model.nodeCount();
  for (const auto& [a, b] : extra) {
    if (a < 0 || b >= n || !(a < b)) {
      throw std::logic_error("SystemMatrix::reset: extra block (" + std::to_string(a) + ", " + std::to_string(b) +
                             ") not a pair of distinct nodes in [0, " + std::to_string(n) + ")");
    }
  }
  extra_.assign(extra.begin(), extra.end());
  const LinearSpringSet& ls = model.linear;
  std::vector<int>& count = count_;

  // Every element's incidences, node by node (counting sort), as codes of
  // (element kind, element, which of its nodes): both the pattern and the
  // element slots below are read from them.
  enum : int { kSpring = 0, kHinge = 1, kLinear = 2, kSection = 3 };
  auto code = [](int kind, int e, int q) { return (e << 5) | (kind << 3) | q; };  // q < 8
  std::vector<int>& incident = rows_;
  count.assign(n + 1, 0);
  for (int e = 0; e < model.springs.size(); ++e) {
    ++count[model.springs.i[e] + 1];
    ++count[model.springs.j[e] + 1];
  }
  for (const auto& nd : model.bending.nodes)
    for (int q = 0; q < 4; ++q) ++count[nd[q] + 1];
  for (const auto& nd : ls.nodes)
    for (int q = 0; q < 3; ++q)
      if (nd[q] >= 0) ++count[nd[q] + 1];
  for (const auto& nd : model.sections.nodes)
    for (int q = 0; q < SectionSpringSet::kNodes; ++q)
      if (nd[q] >= 0) ++count[nd[q] + 1];
  for (int b = 0; b < n; ++b) count[b + 1] += count[b];
  incident.resize(count[n]);
  {
    std::vector<int>& fill = fill_;
    fill.assign(count.begin(), count.end() - 1);
    for (int e = 0; e < model.springs.size(); ++e) {
      incident[fill[model.springs.i[e]]++] = code(kSpring, e, 0);
      incident[fill[model.springs.j[e]]++] = code(kSpring, e, 1);
    }
    for (int e = 0; e < model.bending.size(); ++e)
      for (int q = 0; q < 4; ++q) incident[fill[model.bending.nodes[e][q]]++] = code(kHinge, e, q);
    for (int e = 0; e < ls.size(); ++e)
      for (int q = 0; q < 3; ++q)
        if (ls.nodes[e][q] >= 0) incident[fill[ls.nodes[e][q]]++] = code(kLinear, e, q);
    for (int e = 0; e < model.sections.size(); ++e)
      for (int q = 0; q < SectionSpringSet::kNodes; ++q)
        if (model.sections.nodes[e][q] >= 0) incident[fill[model.sections.nodes[e][q]]++] = code(kSection, e, q);
  }
  // The extra pairs by column (both directions); only contact patterns have any.
  std::vector<int> extra_begin, extra_rows;
  if (!extra_.empty()) {
    extra_begin.assign(n + 1, 0);
    for (const auto& [a, b] : extra_) {
      ++extra_begin[a + 1];
      ++extra_begin[b + 1];
    }
    for (int b = 0; b < n; ++b) extra_begin[b + 1] += extra_begin[b];
    extra_rows.resize(extra_begin[n]);
    std::vector<int> at(extra_begin.begin(), extra_begin.end() - 1);
    for (const auto& [a, b] : extra_) {
      extra_rows[at[a]++] = b;
      extra_rows[at[b]++] = a;
    }
  }

  // The block pattern, one sorted neighbour list per block column, gathered
  // from the column's incident elements with a stamp per node, so that the
  // many repeats (an edge is in its spring and up to five hinges) cost a
  // compare, not a slot in a list to sort. (A first version sorted and
  // uniqued every coupling of every element: on the hybrid's 852-node region
  // system that was 180 of the pattern's 310 us.) Blocks coupling a pinned
  // node stay zero (its row and column are identity), so they are left out:
  // as explicit zeros the factorisation would still fill in behind them (the
  // LR boundary layer is pinned).
  std::vector<int>& stamp = fill_;  // reused: the fill positions are no longer needed
  stamp.assign(n, -1);
  neighbour_begin_.assign(n + 1, 0);
  neighbours_.clear();
  for (int b = 0; b < n; ++b) {
    const std::size_t first = neighbours_.size();
    neighbours_.push_back(b);
    stamp[b] = b;
    if (!pinned_[b]) {
      auto visit = [&](int a) {
        if (a >= 0 && stamp[a] != b && !pinned_[a]) {
          stamp[a] = b;
          neighbours_.push_back(a);
        }
      };
      for (int k = count[b]; k < count[b + 1]; ++k) {
        const int e = incident[k] >> 5, kind = (incident[k] >> 3) & 3;
        if (kind == kSpring) {
          visit(model.springs.i[e]);
          visit(model.springs.j[e]);
        } else if (kind == kHinge) {
          for (int p : model.bending.nodes[e]) visit(p);
        } else if (kind == kLinear) {
          for (int p : ls.nodes[e]) visit(p);
        } else {
          for (int p : model.sections.nodes[e])
            if (p >= 0) visit(p);
        }
      }
      if (!extra_.empty())
        for (int k = extra_begin[b]; k < extra_begin[b + 1]; ++k) visit(extra_rows[k]);
    }
    std::sort(neighbours_.begin() + static_cast<std::ptrdiff_t>(first), neighbours_.end());
    neighbour_begin_[b + 1] = static_cast<int>(neighbours_.size());
  }

  // Scalar CSC, written in place: node b's three columns each hold rows 3a,
  // 3a+1, 3a+2 of every neighbour a. (Fresh pages cost ~5 us each on this
  // machine, so the pattern is not built in a temporary and copied.)
  stride_.resize(n);
  const Eigen::Index nnz = 9 * static_cast<Eigen::Index>(neighbours_.size());
  A_.resize(3 * n, 3 * n);  // keeps the value and index storage
  // Eigen grows a compressed matrix to the exact size, and a cut adds a few
  // blocks an edit: every edit of the 1142-vertex vessel then took a new 2 MB
  // array and faulted in its pages (edits whose solver update took 4-9 ms
  // instead of ~0.5 ms). Growth keeps an eighth spare.
  if (A_.data().allocatedSize() < nnz) A_.data().reserve(nnz + nnz / 8);
  A_.resizeNonZeros(nnz);
  int* outer = A_.outerIndexPtr();
  int* inner = A_.innerIndexPtr();
  int next = 0;
  outer[0] = 0;
  for (int b = 0; b < n; ++b) {
    stride_[b] = 3 * (neighbour_begin_[b + 1] - neighbour_begin_[b]);
    for (int c = 0; c < 3; ++c) {
      for (int k = neighbour_begin_[b]; k < neighbour_begin_[b + 1]; ++k) {
        for (int r = 0; r < 3; ++r) inner[next++] = 3 * neighbours_[k] + r;
      }
      outer[3 * b + c + 1] = next;
    }
  }
  std::fill(A_.valuePtr(), A_.valuePtr() + nnz, 0.0);

  // Each element's slots, column by column: the position of every row of
  // column b is marked in pos_, and the elements with a node at b read theirs
  // from it. A binary search per slot (slot()) was two thirds of a region
  // rebuild's pattern on the hybrid's systems (hinges need 16 slots, centerline columns
  // hold ~100 rows). A row missing from a column (a pinned coupling) reads -1.
  diagonal_.resize(n);
  spring_.resize(model.springs.size());
  bending_.resize(model.bending.size());
  linear_.resize(ls.size());
  for (auto& slots : linear_) slots.fill(-1);
  section_.resize(model.sections.size());
  for (auto& slots : section_) slots.fill(-1);
  std::vector<int>& pos = pos_;
  pos.assign(n, -1);
  for (int b = 0; b < n; ++b) {
    const int base = A_.outerIndexPtr()[3 * b];
    for (int k = neighbour_begin_[b]; k < neighbour_begin_[b + 1]; ++k) pos[neighbours_[k]] = base + 3 * (k - neighbour_begin_[b]);
    diagonal_[b] = pos[b];
    for (int k = count[b]; k < count[b + 1]; ++k) {
      const int e = incident[k] >> 5, kind = (incident[k] >> 3) & 3, q = incident[k] & 7;
      if (kind == kSpring) {
        const int i = model.springs.i[e], j = model.springs.j[e];
        // {slot(i, i), slot(j, j), slot(i, j), slot(j, i)}: slot(r, c) is row r of column c.
        if (q == 0) {
          spring_[e][0] = pos[i];
          spring_[e][3] = pos[j];
        } else {
          spring_[e][1] = pos[j];
          spring_[e][2] = pos[i];
        }
      } else if (kind == kHinge) {
        const auto& nd = model.bending.nodes[e];
        for (int p = 0; p < 4; ++p) bending_[e][4 * p + q] = pos[nd[p]];
      } else if (kind == kLinear) {
        const auto& nd = ls.nodes[e];
        for (int p = 0; p < 3; ++p)
          if (nd[p] >= 0) linear_[e][3 * p + q] = pos[nd[p]];
      } else {
        const auto& nd = model.sections.nodes[e];
        constexpr int m = SectionSpringSet::kNodes;
        for (int p = 0; p < m; ++p)
          if (nd[p] >= 0) section_[e][m * p + q] = pos[nd[p]];
      }
    }
    for (int k = neighbour_begin_[b]; k < neighbour_begin_[b + 1]; ++k) pos[neighbours_[k]] = -1;
  }
}

SystemMatrix::BlockSlot SystemMatrix::slot(int a, int b) const {
  const int* first = neighbours_.data() + neighbour_begin_[b];
  const int* last = neighbours_.data() + neighbour_begin_[b + 1];
  const int* found = std::lower_bound(first, last, a);
  if (found == last || *found != a) return -1;  // a coupling to a pinned node: not stored
  return A_.outerIndexPtr()[3 * b] + 3 * static_cast<int>(found - first);
}

bool SystemMatrix::inModelPattern(int a, int b) const {
  return hasBlock(a, b) && !std::binary_search(extra_.begin(), extra_.end(), std::pair<int, int>(std::min(a, b), std::max(a, b)));
}

void SystemMatrix::addBlock(int a, int b, const Mat3& block) {
  const BlockSlot s = slot(a, b);
  if (s < 0) {
    throw std::logic_error("SystemMatrix::addBlock: block (" + std::to_string(a) + ", " + std::to_string(b) +
                           ") is not in the pattern");
  }
  add(s, b, block);
}

void SystemMatrix::add(BlockSlot s, int b, const Mat3& block) {
  double* column = A_.valuePtr() + s;
  const int stride = stride_[b];
  for (int c = 0; c < 3; ++c, column += stride) {
    for (int r = 0; r < 3; ++r) column[r] += block(r, c);
  }
}

void SystemMatrix::addScaledIdentity(BlockSlot s, int b, double value) {
  double* values = A_.valuePtr() + s;
  const int stride = stride_[b];
  for (int c = 0; c < 3; ++c) values[c * stride + c] += value;
}

void SystemMatrix::assemble(const MassSpringModel& model, const Points3& x, double mass_scale, double damping_scale,
                            double stiffness_scale) {
  std::fill(A_.valuePtr(), A_.valuePtr() + A_.nonZeros(), 0.0);
  const int n = model.nodeCount();
  for (int i = 0; i < n; ++i) {
    const double d = pinned_[i] ? 1.0 : mass_scale * model.mass[i] + damping_scale * model.drag[i];
    addScaledIdentity(diagonal_[i], i, d);
  }
  const SpringSet& s = model.springs;
  for (int e = 0; e < s.size(); ++e) {
    const int a = s.i[e], b = s.j[e];
    const Vec3 d = x.col(a) - x.col(b);
    const double len = d.norm();
    if (len <= 0.0) continue;
    const Vec3 u = d / len;
    const Mat3 uu = u * u.transpose();
    const double geometric = std::max(0.0, 1.0 - s.rest_length[e] / len);
    const Mat3 B = stiffness_scale * s.stiffness[e] * (uu + geometric * (Mat3::Identity() - uu)) +
                   damping_scale * s.damping[e] * uu;
    if (!pinned_[a]) add(spring_[e][0], a, B);
    if (!pinned_[b]) add(spring_[e][1], b, B);
    if (!pinned_[a] && !pinned_[b]) {
      add(spring_[e][2], b, -B);
      add(spring_[e][3], a, -B);
    }
  }
  const BendingSet& bs = model.bending;
  std::array<Vec3, 4> g;
  for (int e = 0; e < bs.size(); ++e) {
    const auto& nd = bs.nodes[e];
    const double c = stiffness_scale * bs.stiffness[e] + damping_scale * bs.damping[e];
    if (c == 0.0) continue;
    dihedralAngleGradient(x.col(nd[0]), x.col(nd[1]), x.col(nd[2]), x.col(nd[3]), g);
    // c g_p g_q^T is the transpose of c g_q g_p^T: each off-diagonal pair is formed once.
    for (int p = 0; p < 4; ++p) {
      if (pinned_[nd[p]]) continue;
      const Vec3 cg = c * g[p];
      add(bending_[e][5 * p], nd[p], cg * g[p].transpose());
      for (int q = p + 1; q < 4; ++q) {
        if (pinned_[nd[q]]) continue;
        const Mat3 block = cg * g[q].transpose();
        add(bending_[e][4 * p + q], nd[q], block);
        add(bending_[e][4 * q + p], nd[p], block.transpose());
      }
    }
  }
  assembleLinear(model, damping_scale, stiffness_scale);
  // Soft supports: k I on the node's own diagonal block, which every node has.
  const SupportSet& sup = model.supports;
  for (int e = 0; e < sup.size(); ++e) {
    const int i = sup.node[e];
    if (!pinned_[i]) addScaledIdentity(diagonal_[i], i, stiffness_scale * sup.stiffness[e]);
  }
}

void SystemMatrix::assembleLinear(const MassSpringModel& model, double damping_scale, double stiffness_scale) {
  const LinearSpringSet& ls = model.linear;
  for (int e = 0; e < ls.size(); ++e) {
    const double c = stiffness_scale * ls.stiffness[e] + damping_scale * ls.damping[e];
    if (c == 0.0) continue;
    const auto& nd = ls.nodes[e];
    for (int p = 0; p < 3; ++p) {
      if (nd[p] < 0 || pinned_[nd[p]]) continue;
      for (int q = 0; q < 3; ++q) {
        if (nd[q] < 0 || pinned_[nd[q]]) continue;
        addScaledIdentity(linear_[e][3 * p + q], nd[q], c * ls.coefficients[e][p] * ls.coefficients[e][q]);
      }
    }
  }
  // Section springs: c J_p^T J_q, constant (the springs are linear).
  const SectionSpringSet& ss = model.sections;
  for (int e = 0; e < ss.size(); ++e) {
    const double c = stiffness_scale * ss.stiffness[e] + damping_scale * ss.damping[e];
    if (c == 0.0) continue;
    const auto& nd = ss.nodes[e];
    const auto J = ss.jacobian(e);
    constexpr int m = SectionSpringSet::kNodes;
    const int used = ss.nodeCount(e);
    for (int p = 0; p < used; ++p) {
      if (pinned_[nd[p]]) continue;
      for (int q = 0; q < used; ++q) {
        if (pinned_[nd[q]]) continue;
        add(section_[e][m * p + q], nd[q], c * J[p].transpose() * J[q]);
      }
    }
  }
}

void SystemMatrix::addToDiagonal(double value) {
  for (std::size_t i = 0; i < diagonal_.size(); ++i) {
    if (pinned_[i]) continue;
    addScaledIdentity(diagonal_[i], static_cast<int>(i), value);
  }
}

double SystemMatrix::maxDiagonal() const {
  double m = 0.0;
  for (std::size_t i = 0; i < diagonal_.size(); ++i) {
    for (int c = 0; c < 3; ++c) m = std::max(m, A_.valuePtr()[diagonal_[i] + c * stride_[i] + c]);
  }
  return m;
}

// ---------------------------------------------------------------------------
// BlockLdlt

namespace {

using Block = Eigen::Matrix3d;
using BlockMap = Eigen::Map<Eigen::Matrix3d>;
using ConstBlockMap = Eigen::Map<const Eigen::Matrix3d>;

// A 3x3 block of the system matrix: columns `stride` apart in the value array.
Block gatherBlock(const double* values, int stride) {
  Block m;
  for (int c = 0; c < 3; ++c) {
    for (int r = 0; r < 3; ++r) m(r, c) = values[c * stride + r];
  }
  return m;
}

// y <- C^-1 y and y <- C^-T y for a lower-triangular 3x3 pivot block C
// (column major), written out: through Eigen's triangularView a 3x3 matrix
// right-hand side took the general blocked solver (packing included), ~15% of
// a factorisation. Same operations in the same order as forward and back
// substitution.
inline void lowerSolve(const double* c, double* y) {
  y[0] /= c[0];
  y[1] = (y[1] - c[1] * y[0]) / c[4];
  y[2] = (y[2] - c[2] * y[0] - c[5] * y[1]) / c[8];
}
inline void lowerTransposeSolve(const double* c, double* y) {
  y[2] /= c[8];
  y[1] = (y[1] - c[5] * y[2]) / c[4];
  y[0] = (y[0] - c[1] * y[1] - c[2] * y[2]) / c[0];
}

}  // namespace

void BlockLdlt::analyzeOrdering(const SystemMatrix& a) {
  const int n = static_cast<int>(a.diagonal_.size());
  n_ = n;
  analyzed_ = factorized_ = false;

  // AMD on the node graph (full symmetric pattern, diagonal included).
  graph_.resize(n, n);
  graph_.resizeNonZeros(static_cast<Eigen::Index>(a.neighbours_.size()));
  std::copy(a.neighbour_begin_.begin(), a.neighbour_begin_.end(), graph_.outerIndexPtr());
  std::copy(a.neighbours_.begin(), a.neighbours_.end(), graph_.innerIndexPtr());
  std::fill(graph_.valuePtr(), graph_.valuePtr() + graph_.nonZeros(), 1.0);
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> amd;
  Eigen::internal::minimum_degree_ordering(graph_, amd);  // destroys graph_ (its workspace)
  perm_.resize(n);
  iperm_.resize(n);
  for (int k = 0; k < n; ++k) perm_[k] = amd.indices()[k];
  for (int k = 0; k < n; ++k) iperm_[perm_[k]] = k;
}

void BlockLdlt::analyze(const SystemMatrix& a) {
  analyzeOrdering(a);
  analyzeSymbolic(a);
}

void BlockLdlt::analyzeSymbolic(const SystemMatrix& a) {
  const int n = n_;
  // Blocks of A above the diagonal, per new column, in the new numbering.
  a_begin_.assign(n + 1, 0);
  a_row_.clear();
  a_offset_.clear();
  a_diagonal_.resize(n);
  const int* outer = a.A_.outerIndexPtr();
  for (int k = 0; k < n; ++k) {
    const int b = perm_[k];
    for (int q = a.neighbour_begin_[b]; q < a.neighbour_begin_[b + 1]; ++q) {
      const int i = iperm_[a.neighbours_[q]];
      const int offset = outer[3 * b] + 3 * (q - a.neighbour_begin_[b]);
      if (i < k) {
        a_row_.push_back(i);
        a_offset_.push_back(offset);
      } else if (i == k) {
        a_diagonal_[k] = offset;
      }
    }
    a_begin_[k + 1] = static_cast<int>(a_row_.size());
  }

  // Elimination tree and, per row of L, its pattern (the row subtree of
  // Liu / CSparse's ereach): each walk from a nonzero of A(:, k) up the tree
  // to a node already seen is stacked before the earlier walks, so every
  // column comes before its ancestors (the order the numeric phase needs).
  parent_.assign(n, -1);
  visited_.assign(n, -1);
  std::vector<int>& counts = l_begin_;
  counts.assign(n + 1, 0);
  r_begin_.assign(n + 1, 0);
  r_column_.clear();
  std::vector<int> stack(n), path(n);
  for (int k = 0; k < n; ++k) {
    visited_[k] = k;
    int top = n;
    for (int p = a_begin_[k]; p < a_begin_[k + 1]; ++p) {
      int len = 0;
      for (int i = a_row_[p]; visited_[i] != k; i = parent_[i]) {
        if (parent_[i] == -1) parent_[i] = k;
        visited_[i] = k;
        path[len++] = i;
      }
      while (len > 0) stack[--top] = path[--len];
    }
    for (int t = top; t < n; ++t) {
      r_column_.push_back(stack[t]);
      ++counts[stack[t] + 1];
    }
    r_begin_[k + 1] = static_cast<int>(r_column_.size());
  }
  for (int j = 0; j < n; ++j) counts[j + 1] += counts[j];  // now l_begin_
  const int nnz = l_begin_[n];
  l_row_.resize(nnz);
  r_slot_.resize(r_column_.size());
  {
    std::vector<int>& fill = stack;  // reused: next free slot per column
    std::copy(l_begin_.begin(), l_begin_.end() - 1, fill.begin());
    for (int k = 0; k < n; ++k) {
      for (int p = r_begin_[k]; p < r_begin_[k + 1]; ++p) {
        const int slot = fill[r_column_[p]]++;
        l_row_[slot] = k;
        r_slot_[p] = slot;
      }
    }
  }
  // The cost of each row (its block updates, plus one for the pivot), so that
  // a sliced factorisation can stop after a given amount of work.
  row_updates_.assign(n + 1, 0);
  for (int k = 0; k < n; ++k) {
    std::int64_t u = 1;
    for (int p = r_begin_[k]; p < r_begin_[k + 1]; ++p) u += 1 + r_slot_[p] - l_begin_[r_column_[p]];
    row_updates_[k + 1] = row_updates_[k] + u;
  }
  l_value_.resize(9 * static_cast<std::size_t>(nnz));
  pivot_.resize(9 * static_cast<std::size_t>(n));
  work_.assign(9 * static_cast<std::size_t>(n), 0.0);
  x_.resize(3 * static_cast<std::size_t>(n));
  next_row_ = 0;
  analyzed_ = true;
}

bool BlockLdlt::factorize(const SystemMatrix& a) {
  beginFactorize();
  return continueFactorize(a, std::numeric_limits<std::int64_t>::max()) == Progress::kDone;
}

void BlockLdlt::beginFactorize() {
  factorized_ = false;
  next_row_ = 0;
}

std::int64_t BlockLdlt::remainingUpdates() const {
  if (row_updates_.empty()) return 0;
  return row_updates_.back() - row_updates_[next_row_];
}

BlockLdlt::Progress BlockLdlt::continueFactorize(const SystemMatrix& a, std::int64_t updates) {
  factorized_ = false;
  const double* values = a.A_.valuePtr();
  double* work = work_.data();
  double* lx = l_value_.data();
  const std::int64_t stop = updates >= std::numeric_limits<std::int64_t>::max() - row_updates_[next_row_]
                                ? std::numeric_limits<std::int64_t>::max()
                                : row_updates_[next_row_] + updates;
  for (int k = next_row_; k < n_; ++k) {
    if (k > next_row_ && row_updates_[k + 1] > stop) {
      next_row_ = k;
      return Progress::kMore;
    }
    const int stride = a.stride_[perm_[k]];
    // Column k of A above the diagonal, scattered into the work blocks.
    for (int p = a_begin_[k]; p < a_begin_[k + 1]; ++p) BlockMap(work + 9 * a_row_[p]) = gatherBlock(values + a_offset_[p], stride);
    Block d = gatherBlock(values + a_diagonal_[k], stride);
    // Row k of G by a sparse block-lower solve G(0:k, 0:k) G(k, 0:k)^T = A(0:k, k):
    // y_j = C_j^-1 (work_j), G(k, j) = y_j^T, then every entry already in
    // column j (rows < k) takes G(r, j) y_j off its row's work block, and
    // C_k C_k^T = A_kk - sum_j y_j^T y_j. Triangular solves with the pivot
    // blocks, not their inverses: an explicit 3x3 inverse lost digits on a
    // stiff contact (k = 3000 N/m against a ~20 N/m wall), enough to move a
    // settled contact scene off its equilibrium.
    for (int p = r_begin_[k]; p < r_begin_[k + 1]; ++p) {
      const int j = r_column_[p];
      const int slot = r_slot_[p];
      BlockMap wj(work + 9 * j);
      Block y = wj;
      wj.setZero();
      for (int c = 0; c < 3; ++c) lowerSolve(pivot_.data() + 9 * j, y.data() + 3 * c);
      for (int q = l_begin_[j]; q < slot; ++q) BlockMap(work + 9 * l_row_[q]).noalias() -= ConstBlockMap(lx + 9 * q) * y;
      BlockMap(lx + 9 * slot) = y.transpose();
      d.noalias() -= y.transpose() * y;
    }
    // D_k is symmetric in exact arithmetic; its Cholesky both tests positive
    // definiteness (every matrix factored here is SPD: M + hC + h^2 K with K
    // the PSD tangent) and is the pivot block.
    Eigen::LLT<Block> llt(0.5 * (d + d.transpose()));
    if (llt.info() != Eigen::Success || !(llt.matrixLLT().diagonal().minCoeff() > 0.0)) {
      // The work blocks of the rows not reached are still zero; the failed
      // row's were cleared as they were read.
      next_row_ = 0;
      return Progress::kFailed;
    }
    BlockMap(pivot_.data() + 9 * k) = llt.matrixL();
  }
  next_row_ = n_;
  factorized_ = true;
  return Progress::kDone;
}

void BlockLdlt::solveInPlace(Eigen::Ref<Eigen::VectorXd> b) const {
  using Vec = Eigen::Vector3d;
  using VecMap = Eigen::Map<Vec>;
  using ConstVecMap = Eigen::Map<const Vec>;
  double* x = x_.data();
  const double* lx = l_value_.data();
  for (int k = 0; k < n_; ++k) VecMap(x + 3 * k) = b.segment<3>(3 * perm_[k]);
  // G y = b, column by column.
  for (int j = 0; j < n_; ++j) {
    VecMap xj(x + 3 * j);
    lowerSolve(pivot_.data() + 9 * j, xj.data());
    const Vec yj = xj;
    for (int q = l_begin_[j]; q < l_begin_[j + 1]; ++q) VecMap(x + 3 * l_row_[q]).noalias() -= ConstBlockMap(lx + 9 * q) * yj;
  }
  // G^T x = y, column j gathering its rows.
  for (int j = n_ - 1; j >= 0; --j) {
    Vec xj = ConstVecMap(x + 3 * j);
    for (int q = l_begin_[j]; q < l_begin_[j + 1]; ++q) xj.noalias() -= ConstBlockMap(lx + 9 * q).transpose() * ConstVecMap(x + 3 * l_row_[q]);
    lowerTransposeSolve(pivot_.data() + 9 * j, xj.data());
    VecMap(x + 3 * j) = xj;
  }
  for (int k = 0; k < n_; ++k) b.segment<3>(3 * perm_[k]) = ConstVecMap(x + 3 * k);
}

}  // namespace sutura::tissue::detail
