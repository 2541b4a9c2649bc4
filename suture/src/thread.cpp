#include <sutura/suture/thread.hpp>

#include <sutura/suture/ftl.hpp>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace sutura::suture {
namespace {

// A span whose chord is within this fraction of its thread is taut (straight): closer
// than that, the hanging shape's sag is below 2e-5 of the span and not worth a solve.
constexpr double kTautFraction = 1e-9;
// Slack (in links) within which a hole-to-hole span still counts as taut; see stage 4.
constexpr double kTautBandLinks = 0.3;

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

// Nodes strictly after arc s_a up to and including arc s_b, and the arc lengths from
// s_a to the first of them and from the last of them to s_b.
struct SpanNodes {
  int first = 0, count = 0;
  double first_length = 0.0, last_length = 0.0;
};
SpanNodes spanNodes(const SutureModel& m, double s_a, double s_b) {
  const double l = m.link_length;
  SpanNodes sn;
  sn.first = static_cast<int>(std::floor(s_a / l)) + 1;
  const int last = std::min(static_cast<int>(std::floor(s_b / l)), m.link_count);
  sn.count = std::max(0, last - sn.first + 1);
  sn.first_length = sn.count > 0 ? std::max(0.0, sn.first * l - s_a) : s_b - s_a;
  sn.last_length = sn.count > 0 ? std::max(0.0, s_b - last * l) : 0.0;
  return sn;
}

Event makeEvent(double time, EventKind kind, const Puncture& p, const Vec3& force_W, std::string detail) {
  Event e;
  e.time = time;
  e.kind = kind;
  e.where = p.id;
  e.point_W = p.point_W;
  e.force_W = force_W;
  e.detail = std::move(detail);
  return e;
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
  m.max_sliding_speed = def.max_sliding_speed;
  m.gravity = def.gravity;
  m.min_puncture_spacing = 3.0 * m.link_length;
  validate(m.contact);
  return m;
}

SutureState makeState(const SutureModel& model, const Vec3& p_needle_W, const Vec3& direction_W) {
  if (!p_needle_W.allFinite()) throw InputError("makeState::p_needle_W", "must be finite");
  if (!direction_W.allFinite() || direction_W.norm() < 1e-12)
    throw InputError("makeState::direction_W", "must be a finite non-zero vector");
  SutureState st;
  st.x_W.resize(3, model.nodeCount());
  const Vec3 d = direction_W.normalized();
  for (int i = 0; i < model.nodeCount(); ++i) st.x_W.col(i) = p_needle_W + (i * model.link_length) * d;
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
  // --- Input checks: bad input is the caller's error, reported before anything moves.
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

  st.x_backup_W = st.x_W;  // roll-back target if anything turns non-finite
  const double l = model.link_length;
  const int N = model.link_count;
  auto& P = st.punctures;
  st.time += in.dt;
  st.max_constraint_error = 0.0;

  // --- Stage 1: the holes follow the tissue.
  if (!in.puncture_points_W.empty())
    for (int c = 0; c < m; ++c) P[c].point_W = in.puncture_points_W[c];
  st.hole_link.resize(m);
  for (int c = 0; c < m; ++c) st.hole_link[c] = std::min(static_cast<int>(std::floor(P[c].s / l)), N - 1);
  std::vector<int>& link_before = st.link_before;
  link_before = st.hole_link;

  // Signed distance by which the needle point lies beyond the thread's reach (the
  // thread between the needle and the first hole); negative: that span has slack.
  auto overreach = [&]() { return m == 0 ? 0.0 : (in.needle_point_W - P[0].point_W).norm() - P[0].s; };

  // --- Stage 2: sliding, decided on the last step's friction state (interaction
  // phases run on the previous forces). The thread slides only as far as the needle
  // asks (its over-reach), no faster than max_sliding_speed, and only as far as the
  // thread behind the first hole can give: slack in spans, passed on through holes
  // that are also at their friction limit, and the free tail up to the knot.
  bool slid = false;
  bool starved = false;  // the slide stopped short of the needle's demand for want of thread behind
  st.was_sliding.resize(m);
  for (int c = 0; c < m; ++c) {
    st.was_sliding[c] = P[c].sliding;
    P[c].sliding = false;
  }
  std::vector<double>& slack = st.slack;
  std::vector<double>& supply = st.supply;
  slack.assign(m, 0.0);
  supply.assign(m, 0.0);
  for (int c = 0; c + 1 < m; ++c) {
    const double thread = P[c + 1].s - P[c].s;
    slack[c] = std::clamp(thread - (P[c + 1].point_W - P[c].point_W).norm(), 0.0,
                          std::max(0.0, thread - model.min_puncture_spacing));
  }
  // A hole gives thread if its grip was at the limit last step, or if the span behind it
  // has gone slack (the tissue moved its holes together) while the pull exceeds what
  // the grips up to it can hold: the tail side then carries nothing, and the massless
  // thread takes the slack up in this step instead of passing a step without tension.
  auto gives = [&](int c) {
    return P[c].at_friction_limit || (c + 1 < m && slack[c] > 0.0 && st.pull > (c + 1) * model.sliding_threshold);
  };
  if (m > 0 && overreach() > 0.0 && gives(0)) {
    supply[m - 1] = st.knot_seated ? 0.0 : std::max(0.0, model.knot_seat_arc - P[m - 1].s);
    for (int c = m - 2; c >= 0; --c) supply[c] = slack[c] + (gives(c + 1) ? supply[c + 1] : 0.0);
    const double demand = std::min(overreach(), model.max_sliding_speed * in.dt);
    // A grip behind that holds (not at its limit) cut the supply short: the pull must
    // win it. Once the knot is seated it, not a grip, holds the thread, and the pull
    // holds as it is while the tissue's motion opens the slack the slide takes up.
    int giving = 1;
    while (giving < m && gives(giving)) ++giving;
    starved = !st.knot_seated && supply[0] < demand && giving < m;
    double delta = std::min(demand, supply[0]);
    for (int c = 0; c < m && delta > 0.0; ++c) {
      P[c].s = std::min(P[c].s + delta, model.knot_seat_arc);
      P[c].sliding = true;
      slid = true;
      delta = std::max(0.0, delta - slack[c]);  // slack ahead of the next hole absorbs it first
    }
  }
  // The knot: the last hole's s stops at the seat; from then on pulling loads the tissue.
  if (m > 0 && !st.knot_seated && P[m - 1].s >= model.knot_seat_arc * (1.0 - 1e-12)) {
    P[m - 1].s = model.knot_seat_arc;
    st.knot_seated = true;
    events.push_back(makeEvent(st.time, EventKind::kKnotSeated, P[m - 1], Vec3::Zero(),
                               "knot reached puncture " + std::to_string(P[m - 1].id)));
  }
  for (int c = 0; c < m; ++c) {
    st.hole_link[c] = std::min(static_cast<int>(std::floor(P[c].s / l)), N - 1);
    if (st.hole_link[c] != link_before[c])
      // The constraint passes to the next suture node. s moved continuously, so span
      // lengths, and with them the tensions, are continuous across this.
      events.push_back(makeEvent(st.time, EventKind::kConstraintHandover, P[c], Vec3::Zero(),
                                 "puncture " + std::to_string(P[c].id) + ": link " + std::to_string(link_before[c]) +
                                     " -> " + std::to_string(st.hole_link[c])));
  }

  // --- Stage 3: pull. While the thread holds the needle back (and does not slide) the
  // user's pull raises the tension at tension_rate: N/s, so the force does not depend
  // on dt. While sliding meets the needle's demand the tension holds (kinetic friction
  // equals the threshold); so does a slide cut short by the knot. A slide that only
  // takes up slack in front of a grip that still holds rises, or the pull would stop
  // just short of that grip's threshold and the thread stall (it did, 2 mN short, for
  // 1.4 s of the suture scene). A slack needle span carries nothing.
  // The needle span, like the spans between holes (below), keeps its tension within
  // a band of slack one step's tissue motion can open: a hole drawn toward the needle
  // by the pull itself (an end sliding in its clamp) must not drop the pull to zero
  // for a step and saw the force.
  const double reach = overreach();
  const double needle_band = m == 0 ? 0.0 : std::max(P[0].s * kTautFraction, kTautBandLinks * l);
  if (m == 0 || !in.needle_held) st.pull = 0.0;
  else if ((!slid || starved) && reach > 1e-12 * model.total_length) st.pull += model.tension_rate * in.dt;
  else if (reach < -needle_band) st.pull = 0.0;
  st.needle_overreach = std::max(0.0, reach);

  // --- Stage 4: placement. Taut spans straight, slack spans hanging, the free tail
  // following its hole (FTL) and turning to hang.
  std::vector<char>& span_taut = st.problem.span_taut;
  std::vector<Vec3>& span_dir = st.problem.span_direction_W;
  span_taut.assign(m, 1);
  span_dir.assign(m, Vec3::UnitX());
  Vec3 x0 = in.needle_point_W;
  if (m > 0 && reach > 0.0) x0 = P[0].point_W + P[0].s * unitOr(in.needle_point_W - P[0].point_W, Vec3::UnitX());
  Vec3 tail_start = x0;
  double tail_arc = 0.0;
  // The free stretches (slack spans, the tail) the contact response may move.
  const bool contact = static_cast<bool>(in.detect_contacts);
  st.free_runs.clear();
  if (m == 0) {
    st.x_W.col(0) = x0;
  } else {
    st.x_W.col(0) = x0;
    for (int c = 0; c < m; ++c) {
      const Vec3 A = c == 0 ? x0 : P[c - 1].point_W;
      const double s_a = c == 0 ? 0.0 : P[c - 1].s;
      const Vec3& B = P[c].point_W;
      const SpanNodes sn = spanNodes(model, s_a, P[c].s);
      const double thread = P[c].s - s_a, rho = (B - A).norm();
      span_dir[c] = unitOr(B - A, Vec3::UnitX());
      // A span between two holes stays taut within a band of slack that the tissue's
      // motion under the span's own tension opens in one step (its holes are solved
      // with the tensions as dead loads): dropping the tension for that step would
      // let the tissue spring back and the span alternate taut / slack every step.
      const double band = c == 0 ? needle_band : std::max(thread * kTautFraction, kTautBandLinks * l);
      if (sn.count == 0 || rho >= thread - band) {
        const double short_by = placeStraightSpan(st.x_W, sn.first, sn.count, A, B, sn.first_length, l, sn.last_length);
        st.max_constraint_error = std::max(st.max_constraint_error, short_by);
        P[c].catenary_W.setZero();
      } else {
        span_taut[c] = 0;
        const CatenaryResult r = placeHangingSpan(st.x_W, sn.first, sn.count, A, B, sn.first_length, l,
                                                  sn.last_length, model.gravity, P[c].catenary_W);
        if (!r.converged) ++st.warning_count;
        st.max_constraint_error = std::max(st.max_constraint_error, r.closure_error);
        if (contact) st.free_runs.push_back({sn.first, sn.count, A, B, sn.first_length, sn.last_length, true});
      }
    }
    tail_start = P[m - 1].point_W;
    tail_arc = P[m - 1].s;
  }
  {
    const SpanNodes tail = spanNodes(model, tail_arc, model.total_length);
    const double g = model.gravity.norm();
    followTheLeader(st.x_W, tail.first, tail.count, tail_start, tail.first_length, l,
                    g > 0.0 ? Vec3(model.gravity / g) : Vec3::Zero(),
                    g > 0.0 ? 1.0 - std::exp(-in.dt / model.tail_relax_time) : 0.0);
    if (contact && tail.count > 0)
      st.free_runs.push_back({tail.first, tail.count, tail_start, Vec3::Zero(), tail.first_length, 0.0, false});
  }
  if (st.max_constraint_error > 1e-9 * model.total_length) ++st.warning_count;

  // --- Stage 4b: thread-tissue contact, on the placed nodes (thread_contact.hpp).
  // Before the tangents and tensions, which then see the thread where it lies.
  st.contact = ThreadContactReport{};
  if (contact) {
    in.detect_contacts(st.x_W, st.contacts);
    st.contact = respondToContacts(model.contact, model.thread_radius, l, st.free_runs, st.x_backup_W, st.x_W,
                                   st.contacts, in.detect_contacts);
    if (st.contact.taut_contacts > 0) ++st.taut_contact_steps, ++st.warning_count;
    if (!st.contact.resolved) ++st.unresolved_contact_steps, ++st.warning_count;
  }

  // Tangent of the thread in each hole: the bisector of the directions it arrives and
  // leaves along (for the last hole, the arriving one: its tail carries no tension and
  // a seated knot bears along the arriving thread).
  st.hole_tangent_W.resize(m);
  for (int c = 0; c < m; ++c) {
    const Vec3& p = P[c].point_W;
    // A point on the thread at least a tenth of a link before / after the hole.
    const double s = P[c].s;
    const int before = std::clamp(static_cast<int>(std::floor((s - 0.1 * l) / l)), 0, N);
    const Vec3 e_in = span_taut[c] ? span_dir[c] : unitOr(p - st.x_W.col(before), span_dir[c]);
    Vec3 d = e_in;
    if (c + 1 < m) {
      const int after = std::clamp(static_cast<int>(std::ceil((s + 0.1 * l) / l)), 0, N);
      const Vec3 e_out = span_taut[c + 1] ? span_dir[c + 1] : unitOr(st.x_W.col(after) - p, span_dir[c + 1]);
      d = unitOr(e_in + e_out, e_in);
    }
    st.hole_tangent_W[c] = d;
  }

  // --- Stage 5: tension (Algorithm 1).
  TensionProblem& pr = st.problem;
  pr.external_force_W.assign(m + 1, Vec3::Zero());
  pr.hole_tangent_W.assign(m + 1, Vec3::Zero());
  pr.sliding_threshold.assign(m + 1, model.sliding_threshold);
  pr.knot_seated = st.knot_seated;
  for (int c = 0; c < m; ++c) {
    pr.hole_tangent_W[c + 1] = st.hole_tangent_W[c];
    if (!in.puncture_forces_W.empty()) pr.external_force_W[c + 1] = in.puncture_forces_W[c];
  }
  if (m > 0) {
    if (!span_taut[0]) st.pull = 0.0;
    // The user pulls the needle away from the first hole, along the span.
    pr.external_force_W[0] = -st.pull * span_dir[0] + in.needle_force_W;
  }
  solveTension(pr, st.tension, st.workspace);
  for (int c = 0; c < m; ++c) P[c].at_friction_limit = st.tension.at_friction_limit[c + 1];

  // --- Stage 6: events, and the never-NaN guarantee.
  // kSliding marks the start of sliding through a hole, not every step of it.
  for (int c = 0; c < m; ++c)
    if (P[c].sliding && !st.was_sliding[c])
      events.push_back(makeEvent(st.time, EventKind::kSliding, P[c], st.tension.load_W[c + 1], "started sliding"));
  if (!st.x_W.allFinite() || !std::isfinite(st.tension.residual)) {
    st.x_W = st.x_backup_W;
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
  const int m = static_cast<int>(st.punctures.size());
  out.polyline_W.resize(3, model.nodeCount() + m);
  out.segment_tension.clear();
  const bool have_tension = static_cast<int>(st.tension.tension.size()) == m;
  int col = 0, node = 0;
  for (int c = 0; c <= m; ++c) {
    // Nodes before hole c (or to the end), then the hole itself.
    const double s_end = c < m ? st.punctures[c].s : model.total_length * 2.0;
    const double T = c < m && have_tension ? st.tension.tension[c] : 0.0;
    while (node <= model.link_count && node * model.link_length <= s_end) {
      if (col > 0) out.segment_tension.push_back(T);
      out.polyline_W.col(col++) = st.x_W.col(node++);
    }
    if (c < m) {
      out.segment_tension.push_back(T);
      out.polyline_W.col(col++) = st.punctures[c].point_W;
    }
  }
  out.polyline_W.conservativeResize(3, col);
}

}  // namespace sutura::suture
