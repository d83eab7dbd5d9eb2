#include "renderer/uv_atlas.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <deque>
#include <limits>
#include <numeric>
#include <queue>
#include <tuple>
#include <unordered_map>
#include <utility>
#include <vector>

#include "renderer/internal/atlas_geometry.h"
#include "renderer/internal/atlas_packing.h"

namespace pb {
namespace {

using atlas::BoundsOf;
using atlas::Box;
using atlas::BoxesMeet;
using atlas::D2;
using atlas::Dot;
using atlas::FlatChart;
using atlas::Placement;
using atlas::SignedArea;
using atlas::Sub;
using atlas::Tri2;

constexpr double kPi = 3.14159265358979323846;

// 3D counterpart of atlas::D2, for projecting faces into chart planes.
struct D3 {
  double x = 0, y = 0, z = 0;
};

D3 ToD3(Vec3 v) { return {v.x, v.y, v.z}; }
D3 Sub(D3 a, D3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
D3 Add(D3 a, D3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
D3 Scale(D3 a, double s) { return {a.x * s, a.y * s, a.z * s}; }
double Dot(D3 a, D3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
D3 Cross(D3 a, D3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
double Length(D3 a) { return std::sqrt(Dot(a, a)); }
D3 Normalized(D3 a) {
  const double n = Length(a);
  return n > 0 ? Scale(a, 1 / n) : D3{0, 0, 0};
}

// Separating-axis test for two triangles of either winding. They "overlap" when every edge
// normal of both sees their projections interpenetrate by more than `eps`; shared edges and
// vertices, and zero-width slivers, therefore do not count. For convex polygons whose
// interiors are disjoint some edge normal separates them, so the test is exact up to `eps`.
bool TrianglesOverlap(const Tri2& a, const Tri2& b, double eps) {
  int axes = 0;
  for (int t = 0; t < 2; ++t) {
    const Tri2& tri = t == 0 ? a : b;
    for (int e = 0; e < 3; ++e) {
      const D2 d = Sub(tri[(e + 1) % 3], tri[e]);
      const double len = std::sqrt(Dot(d, d));
      if (!(len > 0)) continue;
      const D2 n{-d.y / len, d.x / len};
      double a0 = Dot(n, a[0]), a1 = a0, b0 = Dot(n, b[0]), b1 = b0;
      for (int k = 1; k < 3; ++k) {
        a0 = std::min(a0, Dot(n, a[k]));
        a1 = std::max(a1, Dot(n, a[k]));
        b0 = std::min(b0, Dot(n, b[k]));
        b1 = std::max(b1, Dot(n, b[k]));
      }
      if (std::min(a1, b1) - std::max(a0, b0) <= eps) return false;
      ++axes;
    }
  }
  return axes > 0;
}

// Spatial hash of triangle bounding boxes. Triangles are inserted one by one and each new one
// is queried against those already in, so every pair is tested once. Boxes that would cover
// too many cells go to a list that every query scans, which bounds memory for odd inputs.
class TriangleHash {
 public:
  TriangleHash(double cell, int max_id) : inv_cell_(1 / cell), stamp_(max_id, 0) {}

  void Clear() {
    cells_.clear();
    large_.clear();
  }

  void Insert(int id, const Box& box) {
    int ix0, iy0, ix1, iy1;
    if (!CellRange(box, &ix0, &iy0, &ix1, &iy1)) {
      large_.push_back(id);
      return;
    }
    for (int iy = iy0; iy <= iy1; ++iy)
      for (int ix = ix0; ix <= ix1; ++ix) cells_[Key(ix, iy)].push_back(id);
  }

  // Calls `fn(id)` once per stored id whose cells meet `box`; returns true as soon as fn does.
  template <typename Fn>
  bool AnyOf(const Box& box, Fn fn) {
    ++query_;
    auto visit = [&](int id) {
      if (stamp_[id] == query_) return false;
      stamp_[id] = query_;
      return fn(id);
    };
    for (int id : large_)
      if (visit(id)) return true;
    int ix0, iy0, ix1, iy1;
    if (!CellRange(box, &ix0, &iy0, &ix1, &iy1)) {
      for (const auto& [key, ids] : cells_)
        for (int id : ids)
          if (visit(id)) return true;
      return false;
    }
    for (int iy = iy0; iy <= iy1; ++iy)
      for (int ix = ix0; ix <= ix1; ++ix) {
        const auto it = cells_.find(Key(ix, iy));
        if (it == cells_.end()) continue;
        for (int id : it->second)
          if (visit(id)) return true;
      }
    return false;
  }

 private:
  static constexpr int64_t kMaxCellsPerBox = 1024;

  static uint64_t Key(int ix, int iy) { return (uint64_t(uint32_t(ix)) << 32) | uint32_t(iy); }

  int ToCell(double v) const {
    const double c = std::floor(v * inv_cell_);
    return int(std::clamp(c, -1e9, 1e9));
  }

  bool CellRange(const Box& box, int* ix0, int* iy0, int* ix1, int* iy1) const {
    *ix0 = ToCell(box.x0);
    *iy0 = ToCell(box.y0);
    *ix1 = ToCell(box.x1);
    *iy1 = ToCell(box.y1);
    return int64_t(*ix1 - *ix0 + 1) * int64_t(*iy1 - *iy0 + 1) <= kMaxCellsPerBox;
  }

  double inv_cell_;
  std::unordered_map<uint64_t, std::vector<int>> cells_;
  std::vector<int> large_;
  std::vector<int> stamp_;
  int query_ = 0;
};

// Per-face data the chart builder needs.
struct FaceInfo {
  D3 normal;  // unit, or zero for degenerate faces
  double area = 0;
  bool valid = false;       // indices in range and positions finite
  bool degenerate = false;  // valid but (numerically) zero area: fits any chart
};

struct MeshInfo {
  std::vector<D3> positions;
  // Lowest index of a vertex at exactly the same position. Welded vertices are one vertex for
  // adjacency and UVs, so triangle soups (as glTF often stores meshes) grow connected charts.
  std::vector<int> weld;
  std::vector<FaceInfo> faces;
  std::vector<std::vector<int>> neighbours;  // faces sharing an edge (welded positions)
  double mean_edge = 1;
};

std::vector<int> WeldPositions(const std::vector<Vec3>& positions) {
  std::vector<int> order, weld(positions.size());
  std::iota(weld.begin(), weld.end(), 0);
  for (int v = 0; v < int(positions.size()); ++v)
    if (IsFinite(positions[v])) order.push_back(v);
  // + 0.f turns -0 into +0, so the two compare (and weld) as equal.
  auto key = [&](int v) {
    const Vec3& p = positions[v];
    return std::make_tuple(p.x + 0.f, p.y + 0.f, p.z + 0.f, v);
  };
  std::sort(order.begin(), order.end(), [&](int a, int b) { return key(a) < key(b); });
  for (size_t i = 1; i < order.size(); ++i) {
    const Vec3 &a = positions[order[i - 1]], &b = positions[order[i]];
    if (a.x == b.x && a.y == b.y && a.z == b.z) weld[order[i]] = weld[order[i - 1]];
  }
  return weld;
}

MeshInfo AnalyzeMesh(const Mesh& mesh) {
  MeshInfo info;
  const int nf = mesh.num_faces();
  const int nv = int(mesh.positions.size());
  info.positions.reserve(nv);
  for (const Vec3& p : mesh.positions) info.positions.push_back(ToD3(p));
  info.weld = WeldPositions(mesh.positions);
  info.faces.resize(nf);

  double edge_sum = 0;
  int64_t edge_count = 0;
  for (int f = 0; f < nf; ++f) {
    const Tri& t = mesh.faces[f];
    FaceInfo& fi = info.faces[f];
    if (t[0] < 0 || t[1] < 0 || t[2] < 0 || t[0] >= nv || t[1] >= nv || t[2] >= nv) continue;
    const D3 a = info.positions[t[0]], b = info.positions[t[1]], c = info.positions[t[2]];
    if (!IsFinite(mesh.positions[t[0]]) || !IsFinite(mesh.positions[t[1]]) ||
        !IsFinite(mesh.positions[t[2]]))
      continue;
    fi.valid = true;
    const D3 n = Cross(Sub(b, a), Sub(c, a));
    fi.area = 0.5 * Length(n);
    fi.normal = Normalized(n);
    edge_sum += Length(Sub(b, a)) + Length(Sub(c, b)) + Length(Sub(a, c));
    edge_count += 3;
  }
  if (edge_count > 0 && edge_sum > 0) info.mean_edge = edge_sum / double(edge_count);
  // Relative threshold: a face this thin has no usable normal, and its projection has no area
  // to overlap with, so it may join whichever chart reaches it.
  const double tiny_area = 1e-12 * info.mean_edge * info.mean_edge;
  for (FaceInfo& fi : info.faces)
    if (fi.valid && (fi.area <= tiny_area || Length(fi.normal) == 0)) fi.degenerate = true;

  // Edge adjacency by sorting (edge key, face) pairs; non-manifold edges link all their faces.
  std::vector<std::pair<uint64_t, int>> edges;
  edges.reserve(size_t(3) * nf);
  for (int f = 0; f < nf; ++f) {
    if (!info.faces[f].valid) continue;
    const Tri& t = mesh.faces[f];
    for (int e = 0; e < 3; ++e) {
      const uint32_t a = uint32_t(info.weld[t[e]]), b = uint32_t(info.weld[t[(e + 1) % 3]]);
      if (a == b) continue;
      edges.push_back({(uint64_t(std::min(a, b)) << 32) | std::max(a, b), f});
    }
  }
  std::sort(edges.begin(), edges.end());
  info.neighbours.resize(nf);
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j].first == edges[i].first) ++j;
    for (size_t p = i; p < j; ++p)
      for (size_t q = i; q < j; ++q)
        if (p != q && edges[p].second != edges[q].second)
          info.neighbours[edges[p].second].push_back(edges[q].second);
    i = j;
  }
  for (auto& n : info.neighbours) {
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
  }
  return info;
}

// Orthonormal (u, v) with u x v = n, so counter-clockwise faces (seen from n) stay
// counter-clockwise in the chart.
std::pair<D3, D3> PlaneBasis(D3 n) {
  const D3 helper = std::abs(n.x) < 0.6 ? D3{1, 0, 0} : D3{0, 1, 0};
  const D3 u = Normalized(Cross(helper, n));
  return {u, Cross(n, u)};
}

struct Projection {
  D3 normal{0, 0, 1}, u{1, 0, 0}, v{0, 1, 0};
  Projection() = default;
  explicit Projection(D3 n) : normal(n) { std::tie(u, v) = PlaneBasis(n); }
  D2 operator()(const D3& p) const { return {Dot(p, u), Dot(p, v)}; }
};

// Grows and checks charts; holds scratch buffers shared by all charts of one mesh.
class ChartBuilder {
 public:
  ChartBuilder(const Mesh& mesh, const MeshInfo& info, double max_angle_deg)
      : mesh_(mesh),
        info_(info),
        min_cos_(std::cos(std::clamp(max_angle_deg, 0.0, 179.0) * kPi / 180.0) - 1e-9),
        eps_(1e-9 * info.mean_edge),
        hash_(info.mean_edge, mesh.num_faces()),
        seen_(mesh.num_faces(), 0),
        tris_(mesh.num_faces()) {}

  // Best-first growth from `seed` over faces with owner -1, most aligned with `normal` first.
  // Faces that were tried and refused are appended to `refused` (candidate later seeds).
  std::vector<int> Grow(int seed, D3 normal, const std::vector<int>& owner,
                        std::vector<int>* refused) {
    const Projection proj(normal);
    hash_.Clear();
    ++round_;
    std::vector<int> chart;
    using Item = std::pair<double, int>;  // (alignment, -face): larger first, then lower face
    std::priority_queue<Item> queue;
    queue.push({2.0, -seed});  // the seed goes first whatever its alignment
    seen_[seed] = round_;
    while (!queue.empty()) {
      const int f = -queue.top().second;
      queue.pop();
      if (!Accept(f, proj)) {
        if (refused) refused->push_back(f);
        continue;
      }
      chart.push_back(f);
      for (int g : info_.neighbours[f]) {
        if (owner[g] != -1 || seen_[g] == round_ || !info_.faces[g].valid) continue;
        seen_[g] = round_;
        queue.push({Dot(info_.faces[g].normal, normal), -g});
      }
    }
    return chart;
  }

  // Starts a chart from `faces` projected along `normal`; true when they all fit one chart
  // (cone, winding, no overlap). TryAdd then extends it face by face.
  bool Load(const std::vector<int>& faces, D3 normal) {
    proj_ = Projection(normal);
    hash_.Clear();
    ++round_;
    for (int f : faces)
      if (!Accept(f, proj_)) return false;
    return true;
  }
  bool TryAdd(int f) { return Accept(f, proj_); }

  // Area-weighted mean normal of `faces` (unit), or `fallback` when it vanishes.
  D3 MeanNormal(const std::vector<int>& faces, D3 fallback) const {
    D3 sum{0, 0, 0};
    for (int f : faces) sum = Add(sum, Scale(info_.faces[f].normal, info_.faces[f].area));
    const D3 n = Normalized(sum);
    return Length(n) > 0 ? n : fallback;
  }

  double min_cos() const { return min_cos_; }

 private:
  Tri2 Project(int f, const Projection& proj) const {
    const Tri& t = mesh_.faces[f];
    return {proj(info_.positions[t[0]]), proj(info_.positions[t[1]]), proj(info_.positions[t[2]])};
  }

  // Adds face f to the current chart if it is inside the cone, keeps its winding and
  // overlaps nothing already there.
  bool Accept(int f, const Projection& proj) {
    const FaceInfo& fi = info_.faces[f];
    tris_[f] = Project(f, proj);
    if (fi.degenerate) return true;  // no area: cannot overlap, any plane will do
    if (Dot(fi.normal, proj.normal) < min_cos_) return false;
    const Tri2& tri = tris_[f];
    if (SignedArea(tri) <= 0) return false;
    const Box box = BoundsOf(tri);
    const bool overlaps = hash_.AnyOf(box, [&](int g) {
      return BoxesMeet(box, BoundsOf(tris_[g])) && TrianglesOverlap(tri, tris_[g], eps_);
    });
    if (overlaps) return false;
    hash_.Insert(f, box);
    return true;
  }

  const Mesh& mesh_;
  const MeshInfo& info_;
  double min_cos_;
  double eps_;
  Projection proj_;
  TriangleHash hash_;
  std::vector<int> seen_;
  int round_ = 0;
  std::vector<Tri2> tris_;
};

struct Chart {
  D3 normal;
  std::vector<int> faces;
  double area = 0;
};

// Greedy chart growth. Each chart is grown from its seed, then regrown around the area-weighted
// mean normal of what it covered (which centres the cone and usually covers more). Refused faces
// queue up as the next seeds so that charts tile the surface as a front rather than leaving
// islands between them.
std::vector<Chart> GrowCharts(const MeshInfo& info, ChartBuilder& builder,
                              std::vector<int>& owner) {
  const int nf = int(info.faces.size());
  std::vector<Chart> charts;
  std::deque<int> seeds;
  int next_index = 0;
  auto next_seed = [&]() {
    while (!seeds.empty()) {
      const int f = seeds.front();
      seeds.pop_front();
      if (owner[f] == -1 && !info.faces[f].degenerate) return f;
    }
    while (next_index < nf) {
      const int f = next_index++;
      if (owner[f] == -1 && info.faces[f].valid && !info.faces[f].degenerate) return f;
    }
    return -1;
  };
  for (int seed = next_seed(); seed != -1; seed = next_seed()) {
    D3 normal = info.faces[seed].normal;
    std::vector<int> refused;
    std::vector<int> faces = builder.Grow(seed, normal, owner, &refused);
    for (int iter = 0; iter < 2; ++iter) {
      const D3 mean = builder.MeanNormal(faces, normal);
      if (Dot(info.faces[seed].normal, mean) < builder.min_cos()) break;
      std::vector<int> refused_again;
      std::vector<int> regrown = builder.Grow(seed, mean, owner, &refused_again);
      if (regrown.size() <= faces.size()) break;
      faces = std::move(regrown);
      refused = std::move(refused_again);
      normal = mean;
    }
    const int id = int(charts.size());
    Chart chart{normal, std::move(faces), 0};
    for (int f : chart.faces) {
      owner[f] = id;
      chart.area += info.faces[f].area;
    }
    charts.push_back(std::move(chart));
    seeds.insert(seeds.end(), refused.begin(), refused.end());
  }
  // Degenerate faces nobody reached (e.g. whose neighbours are all degenerate) form charts of
  // their own; they have no area, so they only cost a gutter.
  for (int f = 0; f < nf; ++f) {
    if (owner[f] != -1 || !info.faces[f].valid) continue;
    const D3 normal{0, 0, 1};
    std::vector<int> faces = builder.Grow(f, normal, owner, nullptr);
    const int id = int(charts.size());
    for (int g : faces) owner[g] = id;
    charts.push_back({normal, std::move(faces), 0});
  }
  return charts;
}

// Drops emptied charts and renumbers `owner` to match.
void CompactCharts(std::vector<Chart>& charts, std::vector<int>& owner) {
  std::vector<Chart> kept;
  for (Chart& c : charts)
    if (!c.faces.empty()) kept.push_back(std::move(c));
  charts = std::move(kept);
  for (size_t c = 0; c < charts.size(); ++c)
    for (int f : charts[c].faces) owner[f] = int(c);
}

// Moves faces that stick into a neighbouring chart (two or more edge neighbours there, at most
// one in their own chart, so their own chart stays connected) into it when it can take them.
// This straightens the sawtooth borders greedy growth leaves, and empties one-face charts.
void SmoothBorders(const MeshInfo& info, ChartBuilder& builder, std::vector<Chart>& charts,
                   std::vector<int>& owner) {
  auto count_in = [&](int f, int chart) {
    int n = 0;
    for (int g : info.neighbours[f]) n += owner[g] == chart;
    return n;
  };
  for (int pass = 0; pass < 3; ++pass) {
    bool moved = false;
    for (int c = 0; c < int(charts.size()); ++c) {
      std::vector<int> candidates;
      for (int f : charts[c].faces)
        for (int g : info.neighbours[f])
          if (owner[g] != c && owner[g] >= 0) candidates.push_back(g);
      std::sort(candidates.begin(), candidates.end());
      candidates.erase(std::unique(candidates.begin(), candidates.end()), candidates.end());
      auto sticks_in = [&](int g) { return count_in(g, c) >= 2 && count_in(g, owner[g]) <= 1; };
      candidates.erase(std::remove_if(candidates.begin(), candidates.end(),
                                      [&](int g) { return !sticks_in(g); }),
                       candidates.end());
      if (candidates.empty() || !builder.Load(charts[c].faces, charts[c].normal)) continue;
      for (int g : candidates) {
        if (!sticks_in(g) || !builder.TryAdd(g)) continue;
        Chart& from = charts[owner[g]];
        from.faces.erase(std::find(from.faces.begin(), from.faces.end(), g));
        from.area -= info.faces[g].area;
        charts[c].faces.push_back(g);
        charts[c].area += info.faces[g].area;
        owner[g] = c;
        moved = true;
      }
    }
    if (!moved) break;
  }
  CompactCharts(charts, owner);
}

// Folds small charts into a neighbour when the union still satisfies every chart rule,
// projected along the union's mean normal; each chart saved is one gutter less.
void MergeSmallCharts(const MeshInfo& info, ChartBuilder& builder, std::vector<Chart>& charts,
                      std::vector<int>& owner) {
  if (charts.size() < 2) return;
  double total = 0;
  for (const Chart& c : charts) total += c.area;
  const double small_area = 0.25 * total / double(charts.size());
  constexpr size_t kSmallFaces = 8;

  std::vector<int> order(charts.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return charts[a].area < charts[b].area; });
  for (int c : order) {
    Chart& small = charts[c];
    if (small.faces.empty() || (small.area >= small_area && small.faces.size() >= kSmallFaces))
      continue;
    // Neighbouring charts by number of shared edges, most first.
    std::unordered_map<int, int> shared;
    for (int f : small.faces)
      for (int g : info.neighbours[f])
        if (owner[g] != c && owner[g] >= 0) ++shared[owner[g]];
    std::vector<std::pair<int, int>> candidates;  // (-shared, chart)
    for (const auto& [d, n] : shared) candidates.push_back({-n, d});
    std::sort(candidates.begin(), candidates.end());
    for (const auto& [unused, d] : candidates) {
      Chart& big = charts[d];
      std::vector<int> merged = big.faces;
      merged.insert(merged.end(), small.faces.begin(), small.faces.end());
      D3 normal = big.normal;
      bool fits = builder.Load(merged, normal);
      if (!fits) {
        normal = builder.MeanNormal(merged, big.normal);
        fits = builder.Load(merged, normal);
      }
      if (!fits) continue;
      for (int f : small.faces) owner[f] = d;
      big.faces = std::move(merged);
      big.area += small.area;
      big.normal = normal;
      small.faces.clear();
      small.area = 0;
      break;
    }
  }
  CompactCharts(charts, owner);
}

// Projects the chart along its normal, one point per welded vertex, then aligns it for packing.
FlatChart Flatten(const Mesh& mesh, const MeshInfo& info, const Chart& chart,
                  std::vector<int>& point_of) {
  FlatChart flat;
  const Projection proj(chart.normal);
  for (int f : chart.faces) {
    Tri local;
    for (int k = 0; k < 3; ++k) {
      const int v = info.weld[mesh.faces[f][k]];
      if (point_of[v] < 0) {
        point_of[v] = int(flat.vertices.size());
        flat.vertices.push_back(v);
        flat.points.push_back(proj(info.positions[v]));
      }
      local[k] = point_of[v];
    }
    flat.faces.push_back(local);
  }
  for (int v : flat.vertices) point_of[v] = -1;

  atlas::AlignToMinAreaRect(&flat);
  return flat;
}

double UvArea(const Vec2& a, const Vec2& b, const Vec2& c) {
  return 0.5 * std::abs((double(b.x) - a.x) * (double(c.y) - a.y) -
                        (double(b.y) - a.y) * (double(c.x) - a.x));
}

}  // namespace

AtlasStats BuildUvAtlas(Mesh& mesh, const AtlasOptions& options) {
  const MeshInfo info = AnalyzeMesh(mesh);
  const int nf = mesh.num_faces();
  ChartBuilder builder(mesh, info, options.max_chart_angle_deg);
  std::vector<int> owner(nf, -1);
  std::vector<Chart> charts = GrowCharts(info, builder, owner);
  SmoothBorders(info, builder, charts, owner);
  MergeSmallCharts(info, builder, charts, owner);

  std::vector<int> point_of(mesh.positions.size(), -1);
  std::vector<FlatChart> flats;
  flats.reserve(charts.size());
  for (const Chart& c : charts) flats.push_back(Flatten(mesh, info, c, point_of));

  // The padding is halved until the charts fit at all (only for absurd chart counts).
  const int resolution = std::max(options.resolution, 1);
  const int grid = std::clamp(resolution / 2, 64, 512);
  const double cell = 1.0 / grid;
  double pad = std::max(options.gutter_texels, 0) / double(resolution);
  std::vector<Placement> placed;
  double scale = -1;
  while (true) {
    scale = flats.empty() ? 1 : atlas::FindScale(flats, pad, grid, &placed);
    if (scale > 0 || pad == 0) break;
    pad = pad < 1e-9 ? 0 : pad / 2;
  }
  if (scale <= 0) {  // unreachable in practice: zero padding always packs at a tiny scale
    scale = 0;
    placed.assign(flats.size(), {});
  }

  mesh.uvs.clear();
  mesh.face_uvs.assign(nf, Tri{0, 0, 0});
  for (size_t c = 0; c < charts.size(); ++c) {
    const FlatChart& flat = flats[c];
    const int base = int(mesh.uvs.size());
    for (const D2& uv : atlas::PlacedPoints(flat, placed[c], scale, pad, cell))
      mesh.uvs.push_back({float(uv.x), float(uv.y)});
    for (size_t i = 0; i < charts[c].faces.size(); ++i) {
      const Tri& t = flat.faces[i];
      mesh.face_uvs[charts[c].faces[i]] = {base + t[0], base + t[1], base + t[2]};
    }
  }
  // Faces with invalid indices or positions get a zero-area UV in the corner gutter.
  bool parked = false;
  for (int f = 0; f < nf; ++f)
    if (owner[f] < 0) {
      if (!parked) mesh.uvs.push_back({0, 0});
      parked = true;
      const int idx = int(mesh.uvs.size()) - 1;
      mesh.face_uvs[f] = {idx, idx, idx};
    }

  AtlasStats stats;
  stats.charts = int(charts.size());
  double uv_total = 0, area_total = 0;
  std::vector<double> ratio(nf, -1);
  const double tiny = 1e-12 * info.mean_edge * info.mean_edge;
  for (int f = 0; f < nf; ++f) {
    const Tri& t = mesh.face_uvs[f];
    const double uv = UvArea(mesh.uvs[t[0]], mesh.uvs[t[1]], mesh.uvs[t[2]]);
    uv_total += uv;
    if (!info.faces[f].valid || info.faces[f].area <= tiny) continue;
    area_total += info.faces[f].area;
    ratio[f] = uv / info.faces[f].area;
  }
  stats.utilization = float(uv_total);
  // Stretch relative to the atlas-wide ratio: 1 means the face got its fair share of texels.
  if (area_total > 0 && uv_total > 0) {
    const double global = uv_total / area_total;
    double lo = std::numeric_limits<double>::infinity(), hi = 0;
    for (double r : ratio)
      if (r >= 0) {
        lo = std::min(lo, r / global);
        hi = std::max(hi, r / global);
      }
    stats.min_stretch = float(lo);
    stats.max_stretch = float(hi);
  }
  return stats;
}

bool UvTrianglesOverlap(const Mesh& mesh) {
  if (!mesh.has_uvs()) return false;
  const int n = std::min(mesh.num_faces(), int(mesh.face_uvs.size()));
  const int nuv = int(mesh.uvs.size());
  std::vector<Tri2> tris;
  tris.reserve(n);
  Box bounds{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
             -std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()};
  double extent_sum = 0;
  for (int f = 0; f < n; ++f) {
    const Tri& t = mesh.face_uvs[f];
    Tri2 tri;
    bool ok = true;
    for (int k = 0; k < 3 && ok; ++k) {
      ok = t[k] >= 0 && t[k] < nuv && std::isfinite(mesh.uvs[t[k]].x) &&
           std::isfinite(mesh.uvs[t[k]].y);
      if (ok) tri[k] = {mesh.uvs[t[k]].x, mesh.uvs[t[k]].y};
    }
    if (!ok || SignedArea(tri) == 0) continue;
    const Box b = BoundsOf(tri);
    bounds = {std::min(bounds.x0, b.x0), std::min(bounds.y0, b.y0), std::max(bounds.x1, b.x1),
              std::max(bounds.y1, b.y1)};
    extent_sum += std::max(b.x1 - b.x0, b.y1 - b.y0);
    tris.push_back(tri);
  }
  if (tris.size() < 2) return false;
  const double span = std::max(bounds.x1 - bounds.x0, bounds.y1 - bounds.y0);
  // Penetration below this is float noise of stored UVs, not an overlap.
  const double eps = 1e-6 * span;
  const double cell = std::max(extent_sum / double(tris.size()), span / 4096);
  TriangleHash hash(cell, int(tris.size()));
  for (int i = 0; i < int(tris.size()); ++i) {
    const Box box = BoundsOf(tris[i]);
    const bool hit = hash.AnyOf(box, [&](int j) {
      return BoxesMeet(box, BoundsOf(tris[j])) && TrianglesOverlap(tris[i], tris[j], eps);
    });
    if (hit) return true;
    hash.Insert(i, box);
  }
  return false;
}

}  // namespace pb
