#include "renderer/camera.h"

#include <cmath>

#include "common/rng.h"

namespace pb {
namespace {

constexpr double kPi = 3.14159265358979323846;
// Below this |sin| between the view direction and `up`, look-at has no stable right axis.
constexpr float kDegenerateUp = 1e-5f;

double Radians(double degrees) { return degrees * kPi / 180.0; }

// An up vector perpendicular enough to `forward` when the requested one is (anti)parallel:
// the world axis least aligned with it, so the choice never flips between nearby directions.
Vec3 FallbackUp(Vec3 forward) {
  const float ax = std::fabs(forward.x), ay = std::fabs(forward.y), az = std::fabs(forward.z);
  if (ax <= ay && ax <= az) return {1, 0, 0};
  if (az <= ay) return {0, 0, 1};
  return {0, 1, 0};
}

}  // namespace

Mat4 Camera::View() const {
  const Vec3 back = Normalize(eye - target);  // camera +z points away from what it looks at
  Vec3 right = Cross(up, back);
  if (Length(right) < kDegenerateUp * Length(up)) right = Cross(FallbackUp(back), back);
  right = Normalize(right);
  const Vec3 true_up = Cross(back, right);
  const Vec3 axes[3] = {right, true_up, back};
  Mat4 view;
  for (int r = 0; r < 3; ++r) {
    view(r, 0) = axes[r].x;
    view(r, 1) = axes[r].y;
    view(r, 2) = axes[r].z;
    view(r, 3) = -Dot(axes[r], eye);
  }
  return view;
}

Mat4 Camera::Projection(float z_near, float z_far) const {
  const float f = float(1.0 / std::tan(Radians(fov_y_deg) / 2));
  Mat4 proj;
  proj(0, 0) = f;
  proj(1, 1) = f;
  proj(2, 2) = (z_far + z_near) / (z_near - z_far);
  proj(2, 3) = 2 * z_far * z_near / (z_near - z_far);
  proj(3, 2) = -1;
  proj(3, 3) = 0;
  return proj;
}

Camera OrbitCamera(float radius, float elevation_deg, float azimuth_deg, Vec3 target,
                   float fov_y_deg) {
  const double e = Radians(elevation_deg), a = Radians(azimuth_deg);
  Camera camera;
  // As the authors: on a sphere around the world origin, not around `target`.
  camera.eye = {float(radius * std::cos(e) * std::cos(a)), float(radius * std::sin(e)),
                float(radius * std::cos(e) * std::sin(a))};
  camera.target = target;
  camera.fov_y_deg = fov_y_deg;
  camera.radius = radius;
  camera.elevation_deg = elevation_deg;
  camera.azimuth_deg = azimuth_deg;
  const Vec3 forward = Normalize(target - camera.eye);
  if (Length(Cross(camera.up, forward)) < kDegenerateUp) {
    // Straight over (or under) the target: keep the limit of the views just below the pole,
    // whose image-up points away from the camera's azimuth.
    const float s = std::sin(e) > 0 ? -1.f : 1.f;
    camera.up = {s * float(std::cos(a)), 0, s * float(std::sin(a))};
  }
  return camera;
}

std::vector<Camera> SampleCameras(const CameraSampling& sampling, uint64_t seed, int count) {
  std::vector<Camera> cameras;
  if (count <= 0) return cameras;
  cameras.reserve(count);
  Rng rng(seed);
  for (int i = 0; i < count; ++i) {
    // Draw order is part of the contract: the same seed must keep giving the same views.
    const float radius = float(rng.Uniform(sampling.radius_min, sampling.radius_max));
    const float elevation = float(rng.Uniform(sampling.elevation_min, sampling.elevation_max));
    const float azimuth =
        float(rng.Uniform(sampling.azimuth_min, sampling.azimuth_max)) + sampling.azimuth_offset;
    cameras.push_back(OrbitCamera(radius, elevation, azimuth, sampling.target, sampling.fov_y_deg));
  }
  return cameras;
}

std::vector<Camera> TurntableCameras(int count, float elevation_deg, float radius, Vec3 target) {
  std::vector<Camera> cameras;
  if (count <= 0) return cameras;
  cameras.reserve(count);
  for (int i = 0; i < count; ++i) {
    cameras.push_back(OrbitCamera(radius, elevation_deg, 360.f * float(i) / float(count), target));
  }
  return cameras;
}

}  // namespace pb
