// Scene definitions: what a world is built from. A scene builds only what it
// declares. The JSON format is in docs/scene-format.md; every field here has
// the default documented there.
#pragma once

#include <sutura/collision/tissue_contact.hpp>
#include <sutura/tissue/centerline.hpp>
#include <sutura/tissue/clamp.hpp>
#include <sutura/tissue/contact_response.hpp>
#include <sutura/tissue/cutting.hpp>
#include <sutura/tissue/integrator.hpp>
#include <sutura/tissue/localized_body.hpp>
#include <sutura/tissue/material.hpp>
#include <sutura/tissue/piercing.hpp>
#include <sutura/suture/suture_def.hpp>
#include <sutura/tissue/vessel.hpp>
#include <sutura/tools/needle.hpp>
#include <sutura/tools/scalpel.hpp>
#include <sutura/tools/tool_world.hpp>
#include <sutura/tools/trajectory.hpp>

#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <vector>

namespace sutura {

enum class ModelKind {
  kSurface,    // every surface vertex simulated
  kLocalized,  // LR: only vertices inside localization regions move
  kHybrid,     // surface with localization + centerline, surface rebuilt from it
};
const char* toString(ModelKind kind);

// Pinned (clamped) vertices: rigidly, or through a soft support when
// `stiffness` is set (surface model only).
struct PinDef {
  enum class Kind { kEnds, kVertices, kBox };
  Kind kind = Kind::kEnds;
  // kEnds: vertices within `end_extent` (m, along the axis) of either end of the
  // mesh's axis-aligned bounding box in z; 0 pins the end rings and cap apexes.
  double end_extent = 0.0;
  std::vector<int> vertices;  // kVertices
  Vec3 box_min = Vec3::Zero(), box_max = Vec3::Zero();  // kBox, m
  // N/m per vertex, finite and > 0: each selected vertex is free but tied to its
  // rest position by a zero-length spring (tissue::SupportSet). Absent: rigid pin.
  std::optional<double> stiffness;
  // A sliding clamp (tissue/clamp.hpp): the selected vertices stay rigidly pinned
  // to one rigid clamp that can translate along `axis` under the tissue's pull.
  // Each pin entry with "slide" is one clamp. Not with "stiffness".
  std::optional<tissue::SlidingClampDef> slide;
};

struct TissueDef {
  std::string mesh_asset;  // OBJ path (relative to the scene file); empty: generate `vessel`
  // The asset may have boundary edges (a transected vessel's open rims): it is then
  // checked for everything but closedness and an enclosed volume.
  bool mesh_open = false;
  tissue::VesselDef vessel;
  tissue::MaterialDef material;
  ModelKind model = ModelKind::kSurface;
  tissue::IntegratorDef integrator;
  std::vector<PinDef> pins;
  tissue::LocalizationDef localization;  // lr and hybrid
  tissue::CenterlineDef centerline;      // hybrid; zero stiffnesses are calibrated at build
  // Axial prestretch: the vessel mounted stretched by this factor along its
  // axis (1: none), the mesh being its stress-free shape (tissue/mesh.hpp).
  double prestretch = 1.0;
};

// A scripted load in newtons.
struct LoadDef {
  enum class Target {
    kVertexNormal,    // one vertex, along its inward rest normal
    kRandomVertices,  // `count` vertices drawn with `seed`, along `direction`
  };
  enum class Profile { kStep, kRamp };
  Target target = Target::kVertexNormal;
  int vertex = 0;
  int count = 10;
  std::uint64_t seed = 1;
  Vec3 direction = Vec3(0, -1, 0);  // normalised on load
  double force = 0.05;  // N, total: split equally over the vertices of a kRandomVertices load
  Profile profile = Profile::kStep;
  double start = 0.0;      // s
  double ramp_time = 0.0;  // s, kRamp: linear from 0 to `force` over this time
  double end = std::numeric_limits<double>::infinity();  // s, load removed at this time
};

// A scripted tool: a scalpel or a needle following keyframes, kinematically
// (pose = trajectory) or dynamically (pulled to it by the virtual coupling).
struct ToolDef {
  tools::ToolKind kind = tools::ToolKind::kScalpel;
  tools::ToolMode mode = tools::ToolMode::kKinematic;
  tools::ScalpelDef scalpel;  // kScalpel
  tools::NeedleDef needle;    // kNeedle
  // Poses X_WT of the tool frame (docs/tools.md); at least one, times strictly
  // increasing; the tool starts at the first and holds the last.
  std::vector<tools::Keyframe> keyframes;
  // The hand letting go of the tool and taking it again (ToolWorld::release / grasp):
  // at `time` (s) the first step starting then or later applies it. The tool starts
  // grasped, so the list alternates release, grasp, release, ...; times strictly
  // increase.
  struct GripChange {
    double time = 0.0;
    bool grasp = false;  // false: release
  };
  std::vector<GripChange> grip;
};

struct OutputDef {
  bool trace = true;       // trace.csv
  bool summary = true;     // summary.json
  bool final_mesh = true;  // final.obj
  bool snapshots = true;   // cut scenes: OBJ snapshots at the cut's events (runner.hpp)
};

// Tissue-tissue contact (docs/contact.md, "Tissue-tissue contact"): a vertex of one
// part of the surface against a triangle of another, a penalty spring along the
// triangle's normal inside the implicit solve, equal and opposite on both sides.
struct TissueContactDef {
  double stiffness = 500.0;  // N/m per vertex contact
  collision::TissueProximityDef proximity;
  // m: the open rims' contact thickness (TissueProximityDef::rim_thickness);
  // unset: the tissue material's wall thickness.
  std::optional<double> rim_thickness;
};

struct SceneDef {
  std::string name = "scene";
  TissueDef tissue;
  double time_step = 1.0e-3;  // s, one frame
  double duration = 0.1;      // s
  Vec3 gravity = Vec3::Zero();  // m/s^2
  std::vector<LoadDef> loads;
  // Tools touching the tissue. Empty: the world builds no ToolWorld and no
  // CollisionWorld, and steps exactly as before tools existed.
  std::vector<ToolDef> tools;
  tissue::ContactResponseDef contact;  // penalty response of tool contacts (used only with tools)
  // Cutting by the scene's scalpel (force phases and node snapping,
  // docs/cutting.md). Absent: scalpels only press, nothing is ever cut.
  std::optional<tissue::CuttingDef> cutting;
  // Suture (docs/suture.md). `piercing`: needle tips pierce at the surface-tension
  // threshold and slide through their punctures with friction (absent: needles
  // only press). `suture`: a thread on the first needle's tail takes the punctures
  // over when the tail passes them; it needs piercing (its defaults apply when the
  // block is absent). Neither: no suture stage is built.
  std::optional<tissue::PiercingDef> piercing;
  std::optional<suture::SutureDef> suture;
  // Absent: tissue parts pass through each other (no tissue-tissue contact).
  std::optional<TissueContactDef> tissue_contact;
  OutputDef outputs;
  std::string base_dir;  // where relative asset paths resolve (the scene file's folder)
};

// Parses and validates a scene. Throws InputError whose where() is a JSON
// pointer to the offending field ("/tissue/material/youngs_modulus").
SceneDef parseScene(const std::string& json_text, const std::string& base_dir = ".");
SceneDef loadSceneFile(const std::string& path);
// Checks a def built in code; the same checks parseScene applies.
void validate(const SceneDef& def);

}  // namespace sutura
