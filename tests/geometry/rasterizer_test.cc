#include "renderer/rasterizer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace pb {
namespace {

// Double-precision vector for the analytic expectations.
struct D3 {
  double x = 0, y = 0, z = 0;
};
D3 ToD3(Vec3 v) { return {v.x, v.y, v.z}; }
D3 operator+(D3 a, D3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
D3 operator-(D3 a, D3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
D3 operator*(D3 a, double s) { return {a.x * s, a.y * s, a.z * s}; }
double DotD(D3 a, D3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
double LengthD(D3 a) { return std::sqrt(DotD(a, a)); }

struct Pixel {
  double x, y;
};

// Pixel coordinates of p under the camera's own View and Projection (row 0 at the top).
Pixel ToPixel(const Camera& camera, Vec3 p, int width, int height) {
  const Mat4 m = camera.Projection() * camera.View();
  double clip[4];
  for (int r = 0; r < 4; ++r)
    clip[r] = double(m(r, 0)) * p.x + double(m(r, 1)) * p.y + double(m(r, 2)) * p.z + m(r, 3);
  return {(clip[0] / clip[3] + 1) / 2 * width, (1 - clip[1] / clip[3]) / 2 * height};
}

// World-space direction of the ray through the centre of pixel (x, y).
D3 PixelRay(const Camera& camera, int x, int y, int width, int height) {
  const Mat4 view = camera.View();
  const double f = camera.Projection()(0, 0);
  const double nx = (x + 0.5) / width * 2 - 1, ny = 1 - (y + 0.5) / height * 2;
  const double d[3] = {nx / f, ny / f, -1};
  D3 world;  // transpose of the view rotation
  world.x = view(0, 0) * d[0] + view(1, 0) * d[1] + view(2, 0) * d[2];
  world.y = view(0, 1) * d[0] + view(1, 1) * d[1] + view(2, 1) * d[2];
  world.z = view(0, 2) * d[0] + view(1, 2) * d[1] + view(2, 2) * d[2];
  return world;
}

// Distance along the camera's -z axis of a world point.
double ViewDepth(const Camera& camera, D3 p) {
  const Mat4 view = camera.View();
  const D3 back{view(2, 0), view(2, 1), view(2, 2)};
  return -DotD(p - ToD3(camera.eye), back);
}

// Signed distance (pixels) of (px, py) from the line a->b; positive on the left in y-down.
double EdgeDistance(Pixel a, Pixel b, double px, double py) {
  const double dx = b.x - a.x, dy = b.y - a.y;
  return (dx * (py - a.y) - dy * (px - a.x)) / std::hypot(dx, dy);
}

// +1 inside, -1 outside, 0 within `margin` pixels of an edge of a projected convex polygon.
int InsideConvex(const std::vector<Pixel>& poly, double px, double py, double margin = 1e-3) {
  double area = 0;
  for (size_t k = 0; k < poly.size(); ++k) {
    const Pixel a = poly[k], b = poly[(k + 1) % poly.size()];
    area += a.x * b.y - b.x * a.y;
  }
  double lowest = std::numeric_limits<double>::infinity();
  for (size_t k = 0; k < poly.size(); ++k) {
    const double d = EdgeDistance(poly[k], poly[(k + 1) % poly.size()], px, py);
    lowest = std::min(lowest, area > 0 ? d : -d);
  }
  return lowest > margin ? 1 : (lowest < -margin ? -1 : 0);
}

Mesh MakeMesh(std::vector<Vec3> positions, std::vector<Tri> faces) {
  Mesh mesh;
  mesh.positions = std::move(positions);
  mesh.faces = std::move(faces);
  return mesh;
}

Camera AxisCamera(float distance) {
  Camera camera;
  camera.eye = {0, 0, distance};
  camera.target = {0, 0, 0};
  return camera;
}

RasterOptions Threads(int n) {
  RasterOptions options;
  options.threads = n;
  return options;
}

// Rasterizes face f of `mesh` on its own.
RasterBuffers RasterizeFace(const Mesh& mesh, int f, const Camera& camera, int size) {
  Mesh one = MakeMesh(mesh.positions, {mesh.faces[f]});
  return Rasterize(one, camera, size, size, Threads(1));
}

TEST(RasterizerTest, SingleTriangleCoversThePixelCentresInsideItsProjection) {
  const Camera camera = OrbitCamera(2.0f, 20, 35);
  const Mesh mesh = MakeMesh({{-0.5f, 0, 0.2f}, {0.6f, 0.1f, -0.3f}, {0, 0.8f, 0.1f}}, {{0, 1, 2}});
  const int size = 64;
  const RasterBuffers r = Rasterize(mesh, camera, size, size);
  ASSERT_EQ(r.width, size);
  ASSERT_EQ(r.height, size);
  const std::vector<Pixel> v = {ToPixel(camera, mesh.positions[0], size, size),
                                ToPixel(camera, mesh.positions[1], size, size),
                                ToPixel(camera, mesh.positions[2], size, size)};
  int inside = 0, ambiguous = 0, covered = 0;
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const int expected = InsideConvex(v, x + 0.5, y + 0.5);
      const int face = r.face[y * size + x];
      covered += face >= 0;
      if (expected == 0) {
        ++ambiguous;
        continue;
      }
      inside += expected > 0;
      EXPECT_EQ(face, expected > 0 ? 0 : -1) << "pixel " << x << "," << y;
    }
  }
  EXPECT_GT(inside, 200);
  EXPECT_LE(ambiguous, 2);
  EXPECT_EQ(r.covered, covered);
}

TEST(RasterizerTest, FanSharingEdgesThroughPixelCentresCoversEachPixelOnce) {
  // Eight triangles around the centre of a square; with an odd image size the axis edges run
  // exactly through a row and a column of pixel centres, so only the fill rule decides them.
  std::vector<Vec3> positions = {{0, 0, 0},  {1, 0, 0},   {1, 1, 0},  {0, 1, 0}, {-1, 1, 0},
                                 {-1, 0, 0}, {-1, -1, 0}, {0, -1, 0}, {1, -1, 0}};
  std::vector<Tri> faces;
  for (int i = 0; i < 8; ++i) faces.push_back({0, 1 + i, 1 + (i + 1) % 8});
  faces[3] = {faces[3][0], faces[3][2], faces[3][1]};  // winding must not matter
  const Mesh mesh = MakeMesh(positions, faces);
  const Camera camera = AxisCamera(3);
  const int size = 63;
  std::vector<int> owners(size * size, 0);
  std::vector<int> owner(size * size, -1);
  int alone_total = 0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const RasterBuffers alone = RasterizeFace(mesh, f, camera, size);
    alone_total += alone.covered;
    for (int i = 0; i < size * size; ++i) {
      if (alone.face[i] < 0) continue;
      ++owners[i];
      owner[i] = f;
    }
  }
  const RasterBuffers together = Rasterize(mesh, camera, size, size);
  EXPECT_EQ(together.covered, alone_total);
  const Pixel lo = ToPixel(camera, {-1, 1, 0}, size, size);
  const Pixel hi = ToPixel(camera, {1, -1, 0}, size, size);
  int on_axes = 0;
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const int i = y * size + x;
      EXPECT_LE(owners[i], 1) << "pixel " << x << "," << y << " drawn twice";
      EXPECT_EQ(together.face[i], owner[i]) << "pixel " << x << "," << y;
      const double px = x + 0.5, py = y + 0.5;
      if (px > lo.x + 1e-3 && px < hi.x - 1e-3 && py > lo.y + 1e-3 && py < hi.y - 1e-3) {
        EXPECT_EQ(owners[i], 1) << "gap at pixel " << x << "," << y;
        on_axes += (x == size / 2 || y == size / 2);
      } else if (px < lo.x - 1e-3 || px > hi.x + 1e-3 || py < lo.y - 1e-3 || py > hi.y + 1e-3) {
        EXPECT_EQ(owners[i], 0);
      }
    }
  }
  EXPECT_GT(on_axes, 20);
}

TEST(RasterizerTest, JitteredGridCoversItsOutlineWithoutGapsOrOverlaps) {
  // A planar grid with jittered interior vertices seen at an angle.
  const int n = 6;
  std::vector<Vec3> positions;
  for (int j = 0; j <= n; ++j) {
    for (int i = 0; i <= n; ++i) {
      float x = -0.6f + 1.2f * i / n, y = -0.35f + 1.2f * j / n;
      if (i > 0 && i < n && j > 0 && j < n) {
        x += 0.07f * std::sin(float(3 * i + 7 * j));
        y += 0.07f * std::cos(float(5 * i + 2 * j));
      }
      positions.push_back({x, y, 0.1f * x});
    }
  }
  std::vector<Tri> faces;
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i < n; ++i) {
      const int a = j * (n + 1) + i, b = a + 1, c = a + n + 1, d = c + 1;
      faces.push_back((i + j) % 2 ? Tri{a, b, d} : Tri{a, b, c});
      faces.push_back((i + j) % 2 ? Tri{a, d, c} : Tri{b, d, c});
    }
  }
  const Mesh mesh = MakeMesh(positions, faces);
  const Camera camera = OrbitCamera(1.6f, 25, 70);
  const int size = 72;
  std::vector<int> owners(size * size, 0);
  int alone_total = 0;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const RasterBuffers alone = RasterizeFace(mesh, f, camera, size);
    alone_total += alone.covered;
    for (int i = 0; i < size * size; ++i) owners[i] += alone.face[i] >= 0;
  }
  const RasterBuffers together = Rasterize(mesh, camera, size, size);
  EXPECT_EQ(together.covered, alone_total);
  // The outline is the projected square, a convex quad since the grid is planar.
  const std::vector<Pixel> outline = {ToPixel(camera, positions[0], size, size),
                                      ToPixel(camera, positions[n], size, size),
                                      ToPixel(camera, positions[(n + 1) * (n + 1) - 1], size, size),
                                      ToPixel(camera, positions[n * (n + 1)], size, size)};
  int interior = 0;
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const int i = y * size + x;
      EXPECT_LE(owners[i], 1) << "pixel " << x << "," << y << " drawn twice";
      EXPECT_EQ(together.face[i] >= 0, owners[i] == 1);
      const int inside = InsideConvex(outline, x + 0.5, y + 0.5);
      if (inside > 0) {
        EXPECT_EQ(owners[i], 1) << "gap at pixel " << x << "," << y;
        ++interior;
      } else if (inside < 0) {
        EXPECT_EQ(owners[i], 0) << "spill at pixel " << x << "," << y;
      }
    }
  }
  EXPECT_GT(interior, 500);
}

TEST(RasterizerTest, NearestSurfaceWinsWhateverTheFaceOrder) {
  // A small quad at z = 0.5 in front of a large one at z = -0.5.
  const std::vector<Vec3> positions = {
      {-0.5f, -0.5f, 0.5f}, {0.5f, -0.5f, 0.5f}, {0.5f, 0.5f, 0.5f}, {-0.5f, 0.5f, 0.5f},
      {-1, -1, -0.5f},      {1, -1, -0.5f},      {1, 1, -0.5f},      {-1, 1, -0.5f}};
  const std::vector<Tri> near_faces = {{0, 1, 2}, {0, 2, 3}}, far_faces = {{4, 5, 6}, {4, 6, 7}};
  const Camera camera = AxisCamera(3);
  const int size = 64;
  for (bool near_first : {true, false}) {
    std::vector<Tri> faces = near_first ? near_faces : far_faces;
    for (const Tri& t : near_first ? far_faces : near_faces) faces.push_back(t);
    const RasterBuffers r = Rasterize(MakeMesh(positions, faces), camera, size, size);
    const int near_base = near_first ? 0 : 2, far_base = near_first ? 2 : 0;
    for (int y = 0; y < size; ++y) {
      for (int x = 0; x < size; ++x) {
        const D3 dir = PixelRay(camera, x, y, size, size);
        const D3 eye = ToD3(camera.eye);
        const auto hits_square = [&](double z, double half, double margin) {
          const D3 p = eye + dir * ((z - eye.z) / dir.z);
          return std::max(std::fabs(p.x), std::fabs(p.y)) - half < margin;
        };
        const int i = y * size + x, face = r.face[i];
        if (hits_square(0.5, 0.5, -1e-4)) {
          EXPECT_TRUE(face == near_base || face == near_base + 1) << x << "," << y;
          EXPECT_NEAR(r.depth[i], 2.5, 1e-5);
        } else if (!hits_square(0.5, 0.5, 1e-4) && hits_square(-0.5, 1, -1e-4)) {
          EXPECT_TRUE(face == far_base || face == far_base + 1) << x << "," << y;
          EXPECT_NEAR(r.depth[i], 3.5, 1e-5);
        } else if (!hits_square(-0.5, 1, 1e-4)) {
          EXPECT_EQ(face, -1);
        }
      }
    }
  }
}

TEST(RasterizerTest, EqualDepthGoesToTheLowerFace) {
  const Mesh mesh = MakeMesh({{-1, -1, 0}, {1, -1, 0}, {0, 1, 0}, {-1, 1, 0.5f}},
                             {{0, 1, 2}, {0, 1, 2}, {0, 1, 3}});
  const RasterBuffers r = Rasterize(mesh, AxisCamera(3), 40, 40, Threads(3));
  int zero = 0;
  for (int f : r.face) {
    EXPECT_NE(f, 1);  // the duplicate of face 0 never shows
    zero += f == 0;
  }
  EXPECT_GT(zero, 0);
}

TEST(RasterizerTest, BarycentricsArePerspectiveCorrect) {
  // A quad on the slanted plane z = 0.8 x + 0.3 y, seen obliquely and close up.
  const auto plane_z = [](float x, float y) { return 0.8f * x + 0.3f * y; };
  const Mesh mesh = MakeMesh({{-1, -1, plane_z(-1, -1)},
                              {1, -1, plane_z(1, -1)},
                              {1, 1, plane_z(1, 1)},
                              {-1, 1, plane_z(-1, 1)}},
                             {{0, 1, 2}, {0, 2, 3}});
  const Camera camera = OrbitCamera(2.2f, 15, 80);
  const int size = 96;
  const RasterBuffers r = Rasterize(mesh, camera, size, size);
  const D3 n{-0.8, -0.3, 1}, eye = ToD3(camera.eye);
  const Mat4 view = camera.View();
  const D3 n_cam = ToD3(view.TransformDir({-0.8f, -0.3f, 1})) * (1 / LengthD(n));
  ASSERT_GT(r.covered, 2000);
  double worst_affine = 0;
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const int i = y * size + x, f = r.face[i];
      if (f < 0) continue;
      const D3 dir = PixelRay(camera, x, y, size, size);
      const D3 hit = eye + dir * (-DotD(n, eye) / DotD(n, dir));
      const D3 point = ToD3(r.point[i]);
      EXPECT_NEAR(point.x, hit.x, 1e-4) << x << "," << y;
      EXPECT_NEAR(point.y, hit.y, 1e-4) << x << "," << y;
      EXPECT_NEAR(point.z, hit.z, 1e-4) << x << "," << y;
      EXPECT_NEAR(r.depth[i], ViewDepth(camera, hit), 1e-4);
      // The barycentrics are the ones that rebuild the point.
      const float* b = &r.bary[3 * i];
      EXPECT_NEAR(b[0] + b[1] + b[2], 1, 1e-5);
      D3 rebuilt;
      for (int k = 0; k < 3; ++k) {
        EXPECT_GE(b[k], -1e-6);
        rebuilt = rebuilt + ToD3(mesh.positions[mesh.faces[f][k]]) * b[k];
      }
      EXPECT_NEAR(LengthD(rebuilt - hit), 0, 1e-4);
      // Flat camera-space normal of the plane, towards the camera.
      const D3 normal = ToD3(r.normal[i]);
      EXPECT_NEAR(std::fabs(DotD(normal, n_cam)), 1, 1e-5);
      EXPECT_LT(DotD(normal, ToD3(view.TransformPoint(r.point[i]))), 0);
      // How far screen-space interpolation would be off (the test must be able to tell).
      const Pixel v[3] = {ToPixel(camera, mesh.positions[mesh.faces[f][0]], size, size),
                          ToPixel(camera, mesh.positions[mesh.faces[f][1]], size, size),
                          ToPixel(camera, mesh.positions[mesh.faces[f][2]], size, size)};
      const double area =
          (v[1].x - v[0].x) * (v[2].y - v[0].y) - (v[2].x - v[0].x) * (v[1].y - v[0].y);
      D3 affine;
      for (int k = 0; k < 3; ++k) {
        const Pixel a = v[(k + 1) % 3], c = v[(k + 2) % 3];
        const double l = ((c.x - a.x) * (y + 0.5 - a.y) - (c.y - a.y) * (x + 0.5 - a.x)) / area;
        affine = affine + ToD3(mesh.positions[mesh.faces[f][k]]) * l;
      }
      worst_affine = std::max(worst_affine, LengthD(affine - hit));
    }
  }
  EXPECT_GT(worst_affine, 1e-2);
}

// A closed octahedron around (0, 0.25, 0) with outward counter-clockwise faces.
Mesh Octahedron() {
  const float r = 0.5f, c = 0.25f;
  return MakeMesh(
      {{r, c, 0}, {-r, c, 0}, {0, c + r, 0}, {0, c - r, 0}, {0, c, r}, {0, c, -r}},
      {{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4}, {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}});
}

TEST(RasterizerTest, NormalsAreUnitFaceNormalsTowardsTheCamera) {
  Mesh mesh = Octahedron();
  std::swap(mesh.faces[1][0], mesh.faces[1][1]);  // an inconsistent winding must not matter
  std::swap(mesh.faces[6][1], mesh.faces[6][2]);
  const Camera camera = OrbitCamera(1.5f, 30, 20);
  const Mat4 view = camera.View();
  const RasterBuffers r = Rasterize(mesh, camera, 64, 64);
  ASSERT_GT(r.covered, 500);
  for (size_t i = 0; i < r.face.size(); ++i) {
    const int f = r.face[i];
    if (f < 0) continue;
    const Vec3 n = r.normal[i];
    EXPECT_NEAR(Length(n), 1, 1e-5);
    const Vec3 p = view.TransformPoint(r.point[i]);
    EXPECT_GT(Dot(n, p * -1.f), 0) << "normal points away from the camera";
    const Tri& t = mesh.faces[f];
    const Vec3 geometric = Normalize(Cross(mesh.positions[t[1]] - mesh.positions[t[0]],
                                           mesh.positions[t[2]] - mesh.positions[t[0]]));
    EXPECT_NEAR(std::fabs(Dot(n, view.TransformDir(geometric))), 1, 1e-5);
  }
}

TEST(RasterizerTest, CullingDropsOnlyClockwiseFaces) {
  const Mesh closed = Octahedron();
  const Camera camera = OrbitCamera(1.5f, 30, 20);
  RasterOptions cull;
  cull.cull_backfaces = true;
  // On a closed convex mesh with outward faces only back faces are hidden anyway.
  const RasterBuffers with = Rasterize(closed, camera, 48, 48, cull);
  const RasterBuffers without = Rasterize(closed, camera, 48, 48);
  EXPECT_EQ(with.face, without.face);
  EXPECT_EQ(with.covered, without.covered);
  // A single triangle: drawn when counter-clockwise towards the camera, culled when not.
  const Mesh ccw = MakeMesh({{-1, -1, 0}, {1, -1, 0}, {0, 1, 0}}, {{0, 1, 2}});
  const Mesh cw = MakeMesh({{-1, -1, 0}, {1, -1, 0}, {0, 1, 0}}, {{0, 2, 1}});
  EXPECT_GT(Rasterize(ccw, AxisCamera(3), 32, 32, cull).covered, 0);
  EXPECT_EQ(Rasterize(cw, AxisCamera(3), 32, 32, cull).covered, 0);
  EXPECT_EQ(Rasterize(cw, AxisCamera(3), 32, 32).covered,
            Rasterize(ccw, AxisCamera(3), 32, 32).covered);
}

TEST(RasterizerTest, BackgroundPixelsAreMarked) {
  const Mesh mesh = MakeMesh({{-0.3f, -0.3f, 0}, {0.3f, -0.3f, 0}, {0, 0.3f, 0}}, {{0, 1, 2}});
  const RasterBuffers r = Rasterize(mesh, AxisCamera(3), 40, 30);
  ASSERT_EQ(r.face.size(), 40u * 30);
  ASSERT_EQ(r.bary.size(), 3u * 40 * 30);
  ASSERT_EQ(r.depth.size(), 40u * 30);
  ASSERT_EQ(r.point.size(), 40u * 30);
  ASSERT_EQ(r.normal.size(), 40u * 30);
  int covered = 0, background = 0;
  for (int y = 0; y < r.height; ++y) {
    for (int x = 0; x < r.width; ++x) {
      const size_t i = size_t(y) * r.width + x;
      EXPECT_EQ(r.mask(x, y), r.face[i] >= 0);
      if (r.face[i] >= 0) {
        ++covered;
        EXPECT_NEAR(r.depth[i], 3, 1e-5);
        continue;
      }
      ++background;
      EXPECT_EQ(r.face[i], -1);
      EXPECT_TRUE(std::isinf(r.depth[i]) && r.depth[i] > 0);
      EXPECT_EQ(r.bary[3 * i] + r.bary[3 * i + 1] + r.bary[3 * i + 2], 0);
    }
  }
  EXPECT_EQ(r.covered, covered);
  EXPECT_GT(covered, 0);
  EXPECT_GT(background, 0);
  EXPECT_EQ(r.mask(0, 0), false);
}

// A UV sphere (a closed mesh with many small faces) around `centre`.
Mesh Sphere(int rings, int segments, float radius, Vec3 centre) {
  Mesh mesh;
  for (int j = 0; j <= rings; ++j) {
    const float theta = 3.14159265f * j / rings;
    for (int i = 0; i < segments; ++i) {
      const float phi = 2 * 3.14159265f * i / segments;
      mesh.positions.push_back(centre + Vec3{std::sin(theta) * std::cos(phi), std::cos(theta),
                                             std::sin(theta) * std::sin(phi)} *
                                            radius);
    }
  }
  for (int j = 0; j < rings; ++j) {
    for (int i = 0; i < segments; ++i) {
      const int a = j * segments + i, b = j * segments + (i + 1) % segments;
      const int c = a + segments, d = b + segments;
      if (j > 0) mesh.faces.push_back({a, b, c});
      if (j + 1 < rings) mesh.faces.push_back({b, d, c});
    }
  }
  return mesh;
}

void ExpectIdentical(const RasterBuffers& a, const RasterBuffers& b) {
  ASSERT_EQ(a.width, b.width);
  ASSERT_EQ(a.height, b.height);
  EXPECT_EQ(a.covered, b.covered);
  EXPECT_EQ(a.face, b.face);
  EXPECT_EQ(a.bary, b.bary);
  EXPECT_EQ(a.depth, b.depth);
  int differing = 0;
  for (size_t i = 0; i < a.point.size(); ++i) {
    differing += a.point[i].x != b.point[i].x || a.point[i].y != b.point[i].y ||
                 a.point[i].z != b.point[i].z || a.normal[i].x != b.normal[i].x ||
                 a.normal[i].y != b.normal[i].y || a.normal[i].z != b.normal[i].z;
  }
  EXPECT_EQ(differing, 0);
}

TEST(RasterizerTest, ThreadCountDoesNotChangeTheResult) {
  // Overlapping spheres (depth ties and overdraw), one of them cut by the near plane.
  Mesh mesh = Sphere(24, 36, 0.5f, {0, 0.25f, 0});
  const Mesh second = Sphere(12, 16, 0.4f, {0.3f, 0.3f, 0.9f});
  const int offset = int(mesh.positions.size());
  mesh.positions.insert(mesh.positions.end(), second.positions.begin(), second.positions.end());
  for (Tri t : second.faces) mesh.faces.push_back({t[0] + offset, t[1] + offset, t[2] + offset});
  const Camera camera = OrbitCamera(1.2f, 10, 80);
  const RasterBuffers reference = Rasterize(mesh, camera, 100, 90, Threads(1));
  EXPECT_GT(reference.covered, 1000);
  for (int threads : {2, 3, 8, 0}) {
    SCOPED_TRACE(threads);
    ExpectIdentical(reference, Rasterize(mesh, camera, 100, 90, Threads(threads)));
  }
}

TEST(RasterizerTest, FacesCrossingTheNearPlaneAreClipped) {
  // A floor that extends behind the camera: every face has corners behind it.
  const float e = 10;
  const Mesh floor =
      MakeMesh({{-e, 0, -e}, {e, 0, -e}, {e, 0, e}, {-e, 0, e}}, {{0, 1, 2}, {0, 2, 3}});
  Camera camera;
  camera.eye = {0, 0.5f, 0};
  camera.target = {0.2f, 0.3f, -1};
  const int size = 64;
  const RasterBuffers r = Rasterize(floor, camera, size, size, Threads(2));
  const D3 eye = ToD3(camera.eye);
  int checked = 0;
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const int i = y * size + x;
      const D3 dir = PixelRay(camera, x, y, size, size);
      const double t = dir.y < 0 ? -eye.y / dir.y : std::numeric_limits<double>::infinity();
      const D3 hit = eye + dir * (std::isinf(t) ? 0 : t);
      const double slack = std::isinf(t) ? -1 : e - std::max(std::fabs(hit.x), std::fabs(hit.z));
      const double tol = 1e-4 * (1 + t * t);  // grazing rays amplify float rounding
      if (slack > tol) {
        ASSERT_GE(r.face[i], 0) << "hole at " << x << "," << y;
        EXPECT_NEAR(LengthD(ToD3(r.point[i]) - hit), 0, tol) << x << "," << y;
        EXPECT_NEAR(r.depth[i], ViewDepth(camera, hit), tol);
        ++checked;
      } else if (slack < -tol) {
        EXPECT_EQ(r.face[i], -1) << x << "," << y;
      }
    }
  }
  EXPECT_GT(checked, size * size / 3);
}

TEST(RasterizerTest, ScreenFillingTriangleCoversEveryPixel) {
  const Mesh mesh = MakeMesh({{-50, -50, -1}, {50, -50, -1}, {0, 80, -1}}, {{0, 1, 2}});
  const RasterBuffers r = Rasterize(mesh, AxisCamera(1), 70, 70);
  EXPECT_EQ(r.covered, 70 * 70);
  for (float d : r.depth) EXPECT_NEAR(d, 2, 1e-5);
}

TEST(RasterizerTest, BadInputIsSkippedNotFatal) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const Mesh mesh = MakeMesh({{-1, -1, 0}, {1, -1, 0}, {0, 1, 0}, {nan, 0, 0}, {0.5f, 0.5f, 0}},
                             {{0, 1, 7}, {-1, 0, 1}, {0, 1, 3}, {0, 0, 1}, {0, 4, 4}, {0, 1, 2}});
  const RasterBuffers r = Rasterize(mesh, AxisCamera(3), 32, 32);
  EXPECT_GT(r.covered, 0);
  for (int f : r.face) EXPECT_TRUE(f == -1 || f == 5) << f;
  EXPECT_EQ(Rasterize(Mesh{}, AxisCamera(3), 16, 16).covered, 0);
  const RasterBuffers empty = Rasterize(mesh, AxisCamera(3), 0, 16);
  EXPECT_EQ(empty.width * empty.height, 0);
  EXPECT_TRUE(empty.face.empty());
  Camera away = AxisCamera(3);
  away.target = {0, 0, 6};  // everything is behind this one
  EXPECT_EQ(Rasterize(mesh, away, 16, 16).covered, 0);
}

}  // namespace
}  // namespace pb
