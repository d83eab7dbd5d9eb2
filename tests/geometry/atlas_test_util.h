/** @file atlas_test_util.h
 *  @brief Procedural meshes and UV checks shared by the atlas and texel map tests. */
#pragma once

#include <array>
#include <vector>

#include "renderer/mesh.h"

namespace pb::fixtures {

/// Unit icosphere, outward counter-clockwise faces; 20 * 4^subdivisions faces.
Mesh Icosphere(int subdivisions);

/// Closed cube [-1,1]^3 whose sides are `cells` x `cells` grids of quads (welded at the edges).
Mesh Cube(int cells);

/// Torus around z with tube radius `minor` at distance `major`; closed, genus 1.
Mesh Torus(int major_segments, int minor_segments, float major, float minor);

/// Flat `cells` x `cells` grid over [0,1]^2 at z = 0, facing +z.
Mesh Grid(int cells);

/// Helical ramp between radii 0.5 and 1 climbing `pitch` per turn: every normal is within a
/// few degrees of +z, yet its projection along z covers itself once per turn.
Mesh SpiralRamp(float turns, int segments_per_turn, float pitch);

/// Several closed parts side by side (icosphere, cube, torus, small sphere), labelled per part
/// in face_labels, like the procedural creatures.
Mesh MultiPart();

/// Appends `part` moved by `offset` to `mesh`, labelling its faces `label`.
void AppendPart(const Mesh& part, Vec3 offset, int label, Mesh* mesh);

/// Chart id per face: connected components of faces that share a UV index.
std::vector<int> UvCharts(const Mesh& mesh, int* num_charts);

/// Smallest UV distance between triangles of different charts, looking only at pairs closer
/// than `radius` (returns `radius` when there are none).
double MinDistanceBetweenCharts(const Mesh& mesh, const std::vector<int>& chart_of_face,
                                double radius);

/// UV triangle of face f.
std::array<Vec2, 3> UvTriangle(const Mesh& mesh, int f);

/// Signed area of a 2D triangle (positive when counter-clockwise).
double SignedArea(const std::array<Vec2, 3>& t);

}  // namespace pb::fixtures
