#include <sutura/suture/scenes.hpp>

namespace sutura::suture {

SutureScene straightStitch(const SutureDef& def, const std::vector<double>& hole_arcs, double dt) {
  SutureScene sc{makeModel(def), {}, {}};
  sc.state = makeState(sc.model, Vec3::Zero(), Vec3::UnitX());
  for (double s : hole_arcs) addPuncture(sc.model, sc.state, Vec3(s, 0.0, 0.0), s);
  sc.input.dt = dt;
  sc.input.needle_point_W = Vec3::Zero();
  for (const Puncture& p : sc.state.punctures) sc.input.puncture_points_W.push_back(p.point_W);
  std::vector<Event> events;
  step(sc.model, sc.state, sc.input, events);
  return sc;
}

SutureScene runningStitch(double dt) {
  SutureDef def;  // 100 links of 1 mm, 4-0 defaults
  SutureScene sc{makeModel(def), {}, {}};
  sc.state = makeState(sc.model, Vec3(0.0, 0.0, 0.02), Vec3(1.0, 0.0, -1.0));
  // Holes alternate between the two lips of an incision along x (y = +-2 mm), each pair
  // 4 mm apart along x; the thread between them has 3 mm more than the chord: slack.
  const double lip = 2e-3;
  double s = 0.02;
  Vec3 prev(0.0, 0.0, 0.0);
  for (int c = 0; c < 4; ++c) {
    const Vec3 p(4e-3 * c, c % 2 == 0 ? lip : -lip, 0.0);
    if (c > 0) s += (p - prev).norm() + 3e-3;
    addPuncture(sc.model, sc.state, p, s);
    prev = p;
  }
  sc.input.dt = dt;
  sc.input.needle_point_W = Vec3(-5e-3, 0.0, 0.015);
  for (const Puncture& p : sc.state.punctures) sc.input.puncture_points_W.push_back(p.point_W);
  std::vector<Event> events;
  step(sc.model, sc.state, sc.input, events);
  return sc;
}

}  // namespace sutura::suture
