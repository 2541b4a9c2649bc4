#include <sutura/suture/thread.hpp>

#include <sutura/suture/ftl.hpp>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace sutura::suture {
namespace {

// A span whose chord is within this fraction of its thread is taut (straight): closer
// than this the hanging shape's sag is below 1e-4.5 of the span and not worth a solve.
constexpr double kTautFraction = 1e-9;

std::string str(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

Vec3 unitOr(const Vec3& v, const Vec3& fallback) {
  const double n = v.norm();
  return n > 1e-300 ? Vec3(v / n) : fallback;
}

// Link through each hole and its direction. The link's direction bisects the chords to
// the neighbouring constraint points (the direction a taut thread takes through the
// hole); the last hole's link continues its incoming chord.
void holeFrames(const SutureModel& model, SutureState& st, const Vec3& p_needle_W) {
  const int m = static_cast<int>(st.punctures.size());
  st.hole_link.resize(m);
  st.hole_frac.resize(m);
  st.hole_tangent_W.resize(m);
  const double l = model.link_length;
  for (int c = 0; c < m; ++c) {
    const double s = st.punctures[c].s;
    const int j = std::clamp(static_cast<int>(std::floor(s / l)), 0, model.link_count - 1);
    st.hole_link[c] = j;
    st.hole_frac[c] = s / l - j;
    const Vec3& p = st.punctures[c].point_W;
    const Vec3 prev = c == 0 ? p_needle_W : st.punctures[c - 1].point_W;
    const Vec3 old_dir = unitOr(st.x_W.col(j + 1) - st.x_W.col(j), Vec3::UnitX());
    const Vec3 e_in = unitOr(p - prev, old_dir);
    Vec3 d = e_in;
    if (c + 1 < m) d = unitOr(e_in + unitOr(st.punctures[c + 1].point_W - p, e_in), e_in);
    st.hole_tangent_W[c] = d;
  }
}

// Needle-side node of hole c's link: where the span arriving at the hole ends.
Vec3 holeEntry(const SutureModel& model, const SutureState& st, int c) {
  return st.punctures[c].point_W - st.hole_frac[c] * model.link_length * st.hole_tangent_W[c];
}

// Signed distance (m) by which the needle point lies beyond the reach of the thread
// between the needle and the first hole (negative: the needle span has slack).
double needleOverreach(const SutureModel& model, const SutureState& st, const Vec3& p_needle_W) {
  if (st.punctures.empty()) return 0.0;
  const int j = st.hole_link[0];
  if (j == 0) return (st.punctures[0].point_W - p_needle_W).norm() - st.punctures[0].s;
  return (p_needle_W - holeEntry(model, st, 0)).norm() - j * model.link_length;
}

struct SpanPlacement {
  bool taut = true;
  double miss = 0.0;  // m, how far the span's end lands from where it was asked to
  bool shape_converged = true;
};

// Places span nodes first..first+n from x_W.col(first) toward p_b_W.
SpanPlacement placeSpan(const SutureModel& model, SutureState& st, int first, int n, const Vec3& p_b_W,
                        Vec3& catenary_W) {
  SpanPlacement out;
  const double l = model.link_length;
  const Vec3 a = st.x_W.col(first);
  // Always on: two holes on one link would make the chain's indices overlap.
  if (n < 0) throw std::logic_error("suture: two punctures share a link (spacing below 3 links)");
  if (n == 0) {
    out.miss = (p_b_W - a).norm();
    return out;
  }
  const double rho = (p_b_W - a).norm();
  if (n == 1 || rho >= n * l * (1.0 - kTautFraction)) {
    placeStraightSpan(st.x_W, first, n, a, p_b_W, l);
    out.miss = (st.x_W.col(first + n) - p_b_W).norm();
    catenary_W.setZero();
    return out;
  }
  out.taut = false;
  const CatenaryResult r = placeHangingSpan(st.x_W, first, n, a, p_b_W, l, model.gravity, catenary_W);
  out.shape_converged = r.converged;
  out.miss = r.closure_error;
  return out;
}

}  // namespace

SutureModel makeModel(const SutureDef& def) {
  validate(def);
  SutureModel m;
  m.link_count = def.link_count;
  m.link_length = def.link_length > 0.0 ? def.link_length : def.total_length / def.link_count;
  m.total_length = m.link_length * def.link_count;
  m.thread_radius = def.thread_radius;
  m.knot_size = def.knot_size;
  m.knot_seat_arc = m.total_length - 0.5 * def.knot_size;
  m.sliding_threshold = def.sliding_threshold;
  m.tension_rate = def.tension_rate;
  m.tail_relax_time = def.tail_relax_time;
  m.gravity = def.gravity;
  m.min_puncture_spacing = 3.0 * m.link_length;
  return m;
}

SutureState makeState(const SutureModel& model, const Vec3& p_needle_W, const Vec3& direction_W) {
  if (!p_needle_W.allFinite()) throw InputError("makeState::p_needle_W", "must be finite");
  if (!direction_W.allFinite() || direction_W.norm() < 1e-12)
    throw InputError("makeState::direction_W", "must be a finite non-zero vector");
  SutureState st;
  st.x_W.resize(3, model.nodeCount());
  const Vec3 d = direction_W.normalized();
  st.x_W.col(0) = p_needle_W;
  for (int i = 1; i < model.nodeCount(); ++i) st.x_W.col(i) = st.x_W.col(i - 1) + model.link_length * d;
  return st;
}

int addPuncture(const SutureModel& model, SutureState& st, const Vec3& point_W, double s) {
  if (!point_W.allFinite()) throw InputError("addPuncture::point_W", "must be finite");
  if (!std::isfinite(s) || s < 0.0 || s >= model.knot_seat_arc)
    throw InputError("addPuncture::s", "must be in [0, " + str(model.knot_seat_arc) + ") m, got " + str(s));
  for (const Puncture& p : st.punctures)
    if (std::abs(p.s - s) < model.min_puncture_spacing)
      throw InputError("addPuncture::s", "is " + str(s) + " m, within " + str(model.min_puncture_spacing) +
                                             " m (3 links) of puncture " + std::to_string(p.id) + " at " + str(p.s));
  if (st.knot_seated && s > st.punctures.back().s)
    throw InputError("addPuncture::s", "lies beyond the seated knot's puncture");
  Puncture p;
  p.id = st.next_puncture_id++;
  p.s = s;
  p.point_W = point_W;
  auto it = std::upper_bound(st.punctures.begin(), st.punctures.end(), s,
                             [](double v, const Puncture& q) { return v < q.s; });
  st.punctures.insert(it, p);
  return p.id;
}

void step(const SutureModel& model, SutureState& st, const SutureInput& in, std::vector<Event>& events) {
  // --- Input checks (bad input is the caller's error, reported before anything moves).
  if (!std::isfinite(in.dt) || in.dt <= 0.0) throw InputError("SutureInput::dt", "must be positive, got " + str(in.dt));
  if (!in.needle_point_W.allFinite()) throw InputError("SutureInput::needle_point_W", "must be finite");
  if (!in.needle_force_W.allFinite()) throw InputError("SutureInput::needle_force_W", "must be finite");
  const int m = static_cast<int>(st.punctures.size());
  if (!in.puncture_points_W.empty() && static_cast<int>(in.puncture_points_W.size()) != m)
    throw InputError("SutureInput::puncture_points_W", "has " + std::to_string(in.puncture_points_W.size()) +
                                                           " points for " + std::to_string(m) + " punctures");
  if (!in.puncture_forces_W.empty() && static_cast<int>(in.puncture_forces_W.size()) != m)
    throw InputError("SutureInput::puncture_forces_W", "has " + std::to_string(in.puncture_forces_W.size()) +
                                                           " forces for " + std::to_string(m) + " punctures");
  for (int c = 0; c < m; ++c) {
    if (!in.puncture_points_W.empty() && !in.puncture_points_W[c].allFinite())
      throw InputError("SutureInput::puncture_points_W", "point " + std::to_string(c) + " is not finite");
    if (!in.puncture_forces_W.empty() && !in.puncture_forces_W[c].allFinite())
      throw InputError("SutureInput::puncture_forces_W", "force " + std::to_string(c) + " is not finite");
  }

  const Points3 x_before = st.x_W;  // for roll-back if anything turns non-finite
  const double l = model.link_length;
  const int N = model.link_count;
  st.time += in.dt;
  st.max_constraint_error = 0.0;

  // --- Stage 1: holes follow the tissue.
  for (int c = 0; c < m; ++c)
    if (!in.puncture_points_W.empty()) st.punctures[c].point_W = in.puncture_points_W[c];
  holeFrames(model, st, in.needle_point_W);

  // --- Stage 2: sliding, decided on the last step's friction state (the interaction
  // phases run on the previous forces). The thread slides only as far as the needle
  // asks (its over-reach) and only as far as the thread behind the first hole can give:
  // slack in spans whose far hole is not gripping, and the free tail up to the knot.
  std::vector<double> slack(std::max(0, m - 1), 0.0);
  std::vector<int> link_before(m);
  for (int c = 0; c < m; ++c) link_before[c] = st.hole_link[c];
  double overreach = needleOverreach(model, st, in.needle_point_W);
  for (int c = 0; c < m; ++c) st.punctures[c].sliding = false;
  if (m > 0 && overreach > 0.0 && st.punctures[0].at_friction_limit) {
    for (int c = 0; c + 1 < m; ++c) {
      const int n = st.hole_link[c + 1] - st.hole_link[c] - 1;
      const double chord = (st.x_W.col(st.hole_link[c + 1]) - st.x_W.col(st.hole_link[c] + 1)).norm();
      const double thread = st.punctures[c + 1].s - st.punctures[c].s;
      slack[c] = std::clamp(std::min(n * l - chord, thread - model.min_puncture_spacing), 0.0, thread);
    }
    std::vector<double> supply(m, 0.0);
    supply[m - 1] = st.knot_seated ? 0.0 : std::max(0.0, model.knot_seat_arc - st.punctures[m - 1].s);
    for (int c = m - 2; c >= 0; --c)
      supply[c] = slack[c] + (st.punctures[c + 1].at_friction_limit ? supply[c + 1] : 0.0);
    double delta = std::min(overreach, supply[0]);
    for (int c = 0; c < m && delta > 0.0; ++c) {
      Puncture& p = st.punctures[c];
      p.s = std::min(p.s + delta, model.knot_seat_arc);
      p.sliding = true;
      if (c + 1 < m) delta = std::max(0.0, delta - slack[c]);
    }
  }
  // Knot: the last hole's s stops at the seat; from then on pulling loads the tissue.
  if (m > 0 && !st.knot_seated && st.punctures[m - 1].s >= model.knot_seat_arc * (1.0 - 1e-12)) {
    st.punctures[m - 1].s = model.knot_seat_arc;
    st.knot_seated = true;
    Event e;
    e.time = st.time;
    e.kind = EventKind::kKnotSeated;
    e.where = st.punctures[m - 1].id;
    e.point_W = st.punctures[m - 1].point_W;
    e.detail = "knot reached puncture " + std::to_string(e.where);
    events.push_back(e);
  }
  holeFrames(model, st, in.needle_point_W);
  for (int c = 0; c < m; ++c) {
    if (st.hole_link[c] != link_before[c]) {
      // The constraint passes to the next suture node. s moved continuously, so span
      // lengths, and with them tensions, are continuous across this.
      Event e;
      e.time = st.time;
      e.kind = EventKind::kConstraintHandover;
      e.where = st.punctures[c].id;
      e.point_W = st.punctures[c].point_W;
      e.detail = "puncture " + std::to_string(e.where) + ": link " + std::to_string(link_before[c]) + " -> " +
                 std::to_string(st.hole_link[c]);
      events.push_back(e);
    }
  }

  // --- Stage 3: pull. While the thread holds the needle back the user's pull raises
  // the tension at tension_rate (N/s, so independent of dt). While the needle's demand
  // is met by sliding the tension holds (kinetic friction). A slack needle span
  // carries nothing.
  overreach = needleOverreach(model, st, in.needle_point_W);
  const double reach_tol = 1e-12 * std::max(l, model.total_length);
  if (m == 0) {
    st.pull = 0.0;
  } else if (overreach > reach_tol) {
    st.pull += model.tension_rate * in.dt;
  } else if (overreach < -kTautFraction * std::max(1, st.hole_link[0]) * l - reach_tol) {
    st.pull = 0.0;
  }
  st.needle_overreach = std::max(0.0, overreach);

  // --- Stage 4: placement.
  std::vector<char> span_taut(m, 1);
  if (m == 0) {
    followTheLeader(st.x_W, 0, N, in.needle_point_W, l);
  } else {
    const int j0 = st.hole_link[0];
    const Vec3 entry0 = holeEntry(model, st, 0);
    Vec3 x0 = in.needle_point_W;
    if (j0 == 0) x0 = entry0;  // the needle's tail is on the hole's own link
    else if (overreach > 0.0) x0 = entry0 + j0 * l * unitOr(in.needle_point_W - entry0, -st.hole_tangent_W[0]);
    st.x_W.col(0) = x0;
    for (int c = 0; c < m; ++c) {
      const int first = c == 0 ? 0 : st.hole_link[c - 1] + 1;
      const int j = st.hole_link[c];
      const SpanPlacement sp = placeSpan(model, st, first, j - first, holeEntry(model, st, c), st.punctures[c].catenary_W);
      span_taut[c] = sp.taut;
      if (!sp.shape_converged) ++st.warning_count;
      // The hole's own link, straight through the hole.
      st.x_W.col(j + 1) = st.x_W.col(j) + l * st.hole_tangent_W[c];
      const double miss =
          (st.x_W.col(j) + st.hole_frac[c] * l * st.hole_tangent_W[c] - st.punctures[c].point_W).norm();
      st.max_constraint_error = std::max(st.max_constraint_error, miss);
    }
    // Free tail beyond the last hole: follow the leader, then hang.
    const int tail = st.hole_link[m - 1] + 1;
    if (tail < N) followTheLeader(st.x_W, tail, N, st.x_W.col(tail), l);
  }
  {
    const int tail = m == 0 ? 0 : st.hole_link[m - 1] + 1;
    const double g = model.gravity.norm();
    if (tail < N && g > 0.0)
      relaxTowardGravity(st.x_W, tail, N, model.gravity / g, 1.0 - std::exp(-in.dt / model.tail_relax_time), l);
  }
  if (st.max_constraint_error > 1e-9 * model.total_length) ++st.warning_count;

  // --- Stage 5: tension (Algorithm 1).
  TensionProblem& pr = st.problem;
  pr.span_direction_W.resize(m);
  pr.span_taut.assign(span_taut.begin(), span_taut.end());
  pr.external_force_W.assign(m + 1, Vec3::Zero());
  pr.hole_tangent_W.resize(m + 1);
  pr.sliding_threshold.assign(m + 1, model.sliding_threshold);
  pr.knot_seated = st.knot_seated;
  for (int c = 0; c < m; ++c) {
    const int first = c == 0 ? 0 : st.hole_link[c - 1] + 1;
    const int j = st.hole_link[c];
    // A span's tension acts along its straight chord; for a zero-link span along the hole.
    pr.span_direction_W[c] = unitOr(st.x_W.col(j) - st.x_W.col(first), st.hole_tangent_W[c]);
    pr.hole_tangent_W[c + 1] = st.hole_tangent_W[c];
    if (!in.puncture_forces_W.empty()) pr.external_force_W[c + 1] = in.puncture_forces_W[c];
  }
  if (m > 0) {
    if (!span_taut[0]) st.pull = 0.0;
    pr.external_force_W[0] = -st.pull * pr.span_direction_W[0] + in.needle_force_W;
  }
  solveTension(pr, st.tension, st.workspace);
  for (int c = 0; c < m; ++c) st.punctures[c].at_friction_limit = st.tension.at_friction_limit[c + 1];

  // --- Stage 6: events and the never-NaN guarantee.
  for (int c = 0; c < m; ++c) {
    if (st.punctures[c].sliding) {
      Event e;
      e.time = st.time;
      e.kind = EventKind::kSliding;
      e.where = st.punctures[c].id;
      e.point_W = st.punctures[c].point_W;
      e.force_W = st.tension.load_W[c + 1];
      e.detail = "s = " + str(st.punctures[c].s);
      events.push_back(e);
    }
  }
  if (!st.x_W.allFinite() || !std::isfinite(st.tension.residual)) {
    st.x_W = x_before;
    st.pull = 0.0;
    Event e;
    e.time = st.time;
    e.kind = EventKind::kInstability;
    e.detail = "suture state became non-finite; rolled back to the previous step";
    events.push_back(e);
  }
}

Vec3 feedbackForce(const SutureState& st) {
  if (st.tension.load_W.empty()) return Vec3::Zero();
  return st.tension.load_W[0];
}

void renderData(const SutureModel& model, const SutureState& st, RenderData& out) {
  out.polyline_W = st.x_W;
  out.link_tension.assign(model.link_count, 0.0);
  const int m = static_cast<int>(st.punctures.size());
  if (static_cast<int>(st.tension.tension.size()) != m || static_cast<int>(st.hole_link.size()) != m) return;
  for (int c = 0; c < m; ++c) {
    const int first = c == 0 ? 0 : st.hole_link[c - 1] + 1;
    const int j = st.hole_link[c];
    for (int i = first; i < j; ++i) out.link_tension[i] = st.tension.tension[c];
    // The hole's link carries the tension on both sides; show their mean.
    const double after = c + 1 < m ? st.tension.tension[c + 1] : (st.knot_seated ? st.tension.tension[c] : 0.0);
    out.link_tension[j] = 0.5 * (st.tension.tension[c] + after);
  }
}

}  // namespace sutura::suture
