#include "tests/geometry/atlas_test_util.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <string>
#include <tuple>

namespace pb::fixtures {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Splits quad (a, b, c, d), counter-clockwise, into two triangles.
void AddQuad(int a, int b, int c, int d, Mesh* mesh) {
  mesh->faces.push_back({a, b, c});
  mesh->faces.push_back({a, c, d});
}

double Cross(Vec2 a, Vec2 b) { return double(a.x) * b.y - double(a.y) * b.x; }

double PointSegmentDistance(Vec2 p, Vec2 a, Vec2 b) {
  const double ex = double(b.x) - a.x, ey = double(b.y) - a.y;
  const double len2 = ex * ex + ey * ey;
  double t = len2 > 0 ? ((double(p.x) - a.x) * ex + (double(p.y) - a.y) * ey) / len2 : 0;
  t = std::clamp(t, 0.0, 1.0);
  const double dx = a.x + t * ex - p.x, dy = a.y + t * ey - p.y;
  return std::sqrt(dx * dx + dy * dy);
}

bool SegmentsCross(Vec2 a, Vec2 b, Vec2 c, Vec2 d) {
  const double d1 = Cross(b - a, c - a), d2 = Cross(b - a, d - a);
  const double d3 = Cross(d - c, a - c), d4 = Cross(d - c, b - c);
  return ((d1 > 0) != (d2 > 0)) && ((d3 > 0) != (d4 > 0)) && d1 != 0 && d2 != 0 && d3 != 0 &&
         d4 != 0;
}

bool PointInTriangle(Vec2 p, const std::array<Vec2, 3>& t) {
  const double a = Cross(t[1] - t[0], p - t[0]), b = Cross(t[2] - t[1], p - t[1]),
               c = Cross(t[0] - t[2], p - t[2]);
  return (a >= 0 && b >= 0 && c >= 0) || (a <= 0 && b <= 0 && c <= 0);
}

double TriangleDistance(const std::array<Vec2, 3>& s, const std::array<Vec2, 3>& t) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (SegmentsCross(s[i], s[(i + 1) % 3], t[j], t[(j + 1) % 3])) return 0;
  if (PointInTriangle(s[0], t) || PointInTriangle(t[0], s)) return 0;
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      best = std::min(best, PointSegmentDistance(s[i], t[j], t[(j + 1) % 3]));
      best = std::min(best, PointSegmentDistance(t[i], s[j], s[(j + 1) % 3]));
    }
  return best;
}

int Find(std::vector<int>& parent, int x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}

}  // namespace

Mesh Icosphere(int subdivisions) {
  const float t = (1 + std::sqrt(5.f)) / 2;
  Mesh mesh;
  mesh.positions = {{-1, t, 0},  {1, t, 0},  {-1, -t, 0}, {1, -t, 0}, {0, -1, t},  {0, 1, t},
                    {0, -1, -t}, {0, 1, -t}, {t, 0, -1},  {t, 0, 1},  {-t, 0, -1}, {-t, 0, 1}};
  mesh.faces = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> midpoint;
    auto mid = [&](int a, int b) {
      const auto key = std::minmax(a, b);
      const auto it = midpoint.find(key);
      if (it != midpoint.end()) return it->second;
      mesh.positions.push_back((mesh.positions[a] + mesh.positions[b]) * 0.5f);
      return midpoint[key] = int(mesh.positions.size()) - 1;
    };
    std::vector<Tri> next;
    for (const Tri& f : mesh.faces) {
      const int ab = mid(f[0], f[1]), bc = mid(f[1], f[2]), ca = mid(f[2], f[0]);
      next.insert(next.end(), {{f[0], ab, ca}, {f[1], bc, ab}, {f[2], ca, bc}, {ab, bc, ca}});
    }
    mesh.faces = std::move(next);
  }
  for (Vec3& p : mesh.positions) p = Normalize(p);
  // Orient every face outwards (the sphere is convex, so the centroid tells).
  for (Tri& f : mesh.faces) {
    const Vec3 a = mesh.positions[f[0]], b = mesh.positions[f[1]], c = mesh.positions[f[2]];
    if (Dot(Cross(b - a, c - a), a + b + c) < 0) std::swap(f[1], f[2]);
  }
  return mesh;
}

Mesh Cube(int cells) {
  Mesh mesh;
  std::map<std::tuple<int, int, int>, int> index;
  auto vertex = [&](int x, int y, int z) {
    const auto key = std::make_tuple(x, y, z);
    const auto it = index.find(key);
    if (it != index.end()) return it->second;
    mesh.positions.push_back({2.f * x / cells - 1, 2.f * y / cells - 1, 2.f * z / cells - 1});
    return index[key] = int(mesh.positions.size()) - 1;
  };
  // Each side: an origin corner and two grid directions whose cross product points outwards.
  struct Side {
    std::array<int, 3> origin, du, dv;
  };
  const int n = cells;
  const Side sides[6] = {
      {{n, 0, 0}, {0, 1, 0}, {0, 0, 1}}, {{0, 0, 0}, {0, 0, 1}, {0, 1, 0}},
      {{0, n, 0}, {0, 0, 1}, {1, 0, 0}}, {{0, 0, 0}, {1, 0, 0}, {0, 0, 1}},
      {{0, 0, n}, {1, 0, 0}, {0, 1, 0}}, {{0, 0, 0}, {0, 1, 0}, {1, 0, 0}},
  };
  for (const Side& s : sides)
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j) {
        auto at = [&](int a, int b) {
          return vertex(s.origin[0] + a * s.du[0] + b * s.dv[0],
                        s.origin[1] + a * s.du[1] + b * s.dv[1],
                        s.origin[2] + a * s.du[2] + b * s.dv[2]);
        };
        AddQuad(at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1), &mesh);
      }
  return mesh;
}

Mesh Torus(int major_segments, int minor_segments, float major, float minor) {
  Mesh mesh;
  const int m = major_segments, n = minor_segments;
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) {
      const double u = 2 * kPi * i / m, v = 2 * kPi * j / n;
      const double ring = major + minor * std::cos(v);
      mesh.positions.push_back(
          {float(ring * std::cos(u)), float(ring * std::sin(u)), float(minor * std::sin(v))});
    }
  auto at = [&](int i, int j) { return (i % m) * n + (j % n); };
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j)
      AddQuad(at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1), &mesh);
  return mesh;
}

Mesh Grid(int cells) {
  Mesh mesh;
  for (int j = 0; j <= cells; ++j)
    for (int i = 0; i <= cells; ++i)
      mesh.positions.push_back({float(i) / cells, float(j) / cells, 0});
  auto at = [&](int i, int j) { return j * (cells + 1) + i; };
  for (int j = 0; j < cells; ++j)
    for (int i = 0; i < cells; ++i)
      AddQuad(at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1), &mesh);
  return mesh;
}

Mesh SpiralRamp(float turns, int segments_per_turn, float pitch) {
  Mesh mesh;
  const int steps = int(std::ceil(turns * segments_per_turn));
  constexpr int kRadial = 3;
  for (int i = 0; i <= steps; ++i) {
    const double a = 2 * kPi * turns * i / steps;
    const double z = pitch * turns * i / steps;
    for (int j = 0; j <= kRadial; ++j) {
      const double r = 0.5 + 0.5 * j / kRadial;
      mesh.positions.push_back({float(r * std::cos(a)), float(r * std::sin(a)), float(z)});
    }
  }
  auto at = [&](int i, int j) { return i * (kRadial + 1) + j; };
  // Radius then angle: r_hat x theta_hat = +z, so faces are counter-clockwise from above.
  for (int i = 0; i < steps; ++i)
    for (int j = 0; j < kRadial; ++j)
      AddQuad(at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j), &mesh);
  return mesh;
}

void AppendPart(const Mesh& part, Vec3 offset, int label, Mesh* mesh) {
  const int base = int(mesh->positions.size());
  for (const Vec3& p : part.positions) mesh->positions.push_back(p + offset);
  for (const Tri& f : part.faces) {
    mesh->faces.push_back({f[0] + base, f[1] + base, f[2] + base});
    mesh->face_labels.push_back(label);
  }
  mesh->label_names.push_back("part" + std::to_string(label));
}

Mesh MultiPart() {
  Mesh mesh;
  AppendPart(Icosphere(3), {0, 0, 0}, 0, &mesh);
  AppendPart(Cube(6), {3, 0, 0}, 1, &mesh);
  AppendPart(Torus(48, 16, 1.f, 0.3f), {0, 3, 0}, 2, &mesh);
  Mesh small = Icosphere(2);
  for (Vec3& p : small.positions) p = p * 0.2f;
  AppendPart(small, {1.2f, 0, 0.9f}, 3, &mesh);
  return mesh;
}

std::vector<int> UvCharts(const Mesh& mesh, int* num_charts) {
  std::vector<int> parent(mesh.uvs.size());
  std::iota(parent.begin(), parent.end(), 0);
  for (const Tri& t : mesh.face_uvs) {
    parent[Find(parent, t[1])] = Find(parent, t[0]);
    parent[Find(parent, t[2])] = Find(parent, t[0]);
  }
  std::map<int, int> id;
  std::vector<int> chart(mesh.face_uvs.size());
  for (size_t f = 0; f < mesh.face_uvs.size(); ++f) {
    const int root = Find(parent, mesh.face_uvs[f][0]);
    const auto it = id.emplace(root, int(id.size())).first;
    chart[f] = it->second;
  }
  *num_charts = int(id.size());
  return chart;
}

std::array<Vec2, 3> UvTriangle(const Mesh& mesh, int f) {
  const Tri& t = mesh.face_uvs[f];
  return {mesh.uvs[t[0]], mesh.uvs[t[1]], mesh.uvs[t[2]]};
}

double SignedArea(const std::array<Vec2, 3>& t) { return 0.5 * Cross(t[1] - t[0], t[2] - t[0]); }

double MinDistanceBetweenCharts(const Mesh& mesh, const std::vector<int>& chart_of_face,
                                double radius) {
  struct Item {
    float x0, x1, y0, y1;
    int face;
  };
  std::vector<Item> items;
  for (int f = 0; f < int(mesh.face_uvs.size()); ++f) {
    const auto t = UvTriangle(mesh, f);
    items.push_back({std::min({t[0].x, t[1].x, t[2].x}), std::max({t[0].x, t[1].x, t[2].x}),
                     std::min({t[0].y, t[1].y, t[2].y}), std::max({t[0].y, t[1].y, t[2].y}), f});
  }
  std::sort(items.begin(), items.end(), [](const Item& a, const Item& b) { return a.x0 < b.x0; });
  double best = radius;
  for (size_t i = 0; i < items.size(); ++i)
    for (size_t j = i + 1; j < items.size() && items[j].x0 <= items[i].x1 + radius; ++j) {
      const Item &a = items[i], &b = items[j];
      if (chart_of_face[a.face] == chart_of_face[b.face]) continue;
      if (b.y0 > a.y1 + radius || a.y0 > b.y1 + radius) continue;
      best = std::min(best, TriangleDistance(UvTriangle(mesh, a.face), UvTriangle(mesh, b.face)));
    }
  return best;
}

}  // namespace pb::fixtures
