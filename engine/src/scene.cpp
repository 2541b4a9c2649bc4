// Scene loading: JSON text -> SceneDef, and the checks every SceneDef passes
// before a world is built from it. The format is in docs/scene-format.md.
//
// Parsing runs in two passes. The reader walks the JSON document and fills a
// SceneDef, rejecting malformed text, wrong types, unknown fields and bad enum
// names. The checker then applies the semantic limits (positive stiffness,
// sane time step, ...). The checker is shared with validate(const SceneDef&),
// so a def built in code passes exactly the checks a scene file does; only the
// naming of fields differs (JSON pointers here, "SceneDef::loads[2].force"
// there).
#include <sutura/engine/scene.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <limits>
#include <set>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

namespace sutura {

const char* toString(ModelKind kind) {
  switch (kind) {
    case ModelKind::kSurface: return "surface";
    case ModelKind::kLocalized: return "lr";
    case ModelKind::kHybrid: return "hybrid";
  }
  return "unknown";
}

namespace {

using nlohmann::json;

// ---------------------------------------------------------------------------
// Text helpers

std::string formatNumber(double value) {
  if (std::isnan(value)) return "nan";
  if (std::isinf(value)) return value > 0 ? "inf" : "-inf";
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, value);
  return std::string(buffer, result.ptr);
}

std::string formatVec3(const Vec3& v) {
  return "[" + formatNumber(v.x()) + ", " + formatNumber(v.y()) + ", " + formatNumber(v.z()) + "]";
}

// Cuts a string for an error message without splitting a UTF-8 sequence.
std::string truncated(const std::string& text, std::size_t max_bytes = 64) {
  if (text.size() <= max_bytes) return text;
  std::size_t end = max_bytes;
  while (end > 0 && (static_cast<unsigned char>(text[end]) & 0xC0) == 0x80) --end;
  return text.substr(0, end) + "...";
}

// Built by appending: GCC 12 warns falsely (-Wrestrict) on "literal" + string&&.
std::string quotedText(const std::string& text) {
  std::string quoted = "\"";
  quoted += truncated(text);
  quoted += '"';
  return quoted;
}

// A JSON value as it appears in an error message. Containers are named, not
// dumped: dumping recurses, and a hostile document can nest a million deep.
std::string describe(const json& value) {
  switch (value.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return value.get<bool>() ? "true" : "false";
    case json::value_t::string: return "the string " + quotedText(value.get_ref<const std::string&>());
    case json::value_t::number_integer: return std::to_string(value.get<std::int64_t>());
    case json::value_t::number_unsigned: return std::to_string(value.get<std::uint64_t>());
    case json::value_t::number_float: return formatNumber(value.get<double>());
    case json::value_t::array: return "an array of " + std::to_string(value.size()) + " elements";
    case json::value_t::object: return "an object";
    case json::value_t::binary: return "binary data";
    case json::value_t::discarded: return "a discarded value";
  }
  return "an unknown value";
}

// RFC 6901: '~' and '/' inside a reference token are escaped as ~0 and ~1.
std::string escapePointerToken(std::string_view token) {
  std::string escaped;
  escaped.reserve(token.size());
  for (const char c : token) {
    if (c == '~') escaped += "~0";
    else if (c == '/') escaped += "~1";
    else escaped += c;
  }
  return escaped;
}

std::string joinNames(std::initializer_list<const char*> names) {
  std::string text;
  for (const char* name : names) {
    if (!text.empty()) text += ", ";
    text += name;
  }
  return text;
}

// Levenshtein distance, for "did you mean" hints on unknown fields.
std::size_t editDistance(std::string_view a, std::string_view b) {
  std::vector<std::size_t> row(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    std::size_t diagonal = row[0];
    row[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t above = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = above;
    }
  }
  return row[b.size()];
}

// The message of an InputError without its "where: " prefix.
std::string messageOf(const InputError& error) {
  const std::string what = error.what();
  const std::string prefix = error.where() + ": ";
  return what.compare(0, prefix.size(), prefix) == 0 ? what.substr(prefix.size()) : what;
}

// ---------------------------------------------------------------------------
// Field names for the checker: JSON pointers for parsed scenes, C++ member
// paths for defs built in code.

class FieldPath {
 public:
  static FieldPath jsonPointer() { return FieldPath(true, ""); }
  static FieldPath member(std::string root) { return FieldPath(false, std::move(root) + "::"); }

  FieldPath field(std::string_view name) const {
    if (pointer_) return FieldPath(true, path_ + "/" + std::string(name));
    const bool at_root = path_.ends_with("::");
    return FieldPath(false, path_ + (at_root ? "" : ".") + std::string(name));
  }
  FieldPath index(std::size_t i) const {
    return FieldPath(pointer_, path_ + (pointer_ ? "/" + std::to_string(i) : "[" + std::to_string(i) + "]"));
  }
  // TissueDef::vessel is "tissue": {"mesh": {"vessel": ...}} in JSON.
  FieldPath vessel() const { return pointer_ ? field("mesh").field("vessel") : field("vessel"); }

  const std::string& str() const { return path_; }

 private:
  FieldPath(bool pointer, std::string path) : pointer_(pointer), path_(std::move(path)) {}
  bool pointer_;
  std::string path_;
};

// ---------------------------------------------------------------------------
// Semantic checks, shared by parseScene and validate(const SceneDef&).

// More steps than this is a unit mistake (a duration in ms, a step in us),
// and would run for days: 10^9 frames of 1 ms is 11.6 simulated days.
constexpr double kMaxStepCount = 1.0e9;
// One frame longer than this is not a real-time step; it is almost always a
// time step typed in milliseconds.
constexpr double kMaxTimeStep = 0.1;

void checkFinite(double value, const FieldPath& where, std::string_view unit) {
  if (!std::isfinite(value))
    throw InputError(where.str(), "must be a finite number, got " + formatNumber(value) +
                                      (unit.empty() ? "" : " " + std::string(unit)));
}

void checkNonNegative(double value, const FieldPath& where, std::string_view unit) {
  checkFinite(value, where, unit);
  if (!(value >= 0.0))
    throw InputError(where.str(), "must be >= 0, got " + formatNumber(value) +
                                      (unit.empty() ? "" : " " + std::string(unit)));
}

void checkFiniteVec3(const Vec3& v, const FieldPath& where) {
  if (!v.allFinite()) throw InputError(where.str(), "must be finite, got " + formatVec3(v));
}

void checkVessel(const tissue::VesselDef& vessel, const FieldPath& where) {
  try {
    tissue::validate(vessel);
  } catch (const InputError& error) {
    // tissue::validate(VesselDef) names fields "vessel.<member>": re-root them.
    std::string field = error.where();
    const std::string prefix = "vessel.";
    if (field.compare(0, prefix.size(), prefix) == 0) field = field.substr(prefix.size());
    throw InputError(where.field(field).str(), messageOf(error));
  }
}

// A sliding clamp moves rigidly pinned vertices between steps. The hybrid moves
// them with its clamped centerline end (LocalizedBody::moveClamped); the LR body
// holds every unsimulated vertex where it is, and a cut renumbers vertices, so
// both are refused rather than silently ignoring the clamp.
void checkSlide(const SceneDef& scene, std::size_t index, const FieldPath& where) {
  const PinDef& pin = scene.tissue.pins[index];
  const FieldPath at = where.field("slide");
  tissue::validate(*pin.slide, at.str());
  if (pin.stiffness)
    throw InputError(at.str(), "a sliding clamp holds its vertices rigidly; remove \"stiffness\" (soft pins cannot slide)");
  if (scene.tissue.model == ModelKind::kLocalized)
    throw InputError(at.str(), "sliding clamps are supported on the \"surface\" and \"hybrid\" tissue models, not \"" +
                                   std::string(toString(scene.tissue.model)) + "\"");
  if (scene.cutting) throw InputError(at.str(), "sliding clamps and cutting in one scene are not supported yet");
  // The solve moves a pinned node at its velocity only in backward Euler's single
  // substep (tissue/clamp.hpp); elsewhere the clamp's nodes would lag it.
  const tissue::IntegratorDef& integrator = scene.tissue.integrator;
  if (integrator.kind == tissue::IntegratorKind::kSymplecticEuler || integrator.substeps != 1)
    throw InputError(at.str(), "sliding clamps need an implicit integrator with \"substeps\": 1 (got " +
                                   std::string(tissue::toString(integrator.kind)) + ", " + std::to_string(integrator.substeps) +
                                   " substeps)");
}

void checkPin(const PinDef& pin, const FieldPath& where) {
  if (pin.stiffness) {
    const double k = *pin.stiffness;
    if (!std::isfinite(k) || !(k > 0.0))
      throw InputError(where.field("stiffness").str(), "a soft pin's stiffness must be finite and > 0 N/m, got " + formatNumber(k) + " N/m");
  }
  switch (pin.kind) {
    case PinDef::Kind::kEnds:
      checkNonNegative(pin.end_extent, where.field("end_extent"), "m");
      return;
    case PinDef::Kind::kVertices:
      if (pin.vertices.empty())
        throw InputError(where.field("vertices").str(), "a \"vertices\" pin needs at least one vertex");
      for (std::size_t i = 0; i < pin.vertices.size(); ++i) {
        if (pin.vertices[i] < 0)
          throw InputError(where.field("vertices").index(i).str(),
                           "vertex index must be >= 0, got " + std::to_string(pin.vertices[i]));
      }
      return;
    case PinDef::Kind::kBox:
      checkFiniteVec3(pin.box_min, where.field("box_min"));
      checkFiniteVec3(pin.box_max, where.field("box_max"));
      for (int axis = 0; axis < 3; ++axis) {
        if (pin.box_min[axis] > pin.box_max[axis])
          throw InputError(where.field("box_max").str(),
                           std::string("box_max ") + formatVec3(pin.box_max) + " m is below box_min " +
                               formatVec3(pin.box_min) + " m in " + "xyz"[axis]);
      }
      return;
  }
  throw InputError(where.field("kind").str(),
                   "invalid PinDef::Kind value " + std::to_string(static_cast<int>(pin.kind)));
}

void checkLoad(const LoadDef& load, const FieldPath& where) {
  switch (load.target) {
    case LoadDef::Target::kVertexNormal:
      // The upper bound depends on the mesh; the world checks it.
      if (load.vertex < 0)
        throw InputError(where.field("vertex").str(),
                         "vertex index must be >= 0, got " + std::to_string(load.vertex));
      break;
    case LoadDef::Target::kRandomVertices:
      if (load.count < 1)
        throw InputError(where.field("count").str(), "must be >= 1, got " + std::to_string(load.count));
      checkFiniteVec3(load.direction, where.field("direction"));
      // stableNorm: a direction of 1e-200 is tiny but still a direction.
      if (!(load.direction.stableNorm() > 0.0))
        throw InputError(where.field("direction").str(),
                         "must be a non-zero vector, got " + formatVec3(load.direction));
      break;
    default:
      throw InputError(where.field("target").str(), "invalid LoadDef::Target value " +
                                                        std::to_string(static_cast<int>(load.target)));
  }
  checkFinite(load.force, where.field("force"), "N");
  switch (load.profile) {
    case LoadDef::Profile::kStep:
    case LoadDef::Profile::kRamp: break;
    default:
      throw InputError(where.field("profile").str(), "invalid LoadDef::Profile value " +
                                                         std::to_string(static_cast<int>(load.profile)));
  }
  checkNonNegative(load.start, where.field("start"), "s");
  checkNonNegative(load.ramp_time, where.field("ramp_time"), "s");
  // end = +inf (the default) means "never removed".
  if (std::isnan(load.end) || load.end == -std::numeric_limits<double>::infinity())
    throw InputError(where.field("end").str(), "must be a time in s, got " + formatNumber(load.end));
  if (load.end < load.start)
    throw InputError(where.field("end").str(), "end " + formatNumber(load.end) +
                                                   " s is before start " + formatNumber(load.start) + " s");
}

void checkTool(const ToolDef& tool, const FieldPath& where) {
  switch (tool.kind) {
    case tools::ToolKind::kScalpel:
    case tools::ToolKind::kNeedle: break;
    default:
      throw InputError(where.field("kind").str(), "invalid ToolKind value " + std::to_string(static_cast<int>(tool.kind)));
  }
  switch (tool.mode) {
    case tools::ToolMode::kKinematic:
    case tools::ToolMode::kDynamic: break;
    default:
      throw InputError(where.field("mode").str(), "invalid ToolMode value " + std::to_string(static_cast<int>(tool.mode)));
  }
  // The tools module names its own fields ("ScalpelDef::mass"); keep its message
  // and point at the tool that holds the def.
  try {
    if (tool.kind == tools::ToolKind::kScalpel) tools::validate(tool.scalpel);
    else tools::validate(tool.needle);
  } catch (const InputError& e) {
    std::string field = e.where();
    const auto sep = field.find("::");
    if (sep != std::string::npos) field = field.substr(sep + 2);
    if (where.str().find("::") == std::string::npos) std::replace(field.begin(), field.end(), '.', '/');
    throw InputError(where.field(field).str(), messageOf(e));
  }
  const FieldPath keys = where.field("keyframes");
  if (tool.keyframes.empty()) throw InputError(keys.str(), "a tool needs at least one keyframe");
  for (std::size_t i = 0; i < tool.keyframes.size(); ++i) {
    const tools::Keyframe& k = tool.keyframes[i];
    checkFinite(k.time, keys.index(i).field("time"), "s");
    if (i > 0 && !(k.time > tool.keyframes[i - 1].time))
      throw InputError(keys.index(i).field("time").str(), "keyframe times must strictly increase, got " +
                                                              formatNumber(k.time) + " s after " +
                                                              formatNumber(tool.keyframes[i - 1].time) + " s");
    checkFiniteVec3(k.X_WT.p_WT, keys.index(i).field("position"));
    const double norm = k.X_WT.R_WT.norm();
    if (!k.X_WT.R_WT.coeffs().allFinite() || !(std::abs(norm - 1.0) <= 1e-6))
      throw InputError(keys.index(i).field("orientation").str(),
                       "must be a unit quaternion [w, x, y, z] (|q| - 1 within 1e-6), got |q| = " + formatNumber(norm));
  }
  const FieldPath grip = where.field("grip");
  for (std::size_t i = 0; i < tool.grip.size(); ++i) {
    const ToolDef::GripChange& g = tool.grip[i];
    checkFinite(g.time, grip.index(i).field("time"), "s");
    if (g.time < 0.0) throw InputError(grip.index(i).field("time").str(), "must be >= 0, got " + formatNumber(g.time) + " s");
    if (i > 0 && !(g.time > tool.grip[i - 1].time))
      throw InputError(grip.index(i).field("time").str(), "grip times must strictly increase, got " + formatNumber(g.time) +
                                                              " s after " + formatNumber(tool.grip[i - 1].time) + " s");
    // The tool starts in the hand: release first, then alternate.
    const bool expect_grasp = i % 2 == 1;
    if (g.grasp != expect_grasp)
      throw InputError(grip.index(i).field("action").str(),
                       std::string("expected \"") + (expect_grasp ? "grasp" : "release") +
                           "\": the tool starts grasped and the actions alternate");
  }
}

void checkScene(const SceneDef& scene, const FieldPath& root) {
  const FieldPath time_step = root.field("time_step");
  checkFinite(scene.time_step, time_step, "s");
  if (!(scene.time_step > 0.0))
    throw InputError(time_step.str(), "must be > 0, got " + formatNumber(scene.time_step) + " s");
  if (scene.time_step > kMaxTimeStep)
    throw InputError(time_step.str(), "time step " + formatNumber(scene.time_step) +
                                          " s is too large (limit " + formatNumber(kMaxTimeStep) +
                                          " s); the time step is one frame in seconds, e.g. 0.001 for 1 ms");
  const FieldPath duration = root.field("duration");
  checkNonNegative(scene.duration, duration, "s");
  if (scene.duration / scene.time_step > kMaxStepCount)
    throw InputError(duration.str(), "duration " + formatNumber(scene.duration) + " s at a time step of " +
                                         formatNumber(scene.time_step) + " s is more than " +
                                         formatNumber(kMaxStepCount) + " steps");
  checkFiniteVec3(scene.gravity, root.field("gravity"));

  const FieldPath tissue = root.field("tissue");
  checkVessel(scene.tissue.vessel, tissue.vessel());
  tissue::validate(scene.tissue.material, tissue.field("material").str());
  switch (scene.tissue.model) {
    case ModelKind::kSurface:
    case ModelKind::kLocalized:
    case ModelKind::kHybrid: break;
    default:
      throw InputError(tissue.field("model").str(), "invalid ModelKind value " +
                                                        std::to_string(static_cast<int>(scene.tissue.model)));
  }
  tissue::validate(scene.tissue.integrator, tissue.field("integrator").str());
  if (!std::isfinite(scene.tissue.prestretch) || scene.tissue.prestretch < 0.5 || scene.tissue.prestretch > 1.5)
    throw InputError(tissue.field("prestretch").str(),
                     "axial stretch factor must be in [0.5, 1.5] (1: none), got " + formatNumber(scene.tissue.prestretch));
  {
    const FieldPath l = tissue.field("localization");
    const tissue::LocalizationDef& d = scene.tissue.localization;
    checkFinite(d.initial_radius, l.field("initial_radius"), "m");
    if (!(d.initial_radius > 0)) throw InputError(l.field("initial_radius").str(), "must be > 0, got " + formatNumber(d.initial_radius) + " m");
    checkNonNegative(d.growth_step, l.field("growth_step"), "m");
    checkFinite(d.max_radius, l.field("max_radius"), "m");
    if (!(d.max_radius >= d.initial_radius))
      throw InputError(l.field("max_radius").str(), "must be >= initial_radius, got " + formatNumber(d.max_radius) + " m");
    checkFinite(d.boundary_fraction, l.field("boundary_fraction"), "");
    if (!(d.boundary_fraction > 0)) throw InputError(l.field("boundary_fraction").str(), "must be > 0, got " + formatNumber(d.boundary_fraction));
    checkFinite(d.release_tolerance, l.field("release_tolerance"), "m");
    if (!(d.release_tolerance > 0)) throw InputError(l.field("release_tolerance").str(), "must be > 0, got " + formatNumber(d.release_tolerance) + " m");
    checkNonNegative(d.growth_tolerance, l.field("growth_tolerance"), "m");
    if (d.check_interval < 1) throw InputError(l.field("check_interval").str(), "must be >= 1, got " + std::to_string(d.check_interval));
    if (!std::isfinite(d.change_budget_us) || d.change_budget_us < 0.0)
      throw InputError(l.field("change_budget_us").str(), "must be finite and >= 0 us, got " + formatNumber(d.change_budget_us));
    const FieldPath c = tissue.field("centerline");
    const tissue::CenterlineDef& cd = scene.tissue.centerline;
    if (cd.node_count < 0 || cd.node_count == 1)
      throw InputError(c.field("node_count").str(), "must be 0 (automatic) or >= 2, got " + std::to_string(cd.node_count));
    checkNonNegative(cd.stretch_stiffness, c.field("stretch_stiffness"), "N/m");
    checkNonNegative(cd.bending_stiffness, c.field("bending_stiffness"), "N/m");
    checkNonNegative(cd.radial_stiffness, c.field("radial_stiffness"), "N/m");
    checkNonNegative(cd.ovalisation_stiffness, c.field("ovalisation_stiffness"), "N/m");
    checkNonNegative(cd.ovalisation_coupling, c.field("ovalisation_coupling"), "N/m");
    if (cd.ovalisation_coupling > 0 && !(cd.ovalisation_stiffness > 0))
      throw InputError(c.field("ovalisation_coupling").str(),
                       "needs \"ovalisation_stiffness\" > 0 (without it the hybrid has no ovalisation)");
  }
  const FieldPath pins = tissue.field("pins");
  for (std::size_t i = 0; i < scene.tissue.pins.size(); ++i) {
    checkPin(scene.tissue.pins[i], pins.index(i));
    if (scene.tissue.pins[i].slide) checkSlide(scene, i, pins.index(i));
    if (!scene.tissue.pins[i].stiffness) continue;
    const std::string at = pins.index(i).field("stiffness").str();
    // The LR and hybrid bodies build their own sub-models, which carry no supports.
    if (scene.tissue.model != ModelKind::kSurface)
      throw InputError(at, "soft pins (a pin with \"stiffness\") are supported on the \"surface\" tissue model only, not \"" +
                               std::string(toString(scene.tissue.model)) + "\"; remove the stiffness for a rigid pin");
    // A cut duplicates vertices (and may rebuild the model): the copies would carry no support.
    if (scene.cutting) throw InputError(at, "soft pins and cutting in one scene are not supported yet");
    // A soft pin holds its vertices at the stress-free rest shape, not the stretched one.
    if (scene.tissue.prestretch != 1.0)
      throw InputError(at, "soft pins hold the stress-free rest shape; a prestretched tissue takes rigid pins");
  }

  const FieldPath loads = root.field("loads");
  for (std::size_t i = 0; i < scene.loads.size(); ++i) checkLoad(scene.loads[i], loads.index(i));

  const FieldPath tool_path = root.field("tools");
  for (std::size_t i = 0; i < scene.tools.size(); ++i) checkTool(scene.tools[i], tool_path.index(i));
  try {
    tissue::validate(scene.contact);
  } catch (const InputError& e) {
    const std::string field = e.where().substr(e.where().find('.') + 1);
    throw InputError(root.field("contact").field(field).str(), messageOf(e));
  }
  if (scene.cutting) {
    const FieldPath c = root.field("cutting");
    try {
      tissue::validate(*scene.cutting, "cutting");
    } catch (const InputError& e) {
      const std::string field = e.where().substr(e.where().find_last_of(".:") + 1);
      throw InputError(c.field(field).str(), messageOf(e));
    }
    int scalpels = 0;
    for (const ToolDef& t : scene.tools) scalpels += t.kind == tools::ToolKind::kScalpel;
    if (scalpels != 1) throw InputError(c.str(), "cutting needs exactly one scalpel in /tools, found " + std::to_string(scalpels));
    // A cut renumbers the wedges around a puncture's nodes; punctures do not follow a remap yet.
    if (scene.piercing || scene.suture)
      throw InputError(c.str(), "cutting and piercing or suture in one scene are not supported yet");
    if (scene.contact.mode != tissue::ContactMode::kImplicit)
      throw InputError(root.field("contact").field("mode").str(),
                       "cutting needs \"implicit\" contact: the lips against the blade's faces are stiff springs");
  }
  // --- suture stage (piercing, thread)
  if (scene.piercing || scene.suture) {
    int needles = 0;
    for (const ToolDef& t : scene.tools) needles += t.kind == tools::ToolKind::kNeedle;
    const FieldPath at = root.field(scene.suture ? "suture" : "piercing");
    if (needles == 0) throw InputError(at.str(), "needs a needle in /tools, found none");
  }
  if (scene.piercing) {
    try {
      tissue::validate(*scene.piercing, "piercing");
    } catch (const InputError& e) {
      throw InputError(root.field("piercing").field(e.where().substr(e.where().find('.') + 1)).str(), messageOf(e));
    }
  }
  if (scene.suture) {
    try {
      suture::validate(*scene.suture);
    } catch (const InputError& e) {
      throw InputError(root.field("suture").field(e.where().substr(e.where().find("::") + 2)).str(), messageOf(e));
    }
  }
  // --- end suture stage
  if (scene.tissue_contact) {  // --- tissue-tissue contact
    const FieldPath tc = root.field("tissue_contact");
    const double k = scene.tissue_contact->stiffness;
    if (!std::isfinite(k) || !(k > 0.0)) throw InputError(tc.field("stiffness").str(), "must be finite and > 0 N/m, got " + std::to_string(k));
    try {
      collision::validate(scene.tissue_contact->proximity);
    } catch (const InputError& e) {
      throw InputError(tc.field(e.where().substr(e.where().find("::") + 2)).str(), messageOf(e));
    }
    if (scene.tissue.integrator.kind == tissue::IntegratorKind::kSymplecticEuler)
      throw InputError(tc.str(), "tissue_contact needs an implicit integrator, not symplectic_euler (its springs are in the solve)");
  }
  if (scene.contact.mode == tissue::ContactMode::kImplicit &&
      scene.tissue.integrator.kind == tissue::IntegratorKind::kSymplecticEuler)
    throw InputError(root.field("contact").field("mode").str(),
                     "\"implicit\" contact needs an implicit integrator, not symplectic_euler");
}

// ---------------------------------------------------------------------------
// Reader: JSON document -> SceneDef. Every error names the JSON pointer.

template <typename Enum>
struct EnumName {
  const char* name;
  Enum value;
};

class Reader {
 public:
  static void requireObject(const json& value, const std::string& where) {
    if (!value.is_object()) throw InputError(where, "expected an object, got " + describe(value));
  }

  // Every key of `object` must be in `allowed`: a typo is an error, never a
  // silently kept default.
  static void checkKeys(const json& object, const std::string& where,
                        std::initializer_list<const char*> allowed) {
    for (const auto& [key, value] : object.items()) {
      if (std::find_if(allowed.begin(), allowed.end(), [&](const char* a) { return key == a; }) !=
          allowed.end())
        continue;
      std::string message = "unknown field " + quotedText(key);
      // Suggest the closest allowed name for a likely typo.
      const char* best = nullptr;
      std::size_t best_distance = 3;
      if (key.size() < 64) {
        for (const char* name : allowed) {
          const std::size_t d = editDistance(key, name);
          if (d < best_distance) {
            best_distance = d;
            best = name;
          }
        }
      }
      if (best) message += " (did you mean \"" + std::string(best) + "\"?)";
      message += "; allowed: " + joinNames(allowed);
      throw InputError(where + "/" + escapePointerToken(key), message);
    }
  }

  // Keys valid for the object in general but not for its kind (say, "vertices"
  // on an "ends" pin): they would do nothing, so they are errors too.
  static void checkKindKeys(const json& object, const std::string& where,
                            std::initializer_list<const char*> kind_allowed, const std::string& kind_label) {
    for (const auto& [key, value] : object.items()) {
      if (std::find_if(kind_allowed.begin(), kind_allowed.end(), [&](const char* a) { return key == a; }) !=
          kind_allowed.end())
        continue;
      throw InputError(where + "/" + escapePointerToken(key),
                       "field " + quotedText(key) + " does not apply to " + kind_label +
                           "; it takes: " + joinNames(kind_allowed));
    }
  }

  static const json* find(const json& object, const char* key) {
    const auto it = object.find(key);
    return it == object.end() ? nullptr : &*it;
  }

  static double number(const json& value, const std::string& where, std::string_view unit) {
    if (!value.is_number())
      throw InputError(where, "expected a number" + (unit.empty() ? std::string() : " in " + std::string(unit)) +
                                  ", got " + describe(value));
    const double x = value.get<double>();
    // The parser already rejects overflowing literals; keep the check here so
    // the reader does not depend on that.
    if (!std::isfinite(x)) throw InputError(where, "must be a finite number, got " + formatNumber(x));
    return x;
  }

  // An integer in [min, max]. An integral float (3.0, 1e3) is accepted: JSON
  // writers are free to print integers that way.
  static long double integer(const json& value, const std::string& where, long double min, long double max) {
    long double x = 0;
    if (value.is_number_unsigned()) {
      x = static_cast<long double>(value.get<std::uint64_t>());
    } else if (value.is_number_integer()) {
      x = static_cast<long double>(value.get<std::int64_t>());
    } else if (value.is_number_float()) {
      const double d = value.get<double>();
      if (!std::isfinite(d) || std::floor(d) != d)
        throw InputError(where, "expected an integer, got " + describe(value));
      x = d;
    } else {
      throw InputError(where, "expected an integer, got " + describe(value));
    }
    if (x < min || x > max)
      throw InputError(where, "integer " + describe(value) + " is out of range [" +
                                  formatNumber(static_cast<double>(min)) + ", " +
                                  formatNumber(static_cast<double>(max)) + "]");
    return x;
  }

  static int intValue(const json& value, const std::string& where) {
    return static_cast<int>(integer(value, where, std::numeric_limits<int>::min(), std::numeric_limits<int>::max()));
  }

  static std::uint64_t uint64Value(const json& value, const std::string& where) {
    if (value.is_number_unsigned()) return value.get<std::uint64_t>();
    if (value.is_number_integer()) {
      throw InputError(where, "expected a non-negative integer, got " + describe(value));
    }
    // 2^64 itself is not representable; the largest double below it is.
    const long double x = integer(value, where, 0, 18446744073709549568.0L);
    return static_cast<std::uint64_t>(x);
  }

  static bool boolean(const json& value, const std::string& where) {
    if (!value.is_boolean()) throw InputError(where, "expected true or false, got " + describe(value));
    return value.get<bool>();
  }

  static std::string string(const json& value, const std::string& where) {
    if (!value.is_string()) throw InputError(where, "expected a string, got " + describe(value));
    return value.get<std::string>();
  }

  static Vec3 vec3(const json& value, const std::string& where, std::string_view unit) {
    if (!value.is_array() || value.size() != 3)
      throw InputError(where, "expected an array of 3 numbers [x, y, z]" +
                                  (unit.empty() ? std::string() : " in " + std::string(unit)) + ", got " +
                                  describe(value));
    Vec3 v;
    for (int i = 0; i < 3; ++i) v[i] = number(value[static_cast<std::size_t>(i)], where + "/" + std::to_string(i), unit);
    return v;
  }

  template <typename Enum, std::size_t N>
  static Enum enumValue(const json& value, const std::string& where, const EnumName<Enum> (&names)[N]) {
    std::string valid;
    for (const auto& entry : names) valid += (valid.empty() ? "" : ", ") + std::string("\"") + entry.name + "\"";
    if (!value.is_string()) throw InputError(where, "expected one of " + valid + ", got " + describe(value));
    const auto& text = value.get_ref<const std::string&>();
    for (const auto& entry : names) {
      if (text == entry.name) return entry.value;
    }
    throw InputError(where, "unknown value " + quotedText(text) + "; valid: " + valid);
  }
};

constexpr EnumName<ModelKind> kModelNames[] = {
    {"surface", ModelKind::kSurface}, {"lr", ModelKind::kLocalized}, {"hybrid", ModelKind::kHybrid}};
constexpr EnumName<PinDef::Kind> kPinKindNames[] = {
    {"ends", PinDef::Kind::kEnds}, {"vertices", PinDef::Kind::kVertices}, {"box", PinDef::Kind::kBox}};
constexpr EnumName<LoadDef::Target> kTargetNames[] = {
    {"vertex_normal", LoadDef::Target::kVertexNormal}, {"random_vertices", LoadDef::Target::kRandomVertices}};
constexpr EnumName<LoadDef::Profile> kProfileNames[] = {
    {"step", LoadDef::Profile::kStep}, {"ramp", LoadDef::Profile::kRamp}};

constexpr EnumName<tools::ToolKind> kToolKindNames[] = {
    {"scalpel", tools::ToolKind::kScalpel}, {"needle", tools::ToolKind::kNeedle}};
constexpr EnumName<bool> kGripActionNames[] = {{"release", false}, {"grasp", true}};
constexpr EnumName<tools::ToolMode> kToolModeNames[] = {
    {"kinematic", tools::ToolMode::kKinematic}, {"dynamic", tools::ToolMode::kDynamic}};

// Reads `object[key]` into `out` with `read` when present.
template <typename T, typename Read>
void optional(const json& object, const std::string& where, const char* key, T& out, Read read) {
  if (const json* value = Reader::find(object, key)) out = read(*value, where + "/" + key);
}

auto numberIn(std::string_view unit) {
  return [unit](const json& v, const std::string& w) { return Reader::number(v, w, unit); };
}
auto vec3In(std::string_view unit) {
  return [unit](const json& v, const std::string& w) { return Reader::vec3(v, w, unit); };
}
constexpr auto kInt = [](const json& v, const std::string& w) { return Reader::intValue(v, w); };
constexpr auto kBool = [](const json& v, const std::string& w) { return Reader::boolean(v, w); };

void readMaterial(const json& j, const std::string& where, tissue::MaterialDef& m) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"youngs_modulus", "poisson_ratio", "thickness", "density", "damping_ratio", "nodal_drag"});
  optional(j, where, "youngs_modulus", m.youngs_modulus, numberIn("Pa"));
  optional(j, where, "poisson_ratio", m.poisson_ratio, numberIn(""));
  optional(j, where, "thickness", m.thickness, numberIn("m"));
  optional(j, where, "density", m.density, numberIn("kg/m^3"));
  optional(j, where, "damping_ratio", m.damping_ratio, numberIn(""));
  optional(j, where, "nodal_drag", m.nodal_drag, numberIn("N s/m"));
}

void readVessel(const json& j, const std::string& where, tissue::VesselDef& v) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"radius", "length", "rings", "around"});
  optional(j, where, "radius", v.radius, numberIn("m"));
  optional(j, where, "length", v.length, numberIn("m"));
  optional(j, where, "rings", v.rings, kInt);
  optional(j, where, "around", v.around, kInt);
}

void readMesh(const json& j, const std::string& where, const std::string& base_dir, TissueDef& tissue) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"asset", "vessel", "open"});
  optional(j, where, "open", tissue.mesh_open, kBool);
  const json* asset = Reader::find(j, "asset");
  const json* vessel = Reader::find(j, "vessel");
  if (asset && vessel)
    throw InputError(where, "give either \"asset\" (an OBJ file) or \"vessel\" (a generated tube), not both");
  if (!asset && !vessel)
    throw InputError(where, "needs \"asset\" (an OBJ file) or \"vessel\" (a generated tube)");
  if (vessel) {
    readVessel(*vessel, where + "/vessel", tissue.vessel);
    return;
  }
  const std::string asset_where = where + "/asset";
  const std::string path = Reader::string(*asset, asset_where);
  if (path.empty()) throw InputError(asset_where, "must be a file path, got an empty string");
  if (path.find('\0') != std::string::npos) throw InputError(asset_where, "file path contains a NUL character");
  std::filesystem::path resolved(path);
  if (resolved.is_relative()) resolved = std::filesystem::path(base_dir.empty() ? "." : base_dir) / resolved;
  tissue.mesh_asset = resolved.lexically_normal().string();
}

void readIntegrator(const json& j, const std::string& where, tissue::IntegratorDef& d) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where,
                    {"kind", "substeps", "newton_tolerance", "max_newton_iterations", "chord_iterations", "max_speed",
                     "linearize_free_motion"});
  if (const json* kind = Reader::find(j, "kind")) {
    const std::string kind_where = where + "/kind";
    if (!kind->is_string())
      throw InputError(kind_where, "expected one of \"symplectic_euler\", \"implicit_euler\", \"fast_implicit\", "
                                   "\"linearly_implicit\", got " +
                                       describe(*kind));
    d.kind = tissue::integratorKindFromString(kind->get<std::string>(), kind_where);
  }
  optional(j, where, "substeps", d.substeps, kInt);
  optional(j, where, "newton_tolerance", d.newton_tolerance, numberIn(""));
  optional(j, where, "max_newton_iterations", d.max_newton_iterations, kInt);
  optional(j, where, "chord_iterations", d.chord_iterations, kInt);
  optional(j, where, "max_speed", d.max_speed, numberIn("m/s"));
  optional(j, where, "linearize_free_motion", d.linearize_free_motion, kBool);
}

PinDef readPin(const json& j, const std::string& where) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"kind", "end_extent", "vertices", "box_min", "box_max", "stiffness", "slide"});
  PinDef pin;
  optional(j, where, "kind", pin.kind,
           [](const json& v, const std::string& w) { return Reader::enumValue(v, w, kPinKindNames); });
  optional(j, where, "stiffness", pin.stiffness, numberIn("N/m"));
  if (const json* slide = Reader::find(j, "slide")) {
    const std::string at = where + "/slide";
    Reader::requireObject(*slide, at);
    Reader::checkKeys(*slide, at, {"axis", "mass", "damping", "stiffness", "friction"});
    tissue::SlidingClampDef d;
    optional(*slide, at, "axis", d.axis, vec3In(""));
    optional(*slide, at, "mass", d.mass, numberIn("kg"));
    optional(*slide, at, "damping", d.damping, numberIn("N s/m"));
    optional(*slide, at, "stiffness", d.stiffness, numberIn("N/m"));
    optional(*slide, at, "friction", d.friction, numberIn("N"));
    pin.slide = d;
  }
  switch (pin.kind) {
    case PinDef::Kind::kEnds:
      Reader::checkKindKeys(j, where, {"kind", "end_extent", "stiffness", "slide"}, "an \"ends\" pin");
      optional(j, where, "end_extent", pin.end_extent, numberIn("m"));
      break;
    case PinDef::Kind::kVertices: {
      Reader::checkKindKeys(j, where, {"kind", "vertices", "stiffness", "slide"}, "a \"vertices\" pin");
      const json* vertices = Reader::find(j, "vertices");
      if (!vertices) throw InputError(where + "/vertices", "missing required field \"vertices\" of a \"vertices\" pin");
      if (!vertices->is_array())
        throw InputError(where + "/vertices", "expected an array of vertex indices, got " + describe(*vertices));
      pin.vertices.reserve(vertices->size());
      for (std::size_t i = 0; i < vertices->size(); ++i)
        pin.vertices.push_back(Reader::intValue((*vertices)[i], where + "/vertices/" + std::to_string(i)));
      break;
    }
    case PinDef::Kind::kBox:
      Reader::checkKindKeys(j, where, {"kind", "box_min", "box_max", "stiffness", "slide"}, "a \"box\" pin");
      // A box with a defaulted corner at the origin is almost surely a mistake.
      for (const char* corner : {"box_min", "box_max"}) {
        if (!Reader::find(j, corner))
          throw InputError(where + "/" + corner, std::string("missing required field \"") + corner + "\" of a \"box\" pin");
      }
      optional(j, where, "box_min", pin.box_min, vec3In("m"));
      optional(j, where, "box_max", pin.box_max, vec3In("m"));
      break;
  }
  return pin;
}

void readLocalization(const json& j, const std::string& where, tissue::LocalizationDef& d) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"initial_radius", "growth_step", "max_radius", "boundary_fraction", "release_tolerance",
                               "growth_tolerance", "check_interval", "simulate_all", "change_budget_us"});
  optional(j, where, "initial_radius", d.initial_radius, numberIn("m"));
  optional(j, where, "change_budget_us", d.change_budget_us, numberIn("us"));
  optional(j, where, "growth_step", d.growth_step, numberIn("m"));
  optional(j, where, "max_radius", d.max_radius, numberIn("m"));
  optional(j, where, "boundary_fraction", d.boundary_fraction, numberIn(""));
  optional(j, where, "release_tolerance", d.release_tolerance, numberIn("m"));
  optional(j, where, "growth_tolerance", d.growth_tolerance, numberIn("m"));
  optional(j, where, "check_interval", d.check_interval, kInt);
  optional(j, where, "simulate_all", d.simulate_all, kBool);
}

void readCenterline(const json& j, const std::string& where, tissue::CenterlineDef& d) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"node_count", "stretch_stiffness", "bending_stiffness", "radial_stiffness",
                               "ovalisation_stiffness", "ovalisation_coupling"});
  optional(j, where, "node_count", d.node_count, kInt);
  optional(j, where, "stretch_stiffness", d.stretch_stiffness, numberIn("N/m"));
  optional(j, where, "bending_stiffness", d.bending_stiffness, numberIn("N/m"));
  optional(j, where, "radial_stiffness", d.radial_stiffness, numberIn("N/m"));
  optional(j, where, "ovalisation_stiffness", d.ovalisation_stiffness, numberIn("N/m"));
  optional(j, where, "ovalisation_coupling", d.ovalisation_coupling, numberIn("N/m"));
}

void readTissue(const json& j, const std::string& where, const std::string& base_dir, TissueDef& tissue) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"mesh", "material", "model", "integrator", "pins", "localization", "centerline", "prestretch"});
  optional(j, where, "prestretch", tissue.prestretch, numberIn(""));
  if (const json* l = Reader::find(j, "localization")) readLocalization(*l, where + "/localization", tissue.localization);
  if (const json* c = Reader::find(j, "centerline")) readCenterline(*c, where + "/centerline", tissue.centerline);
  if (const json* mesh = Reader::find(j, "mesh")) readMesh(*mesh, where + "/mesh", base_dir, tissue);
  if (const json* material = Reader::find(j, "material")) readMaterial(*material, where + "/material", tissue.material);
  optional(j, where, "model", tissue.model,
           [](const json& v, const std::string& w) { return Reader::enumValue(v, w, kModelNames); });
  if (const json* integrator = Reader::find(j, "integrator"))
    readIntegrator(*integrator, where + "/integrator", tissue.integrator);
  if (const json* pins = Reader::find(j, "pins")) {
    const std::string pins_where = where + "/pins";
    if (!pins->is_array()) throw InputError(pins_where, "expected an array of pins, got " + describe(*pins));
    for (std::size_t i = 0; i < pins->size(); ++i)
      tissue.pins.push_back(readPin((*pins)[i], pins_where + "/" + std::to_string(i)));
  }
}

LoadDef readLoad(const json& j, const std::string& where) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where,
                    {"target", "vertex", "count", "seed", "direction", "force", "profile", "start", "ramp_time", "end"});
  LoadDef load;
  optional(j, where, "target", load.target,
           [](const json& v, const std::string& w) { return Reader::enumValue(v, w, kTargetNames); });
  optional(j, where, "profile", load.profile,
           [](const json& v, const std::string& w) { return Reader::enumValue(v, w, kProfileNames); });
  const bool ramp = load.profile == LoadDef::Profile::kRamp;
  if (load.target == LoadDef::Target::kVertexNormal) {
    if (ramp)
      Reader::checkKindKeys(j, where, {"target", "vertex", "force", "profile", "start", "ramp_time", "end"},
                            "a \"vertex_normal\" load");
    else
      Reader::checkKindKeys(j, where, {"target", "vertex", "force", "profile", "start", "end"},
                            "a \"vertex_normal\" load with a \"step\" profile");
  } else {
    if (ramp)
      Reader::checkKindKeys(j, where,
                            {"target", "count", "seed", "direction", "force", "profile", "start", "ramp_time", "end"},
                            "a \"random_vertices\" load");
    else
      Reader::checkKindKeys(j, where, {"target", "count", "seed", "direction", "force", "profile", "start", "end"},
                            "a \"random_vertices\" load with a \"step\" profile");
  }
  optional(j, where, "vertex", load.vertex, kInt);
  optional(j, where, "count", load.count, kInt);
  optional(j, where, "seed", load.seed,
           [](const json& v, const std::string& w) { return Reader::uint64Value(v, w); });
  optional(j, where, "direction", load.direction, vec3In(""));
  optional(j, where, "force", load.force, numberIn("N"));
  optional(j, where, "start", load.start, numberIn("s"));
  optional(j, where, "ramp_time", load.ramp_time, numberIn("s"));
  optional(j, where, "end", load.end, numberIn("s"));
  return load;
}

void readCoupling(const json& j, const std::string& where, tools::CouplingDef& d) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"linear_stiffness", "angular_stiffness", "damping_ratio"});
  optional(j, where, "linear_stiffness", d.linear_stiffness, numberIn("N/m"));
  optional(j, where, "angular_stiffness", d.angular_stiffness, numberIn("N m/rad"));
  optional(j, where, "damping_ratio", d.damping_ratio, numberIn(""));
}

tools::Keyframe readKeyframe(const json& j, const std::string& where) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"time", "position", "orientation"});
  tools::Keyframe key;
  const json* time = Reader::find(j, "time");
  if (!time) throw InputError(where + "/time", "missing required field \"time\" of a keyframe");
  key.time = Reader::number(*time, where + "/time", "s");
  const json* position = Reader::find(j, "position");
  if (!position) throw InputError(where + "/position", "missing required field \"position\" of a keyframe");
  key.X_WT.p_WT = Reader::vec3(*position, where + "/position", "m");
  if (const json* q = Reader::find(j, "orientation")) {
    const std::string w = where + "/orientation";
    if (!q->is_array() || q->size() != 4)
      throw InputError(w, "expected a quaternion as an array of 4 numbers [w, x, y, z], got " + describe(*q));
    double c[4];
    for (std::size_t i = 0; i < 4; ++i) c[i] = Reader::number((*q)[i], w + "/" + std::to_string(i), "");
    key.X_WT.R_WT = Eigen::Quaterniond(c[0], c[1], c[2], c[3]);
  }
  return key;
}

ToolDef readTool(const json& j, const std::string& where) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"kind", "mode", "keyframes", "mass", "coupling", "arc_radius", "wire_radius",
                               "arc_fraction", "segments", "grip"});
  ToolDef tool;
  const json* kind = Reader::find(j, "kind");
  if (!kind) throw InputError(where + "/kind", "missing required field \"kind\" (\"scalpel\" or \"needle\")");
  tool.kind = Reader::enumValue(*kind, where + "/kind", kToolKindNames);
  optional(j, where, "mode", tool.mode,
           [](const json& v, const std::string& w) { return Reader::enumValue(v, w, kToolModeNames); });
  if (tool.kind == tools::ToolKind::kScalpel) {
    Reader::checkKindKeys(j, where, {"kind", "mode", "keyframes", "mass", "coupling", "grip"}, "a \"scalpel\" tool");
    optional(j, where, "mass", tool.scalpel.mass, numberIn("kg"));
    if (const json* c = Reader::find(j, "coupling")) readCoupling(*c, where + "/coupling", tool.scalpel.coupling);
  } else {
    optional(j, where, "mass", tool.needle.mass, numberIn("kg"));
    if (const json* c = Reader::find(j, "coupling")) readCoupling(*c, where + "/coupling", tool.needle.coupling);
    optional(j, where, "arc_radius", tool.needle.arc_radius, numberIn("m"));
    optional(j, where, "wire_radius", tool.needle.wire_radius, numberIn("m"));
    optional(j, where, "arc_fraction", tool.needle.arc_fraction, numberIn(""));
    optional(j, where, "segments", tool.needle.segments, kInt);
  }
  const json* keys = Reader::find(j, "keyframes");
  if (!keys) throw InputError(where + "/keyframes", "missing required field \"keyframes\"");
  if (!keys->is_array()) throw InputError(where + "/keyframes", "expected an array of keyframes, got " + describe(*keys));
  for (std::size_t i = 0; i < keys->size(); ++i)
    tool.keyframes.push_back(readKeyframe((*keys)[i], where + "/keyframes/" + std::to_string(i)));
  if (const json* grip = Reader::find(j, "grip")) {
    const std::string at = where + "/grip";
    if (!grip->is_array()) throw InputError(at, "expected an array of {\"time\", \"action\"} objects, got " + describe(*grip));
    for (std::size_t i = 0; i < grip->size(); ++i) {
      const json& g = (*grip)[i];
      const std::string gi = at + "/" + std::to_string(i);
      Reader::requireObject(g, gi);
      Reader::checkKeys(g, gi, {"time", "action"});
      ToolDef::GripChange change;
      if (!Reader::find(g, "time")) throw InputError(gi + "/time", "missing required field \"time\"");
      if (!Reader::find(g, "action")) throw InputError(gi + "/action", "missing required field \"action\" (\"release\" or \"grasp\")");
      optional(g, gi, "time", change.time, numberIn("s"));
      optional(g, gi, "action", change.grasp,
               [](const json& v, const std::string& w) { return Reader::enumValue(v, w, kGripActionNames); });
      tool.grip.push_back(change);
    }
  }
  return tool;
}

constexpr EnumName<tissue::ContactMode> kContactModeNames[] = {
    {"lagged", tissue::ContactMode::kLagged},
    {"implicit", tissue::ContactMode::kImplicit},
};

void readContact(const json& j, const std::string& where, tissue::ContactResponseDef& d) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"mode", "stiffness", "damping"});
  optional(j, where, "mode", d.mode,
           [](const json& v, const std::string& w) { return Reader::enumValue(v, w, kContactModeNames); });
  optional(j, where, "stiffness", d.stiffness, numberIn("N/m"));
  optional(j, where, "damping", d.damping, numberIn("N s/m"));
}

void readCutting(const json& j, const std::string& where, tissue::CuttingDef& d) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"fracture_threshold", "friction", "friction_speed", "fracture_sheet_height",
                               "min_angle_deg", "min_area_fraction"});
  optional(j, where, "fracture_threshold", d.fracture_threshold, numberIn("N"));
  optional(j, where, "friction", d.friction, numberIn("N"));
  optional(j, where, "friction_speed", d.friction_speed, numberIn("m/s"));
  optional(j, where, "fracture_sheet_height", d.fracture_sheet_height, numberIn("m"));
  optional(j, where, "min_angle_deg", d.incision.min_angle_deg, numberIn("deg"));
  optional(j, where, "min_area_fraction", d.incision.min_area_fraction, numberIn(""));
}

void readPiercing(const json& j, const std::string& where, tissue::PiercingDef& d) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"threshold", "friction", "friction_speed", "hole_radius", "snap_distance", "hold_stiffness"});
  optional(j, where, "threshold", d.threshold, numberIn("N"));
  optional(j, where, "friction", d.friction, numberIn("N"));
  optional(j, where, "friction_speed", d.friction_speed, numberIn("m/s"));
  optional(j, where, "hole_radius", d.hole_radius, numberIn("m"));
  optional(j, where, "snap_distance", d.snap_distance, numberIn("m"));
  optional(j, where, "hold_stiffness", d.hold_stiffness, numberIn("N/m"));
}

void readSuture(const json& j, const std::string& where, suture::SutureDef& d) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"link_count", "link_length", "total_length", "thread_radius", "knot_size",
                               "sliding_threshold", "tension_rate", "gravity", "tail_relax_time", "max_sliding_speed",
                               "tissue_contact"});
  optional(j, where, "link_count", d.link_count, kInt);
  // Either length may be given alone: the other one then follows from link_count.
  if (Reader::find(j, "link_length") && !Reader::find(j, "total_length")) d.total_length = 0.0;
  optional(j, where, "link_length", d.link_length, numberIn("m"));
  optional(j, where, "total_length", d.total_length, numberIn("m"));
  optional(j, where, "thread_radius", d.thread_radius, numberIn("m"));
  optional(j, where, "knot_size", d.knot_size, numberIn("m"));
  optional(j, where, "sliding_threshold", d.sliding_threshold, numberIn("N"));
  optional(j, where, "tension_rate", d.tension_rate, numberIn("N/s"));
  optional(j, where, "gravity", d.gravity, vec3In("m/s^2"));
  optional(j, where, "tail_relax_time", d.tail_relax_time, numberIn("s"));
  optional(j, where, "max_sliding_speed", d.max_sliding_speed, numberIn("m/s"));
  optional(j, where, "tissue_contact", d.tissue_contact, kBool);
}

void readTissueContact(const json& j, const std::string& where, TissueContactDef& d) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where,
                    {"stiffness", "margin", "max_depth", "same_component", "exclusion_rings", "edge_contact", "feature_angle",
                     "rim_thickness"});
  optional(j, where, "stiffness", d.stiffness, numberIn("N/m"));
  optional(j, where, "margin", d.proximity.margin, numberIn("m"));
  optional(j, where, "max_depth", d.proximity.max_depth, numberIn("m"));
  optional(j, where, "same_component", d.proximity.same_component, kBool);
  optional(j, where, "exclusion_rings", d.proximity.exclusion_rings, kInt);
  optional(j, where, "edge_contact", d.proximity.edge_contact, kBool);
  optional(j, where, "feature_angle", d.proximity.feature_angle, numberIn("rad"));
  if (Reader::find(j, "rim_thickness")) {
    optional(j, where, "rim_thickness", d.proximity.rim_thickness, numberIn("m"));
    d.rim_thickness = d.proximity.rim_thickness;
  }
}

void readOutputs(const json& j, const std::string& where, OutputDef& outputs) {
  Reader::requireObject(j, where);
  Reader::checkKeys(j, where, {"trace", "summary", "final_mesh", "snapshots"});
  optional(j, where, "trace", outputs.trace, kBool);
  optional(j, where, "summary", outputs.summary, kBool);
  optional(j, where, "final_mesh", outputs.final_mesh, kBool);
  optional(j, where, "snapshots", outputs.snapshots, kBool);
}

SceneDef readScene(const json& j, const std::string& base_dir) {
  SceneDef scene;
  scene.base_dir = base_dir;
  Reader::requireObject(j, "");
  Reader::checkKeys(j, "", {"name", "tissue", "time_step", "duration", "gravity", "loads", "outputs", "tools", "contact",
                            "cutting", "piercing", "suture", "tissue_contact"});
  optional(j, "", "name", scene.name, [](const json& v, const std::string& w) { return Reader::string(v, w); });
  const json* tissue = Reader::find(j, "tissue");
  if (!tissue) throw InputError("/tissue", "missing required field \"tissue\"");
  readTissue(*tissue, "/tissue", base_dir, scene.tissue);
  optional(j, "", "time_step", scene.time_step, numberIn("s"));
  optional(j, "", "duration", scene.duration, numberIn("s"));
  optional(j, "", "gravity", scene.gravity, vec3In("m/s^2"));
  if (const json* loads = Reader::find(j, "loads")) {
    if (!loads->is_array()) throw InputError("/loads", "expected an array of loads, got " + describe(*loads));
    for (std::size_t i = 0; i < loads->size(); ++i) scene.loads.push_back(readLoad((*loads)[i], "/loads/" + std::to_string(i)));
  }
  if (const json* tools = Reader::find(j, "tools")) {
    if (!tools->is_array()) throw InputError("/tools", "expected an array of tools, got " + describe(*tools));
    for (std::size_t i = 0; i < tools->size(); ++i) scene.tools.push_back(readTool((*tools)[i], "/tools/" + std::to_string(i)));
  }
  if (const json* contact = Reader::find(j, "contact")) readContact(*contact, "/contact", scene.contact);
  if (const json* outputs = Reader::find(j, "outputs")) readOutputs(*outputs, "/outputs", scene.outputs);
  if (const json* cutting = Reader::find(j, "cutting")) readCutting(*cutting, "/cutting", scene.cutting.emplace());
  if (const json* piercing = Reader::find(j, "piercing")) readPiercing(*piercing, "/piercing", scene.piercing.emplace());
  if (const json* suture = Reader::find(j, "suture")) readSuture(*suture, "/suture", scene.suture.emplace());
  if (const json* tc = Reader::find(j, "tissue_contact"))
    readTissueContact(*tc, "/tissue_contact", scene.tissue_contact.emplace());
  return scene;
}

// ---------------------------------------------------------------------------
// Parsing with a path tracker. nlohmann keeps the last of two equal keys
// silently and reports a number overflow (1e999) without saying where; the
// parser callback follows the path of the value being parsed so that both
// errors name their JSON pointer.

class PathTracker {
 public:
  static constexpr std::size_t kMaxDepth = 64;

  bool operator()(int /*depth*/, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start:
      case json::parse_event_t::array_start:
        // The format nests 5 deep; a deeper document is not a scene, and
        // tracking a million levels would only burn memory.
        if (frames_.size() >= kMaxDepth)
          throw InputError(pointer(), "JSON nested deeper than " + std::to_string(kMaxDepth) + " levels");
        frames_.push_back({event == json::parse_event_t::array_start, 0, {}, {}});
        break;
      case json::parse_event_t::key: {
        Frame& frame = frames_.back();
        frame.key = parsed.get<std::string>();
        if (!frame.keys.insert(frame.key).second)
          throw InputError(pointer(), "duplicate field " + quotedText(frame.key) + " (JSON keeps only the last one)");
        break;
      }
      case json::parse_event_t::object_end:
      case json::parse_event_t::array_end:
        frames_.pop_back();
        advance();
        break;
      case json::parse_event_t::value: advance(); break;
    }
    return true;
  }

  // Pointer to the value being parsed (the key just read, or the next element).
  std::string pointer() const {
    std::string path;
    for (const Frame& frame : frames_)
      path += "/" + (frame.array ? std::to_string(frame.index) : escapePointerToken(frame.key));
    return path;
  }

 private:
  struct Frame {
    bool array;
    std::size_t index;
    std::string key;
    std::set<std::string> keys;
  };
  void advance() {
    if (!frames_.empty() && frames_.back().array) ++frames_.back().index;
  }
  std::vector<Frame> frames_;
};

// nlohmann prefixes its messages with "[json.exception.parse_error.101] ".
std::string withoutExceptionId(const std::string& what) {
  if (!what.empty() && what.front() == '[') {
    const auto close = what.find("] ");
    if (close != std::string::npos) return what.substr(close + 2);
  }
  return what;
}

json parseJson(const std::string& text) {
  PathTracker tracker;
  try {
    return json::parse(text, [&tracker](int depth, json::parse_event_t event, json& parsed) {
      return tracker(depth, event, parsed);
    });
  } catch (const json::parse_error& error) {
    throw InputError("", "malformed JSON at byte " + std::to_string(error.byte) + ": " +
                             withoutExceptionId(error.what()));
  } catch (const json::out_of_range& error) {
    // 406: a number literal too large for a double (1e999).
    throw InputError(tracker.pointer(), "number is not finite: " + withoutExceptionId(error.what()));
  } catch (const json::exception& error) {
    throw InputError(tracker.pointer(), "invalid JSON: " + withoutExceptionId(error.what()));
  }
}

}  // namespace

SceneDef parseScene(const std::string& json_text, const std::string& base_dir) {
  const json document = parseJson(json_text);
  SceneDef scene = readScene(document, base_dir);
  checkScene(scene, FieldPath::jsonPointer());
  // "normalised on load": consumers get a unit direction.
  for (LoadDef& load : scene.loads) load.direction = load.direction.stableNormalized();
  return scene;
}

SceneDef loadSceneFile(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw InputError(path, "is a directory, not a scene file");
  std::ifstream file(path, std::ios::binary);
  if (!file) throw InputError(path, "cannot open scene file");
  std::ostringstream text;
  text << file.rdbuf();
  if (file.bad()) throw InputError(path, "error while reading scene file");
  std::string base_dir = std::filesystem::path(path).parent_path().string();
  if (base_dir.empty()) base_dir = ".";
  try {
    return parseScene(text.str(), base_dir);
  } catch (const InputError& error) {
    // Keep the JSON pointer in where(); say which file in the message.
    throw InputError(error.where(), messageOf(error) + " (in " + path + ")");
  }
}

void validate(const SceneDef& def) { checkScene(def, FieldPath::member("SceneDef")); }

}  // namespace sutura
