// The surface model: a mass-spring network built from a closed triangle mesh
// and physical material parameters. See docs/material.md for the mapping.
#pragma once

#include <sutura/tissue/mass_spring.hpp>
#include <sutura/tissue/material.hpp>
#include <sutura/tissue/mesh.hpp>

#include <cstdint>
#include <vector>

namespace sutura::tissue {

// What the material mapping produced, for reports and tests.
struct MaterialMapping {
  double bending_rigidity = 0.0;     // D = E t^3 / (12 (1 - nu^2)), N m
  double reference_frequency = 0.0;  // rad/s, lowest clamped bending mode estimate
  double stiffness_damping = 0.0;    // beta = 2 zeta / omega_ref, s
  double total_mass = 0.0;           // kg
  double axial_length = 0.0;         // m, along the mesh's longest bounding-box axis
  double mean_radius = 0.0;          // m, mean distance of the vertices from that axis
};

// Springs on every edge (Van Gelder: k_e = E t sum_T A_T / |e|^2), dihedral
// bending springs on every interior edge (k_b = 3 D |e|^2 / (2 (A_0 + A_1))),
// lumped masses rho t A_T / 3 per corner, stiffness-proportional damping
// beta = 2 zeta / omega_ref on both, nodal drag d_i = material.nodal_drag.
// `pinned` has one entry per vertex (empty: none pinned).
MassSpringModel buildSurfaceModel(const TriangleMesh& mesh, const MaterialDef& material,
                                  const std::vector<std::uint8_t>& pinned, const Vec3& gravity,
                                  MaterialMapping* mapping = nullptr);

}  // namespace sutura::tissue
