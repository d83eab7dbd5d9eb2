#include "renderer/rasterizer.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <thread>

namespace pb {
namespace {

// Near clip distance (camera space). The far plane is not clipped: depth is reported as is.
constexpr float kNear = 0.01f;
constexpr float kFar = 100.f;
constexpr int kTile = 32;
constexpr int kNarrowWidth = 8;
// Below these sizes a parallel pass costs more in thread start-up than it saves.
constexpr int kVertexGrain = 16384;
constexpr int kFaceGrain = 8192;
constexpr size_t kMaxScratchBytes = size_t(64) << 20;

// A mesh vertex after the view and projection transforms.
struct ProjectedVertex {
  Vec3 cam;      // camera space
  float w = 0;   // clip-space w (camera-space depth)
  float sx = 0;  // pixel coordinates, row 0 at the top
  float sy = 0;
};

// A screen-space triangle ready for scan conversion; a face cut by the near plane gives two.
struct ScreenTri {
  float x[3], y[3], inv_w[3];
  int face;
  int basis;           // -1: corners are the face's own vertices; else an index into the bases
  int x0, y0, x1, y1;  // inclusive pixel bounding box, inside the image
};

// Barycentrics of a clipped triangle's corners with respect to its face, one row per corner.
using Basis = std::array<float, 9>;

// Vertices of a face clipped against the near plane: camera-space point and face barycentrics.
struct ClipVertex {
  Vec3 cam;
  float bary[3];
};

// Working memory kept between calls on one thread: faulting in fresh pages costs about as much
// as rasterizing a small view.
struct Scratch {
  std::vector<ProjectedVertex> projected;
  std::vector<ScreenTri> tris;  // sorted by face
  std::vector<Basis> bases;
  std::vector<uint32_t> bin_start;  // tile t owns bins[bin_start[t], bin_start[t + 1])
  std::vector<uint32_t> bin_fill;
  std::vector<uint32_t> bins;

  void Clear() {
    projected.clear();
    tris.clear();
    bases.clear();
    bin_start.clear();
    bin_fill.clear();
    bins.clear();
  }
  // Drops the memory after an unusually large mesh instead of holding it for good.
  void Trim() {
    const size_t bytes = projected.capacity() * sizeof(ProjectedVertex) +
                         tris.capacity() * sizeof(ScreenTri) + bases.capacity() * sizeof(Basis) +
                         (bin_start.capacity() + bin_fill.capacity() + bins.capacity()) * 4;
    if (bytes > kMaxScratchBytes) *this = Scratch();
  }
};

// Runs fn(chunk) for chunk in [0, chunks) on up to `threads` threads, the caller included.
template <typename Fn>
void ParallelFor(int threads, int chunks, const Fn& fn) {
  threads = std::min(threads, chunks);
  if (threads <= 1) {
    for (int c = 0; c < chunks; ++c) fn(c);
    return;
  }
  std::atomic<int> next{0};
  auto worker = [&] {
    for (int c = next++; c < chunks; c = next++) fn(c);
  };
  std::vector<std::thread> pool;
  pool.reserve(threads - 1);
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();
}

class Rasterizer {
 public:
  Rasterizer(const Mesh& mesh, const Camera& camera, int width, int height, int threads,
             bool cull_backfaces, Scratch& scratch)
      : mesh_(mesh),
        view_(camera.View()),
        proj_(camera.Projection(kNear, kFar)),
        width_(width),
        height_(height),
        threads_(threads),
        cull_backfaces_(cull_backfaces),
        projected_(scratch.projected),
        tris_(scratch.tris),
        bases_(scratch.bases),
        bin_start_(scratch.bin_start),
        bin_fill_(scratch.bin_fill),
        bins_(scratch.bins) {}

  RasterBuffers Run() {
    RasterBuffers out;
    out.width = width_;
    out.height = height_;
    const size_t pixels = size_t(width_) * height_;
    // Clearing the outputs touches fresh pages, as slow as setting up a small mesh: split it
    // over the threads, and for small meshes let it overlap the (then serial) setup.
    const auto clear = [&](int buffer) {
      switch (buffer) {
        case 0:
          out.face.assign(pixels, -1);
          break;
        case 1:
          out.bary.assign(pixels * 3, 0.f);
          break;
        case 2:
          out.depth.assign(pixels, std::numeric_limits<float>::infinity());
          break;
        case 3:
          out.point.assign(pixels, Vec3{});
          break;
        default:
          out.normal.assign(pixels, Vec3{});
          break;
      }
    };
    const auto setup = [&] {
      ProjectVertices();
      SetupTriangles();
      BinTriangles();
    };
    constexpr int kBuffers = 5;
    if (mesh_.num_faces() < kFaceGrain && int(mesh_.positions.size()) < kVertexGrain) {
      ParallelFor(threads_, kBuffers + 1, [&](int task) {
        if (task == 0) {
          setup();
        } else {
          clear(task - 1);
        }
      });
    } else {
      setup();
      ParallelFor(threads_, kBuffers, clear);
    }
    RasterizeTiles(out);
    return out;
  }

 private:
  ProjectedVertex Project(Vec3 cam) const {
    ProjectedVertex v;
    v.cam = cam;
    const auto row = [&](int r) {
      return proj_(r, 0) * cam.x + proj_(r, 1) * cam.y + proj_(r, 2) * cam.z + proj_(r, 3);
    };
    v.w = row(3);
    if (v.w > 0) {
      v.sx = (row(0) / v.w + 1.f) * 0.5f * float(width_);
      v.sy = (1.f - row(1) / v.w) * 0.5f * float(height_);
    }
    return v;
  }

  void ProjectVertices() {
    const int n = int(mesh_.positions.size());
    projected_.resize(n);
    const int chunks = std::max(1, n / kVertexGrain);
    ParallelFor(threads_, chunks, [&](int c) {
      const int begin = int(int64_t(n) * c / chunks), end = int(int64_t(n) * (c + 1) / chunks);
      for (int i = begin; i < end; ++i)
        projected_[i] = Project(view_.TransformPoint(mesh_.positions[i]));
    });
  }

  bool ValidFace(const Tri& tri) const {
    const int n = int(projected_.size());
    for (int i : tri) {
      if (i < 0 || i >= n || !IsFinite(projected_[i].cam)) return false;
    }
    return true;
  }

  // Appends the screen triangle with corners (a, b, c) of `face`, unless it covers no pixel.
  static void Emit(const float (&x)[3], const float (&y)[3], const float (&w)[3], int face,
                   int basis, int width, int height, std::vector<ScreenTri>& out) {
    const double area = (double(x[1]) - x[0]) * (double(y[2]) - y[0]) -
                        (double(x[2]) - x[0]) * (double(y[1]) - y[0]);
    if (!(area != 0) || !std::isfinite(area)) return;
    const double min_x = std::min({x[0], x[1], x[2]}), max_x = std::max({x[0], x[1], x[2]});
    const double min_y = std::min({y[0], y[1], y[2]}), max_y = std::max({y[0], y[1], y[2]});
    // Pixels whose centre (i + 0.5) lies inside the bounding box.
    const double x0 = std::max(0.0, std::ceil(min_x - 0.5));
    const double x1 = std::min(double(width - 1), std::floor(max_x - 0.5));
    const double y0 = std::max(0.0, std::ceil(min_y - 0.5));
    const double y1 = std::min(double(height - 1), std::floor(max_y - 0.5));
    if (x0 > x1 || y0 > y1) return;
    ScreenTri t;
    for (int k = 0; k < 3; ++k) {
      t.x[k] = x[k];
      t.y[k] = y[k];
      t.inv_w[k] = 1.f / w[k];
    }
    t.face = face;
    t.basis = basis;
    t.x0 = int(x0);
    t.x1 = int(x1);
    t.y0 = int(y0);
    t.y1 = int(y1);
    out.push_back(t);
  }

  // Clips `face` against the near plane and emits the visible part as one or two triangles.
  void ClipFace(int face, std::vector<ScreenTri>& out, std::vector<Basis>& bases) const {
    const Tri& tri = mesh_.faces[face];
    ClipVertex poly[4];
    int count = 0;
    for (int k = 0; k < 3; ++k) {
      const int i = tri[k], j = tri[(k + 1) % 3];
      const ProjectedVertex& pi = projected_[i];
      const ProjectedVertex& pj = projected_[j];
      if (pi.w >= kNear) {
        ClipVertex& v = poly[count++];
        v.cam = pi.cam;
        for (int c = 0; c < 3; ++c) v.bary[c] = c == k ? 1.f : 0.f;
      }
      if ((pi.w >= kNear) == (pj.w >= kNear)) continue;
      // Cut the edge in a fixed vertex order so that both faces sharing it agree on the point.
      const bool forward = i < j;
      const ProjectedVertex& a = forward ? pi : pj;
      const ProjectedVertex& b = forward ? pj : pi;
      const double t = (double(kNear) - a.w) / (double(b.w) - a.w);
      ClipVertex& v = poly[count++];
      v.cam = {float(a.cam.x + (double(b.cam.x) - a.cam.x) * t),
               float(a.cam.y + (double(b.cam.y) - a.cam.y) * t),
               float(a.cam.z + (double(b.cam.z) - a.cam.z) * t)};
      const float t_k = float(forward ? t : 1.0 - t);  // weight of corner (k + 1)
      for (int c = 0; c < 3; ++c) v.bary[c] = 0.f;
      v.bary[k] = 1.f - t_k;
      v.bary[(k + 1) % 3] = t_k;
    }
    for (int fan = 1; fan + 1 < count; ++fan) {
      const ClipVertex* corners[3] = {&poly[0], &poly[fan], &poly[fan + 1]};
      float x[3], y[3], w[3];
      Basis basis;
      for (int k = 0; k < 3; ++k) {
        const ProjectedVertex p = Project(corners[k]->cam);
        // A cut point may round a hair behind the plane; it is on it.
        w[k] = std::max(p.w, kNear);
        x[k] = p.sx;
        y[k] = p.sy;
        for (int c = 0; c < 3; ++c) basis[3 * k + c] = corners[k]->bary[c];
      }
      const size_t before = out.size();
      Emit(x, y, w, face, int(bases.size()), width_, height_, out);
      if (out.size() != before) bases.push_back(basis);
    }
  }

  void SetupFace(int face, std::vector<ScreenTri>& out, std::vector<Basis>& bases) const {
    const Tri& tri = mesh_.faces[face];
    if (!ValidFace(tri)) return;
    const ProjectedVertex* v[3] = {&projected_[tri[0]], &projected_[tri[1]], &projected_[tri[2]]};
    if (cull_backfaces_) {
      // OpenGL convention: counter-clockwise faces (normal towards the viewer) are front.
      const Vec3 n = Cross(v[1]->cam - v[0]->cam, v[2]->cam - v[0]->cam);
      if (Dot(n, v[0]->cam) >= 0) return;
    }
    const int in_front = int(v[0]->w >= kNear) + int(v[1]->w >= kNear) + int(v[2]->w >= kNear);
    if (in_front == 0) return;
    if (in_front < 3) {
      ClipFace(face, out, bases);
      return;
    }
    const float x[3] = {v[0]->sx, v[1]->sx, v[2]->sx};
    const float y[3] = {v[0]->sy, v[1]->sy, v[2]->sy};
    const float w[3] = {v[0]->w, v[1]->w, v[2]->w};
    Emit(x, y, w, face, -1, width_, height_, out);
  }

  void SetupTriangles() {
    const int n = mesh_.num_faces();
    const int chunks = std::max(1, n / kFaceGrain);
    if (chunks == 1) {
      for (int f = 0; f < n; ++f) SetupFace(f, tris_, bases_);
      return;
    }
    std::vector<std::vector<ScreenTri>> tris(chunks);
    std::vector<std::vector<Basis>> bases(chunks);
    ParallelFor(threads_, chunks, [&](int c) {
      const int begin = int(int64_t(n) * c / chunks), end = int(int64_t(n) * (c + 1) / chunks);
      tris[c].reserve(end - begin);
      for (int f = begin; f < end; ++f) SetupFace(f, tris[c], bases[c]);
    });
    // Concatenate in chunk order, which keeps the triangles sorted by face.
    size_t total = 0;
    for (const auto& t : tris) total += t.size();
    tris_.reserve(total);
    for (int c = 0; c < chunks; ++c) {
      const int offset = int(bases_.size());
      for (ScreenTri t : tris[c]) {
        if (t.basis >= 0) t.basis += offset;
        tris_.push_back(t);
      }
      bases_.insert(bases_.end(), bases[c].begin(), bases[c].end());
    }
  }

  // Counting sort of triangle indices into the tiles their bounding boxes touch.
  void BinTriangles() {
    tiles_x_ = (width_ + kTile - 1) / kTile;
    tiles_y_ = (height_ + kTile - 1) / kTile;
    bin_start_.assign(size_t(tiles_x_) * tiles_y_ + 1, 0);
    const auto for_each_tile = [&](const ScreenTri& t, auto&& fn) {
      for (int ty = t.y0 / kTile; ty <= t.y1 / kTile; ++ty)
        for (int tx = t.x0 / kTile; tx <= t.x1 / kTile; ++tx) fn(size_t(ty) * tiles_x_ + tx);
    };
    for (const ScreenTri& t : tris_) for_each_tile(t, [&](size_t tile) { ++bin_start_[tile + 1]; });
    for (size_t i = 1; i < bin_start_.size(); ++i) bin_start_[i] += bin_start_[i - 1];
    bins_.resize(bin_start_.back());
    bin_fill_.assign(bin_start_.begin(), bin_start_.end() - 1);
    for (uint32_t i = 0; i < tris_.size(); ++i)
      for_each_tile(tris_[i], [&](size_t tile) { bins_[bin_fill_[tile]++] = i; });
  }

  void RasterizeTiles(RasterBuffers& out) const {
    const int tiles = tiles_x_ * tiles_y_;
    std::vector<int> covered(tiles, 0);
    ParallelFor(threads_, tiles, [&](int tile) { covered[tile] = RasterizeTile(tile, out); });
    for (int c : covered) out.covered += c;
  }

  // Scan-converts one tile's triangles into tile-local buffers, then writes the winners'
  // attributes to `out`. Returns the number of covered pixels.
  int RasterizeTile(int tile, RasterBuffers& out) const {
    const int tx0 = (tile % tiles_x_) * kTile, ty0 = (tile / tiles_x_) * kTile;
    const int tx1 = std::min(tx0 + kTile, width_) - 1, ty1 = std::min(ty0 + kTile, height_) - 1;
    float depth[kTile * kTile];
    int winner[kTile * kTile];  // index into tris_, or -1
    float sub_bary[kTile * kTile][3];
    std::fill(std::begin(depth), std::end(depth), std::numeric_limits<float>::infinity());
    std::fill(std::begin(winner), std::end(winner), -1);

    for (uint32_t b = bin_start_[tile]; b < bin_start_[tile + 1]; ++b) {
      const uint32_t index = bins_[b];
      const ScreenTri& t = tris_[index];
      ScanTriangle(t, int(index), std::max(t.x0, tx0), std::max(t.y0, ty0), std::min(t.x1, tx1),
                   std::min(t.y1, ty1), tx0, ty0, depth, winner, sub_bary);
    }
    return Resolve(tx0, ty0, tx1, ty1, depth, winner, sub_bary, out);
  }

  // Edge function of one triangle edge, evaluated in a canonical vertex order (so the two
  // triangles sharing an edge compute exactly negated values) and then signed for this one.
  struct Edge {
    double cx, cy;       // canonical start vertex
    double dx, sign_dy;  // canonical direction; dy carries the sign
    double inv_sign_dy;
    double sign;
    bool top_left;  // owns pixels exactly on the edge
    double Row(double py) const { return sign * (dx * (py - cy)); }
    double At(double row, double px) const { return row - sign_dy * (px - cx); }
    bool Inside(double value) const { return value > 0 || (value == 0 && top_left); }
    // Narrows [lo, hi] to the pixel columns of this row that may be inside the edge, with a
    // column of slack for rounding; the exact test still decides each of them.
    // Both bounds stay >= 0, so the caller's truncation to int rounds them outwards.
    bool Narrow(double row, double& lo, double& hi) const {
      if (sign_dy == 0) return Inside(row);
      const double crossing = cx + row * inv_sign_dy - 0.5;  // column centred on the edge
      if (sign_dy > 0) {
        hi = std::min(hi, crossing + 1);
      } else {
        lo = std::max(lo, crossing - 1);
      }
      return lo <= hi;
    }
  };

  static Edge MakeEdge(double ax, double ay, double bx, double by, double orientation) {
    Edge e;
    const bool swap = bx < ax || (bx == ax && by < ay);
    e.cx = swap ? bx : ax;
    e.cy = swap ? by : ay;
    e.dx = swap ? ax - bx : bx - ax;
    const double dy = swap ? ay - by : by - ay;
    e.sign = swap ? -orientation : orientation;
    e.sign_dy = e.sign * dy;
    e.inv_sign_dy = e.sign_dy != 0 ? 1 / e.sign_dy : 0;
    // Direction of travel with the interior on the positive side; in y-down pixel space
    // the top-left rule owns horizontal top edges (going +x) and left edges (going -y).
    const double ddx = orientation * (bx - ax), ddy = orientation * (by - ay);
    e.top_left = ddy < 0 || (ddy == 0 && ddx > 0);
    return e;
  }

  void ScanTriangle(const ScreenTri& t, int index, int x0, int y0, int x1, int y1, int tx0, int ty0,
                    float* depth, int* winner, float (*sub_bary)[3]) const {
    if (x0 > x1 || y0 > y1) return;
    const double area = (double(t.x[1]) - t.x[0]) * (double(t.y[2]) - t.y[0]) -
                        (double(t.x[2]) - t.x[0]) * (double(t.y[1]) - t.y[0]);
    const double orientation = area > 0 ? 1 : -1;
    Edge edges[3];
    for (int k = 0; k < 3; ++k) {
      const int a = (k + 1) % 3, b = (k + 2) % 3;  // edge k is opposite corner k
      edges[k] = MakeEdge(t.x[a], t.y[a], t.x[b], t.y[b], orientation);
    }
    const double abs_area = std::fabs(area);
    const double iw0 = t.inv_w[0], iw1 = t.inv_w[1], iw2 = t.inv_w[2];
    // Narrowing each row pays off only when rows are long.
    const bool narrow = x1 - x0 >= kNarrowWidth;
    for (int y = y0; y <= y1; ++y) {
      const double py = y + 0.5;
      const double r0 = edges[0].Row(py), r1 = edges[1].Row(py), r2 = edges[2].Row(py);
      double lo = x0, hi = x1;
      if (narrow && (!edges[0].Narrow(r0, lo, hi) || !edges[1].Narrow(r1, lo, hi) ||
                     !edges[2].Narrow(r2, lo, hi))) {
        continue;
      }
      const int row = (y - ty0) * kTile - tx0;
      for (int x = int(lo); x <= int(hi); ++x) {
        const double px = x + 0.5;
        const double e0 = edges[0].At(r0, px), e1 = edges[1].At(r1, px), e2 = edges[2].At(r2, px);
        if (!edges[0].Inside(e0) || !edges[1].Inside(e1) || !edges[2].Inside(e2)) continue;
        // Perspective-correct: 1/w is affine in screen space, so weight by it and renormalise.
        const double q0 = e0 * iw0, q1 = e1 * iw1, q2 = e2 * iw2;
        const double q = q0 + q1 + q2;
        if (!(q > 0)) continue;
        const float z = float(abs_area / q);
        const int p = row + x;
        const int current = winner[p];
        // Nearest wins; equal depths go to the lower face (tris_ are sorted by face).
        if (z < depth[p] || (z == depth[p] && current >= 0 && t.face < tris_[current].face)) {
          depth[p] = z;
          winner[p] = index;
          const double inv_q = 1.0 / q;
          sub_bary[p][0] = float(q0 * inv_q);
          sub_bary[p][1] = float(q1 * inv_q);
          sub_bary[p][2] = float(q2 * inv_q);
        }
      }
    }
  }

  int Resolve(int tx0, int ty0, int tx1, int ty1, const float* depth, const int* winner,
              const float (*sub_bary)[3], RasterBuffers& out) const {
    int covered = 0;
    int cached_face = -1;
    Vec3 normal;
    for (int y = ty0; y <= ty1; ++y) {
      for (int x = tx0; x <= tx1; ++x) {
        const int p = (y - ty0) * kTile + (x - tx0);
        if (winner[p] < 0) continue;
        const ScreenTri& t = tris_[winner[p]];
        float b[3] = {sub_bary[p][0], sub_bary[p][1], sub_bary[p][2]};
        if (t.basis >= 0) {
          const Basis& m = bases_[t.basis];
          for (int c = 0; c < 3; ++c)
            b[c] = sub_bary[p][0] * m[c] + sub_bary[p][1] * m[3 + c] + sub_bary[p][2] * m[6 + c];
        }
        const Tri& tri = mesh_.faces[t.face];
        if (t.face != cached_face) {
          cached_face = t.face;
          const Vec3 c0 = projected_[tri[0]].cam;
          normal = Normalize(Cross(projected_[tri[1]].cam - c0, projected_[tri[2]].cam - c0));
          if (Dot(normal, c0) > 0) normal = normal * -1.f;  // the camera sits at the origin
        }
        const size_t i = size_t(y) * width_ + x;
        out.face[i] = t.face;
        out.depth[i] = depth[p];
        for (int c = 0; c < 3; ++c) out.bary[3 * i + c] = b[c];
        out.point[i] = mesh_.positions[tri[0]] * b[0] + mesh_.positions[tri[1]] * b[1] +
                       mesh_.positions[tri[2]] * b[2];
        out.normal[i] = normal;
        ++covered;
      }
    }
    return covered;
  }

  const Mesh& mesh_;
  const Mat4 view_, proj_;
  const int width_, height_, threads_;
  const bool cull_backfaces_;

  std::vector<ProjectedVertex>& projected_;
  std::vector<ScreenTri>& tris_;
  std::vector<Basis>& bases_;
  std::vector<uint32_t>& bin_start_;
  std::vector<uint32_t>& bin_fill_;
  std::vector<uint32_t>& bins_;
  int tiles_x_ = 0, tiles_y_ = 0;
};

}  // namespace

RasterBuffers Rasterize(const Mesh& mesh, const Camera& camera, int width, int height,
                        const RasterOptions& options) {
  if (width <= 0 || height <= 0) return RasterBuffers{};
  int threads = options.threads > 0 ? options.threads : int(std::thread::hardware_concurrency());
  threads = std::max(threads, 1);
  thread_local Scratch scratch;
  scratch.Clear();
  RasterBuffers out =
      Rasterizer(mesh, camera, width, height, threads, options.cull_backfaces, scratch).Run();
  scratch.Trim();
  return out;
}

}  // namespace pb
