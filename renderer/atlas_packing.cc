#include "renderer/internal/atlas_packing.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <utility>
#include <vector>

namespace pb {
namespace atlas {
namespace {

std::vector<D2> ConvexHull(std::vector<D2> pts) {
  std::sort(pts.begin(), pts.end(),
            [](D2 a, D2 b) { return a.x < b.x || (a.x == b.x && a.y < b.y); });
  if (pts.size() < 3) return pts;
  std::vector<D2> hull(2 * pts.size());
  size_t k = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    while (k >= 2 && Cross(Sub(hull[k - 1], hull[k - 2]), Sub(pts[i], hull[k - 2])) <= 0) --k;
    hull[k++] = pts[i];
  }
  for (size_t i = pts.size() - 1, lower = k + 1; i > 0; --i) {
    while (k >= lower && Cross(Sub(hull[k - 1], hull[k - 2]), Sub(pts[i - 1], hull[k - 2])) <= 0)
      --k;
    hull[k++] = pts[i - 1];
  }
  hull.resize(k - 1);
  return hull;
}

// Unit direction of the hull edge whose bounding rectangle has the least area (rotating
// calipers, quadratic in hull size, which is small for these charts).
D2 MinAreaRectDirection(const std::vector<D2>& hull) {
  D2 best{1, 0};
  double best_area = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < hull.size(); ++i) {
    const D2 d = Sub(hull[(i + 1) % hull.size()], hull[i]);
    const double len = std::sqrt(Dot(d, d));
    if (!(len > 0)) continue;
    const D2 e{d.x / len, d.y / len};
    double x0 = 0, x1 = 0, y0 = 0, y1 = 0;
    for (size_t j = 0; j < hull.size(); ++j) {
      const double x = Dot(hull[j], e), y = Cross(e, hull[j]);
      if (j == 0 || x < x0) x0 = x;
      if (j == 0 || x > x1) x1 = x;
      if (j == 0 || y < y0) y0 = y;
      if (j == 0 || y > y1) y1 = y;
    }
    const double area = (x1 - x0) * (y1 - y0);
    if (area < best_area) {
      best_area = area;
      best = e;
    }
  }
  return best;
}

// True when triangle t meets the closed box b (separating axes: the box's two, t's three).
bool TriangleMeetsBox(const Tri2& t, const Box& b) {
  if (!BoxesMeet(BoundsOf(t), b)) return false;
  const double area = SignedArea(t);
  for (int e = 0; e < 3; ++e) {
    const D2 a = t[e], d = Sub(t[(e + 1) % 3], t[e]);
    // Outward normal of edge e; the box is separated when even its nearest corner is beyond.
    const D2 n = area >= 0 ? D2{d.y, -d.x} : D2{-d.y, d.x};
    const double nearest = std::min(n.x * (b.x0 - a.x), n.x * (b.x1 - a.x)) +
                           std::min(n.y * (b.y0 - a.y), n.y * (b.y1 - a.y));
    if (nearest > 0) return false;
  }
  return true;
}

// One chart rasterized onto the packing grid at some scale: the cells its triangles, grown by
// the padding, touch; as per-column lowest/highest occupied row in each of the four
// quarter-turn orientations (the packer needs nothing else).
struct Footprint {
  struct Profile {
    int width = 0, height = 0;
    std::vector<int> bottom, top;  // per column; bottom > top for an empty column
  };
  std::array<Profile, 4> turns;
};

// Cells a chart extent (in 3D units) needs on the board, padding included.
int CellsFor(double extent, double scale, double pad, double cell) {
  return std::max(1, int(std::ceil((extent * scale + 2 * pad) / cell - 1e-9)));
}

Footprint Rasterize(const FlatChart& flat, double scale, double pad, double cell) {
  const int w = CellsFor(flat.width, scale, pad, cell);
  const int h = CellsFor(flat.height, scale, pad, cell);
  std::vector<int> col_lo(w, h), col_hi(w, -1), row_lo(h, w), row_hi(h, -1);
  for (const Tri& f : flat.faces) {
    Tri2 t;
    for (int k = 0; k < 3; ++k)
      t[k] = {flat.points[f[k]].x * scale + pad, flat.points[f[k]].y * scale + pad};
    const Box box = BoundsOf(t);
    const int i0 = std::max(0, int(std::floor((box.x0 - pad) / cell)));
    const int i1 = std::min(w - 1, int(std::floor((box.x1 + pad) / cell)));
    const int j0 = std::max(0, int(std::floor((box.y0 - pad) / cell)));
    const int j1 = std::min(h - 1, int(std::floor((box.y1 + pad) / cell)));
    for (int j = j0; j <= j1; ++j)
      for (int i = i0; i <= i1; ++i) {
        if (j >= col_lo[i] && j <= col_hi[i] && i >= row_lo[j] && i <= row_hi[j]) continue;
        const Box c{i * cell - pad, j * cell - pad, (i + 1) * cell + pad, (j + 1) * cell + pad};
        if (!TriangleMeetsBox(t, c)) continue;
        col_lo[i] = std::min(col_lo[i], j);
        col_hi[i] = std::max(col_hi[i], j);
        row_lo[j] = std::min(row_lo[j], i);
        row_hi[j] = std::max(row_hi[j], i);
      }
  }
  // Quarter turn k maps cell (i, j) to: k=1 (h-1-j, i), k=2 (w-1-i, h-1-j), k=3 (j, w-1-i).
  Footprint fp;
  for (int k = 0; k < 4; ++k) {
    Footprint::Profile& p = fp.turns[k];
    p.width = k % 2 ? h : w;
    p.height = k % 2 ? w : h;
    p.bottom.resize(p.width);
    p.top.resize(p.width);
    for (int c = 0; c < p.width; ++c) {
      switch (k) {
        case 0:
          p.bottom[c] = col_lo[c];
          p.top[c] = col_hi[c];
          break;
        case 1:
          p.bottom[c] = row_lo[h - 1 - c];
          p.top[c] = row_hi[h - 1 - c];
          break;
        case 2:
          p.bottom[c] = h - 1 - col_hi[w - 1 - c];
          p.top[c] = h - 1 - col_lo[w - 1 - c];
          break;
        default:
          p.bottom[c] = w - 1 - row_hi[c];
          p.top[c] = w - 1 - row_lo[c];
          break;
      }
    }
  }
  return fp;
}

// Free rows of each column of the packing board, as sorted disjoint [begin, end) runs. A
// footprint's columns are solid between their lowest and highest cell, so a column keeps few
// runs, and charts can still drop into holes and under overhangs of those placed before.
class PackingBoard {
 public:
  static constexpr int kNone = std::numeric_limits<int>::max();

  explicit PackingBoard(int size) : free_(size, {{0, size}}) {}

  // Lowest y at which profile p fits with its left column at x, below `limit` (kNone if not).
  int LowestFit(const Footprint::Profile& p, int x, int limit) const {
    int y = 0;
    // Raise y until every column fits at the same y; each raise is to a free run's start.
    for (bool settled = false; !settled;) {
      if (y == kNone || y + p.height >= limit) return kNone;
      settled = true;
      for (int c = 0; c < p.width && settled; ++c) {
        if (p.bottom[c] > p.top[c]) continue;
        const int fit = FitInColumn(x + c, p.bottom[c], p.top[c], y);
        settled = fit == y;
        y = fit;
      }
    }
    return y;
  }

  void Occupy(const Footprint::Profile& p, int x, int y) {
    for (int c = 0; c < p.width; ++c) {
      if (p.bottom[c] > p.top[c]) continue;
      const int b = y + p.bottom[c], t = y + p.top[c] + 1;
      std::vector<std::pair<int, int>> runs;
      for (const auto& [begin, end] : free_[x + c]) {
        if (end <= b || begin >= t) {
          runs.push_back({begin, end});
          continue;
        }
        if (begin < b) runs.push_back({begin, b});
        if (t < end) runs.push_back({t, end});
      }
      free_[x + c] = std::move(runs);
    }
  }

 private:
  // Lowest y' >= y such that rows [y' + bottom, y' + top] of column col are free.
  int FitInColumn(int col, int bottom, int top, int y) const {
    for (const auto& [begin, end] : free_[col]) {
      const int start = std::max(y, begin - bottom);
      if (start + top < end) return start;
    }
    return kNone;
  }

  std::vector<std::vector<std::pair<int, int>>> free_;
};

// Bottom-left packing of chart footprints: each chart goes, in whichever orientation, where
// its top ends lowest (then leftmost).
bool PackFootprints(const std::vector<Footprint>& fps, const std::vector<int>& order, int grid,
                    std::vector<Placement>* out) {
  PackingBoard board(grid);
  out->assign(fps.size(), {});
  for (int r : order) {
    int best_top = PackingBoard::kNone;
    Placement best{-1, -1, 0};
    for (int k = 0; k < 4; ++k) {
      const Footprint::Profile& p = fps[r].turns[k];
      for (int x = 0; x + p.width <= grid; ++x) {
        const int y = board.LowestFit(p, x, std::min(best_top, grid + 1));
        if (y == PackingBoard::kNone) continue;
        best_top = y + p.height;
        best = {x, y, k};
      }
    }
    if (best.x < 0) return false;
    board.Occupy(fps[r].turns[best.turn], best.x, best.y);
    (*out)[r] = best;
  }
  return true;
}

}  // namespace

void AlignToMinAreaRect(FlatChart* flat) {
  // Rotations only (determinant +1), so windings and the no-overlap property survive.
  const D2 e = MinAreaRectDirection(ConvexHull(flat->points));
  double x0 = std::numeric_limits<double>::infinity(), y0 = x0, x1 = -x0, y1 = -x0;
  for (D2& p : flat->points) {
    p = {Dot(p, e), Cross(e, p)};
    x0 = std::min(x0, p.x);
    x1 = std::max(x1, p.x);
    y0 = std::min(y0, p.y);
    y1 = std::max(y1, p.y);
  }
  const bool turn = (y1 - y0) > (x1 - x0);  // long side horizontal: the packer sorts by height
  for (D2& p : flat->points) p = turn ? D2{y1 - p.y, p.x - x0} : D2{p.x - x0, p.y - y0};
  flat->width = turn ? y1 - y0 : x1 - x0;
  flat->height = turn ? x1 - x0 : y1 - y0;
}

// By bisection (packing success is not quite monotone in the scale, so this finds a good
// feasible scale rather than the supremum).
double FindScale(const std::vector<FlatChart>& flats, double pad, int grid,
                 std::vector<Placement>* out) {
  const double cell = 1.0 / grid;
  double area = 0, longest = 0;
  for (const FlatChart& f : flats) {
    for (const Tri& t : f.faces)
      area += SignedArea({f.points[t[0]], f.points[t[1]], f.points[t[2]]});
    longest = std::max(longest, f.width);
  }
  std::vector<Footprint> fps(flats.size());
  std::vector<int> order(flats.size());
  auto try_scale = [&](double s, std::vector<Placement>* placed) {
    for (size_t c = 0; c < flats.size(); ++c) fps[c] = Rasterize(flats[c], s, pad, cell);
    // Tallest footprints first (their long side is horizontal), small charts fill the rest.
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(),
                     [&](int a, int b) { return fps[a].turns[0].height > fps[b].turns[0].height; });
    return PackFootprints(fps, order, grid, placed);
  };
  if (!(longest > 0)) return try_scale(1, out) ? 1 : -1;  // nothing has extent
  double hi = (1 - 2 * pad) / longest;
  if (area > 0) hi = std::min(hi, 1 / std::sqrt(area));
  if (!(hi > 0)) return -1;
  std::vector<Placement> placed;
  if (try_scale(hi, &placed)) {
    *out = placed;
    return hi;
  }
  double lo = hi;
  for (int halvings = 0;; ++halvings) {
    if (halvings == 20) return -1;
    hi = lo;
    lo /= 2;
    if (try_scale(lo, &placed)) break;
  }
  *out = placed;
  for (int iter = 0; iter < 8; ++iter) {  // to within 0.4% of the best scale
    const double mid = 0.5 * (lo + hi);
    if (try_scale(mid, &placed)) {
      lo = mid;
      *out = placed;
    } else {
      hi = mid;
    }
  }
  return lo;
}

std::vector<D2> PlacedPoints(const FlatChart& flat, const Placement& p, double scale, double pad,
                             double cell) {
  // Footprint size in orientation 0, as Rasterize computed it.
  const double w = CellsFor(flat.width, scale, pad, cell) * cell;
  const double h = CellsFor(flat.height, scale, pad, cell) * cell;
  std::vector<D2> placed;
  placed.reserve(flat.points.size());
  for (const D2& q : flat.points) {
    const D2 a{q.x * scale + pad, q.y * scale + pad};
    // Quarter turns only: the chart stays a rotation of its projection.
    D2 b = a;
    if (p.turn == 1) b = {h - a.y, a.x};
    if (p.turn == 2) b = {w - a.x, h - a.y};
    if (p.turn == 3) b = {a.y, w - a.x};
    placed.push_back({p.x * cell + b.x, p.y * cell + b.y});
  }
  return placed;
}

}  // namespace atlas
}  // namespace pb
