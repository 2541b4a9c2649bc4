// Algorithm 1 (see docs/suture.md, "Tension"). Rows: three balance equations at the
// needle node and, at each puncture, the balance along the hole's tangent d_c (the two
// transverse equations there only fix the hole's transverse reaction, which is free,
// so they are eliminated exactly and the reaction is recovered afterwards). Columns:
// one tension per taut span (>= 0), one friction per gripping hole (>= 0, <= limit) and
// the knot's bearing force (>= 0) when it is seated.
#include <sutura/suture/tension.hpp>

#include <algorithm>
#include <cmath>

namespace sutura::suture {
namespace {

constexpr int kSpan = 0, kFriction = 1, kKnot = 2;
// Friction in several gripping holes is statically indeterminate for an inextensible
// thread. A small penalty picks the least-norm split, which is what equally compliant
// holes share; it is weighted far below the balance rows so it never trades balance.
constexpr double kFrictionRegularisation = 1e-5;

}  // namespace

void solveTension(const TensionProblem& p, TensionSolution& s, TensionWorkspace& ws) {
  const int m = static_cast<int>(p.span_direction_W.size());
  const int nodes = m + 1;
  s.tension.assign(m, 0.0);
  s.force_on_head_W.assign(m, Vec3::Zero());
  s.force_on_tail_W.assign(m, Vec3::Zero());
  s.friction.assign(nodes, 0.0);
  s.at_friction_limit.assign(nodes, 0);
  s.load_W.assign(nodes, Vec3::Zero());
  s.knot_bearing = 0.0;
  s.iterations = 0;
  s.converged = true;

  // Columns.
  ws.column_kind.clear();
  ws.column_index.clear();
  for (int k = 0; k < m; ++k)
    if (p.span_taut[k]) {
      ws.column_kind.push_back(kSpan);
      ws.column_index.push_back(k);
    }
  std::vector<double>& limit = ws.limit;
  limit.assign(nodes, 0.0);
  for (int c = 1; c < nodes; ++c) {
    if (c == m && p.knot_seated) {
      ws.column_kind.push_back(kKnot);
      ws.column_index.push_back(c);
      continue;
    }
    // The threshold bounds the tension difference; along d_c that is kappa * dT, with
    // kappa the mean cosine between d_c and the two spans (1 for a straight thread).
    const Vec3& d = p.hole_tangent_W[c];
    double kappa = p.span_direction_W[c - 1].dot(d);
    if (c < m) kappa = 0.5 * (kappa + p.span_direction_W[c].dot(d));
    limit[c] = std::max(0.0, kappa) * p.sliding_threshold[c];
    ws.column_kind.push_back(kFriction);
    ws.column_index.push_back(c);
  }
  const int cols = static_cast<int>(ws.column_kind.size());
  const int balance_rows = 3 + m;
  int friction_cols = 0;
  for (int j = 0; j < cols; ++j) friction_cols += ws.column_kind[j] == kFriction;
  const int rows = balance_rows + friction_cols;

  ws.A.setZero(rows, cols);
  ws.b.setZero(rows);
  ws.b.head<3>() = -p.external_force_W[0];
  for (int c = 1; c < nodes; ++c) ws.b[2 + c] = -p.external_force_W[c].dot(p.hole_tangent_W[c]);
  int reg_row = balance_rows;
  for (int j = 0; j < cols; ++j) {
    const int i = ws.column_index[j];
    switch (ws.column_kind[j]) {
      case kSpan: {
        const Vec3& e = p.span_direction_W[i];
        if (i == 0) ws.A.block<3, 1>(0, j) = e;                      // head is the needle: +T e
        else ws.A(2 + i, j) += e.dot(p.hole_tangent_W[i]);          // head is hole i: +T e . d_i
        ws.A(2 + i + 1, j) -= e.dot(p.hole_tangent_W[i + 1]);       // tail is hole i+1: -T e . d
        break;
      }
      case kFriction:
        ws.A(2 + i, j) = 1.0;  // the hole grips the thread toward its tail: +G d_c
        ws.A(reg_row++, j) = kFrictionRegularisation;
        break;
      case kKnot:
        ws.A(2 + i, j) = 1.0;  // the seated knot pushes the thread toward the tail
        break;
    }
  }

  // Outer active set on the friction upper bounds: a hole whose grip would exceed its
  // limit slips, so its friction is fixed at the limit (kinetic = static threshold) and
  // the rest is solved again; a fixed hole whose grip the balance would now rather
  // lower below its limit (its dual A_j . (b - A x) < 0: the KKT condition at an upper
  // bound fails) is let go again, one at a time. With full column rank the bounded
  // problem has one answer, so where this starts does not change it: the holes the last
  // solve held at their limit (by hole) start fixed, which takes a steady slide through
  // every hole from three NNLS solves to one.
  Eigen::VectorXd& full = ws.full;
  full.setZero(cols);
  std::vector<int>& free_cols = ws.free_cols;
  // Each NNLS guesses its positive set from the previous pass (the first: the last solve).
  ws.positive.assign(cols, 0);
  std::vector<char>& at_limit_before = ws.at_limit_before;
  at_limit_before.assign(cols, 0);
  for (int j = 0; j < cols; ++j)
    for (std::size_t q = 0; q < ws.last_kind.size(); ++q)
      if (ws.last_kind[q] == ws.column_kind[j] && ws.last_index[q] == ws.column_index[j]) {
        ws.positive[j] = ws.last_positive[q];
        at_limit_before[j] = ws.last_fixed[q];
        break;
      }
  auto solvePasses = [&](bool warm) {
    // A hole with no friction capacity never grips: its column is held at 0 throughout.
    ws.fixed.assign(cols, 0);
    for (int j = 0; j < cols; ++j)
      if (ws.column_kind[j] == kFriction)
        ws.fixed[j] = limit[ws.column_index[j]] <= 0.0 || (warm && at_limit_before[j]);
    const double release_tol = 1e-12 * std::max(1.0, ws.b.norm());
    const int max_passes = 3 * cols + 3;
    for (int pass = 0; pass < max_passes; ++pass) {
      ws.b_free = ws.b;
      free_cols.clear();
      for (int j = 0; j < cols; ++j) {
        if (ws.fixed[j]) ws.b_free -= ws.A.col(j) * limit[ws.column_index[j]];
        else free_cols.push_back(j);
      }
      const int nf = static_cast<int>(free_cols.size());
      ws.A_free.resize(rows, nf);
      for (int q = 0; q < nf; ++q) ws.A_free.col(q) = ws.A.col(free_cols[q]);
      ws.guess.resize(nf);
      for (int q = 0; q < nf; ++q) ws.guess[q] = ws.positive[free_cols[q]];
      const NnlsResult r = solveNnls(ws.A_free, ws.b_free, ws.x, ws.nnls, 1e-12, -1, ws.guess);
      s.iterations += r.iterations;
      s.converged = s.converged && r.converged;
      for (int j = 0; j < cols; ++j) full[j] = ws.fixed[j] ? limit[ws.column_index[j]] : 0.0;
      for (int q = 0; q < nf; ++q) {
        full[free_cols[q]] = ws.x[q];
        ws.positive[free_cols[q]] = ws.x[q] > 0.0;
      }
      bool changed = false;
      for (int q = 0; q < nf; ++q) {
        const int j = free_cols[q];
        if (ws.column_kind[j] == kFriction) {
          const double lim = limit[ws.column_index[j]];
          if (full[j] > lim * (1.0 + 1e-12) + 1e-15) {
            ws.fixed[j] = 1;
            changed = true;
          }
        }
      }
      if (changed) continue;
      // Release check: the most violated fixed hole with capacity, if any.
      ws.r_full = ws.b - ws.A * full;
      int release = -1;
      double worst = -release_tol;
      for (int j = 0; j < cols; ++j) {
        if (!ws.fixed[j] || !(limit[ws.column_index[j]] > 0.0)) continue;
        const double w = ws.A.col(j).dot(ws.r_full);
        if (w < worst) worst = w, release = j;
      }
      if (release < 0) return true;
      ws.fixed[release] = 0;
    }
    return false;
  };
  if (!solvePasses(true) && !solvePasses(false)) s.converged = false;

  ws.last_kind = ws.column_kind;
  ws.last_index = ws.column_index;
  ws.last_positive.resize(cols);
  ws.last_fixed.resize(cols);
  for (int j = 0; j < cols; ++j) {
    ws.last_positive[j] = !ws.fixed[j] && full[j] > 0.0;
    ws.last_fixed[j] = ws.fixed[j] && limit[ws.column_index[j]] > 0.0;
  }

  double r2 = 0.0;
  for (int r = 0; r < balance_rows; ++r) {
    double v = -ws.b[r];
    for (int j = 0; j < cols; ++j) v += ws.A(r, j) * full[j];
    r2 += v * v;
  }
  s.residual = std::sqrt(r2);
  for (int j = 0; j < cols; ++j) {
    const int i = ws.column_index[j];
    switch (ws.column_kind[j]) {
      case kSpan: s.tension[i] = full[j]; break;
      case kFriction:
        s.friction[i] = full[j];
        s.at_friction_limit[i] = ws.fixed[j] || full[j] >= limit[i] * (1.0 - 1e-9);
        break;
      case kKnot: s.knot_bearing = full[j]; break;
    }
  }
  for (int k = 0; k < m; ++k) {
    s.force_on_head_W[k] = s.tension[k] * p.span_direction_W[k];
    s.force_on_tail_W[k] = -s.force_on_head_W[k];
  }
  // Loads on the holders. The needle feels the first span's pull. A hole takes the
  // transverse part of everything acting on the thread there (its reaction is whatever
  // balances it) and, along the thread, exactly its grip plus the knot's bearing.
  if (m > 0) s.load_W[0] = s.force_on_head_W[0];
  for (int c = 1; c < nodes; ++c) {
    Vec3 on_thread = s.force_on_tail_W[c - 1] + p.external_force_W[c];
    if (c < m) on_thread += s.force_on_head_W[c];
    const Vec3& d = p.hole_tangent_W[c];
    const double grip = s.friction[c] + (c == m ? s.knot_bearing : 0.0);
    s.load_W[c] = on_thread - on_thread.dot(d) * d - grip * d;
  }
}

}  // namespace sutura::suture
