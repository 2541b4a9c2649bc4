// Tissue-tissue proximity: vertices of the tissue surface near triangles of another
// part of the same surface (another connected component, e.g. the second vessel end
// of a transection; optionally a non-adjacent patch of the same component), as plain
// contact data. A uniform grid is the broad phase; the exact point-triangle kernel
// (point_triangle.hpp) gives the closest point.
//
// Conventions: metres, world frame W, triangles counter-clockwise seen from outside
// (outward normal n = (B - A) x (C - A) / |...|). The wall is one layer thick, so
// each contact has a side: kFront when the vertex is on the triangle's outward side,
// kBack when on its lumen side. A contact's normal_W is the triangle's normal turned
// toward that side; depth is measured along it at the closest point p_WT:
//   depth = -normal_W . (p_WV - p_WT)    (> 0 penetrating, < 0 a gap).
// The response (engine) pushes the vertex along +normal_W and the triangle's three
// nodes along -normal_W, with equal and opposite forces.
#pragma once

#include <sutura/collision/broad_phase.hpp>
#include <sutura/collision/contact.hpp>

#include <array>
#include <cstdint>
#include <span>
#include <vector>

namespace sutura::collision {

struct TissueProximityDef {
  // m. A vertex is reported once it is within this distance of a triangle of another
  // part, on the side it comes from. It should exceed the largest per-step approach
  // speed times the step, so that a pair is seen (and its side known) before it crosses.
  double margin = 0.1e-3;
  // m. Deepest penetration still reported. A vertex further behind a triangle than
  // this has gone through the one-layer wall (or sits on its far face) and is left
  // alone rather than pushed back across the whole wall.
  double max_depth = 0.3e-3;
  // Also pairs within one connected component (self-contact of opposite walls),
  // excluding the triangles that have a node within `exclusion_rings` edge hops of
  // the vertex (its own neighbourhood, which the membrane springs already hold).
  bool same_component = false;
  int exclusion_rings = 2;
  // Edge against edge (findEdges), between feature edges of different parts: a
  // mesh boundary edge, or one whose two faces turn by more than feature_angle
  // (rad) at rest. Where parts meet rim to rim (two capped ends' rims, a
  // transection's cut edges) neither side's vertices need come near the other's
  // faces; on smooth walls the vertex-triangle pairs already see each other.
  bool edge_contact = true;
  double feature_angle = 0.7853981633974483;  // 45 degrees
  // m. The wall's thickness at an open rim (a boundary edge): there the one-layer
  // surface ends in a cut face, a strip this wide across the wall. With it > 0,
  // open rims meet face to face (findRims: each rim vertex against the other
  // part's rim faces, pushed along the face's normal while it lies within the
  // wall's thickness of the face's centre line), so rims radially offset by less
  // than this press end to end instead of passing one inside the other; and a
  // boundary edge crossing another edge at more than 45 degrees meets it when
  // their centre lines come within half of it each (findEdges; a sharp edge of a
  // closed surface, whose faces already bound it, has none).
  double rim_thickness = 0.0;
};
// @throws InputError("TissueProximityDef::<field>", ...) for a non-finite or
// non-positive margin, a non-finite or negative max_depth, exclusion_rings < 1, a
// feature_angle outside [0, pi], a non-finite or negative rim_thickness.
void validate(const TissueProximityDef& def);

// One vertex against one triangle of another part.
struct TissueContact {
  int vertex = -1;
  int triangle = -1;
  int vertex_component = -1;    // connected component of the vertex
  int triangle_component = -1;  // and of the triangle
  Vec3 barycentric = Vec3::Zero();  // of point_W in the triangle: weights of its nodes 0, 1, 2
  Vec3 point_W = Vec3::Zero();      // m, closest point on the triangle
  Vec3 normal_W = Vec3::UnitZ();    // unit: the triangle's normal, turned toward the vertex's side
  double depth = 0.0;               // m, along normal_W (see above); > 0 penetrating
  double distance = 0.0;            // m, |p_WV - point_W|
  TriangleRegion region = TriangleRegion::kFace;
  Side side = Side::kFront;

  friend bool operator==(const TissueContact&, const TissueContact&) = default;
};

// One feature edge against one feature edge of another part, at their closest
// points interior to both (an end-point closest pair is a vertex's, left to the
// vertex-triangle pairs). normal_W points from edge a toward the side edge b was on
// when the pair was first seen within the margin (the segments' closest direction
// then), and is kept while the pair lasts, like a vertex's side:
//   depth = reach - normal_W . (point_b_W - point_a_W)    (> 0 penetrating),
// reach the two edges' half rim thicknesses summed (zero between sharp edges).
// The response pushes edge b's nodes along +normal_W and edge a's along -normal_W.
struct TissueEdgeContact {
  int edge_a = -1, edge_b = -1;  // indices into TissueProximity::featureEdges(); a's part < b's
  std::array<int, 2> nodes_a{-1, -1}, nodes_b{-1, -1};
  int component_a = -1, component_b = -1;
  double s = 0.0, t = 0.0;       // along each edge from its first node, in (0, 1)
  Vec3 point_a_W = Vec3::Zero(), point_b_W = Vec3::Zero();
  Vec3 normal_W = Vec3::UnitZ();
  double depth = 0.0;            // m; > 0 penetrating
  double distance = 0.0;         // m, |point_b_W - point_a_W|
  double reach = 0.0;            // m, the edges' contact distance (half rim thicknesses)

  friend bool operator==(const TissueEdgeContact&, const TissueEdgeContact&) = default;
};

// One rim vertex (on a boundary edge) against the cut face of another part's open
// rim: the strip of width rim_thickness across the wall at a boundary edge e =
// (b0, b1), centred on the edge, with the face normal n_f = the direction in the
// wall's plane, perpendicular to e, pointing out of the mesh (away from the edge's
// triangle). With q = b0 + s (b1 - b0) the closest point of the edge to the vertex
// p and d = p - q:
//   lateral = n_w . d   (n_w the edge triangle's normal: across the wall)
//   depth   = -normal_W . d   (> 0 the vertex is past the face's plane)
// The pair is reported while |lateral| <= rim_thickness (the two strips' half
// widths), p projects onto the edge or within rim_thickness past an end, the faces oppose (the vertex's own rim faces outward against this one)
// and -max_depth < -depth < margin; a pair seen for the first time must be in front
// of the face, within the margin. normal_W is the face's normal, kept from
// `previous` while within 25 degrees of the present one (like a vertex contact's
// normal, so a tilt is not fed back a step late). The response pushes the vertex
// along +normal_W and the edge's nodes (weights 1 - s, s) along -normal_W.
struct TissueRimContact {
  int vertex = -1;
  int edge = -1;                 // index into TissueProximity::featureEdges()
  std::array<int, 2> nodes{-1, -1};
  int vertex_component = -1, edge_component = -1;
  double s = 0.0;                // along the edge from nodes[0], in [0, 1]
  Vec3 point_W = Vec3::Zero();   // m, the closest point q on the edge
  Vec3 normal_W = Vec3::UnitZ(); // unit, the face's outward normal
  double depth = 0.0;            // m; > 0 penetrating
  double lateral = 0.0;          // m, across the wall (n_w . d)

  friend bool operator==(const TissueRimContact&, const TissueRimContact&) = default;
};

// What one step's query finds, every kind of pair (TissueProximity::findAll).
struct TissueContactSet {
  std::vector<TissueContact> contacts;   // vertex against triangle
  std::vector<TissueEdgeContact> edges;  // feature edge against feature edge
  std::vector<TissueRimContact> rims;    // rim vertex against cut face
};

struct TissueContactStats {
  int candidate_pairs = 0;     // (vertex, triangle) pairs the grid passed to the kernel
  int degenerate_skipped = 0;  // triangles of (near) zero area left out this query
};

// Connected components of the triangle graph (vertices joined by triangle edges):
// component id per vertex, numbered from 0 in order of the lowest vertex. A vertex in
// no triangle is its own component.
std::vector<int> connectedComponents(std::span<const Triangle> triangles, int vertex_count);

// Finds the contacts. Holds the topology (components, adjacency) and the grid's
// scratch; rebuild after a topology change.
class TissueProximity {
 public:
  // @throws InputError on a bad def, or a triangle index out of [0, vertex_count).
  // Without rest positions the feature edges are the boundary edges alone.
  TissueProximity(std::span<const Triangle> triangles, int vertex_count, const TissueProximityDef& def = {});
  // The same, with the rest positions (3 x vertex_count) that pick the sharp edges too.
  // @throws InputError also on a wrong column count or a non-finite position.
  TissueProximity(std::span<const Triangle> triangles, const Points3& rest_W, const TissueProximityDef& def = {});

  // For every vertex, at most one contact per other part (the nearest triangle of
  // that part; ties to the lower triangle index): reported when, on the vertex's
  // side, -max_depth < depth-signed distance < margin. The side is the one in
  // `previous` (the last query's contacts) for the same vertex and part; a pair seen
  // for the first time takes the side the vertex is on now, so only a pair within
  // `margin` of the surface can start (a vertex found deep behind a triangle never
  // starts a contact). Output sorted by (vertex, triangle_component).
  // @throws InputError on a non-finite position or a wrong column count.
  void find(const Points3& p_WV, std::span<const TissueContact> previous, std::vector<TissueContact>& out,
            TissueContactStats* stats = nullptr);

  // Edge-edge contacts between feature edges of different parts (none when
  // def.edge_contact is off): reported while -max_depth < signed distance < margin
  // along the pair's normal, which `previous` (the last query's) carries for a
  // pair seen before; a new pair must be within margin and apart. Parts out of
  // each other's reach cost their boxes alone; the feature edges within reach of
  // another part are then paired by brute force with a box test (rims: tens of
  // edges). Output sorted by (edge_a, edge_b).
  // @throws InputError on a non-finite position or a wrong column count.
  void findEdges(const Points3& p_WV, std::span<const TissueEdgeContact> previous, std::vector<TissueEdgeContact>& out);
  // Rim vertices against other parts' rim faces (none unless def.edge_contact and
  // rim_thickness > 0, or with fewer than two parts): at most one contact per
  // vertex and other part, the nearest rim edge of that part that takes the
  // vertex (ties to the lower edge). Parts out of each other's reach cost their
  // boxes alone; within reach, brute force over the rims (tens of vertices).
  // Output sorted by (vertex, edge_component).
  // @throws InputError on a non-finite position or a wrong column count.
  void findRims(const Points3& p_WV, std::span<const TissueRimContact> previous, std::vector<TissueRimContact>& out);
  // find, findEdges and findRims at once, on positions checked and boxed once (the
  // engine's per-step query): the same results; parts out of each other's widest
  // reach cost their boxes alone. `previous` is the last call's `out`.
  // @throws InputError on a non-finite position or a wrong column count.
  void findAll(const Points3& p_WV, const TissueContactSet& previous, TissueContactSet& out,
               TissueContactStats* stats = nullptr);
  // The feature edges (node pairs, lower node first), in order of their nodes.
  const std::vector<std::array<int, 2>>& featureEdges() const { return feature_edges_; }

  const std::vector<int>& components() const { return component_; }
  int componentCount() const { return component_count_; }
  const TissueProximityDef& def() const { return def_; }

 private:
  bool excluded(int vertex, int triangle);
  // The queries after the positions are checked and part_ holds the part boxes.
  void findVertices(const Points3& p_WV, std::span<const TissueContact> previous, std::vector<TissueContact>& out,
                    TissueContactStats* stats);
  void findEdgePairs(const Points3& p_WV, std::span<const TissueEdgeContact> previous,
                     std::vector<TissueEdgeContact>& out);
  void findRimPairs(const Points3& p_WV, std::span<const TissueRimContact> previous, std::vector<TissueRimContact>& out);

  TissueProximityDef def_;
  std::vector<Triangle> triangles_;
  std::vector<int> component_;
  int component_count_ = 0;
  std::vector<int> adjacency_begin_, adjacency_;  // vertex graph (CSR), for the ring exclusion
  std::vector<std::array<int, 2>> feature_edges_;
  std::vector<std::uint8_t> boundary_edge_;  // per feature edge: on one triangle only
  std::vector<int> rim_triangle_;            // per feature edge: its triangle if a boundary edge, else -1
  std::vector<Aabb> part_;                   // scratch: each part's box at the positions of the query
  void findFeatureEdges(const Points3* rest_W);
  // Grid scratch: (cell key, triangle) sorted by key.
  std::vector<std::pair<std::uint64_t, int>> cells_;
  // Ring exclusion scratch: stamp per vertex of the last BFS.
  std::vector<int> ring_stamp_;
  std::vector<int> ring_queue_;
  int ring_vertex_ = -1;
};

// The same contacts by testing every (vertex, triangle) pair: the reference the
// tests hold the grid to.
void findTissueContactsBruteForce(std::span<const Triangle> triangles, const Points3& p_WV, const TissueProximityDef& def,
                                  std::span<const TissueContact> previous, std::vector<TissueContact>& out);

}  // namespace sutura::collision
