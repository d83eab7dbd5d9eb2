/** @file atlas_packing.h
 *  @brief Internal: orients flattened atlas charts and packs them into the unit square. */
#pragma once

#include <vector>

#include "renderer/internal/atlas_geometry.h"
#include "renderer/mesh.h"

namespace pb {
namespace atlas {

// A chart flattened into its own frame: points rotated so that its minimum-area bounding
// rectangle is [0, width] x [0, height] with width >= height.
struct FlatChart {
  std::vector<int> vertices;  // mesh position index per chart point
  std::vector<D2> points;
  std::vector<Tri> faces;  // chart point indices, parallel to the chart's faces
  double width = 0, height = 0;
};

// Rotates the projected `flat->points` into the frame FlatChart describes and sets its width
// and height.
void AlignToMinAreaRect(FlatChart* flat);

struct Placement {
  int x = 0, y = 0;  // grid cell of the footprint's lower-left corner
  int turn = 0;      // quarter turns counter-clockwise
};

// Largest global scale (UV units per 3D unit) at which all charts pack into the unit square
// with `pad` around each, on a `grid` x `grid` board; -1 when none is found. Fills `out` with
// one placement per chart.
double FindScale(const std::vector<FlatChart>& flats, double pad, int grid,
                 std::vector<Placement>* out);

// Final UV (in double) of every point of `flat`, scaled by `scale`, padded by `pad` and put
// where `p` says on a board of `cell`-sized cells.
std::vector<D2> PlacedPoints(const FlatChart& flat, const Placement& p, double scale, double pad,
                             double cell);

}  // namespace atlas
}  // namespace pb
