#include <sutura/tissue/surface_model.hpp>

#include <cmath>

namespace sutura::tissue {

namespace {

// Lowest bending mode of a clamped-clamped thin-walled tube (Euler-Bernoulli):
// omega_1 = (4.730 / L)^2 sqrt(E I / (rho A)), with I = pi r^3 t and A = 2 pi r t,
// so sqrt(E I / (rho A)) = r sqrt(E / (2 rho)). The vessel is the paper's case;
// for other meshes it is an estimate of the slowest structural mode.
void estimateReferenceFrequency(const TriangleMesh& mesh, const MaterialDef& material, MaterialMapping& out) {
  const Vec3 lo = mesh.vertices.rowwise().minCoeff();
  const Vec3 hi = mesh.vertices.rowwise().maxCoeff();
  Eigen::Index axis = 0;
  (hi - lo).maxCoeff(&axis);
  const Vec3 centre = 0.5 * (lo + hi);
  double radius_sum = 0.0;
  for (int i = 0; i < mesh.vertexCount(); ++i) {
    Vec3 d = mesh.vertices.col(i) - centre;
    d[axis] = 0.0;
    radius_sum += d.norm();
  }
  out.axial_length = (hi - lo)[axis];
  out.mean_radius = radius_sum / mesh.vertexCount();
  const double beta_l = 4.730 / out.axial_length;
  out.reference_frequency = beta_l * beta_l * out.mean_radius * std::sqrt(material.youngs_modulus / (2.0 * material.density));
}

}  // namespace

MassSpringModel buildSurfaceModel(const TriangleMesh& mesh, const MaterialDef& material,
                                  const std::vector<std::uint8_t>& pinned, const Vec3& gravity,
                                  MaterialMapping* mapping) {
  validate(material);
  // Open meshes are models too (a boundary edge has its spring and no hinge): whether
  // a scene's asset must be closed is the scene's rule (TissueDef::mesh_open).
  MeshCheckOptions check;
  check.require_closed = false;
  validateMesh(mesh, "tissue mesh", check);
  const int n = mesh.vertexCount();
  if (!pinned.empty() && static_cast<int>(pinned.size()) != n) {
    throw InputError("pinned", "needs one entry per vertex");
  }
  MaterialMapping map;
  map.bending_rigidity = material.youngs_modulus * std::pow(material.thickness, 3) /
                         (12.0 * (1.0 - material.poisson_ratio * material.poisson_ratio));
  estimateReferenceFrequency(mesh, material, map);
  map.stiffness_damping = map.reference_frequency > 0 ? 2.0 * material.damping_ratio / map.reference_frequency : 0.0;

  MassSpringModel model;
  model.rest_positions = mesh.vertices;
  model.mass.assign(n, 0.0);
  model.drag.assign(n, material.nodal_drag);
  model.pinned = pinned.empty() ? std::vector<std::uint8_t>(n, 0) : pinned;
  model.gravity = gravity;

  std::vector<double> area(mesh.triangles.size());
  for (int t = 0; t < mesh.triangleCount(); ++t) {
    const Triangle& tri = mesh.triangles[t];
    area[t] = 0.5 * (mesh.vertices.col(tri[1]) - mesh.vertices.col(tri[0]))
                        .cross(mesh.vertices.col(tri[2]) - mesh.vertices.col(tri[0]))
                        .norm();
    for (int k = 0; k < 3; ++k) model.mass[tri[k]] += material.density * material.thickness * area[t] / 3.0;
  }

  const double beta = map.stiffness_damping;
  const double et = material.youngs_modulus * material.thickness;
  const std::vector<MeshEdge> edges = buildEdges(mesh);
  for (const MeshEdge& e : edges) {
    const double rest = (mesh.vertices.col(e.v0) - mesh.vertices.col(e.v1)).norm();
    const double sum_area = area[e.tri0] + (e.tri1 >= 0 ? area[e.tri1] : 0.0);
    const double k = et * sum_area / (rest * rest);
    model.springs.add(e.v0, e.v1, k, rest, beta * k);
    if (e.tri1 < 0) continue;
    // Hinge oriented as in tri0 so the dihedral sign convention holds.
    const Triangle& t0 = mesh.triangles[e.tri0];
    int e0 = e.v0, e1 = e.v1;
    for (int c = 0; c < 3; ++c) {
      if (t0[c] == e.v1 && t0[(c + 1) % 3] == e.v0) std::swap(e0, e1);
    }
    const double kb = 3.0 * map.bending_rigidity * rest * rest / (2.0 * sum_area);
    model.bending.nodes.push_back({e0, e1, e.opposite0, e.opposite1});
    model.bending.stiffness.push_back(kb);
    model.bending.rest_angle.push_back(dihedralAngle(mesh.vertices.col(e0), mesh.vertices.col(e1),
                                                     mesh.vertices.col(e.opposite0), mesh.vertices.col(e.opposite1)));
    model.bending.damping.push_back(beta * kb);
  }
  map.total_mass = model.totalMass();
  if (mapping) *mapping = map;
  return model;
}

}  // namespace sutura::tissue
