/** @file camera.h
 *  @brief Pinhole cameras: the authors' random training views and fixed turntable views. */
#pragma once

#include <cstdint>
#include <vector>

#include "common/vec.h"

namespace pb {

struct Camera {
  Vec3 eye{0, 0, 1.5f};
  Vec3 target{0, 0.25f, 0};
  Vec3 up{0, 1, 0};
  float fov_y_deg = 60.f;
  // Spherical parameters it was made from (for logs and previews).
  float radius = 0, elevation_deg = 0, azimuth_deg = 0;

  /// World -> camera (right-handed, camera looks down -z).
  Mat4 View() const;
  /// Camera -> clip, OpenGL convention, square aspect.
  Mat4 Projection(float z_near = 0.01f, float z_far = 100.f) const;
};

/// eye = r (cos e cos a, sin e, cos e sin a) on a sphere around the world origin (as the
/// authors), looking at `target`.
Camera OrbitCamera(float radius, float elevation_deg, float azimuth_deg, Vec3 target = {0, 0.25f, 0},
                   float fov_y_deg = 60.f);

struct CameraSampling {
  float radius_min = 1.0f, radius_max = 1.5f;
  float elevation_min = 0.f, elevation_max = 150.f;  // degrees; > 90 passes over the top
  float azimuth_min = 0.f, azimuth_max = 360.f;
  float azimuth_offset = 0.f;  // the authors' init_azim
  Vec3 target{0, 0.25f, 0};
  float fov_y_deg = 60.f;
};

/// `count` i.i.d. views drawn from `seed` (the same seed always gives the same views).
std::vector<Camera> SampleCameras(const CameraSampling& sampling, uint64_t seed, int count);

/// `count` views evenly spaced in azimuth at one elevation, for previews.
std::vector<Camera> TurntableCameras(int count, float elevation_deg = 30.f, float radius = 1.5f,
                                     Vec3 target = {0, 0.25f, 0});

}  // namespace pb
